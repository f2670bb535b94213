"""The numbers of docs/reproduction.md: committed data files in, markdown sections out.

Every number the document reports about our runs sits between ``<!-- repro:NAME -->`` and
``<!-- /repro:NAME -->`` and is written here, by a pure renderer ``render_NAME(data) -> str``
from small data files in ``docs/figures/`` that the analysis scripts commit.  Each script
writes its data files, then calls :func:`write` (load the files back, render, replace the
section), so the section always equals the renderer applied to the committed files, and
``tests/test_reproduction.py`` checks exactly that.  Paragraphs outside the markers are
written by hand and state readings in words (they may quote the paper's published numbers,
attributed; they carry no number of ours).

==========  ===============================================  ==========================================
section     data files (docs/figures/)                        written by
==========  ===============================================  ==========================================
moth        table1_moth.csv, moth_fit.json                    analysis/fig_regularization_path.py
refined     refine_experimental.json                          analysis/refine_experimental.py
fig5        fig5_reward.json                                  analysis/fig_reward.py
fig6        fig6_stationary.json                              analysis/fig_stationary.py
fig8        fig8_artificial_forests.{csv,json}                analysis/fig_artificial_forests.py
fig8_code   fig8_artificial_forests_code.{csv,json}, and the  analysis/fig_artificial_forests.py
            paper layout's csv (densities compared)           --layout code
fig9        fig9_reward_parameters.{csv,json}                 analysis/fig_artificial_forests.py
==========  ===============================================  ==========================================

The section mechanism is the one of docs/benchmarks.md (:mod:`_benchdoc`), marker prefix
``repro``.  This module reads plain csv and json only (no fitting, no plotting).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from _benchdoc import read_section, write_section

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "reproduction.md"
FIG_DIR = ROOT / "docs" / "figures"
PREFIX = "repro"
HEADER = "# Reproduction of the paper's results\n"

#: The paper's published numbers (Table 1, the text of the results sections).
PAPER = {
    "features": ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy"),
    "moth": (0.0000, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546),
    "moth_share": (0.0000, 0.0286, 0.0432, 0.2674, 0.3970, 0.2639),
    "refined": (1.2590, 38.8491, -8.6711, 66.5153, -9.2061, 15.7742),
    "refined_share": (0.0090, 0.2770, 0.0618, 0.4742, 0.0656, 0.1125),
    "lambda": 0.0053,
    "reward_moth": 0.1006,
    "reward_refined": 0.1668,
    "a0": 0.0972,
    "n_moths": 8,
    "n_samples": 62651,
    "density_lo": 1 / 432,
    "density_hi": 1 / 48,
    "within_best": 0.30,
}

#: A damped value counts as agreeing with the exact one within this relative difference.
DAMPED_TOL = 0.03


# ------------------------------------------------------------------------------ formatting
def _f(x: float, d: int = 4) -> str:
    return f"{x:.{d}f}"


def _g(x: float, s: int = 3) -> str:
    return f"{x:.{s}g}"


def _pct(x: float, d: int = 1) -> str:
    return f"{100 * x:.{d}f}%"


def _int(x) -> str:
    return f"{int(x):,}"


def _join(items: list[str]) -> str:
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def ranges(ns) -> str:
    """``[2, 3, 4, 7]`` -> ``"2-4, 7"`` (sorted integers as runs)."""
    ns = sorted(int(n) for n in ns)
    parts, i = [], 0
    while i < len(ns):
        j = i
        while j + 1 < len(ns) and ns[j + 1] == ns[j] + 1:
            j += 1
        parts.append(str(ns[i]) if i == j else f"{ns[i]}-{ns[j]}")
        i = j + 1
    return ", ".join(parts)


def _span(lo: float, hi: float, fmt: str) -> str:
    """``"lo to hi"``, or one value when both print the same."""
    a, b = format(lo, fmt), format(hi, fmt)
    return a if a == b else f"{a} to {b}"


def _share(theta) -> np.ndarray:
    t = np.abs(np.asarray(theta, float))
    return t / t.sum() if t.sum() > 0 else t


def _table(head: list[str], rows: list[list[str]], align: str | None = None) -> str:
    align = align or "l" + "r" * (len(head) - 1)
    sep = ["---" if a == "l" else "---:" for a in align]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------ loading
def _json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def load_moth(figdir: Path = FIG_DIR) -> dict:
    return {"table": pd.read_csv(figdir / "table1_moth.csv"), "fit": _json(figdir / "moth_fit.json")}


def load_refined(figdir: Path = FIG_DIR) -> dict:
    return _json(figdir / "refine_experimental.json")


def load_fig5(figdir: Path = FIG_DIR) -> dict:
    return _json(figdir / "fig5_reward.json")


def load_fig6(figdir: Path = FIG_DIR) -> dict:
    return _json(figdir / "fig6_stationary.json")


def load_fig8(figdir: Path = FIG_DIR, suffix: str = "") -> dict:
    stem = figdir / f"fig8_artificial_forests{suffix}"
    return {"table": pd.read_csv(stem.with_suffix(".csv")), "run": _json(stem.with_suffix(".json"))}


def load_fig8_code(figdir: Path = FIG_DIR) -> dict:
    data = load_fig8(figdir, "_code")
    data["paper_table"] = pd.read_csv(figdir / "fig8_artificial_forests.csv")
    return data


def load_fig9(figdir: Path = FIG_DIR) -> dict:
    return {"table": pd.read_csv(figdir / "fig9_reward_parameters.csv"),
            "run": _json(figdir / "fig9_reward_parameters.json")}


# ------------------------------------------------------------------------------ moth
_CV_LABEL = {"split:0.8": "ours, 80/20 split (the CLI default; theta from Clarabel)",
             "kfold:5": "ours, 5-fold CV", "moth": "ours, leave one moth out",
             "trial": "ours, leave one trial out",
             "paper_lambda": "ours at the paper's lambda (all samples)"}


def entry_lambdas(lambdas, coefs, names) -> list[tuple[str, float]]:
    """Features in order of entry along a path: (name, largest lambda with a non-zero weight)."""
    lam = np.asarray(lambdas, float)
    C = np.asarray(coefs, float)
    out = []
    for j, n in enumerate(names):
        nz = lam[C[j] != 0]
        out.append((n, float(nz.max()) if nz.size else float("nan")))
    return sorted(out, key=lambda t: -t[1] if np.isfinite(t[1]) else np.inf)


def render_moth(data: dict) -> str:
    """The moth half of Table 1, the audit of the fit and the measured statements on Figs 3-4."""
    tab, fit = data["table"], data["fit"]
    names = list(fit["features"])
    d, path, boot = fit["data"], fit["path"], fit["bootstrap"]
    th = np.asarray(fit["theta"], float)
    rows = tab.set_index("key")
    col = [f"theta_{n}" for n in names]
    head = ["", "lambda"] + names
    w_rows = [[f"paper ({PAPER['n_moths']} moths, {_int(PAPER['n_samples'])} samples)", _g(PAPER["lambda"])]
              + [_f(v) for v in PAPER["moth"]]]
    p_rows = [["paper"] + [_pct(v) for v in PAPER["moth_share"]]]
    for key, r in rows.iterrows():
        t = r[col].to_numpy(float)
        w_rows.append([_CV_LABEL.get(key, key), _g(r["lambda"])] + [_f(v) for v in t])
        p_rows.append([_CV_LABEL.get(key, key).split(" (")[0]] + [_pct(v) for v in _share(t)])
    g = fit["grid"]
    out = [
        "Written by `analysis/fig_regularization_path.py` from `figures/table1_moth.csv` and "
        "`figures/moth_fit.json` (which it makes from its own cross-validation runs and from the "
        f"outputs of `{fit['command']}`: `theta.json`, `selection.csv`).",
        "",
        f"Data: {d['n_moths']} moths, {d['n_trials']} trials, {_int(d['n_samples'])} samples x "
        f"{d['n_actions']} actions, the {len(names)} features of Table 1 standardized as in "
        f"`reference-conventions.md` section 5 (data fingerprint {d['fingerprint']}). Grid "
        f"logspace({np.log10(g['lo']):.0f}, {np.log10(g['hi']):.0f}, {g['n']}), mean NLL, cv "
        f"`{fit['cv']['spec']}` (seed {fit['cv']['seed']}); lambda_max = {_g(fit['lambda_max'])}.",
        "",
        "Weights (theta of Eq. 2, standardized features):",
        "",
        _table(head, w_rows),
        "",
        "Table-1 percentages |theta_j| / ||theta||_1:",
        "",
        _table([""] + names, p_rows),
        "",
    ]
    # audit
    se, tu = fit["standard_errors"], fit["theta_unpenalized"]
    a_rows, inside, outside = [], [], []
    for j, n in enumerate(names):
        lo, hi = boot["lo"][j], boot["hi"][j]
        (inside if lo <= PAPER["moth"][j] <= hi else outside).append(n)
        a_rows.append([n, _f(th[j]), _f(tu[j]), _f(se[j], 3), f"[{lo:.2f}, {hi:.2f}]",
                       _pct(boot["frequency"][j], 0)])
    pc = boot["percentiles"]
    out += [
        f"Audit of the reported fit (cv {fit['cv']['spec']}, lambda = {_g(fit['lambda'])}): standard errors of the "
        "unpenalized fit (inverse observed information / n) and the bootstrap resampling whole "
        f"{boot['resampling']} ({boot['n_boot']} replicates, {boot['n_groups']} trials, "
        f"{pc[0]:g}-{pc[1]:g} percentile intervals; selected = share of replicates with a non-zero weight):",
        "",
        _table(["feature", "theta", "theta (lambda = 0)", "se", "bootstrap interval", "selected"], a_rows),
        "",
        f"The paper's weight lies inside our bootstrap interval for {_join(inside) or 'no feature'}"
        + (f", outside it for {_join(outside)}." if outside else "."),
        "",
    ]
    # solvers
    s_rows = [[n, f"{s['objective']:.12f}", f"{s['seconds']:.1f}"] for n, s in fit["solvers"].items()]
    pairs = "; ".join(f"{p}: max |dtheta| {v['max_abs_theta_diff']:.1e}, relative objective difference "
                      f"{v['objective_rel_diff']:.0e}" for p, v in fit["agreement"].items())
    out += [
        f"Solver agreement at the chosen lambda on all {_int(d['n_samples'])} samples ({pairs}):",
        "",
        _table(["solver", "objective", "seconds"], s_rows),
        "",
        "(seconds on a shared machine; `docs/benchmarks.md` times the solvers properly.)",
        "",
    ]
    # measured statements
    lam, val = np.asarray(path["lambda"], float), np.asarray(path["val_nll"], float)
    k = int(np.argmin(np.abs(np.log(lam / PAPER["lambda"]))))
    kc = int(np.argmin(np.abs(lam - fit["lambda"])))
    flat = lam <= 1e-3
    spread = (val[flat].max() - val[flat].min()) / val[flat].min()
    cvs = rows.drop(index=["paper_lambda"], errors="ignore")
    others = cvs.drop(index=[fit["cv"]["spec"]], errors="ignore")
    move = (cvs[col].max() - cvs[col].min()).max()
    share = _share(th)
    pshare = np.asarray(PAPER["moth_share"])
    big = [names.index(n) for n in ("OF", "History", "Energy")]
    osd = [j for j, n in enumerate(names) if n.startswith("OSD")]
    top = names[int(np.argmax(np.abs(th)))]
    ptop = PAPER["features"][int(np.argmax(np.abs(PAPER["moth"])))]
    pl = rows.loc["paper_lambda", col].to_numpy(float) if "paper_lambda" in rows.index else None
    order = entry_lambdas(path["coef_lambda"], path["coefs"], names)
    smallest = "the smallest lambda of the grid" if fit["lambda"] == lam.min() else "inside the grid"
    out += [
        "Measured (computed from the files above):",
        "",
        f"* Fig 3: validation mean NLL {val[kc]:.5f} at the chosen lambda {_g(fit['lambda'])} "
        f"({smallest}) against {val[k]:.5f} at the grid point nearest the paper's {PAPER['lambda']} "
        f"(lambda = {_g(lam[k])}), {(val[k] - val[kc]) / val[kc]:.1e} relative; over lambda <= 1e-3 "
        f"the curve varies by {spread:.1e} relative.",
        f"* The chosen lambda: {_g(fit['lambda'])} with the reported cv ({fit['cv']['spec']}); "
        + _join([f"{_g(r['lambda'])} with {_CV_LABEL[key].replace('ours, ', '')}" for key, r in others.iterrows()])
        + f". Over these fits no weight moves by more than {move:.3f}.",
    ]
    if pl is not None:
        sm = [j for j in osd if abs(th[j]) > 0]
        out.append("* At the paper's lambda (all samples) the OSD weights are "
                   + _join([f"{names[j]} {pl[j]:.3f}" for j in osd])
                   + " (at the chosen lambda " + _join([f"{th[j]:.3f}" for j in sm]) + ").")
    out += [
        f"* OF, History and Energy carry {_pct(share[big].sum())} of ||theta||_1 "
        f"({' + '.join(_pct(share[j]) for j in big)}; paper {_pct(pshare[big].sum())}); the OSD "
        f"features {_pct(share[osd].sum())} (paper {_pct(pshare[osd].sum())}). The largest weight "
        f"in absolute value is {top}'s ({th[names.index(top)]:.3f}); the paper's is {ptop}'s "
        f"({PAPER['moth'][PAPER['features'].index(ptop)]:.4f}).",
        "* Fig 4, order of entry along the training path (largest grid lambda with a non-zero "
        "weight): " + ", ".join(f"{n} ({_g(v, 2)})" for n, v in order) + ".",
    ]
    return "\n".join(out)


# ------------------------------------------------------------------------------ refined
def render_refined(ev: dict) -> str:
    """Table 1's refined column, the rewards (exact and damped) and the top runs."""
    names, m, r, c = ev["features"], ev["moth"], ev["refined"], ev["command"]
    rows = []
    for j, n in enumerate(names):
        rows.append([n, _f(PAPER["moth"][j]), f"{_f(m['theta'][j])} ({m['percentages'][j]:.3f})",
                     f"{_f(PAPER['refined'][j])} ({PAPER['refined_share'][j]:.3f})",
                     f"{_f(r['theta'][j])} ({r['percentages'][j]:.3f})"])
    gain_p = PAPER["reward_refined"] / PAPER["reward_moth"] - 1
    rw = [["moth policy", _f(PAPER["reward_moth"]), _f(m["exact"]), _f(m["damped"])],
          ["refined policy", _f(PAPER["reward_refined"]), _f(r["exact"]), _f(r["damped"])],
          ["increase", f'"more than 60%" ({gain_p:+.1%})', f"{r['exact'] / m['exact'] - 1:+.1%}",
           f"{r['damped'] / m['damped'] - 1:+.1%}"]]
    top = ev["top_runs"]
    t_rows = [[str(t["run"]), _f(t["estimate"]), _f(t["exact"]), "yes" if t["exact"] > m["exact"] else "no"]
              for t in top]
    rw_, fo = ev["reward"], ev["forest"]
    beat = sum(t["exact"] > m["exact"] for t in top)
    zero = sum(t["exact"] < 1e-3 for t in top)
    sh_m, sh_r = np.asarray(m["percentages"]), np.asarray(r["percentages"])
    order = np.argsort(-sh_r)[:2]
    porder = np.argsort(-np.asarray(PAPER["refined_share"]))[:2]
    h = names.index("History") if "History" in names else None
    flip = [n for j, n in enumerate(names) if np.sign(r["theta"][j]) * np.sign(PAPER["refined"][j]) < 0]
    ours_top = _join([f"{names[j]} {_pct(sh_r[j])}" for j in order])
    paper_top = _join([f"{PAPER['features'][j]} {_pct(PAPER['refined_share'][j])}" for j in porder])
    kept_moth = ev.get("kept") == "moth"
    best = (f"run {r['run']} (final estimate {_f(r['estimate'])}), the best by exact reward of the top "
            f"{c['top']} runs by final estimate")
    kept = (f"the moth policy itself: no run reached its exact reward (the best run, {best}, is the "
            "column 'ours refined')" if kept_moth else best)
    nd = ev.get("n_diverged")
    diverged = ("" if nd is None else
                f" Runs that diverged (non-finite theta; excluded): {nd} of {c['runs']}.")
    out = [
        f"Written by `analysis/refine_experimental.py` from `figures/refine_experimental.json` (its "
        f"summary of `python -m mothfit.refine --theta {c['theta']} --runs {c['runs']} --steps "
        f"{c['steps']} --top {c['top']} --seed {c['seed']} --out {c['out']}`). Moth "
        f"theta: `{c['theta']}`. Data: the forest of {fo['n_trees']} trees, grid {fo['n_x']} x "
        f"{fo['n_y']}, fog {fo['fog']}, reward alpha = {rw_['alpha']:g}, beta = {rw_['beta']:g}, "
        f"P = {rw_['peak']:g}, f(0) = {rw_['f0']:g}. Actor rule: `{ev['actor_critic']['actor']}` "
        "(the code's: theta += eta Gamma ||psi||^2 r), critic r = -A^{-1} b.",
        "",
        _table(["feature", "paper moth", "ours moth (share)", "paper refined (share)", "ours refined (share)"], rows),
        "",
        _table(["expected average reward (Eq. 3 on the reduced chain, Eq. 11)", "paper",
                "ours, exact stationary", "ours, published damped iteration"], rw),
        "",
        f"Kept: {kept}.{diverged}",
        "",
        _table(["run", "final estimate", "exact reward", "beats the moth policy"], t_rows),
        "",
    ]
    extra = ev.get("extra") or {}
    if extra:
        out += ["Also recorded by the refine command: "
                + "; ".join(f"{k.replace('_', ' ')} {v}" for k, v in extra.items()) + ".", ""]
    out += [
        f"Stationary residuals ||pi T - pi||_1: moth {m['residual']:.1e}, refined {r['residual']:.1e}. "
        f"Timing: table {ev['seconds']['table']:.0f} s, {c['runs']} runs {ev['seconds']['runs']:.0f} s "
        f"(mean {ev['seconds']['per_run_mean']:.3f} s per run).",
        "",
        "Measured (computed from the file above):",
        "",
        f"* The moth policy's damped value {_f(m['damped'])} is {m['damped'] / PAPER['a0'] - 1:+.1%} "
        f"from the paper's a_0 = {PAPER['a0']} (and {m['damped'] / PAPER['reward_moth'] - 1:+.1%} from its "
        f"Table 1 reward {PAPER['reward_moth']}); its exact value {_f(m['exact'])} is "
        f"{m['exact'] / m['damped'] - 1:+.1%} from the damped one.",
        f"* {beat} of the top {len(top)} runs beat the moth policy exactly; {zero} collapsed to a "
        "reward below 0.001.",
        f"* The refined policy's two largest shares: {ours_top} (paper: {paper_top})."
        + (f" History's share falls from {_pct(sh_m[h])} to {_pct(sh_r[h])} (paper: from "
           f"{_pct(PAPER['moth_share'][h])} to {_pct(PAPER['refined_share'][h])})." if h is not None else "")
        + (f" Weights of the opposite sign to the paper's refined ones: {_join(flip)}." if flip
           else " Every weight has the sign of the paper's refined one."),
    ]
    return "\n".join(out)


# ------------------------------------------------------------------------------ Figs 5-6
def render_fig5(d: dict) -> str:
    """The measured description of Fig 5 (the reward map and f)."""
    return "\n".join([
        "Written by `analysis/fig_reward.py` from `figures/fig5_reward.json`.",
        "",
        f"* (b) f for alpha = {d['alpha']:g}, beta = {d['beta']:g}: f(0) = {d['f0']:g} (the code's; the "
        f"paper's text writes {d['f0_paper']:g}), 0 at alpha = {d['alpha']:g} radius, the peak "
        f"P = {d['peak']:g} at (alpha + gamma) / 2 = {(d['alpha'] + d['gamma']) / 2:.1f} radii, back to 0 "
        f"at gamma = beta / sin(pi / 72) = {d['gamma']:.1f} radii.",
        f"* (a) the normalized reward over the {d['n_x']} x {d['n_y']} cells of the experimental forest "
        f"ranges from {d['min']:.4g} to {d['max']:.4g}; {_pct(d['share_positive'])} of the cells are positive, "
        f"{_pct(d['share_trunk'], 2)} lie inside a trunk (values in [{d['trunk_min']:.4g}, {d['trunk_max']:.2g}]), "
        f"{_pct(d['share_zero'])} are beyond every tree's reach (reward 0).",
    ])


def render_fig6(d: dict) -> str:
    """The measured concentration of the stationary distributions of Fig 6."""
    rows = []
    for key, lab in (("moth", "moth policy"), ("refined", "refined policy")):
        s = d[key]
        rows.append([lab, _f(s["exact"]), _pct(s["top100_mass"]), _pct(s["share_above_1e-6"]),
                     _pct(s["mass_in_forest_box"]), f"{s['max_over_uniform']:,.1f}"])
    return "\n".join([
        "Written by `analysis/fig_stationary.py` from `figures/fig6_stationary.json` (its summary of "
        "`out/real/refine/stationary.npz`).",
        "",
        _table(["", "exact R", "mass in the top 100 cells", "cells above 1e-6",
                f"mass in the trees' bounding box ({_pct(d['box_share_cells'])} of the cells)",
                "largest pi / uniform"], rows),
    ])


# ------------------------------------------------------------------------------ Fig 8
def damped_gap(df: pd.DataFrame, policy: str) -> pd.Series:
    """Relative difference damped / exact - 1 of one policy, indexed by n."""
    return (df[f"R_{policy}_damped"] / df[f"R_{policy}"] - 1).set_axis(df["n"].to_numpy())


def damped_statement(df: pd.DataFrame, policy: str, label: str, var: str = "n",
                     tol: float = DAMPED_TOL) -> str:
    """How far the published damped iteration is from the exact value, computed from ``df``."""
    gap = damped_gap(df, policy)
    close, far = gap[gap.abs() <= tol], gap[gap.abs() > tol]
    parts = []
    if len(close):
        parts.append(f"within {tol:.0%} of the exact value for {var} = {ranges(close.index)} "
                     f"(at most {close.abs().max():.1%})")
    if len(far):
        side = "below" if (far < 0).all() else ("above" if (far > 0).all() else "away from")
        parts.append(f"{far.abs().min():.1%} to {far.abs().max():.1%} {side} it for {var} = {ranges(far.index)}")
    return f"for the {label}, the damped iteration is " + _join(parts)


def best_statement(df: pd.DataFrame, var: str = "n") -> str:
    """Where R_best exceeds R_AC, computed from ``df``."""
    m = df["R_best"] / df["R_AC"] - 1
    m.index = df[var if var in df else "n"].to_numpy()
    above, below = m[m > 0], m[m <= 0]
    if not len(below):
        k = int(above.idxmin())
        return (f"R_best exceeds R_AC at every {var} (by {above.min():.1%} at {var} = {k}, the smallest "
                f"margin, up to {above.max():.1%})")
    s = f"R_best exceeds R_AC for {var} = {ranges(above.index)}" if len(above) else "R_best never exceeds R_AC"
    return s + f", except at {var} = {ranges(below.index)} (R_best / R_AC {_join([f'{1 + v:.3f}' for v in below])})"


def _fig8_rows(df: pd.DataFrame, code: bool) -> list[list[str]]:
    rows = []
    for _, r in df.iterrows():
        dens = f"1/{1 / r['density']:.0f}" if not code else _f(r["density"], 3)
        row = [str(int(r["n"]))] + ([r["block_m"]] if code else []) + [
            dens, _f(r["R_moth"]), _f(r["R_AC"]), _f(r["R_best"]), _f(r["R_mean_cells"]),
            _f(r["moth_over_AC"], 3), _f(r["moth_over_best"], 3)]
        rows.append(row)
    return rows


def _fig8_head(run: dict, which: str) -> str:
    return (f"Written by `analysis/fig_artificial_forests.py{' --layout code' if run['layout'] == 'code' else ''}` "
            f"({run['seconds']:.0f} s) to `figures/{which}.csv` and `.json`, from the moth theta "
            f"(`{run['moth']['path']}`) and the policy refined in the experimental forest "
            f"(`{run['refined']['path']}`). Fog {run['fog']}, reward alpha = {run['reward']['alpha']:g}, "
            f"beta = {run['reward']['beta']:g}. R is the exact expected average reward of the reduced "
            f"chain (Eq. 11); R_best: {run['runs']} actor-critic runs of {run['steps']} steps from the "
            f"moth policy in each forest, the top {run['top']} by final estimate evaluated exactly "
            f"(seed {run['seed']} + n); R_mean: the mean reward over the forest's cells.")


def _common_fig8(df: pd.DataFrame, var: str) -> list[str]:
    oa, ob = df["moth_over_AC"].to_numpy(), df["moth_over_best"].to_numpy()
    n = df["n"].to_numpy()
    win = n[oa > 1]
    near = n[ob >= 1 - PAPER["within_best"]]
    rm = (df["R_moth"] / df["R_mean_cells"]).to_numpy()
    return [
        f"* R_moth / R_AC goes from {oa[0]:.3f} ({var} = {n[0]}) to {oa[-1]:.3f} ({var} = {n[-1]}); "
        + (f"it exceeds 1 (the moth policy beats the refined one) for {var} = {ranges(win)}."
           if win.size else "it never exceeds 1."),
        f"* R_moth / R_best goes from {ob[0]:.3f} to {ob[-1]:.3f}; the moth policy is within "
        f"{PAPER['within_best']:.0%} of the best (ratio >= {1 - PAPER['within_best']:.1f}) for "
        + (f"{var} = {ranges(near)}." if near.size else f"no {var}."),
        f"* R_moth / R_mean lies between {rm.min():.2f} and {rm.max():.2f}.",
        f"* R_best lies between {df['R_best'].min():.3f} and {df['R_best'].max():.3f}; "
        + best_statement(df, var) + ".",
        "* Damped against exact: " + damped_statement(df, "moth", "moth policy", var) + "; "
        + damped_statement(df, "AC", "AC policy", var) + ".",
    ]


def render_fig8(data: dict) -> str:
    """Fig 8 in the paper's layout: the table and the measured statements."""
    df, run = data["table"], data["run"]
    names = run["features"]
    ac = np.asarray(run["refined"]["theta"], float)
    sh = _share(ac)
    order = np.argsort(-sh)[:2]
    n = df["n"].to_numpy()
    inner = df[(df["density"] >= PAPER["density_lo"] * (1 - 1e-9)) & (df["density"] <= PAPER["density_hi"] * (1 + 1e-9))]
    out = [
        _fig8_head(run, "fig8_artificial_forests")
        + " Forests: the paper's layout, blocks of 4n x 3n m with one tree of radius "
        f"{run['tree_radius']:g} m, tiled periodically.",
        "",
        _table(["n", "density (trees/m^2)", "R_moth", "R_AC", "R_best", "R_mean", "R_moth / R_AC",
                "R_moth / R_best"], _fig8_rows(df, code=False), "r" * 8),
        "",
        "Measured (computed from the files above):",
        "",
        *_common_fig8(df, "n"),
        f"* R_AC lies between {df['R_AC'].min():.3f} and {df['R_AC'].max():.3f} over n = {ranges(n)} "
        f"({_join([f'{v:.3f} at n = {k}' for k, v in zip(n[[0, -1]], df['R_AC'].iloc[[0, -1]])])}); R_moth falls "
        f"{df['R_moth'].iloc[0] / df['R_moth'].iloc[-1]:.0f}-fold and the density {df['density'].iloc[0] / df['density'].iloc[-1]:.0f}-fold. "
        "The AC policy's largest weights: "
        + _join([f"{names[j]} ({ac[j]:+.1f})" for j in order]) + ".",
        f"* Over the paper's densities 1/48 to 1/432 (n = {ranges(inner['n'])}), R_moth / R_best is "
        f"at most {inner['moth_over_best'].max():.3f}.",
    ]
    return "\n".join(out)


def render_fig8_code(data: dict) -> str:
    """Fig 8 in the published code's layout, and its density against the paper's layout."""
    df, run, paper = data["table"], data["run"], data["paper_table"]
    both = df.merge(paper[["n", "density"]], on="n", suffixes=("", "_paper"))
    ratio = both["density"] / both["density_paper"]
    win = df[df["moth_over_AC"] > 1]
    gaps = "; ".join(f"k = {int(r['n'])}: {1 - r['moth_over_best']:.0%}" for _, r in win.iterrows())
    out = [
        _fig8_head(run, "fig8_artificial_forests_code")
        + " Forests: the published code's layout, blocks of 3k x 4k cells of the experimental "
        "forest's widths, the tree at the centre of cell (0, 0).",
        "",
        _table(["k", "block (m)", "density (trees/m^2)", "R_moth", "R_AC", "R_best", "R_mean",
                "R_moth / R_AC", "R_moth / R_best"], _fig8_rows(df, code=True), "rlrrrrrrr"),
        "",
        "Measured (computed from the files above):",
        "",
        *_common_fig8(df, "k"),
        f"* Where the moth policy beats the refined one, its shortfall from the best, 1 - R_moth / R_best: "
        f"{gaps or 'none'}.",
        f"* At the same n = k these forests are {_span(ratio.min(), ratio.max(), '.1f')} times denser than "
        f"the paper's layout (block k = {int(df['n'].iloc[0])}: {df['block_m'].iloc[0]} m; "
        f"k = {int(df['n'].iloc[-1])}: {df['block_m'].iloc[-1]} m).",
    ]
    return "\n".join(out)


# ------------------------------------------------------------------------------ Fig 9
def render_fig9(data: dict) -> str:
    """Fig 9: the reward's alpha and beta varied in one forest."""
    df, run = data["table"], data["run"]
    rows = [[r["vary"], f"{r['alpha']:g}", f"{r['beta']:g}", _f(r["R_moth"]), _f(r["R_AC"]),
             _f(r["R_mean_cells"]), _f(r["moth_over_AC"], 3)] for _, r in df.iterrows()]
    a, b = df[df["vary"] == "alpha"], df[df["vary"] == "beta"]
    above = a[a["moth_over_AC"] > 1]["alpha"]
    near = a.iloc[int(np.argmin(np.abs(np.log(a["moth_over_AC"]))))]
    mono = bool(np.all(np.diff(b["moth_over_AC"]) > 0))
    return "\n".join([
        f"Written by `analysis/fig_artificial_forests.py` ({run['seconds']:.0f} s) to "
        f"`figures/fig9_reward_parameters.csv` and `.json`: the {run['layout']} layout's n = {run['n']} "
        f"forest ({run['block_m']} m block), exact rewards, alpha varied with beta = 1 and beta "
        "varied with alpha = 1.",
        "",
        _table(["varied", "alpha", "beta", "R_moth", "R_AC", "R_mean", "R_moth / R_AC"], rows, "lrrrrrr"),
        "",
        "Measured (computed from the files above):",
        "",
        f"* alpha: R_moth / R_AC goes from {a['moth_over_AC'].iloc[0]:.3f} (alpha = {a['alpha'].iloc[0]:g}) "
        f"to {a['moth_over_AC'].iloc[-1]:.2f} (alpha = {a['alpha'].iloc[-1]:g}); closest to 1 at alpha = "
        f"{near['alpha']:g} ({near['moth_over_AC']:.3f}); above 1 for alpha = "
        + (_join([f"{v:g}" for v in above]) if len(above) else "none") + ". "
        f"R_AC falls from {a['R_AC'].max():.3f} to {a['R_AC'].min():.4f}; R_moth stays between "
        f"{a['R_moth'].min():.4f} and {a['R_moth'].max():.4f} (R_mean {a['R_mean_cells'].min():.4f} to "
        f"{a['R_mean_cells'].max():.4f}).",
        f"* beta: R_moth / R_AC goes from {b['moth_over_AC'].iloc[0]:.3f} (beta = {b['beta'].iloc[0]:g}) to "
        f"{b['moth_over_AC'].iloc[-1]:.3f} (beta = {b['beta'].iloc[-1]:g})"
        + (", rising with beta at every step." if mono else ", not monotonically."),
    ])


# ------------------------------------------------------------------------------ registry
#: name -> (loader, renderer, data files relative to docs/figures/)
SECTIONS: dict[str, tuple[Callable, Callable, tuple[str, ...]]] = {
    "moth": (load_moth, render_moth, ("table1_moth.csv", "moth_fit.json")),
    "refined": (load_refined, render_refined, ("refine_experimental.json",)),
    "fig5": (load_fig5, render_fig5, ("fig5_reward.json",)),
    "fig6": (load_fig6, render_fig6, ("fig6_stationary.json",)),
    "fig8": (load_fig8, render_fig8, ("fig8_artificial_forests.csv", "fig8_artificial_forests.json")),
    "fig8_code": (load_fig8_code, render_fig8_code,
                  ("fig8_artificial_forests_code.csv", "fig8_artificial_forests_code.json",
                   "fig8_artificial_forests.csv")),
    "fig9": (load_fig9, render_fig9, ("fig9_reward_parameters.csv", "fig9_reward_parameters.json")),
}


def render(name: str, figdir: Path = FIG_DIR) -> str:
    """The markdown of section ``name`` from the data files in ``figdir``."""
    load, rend, _ = SECTIONS[name]
    return rend(load(figdir))


def update_section(name: str, body: str, doc: Path = DOC) -> Path:
    """Replace the section ``<!-- repro:NAME -->`` of docs/reproduction.md with ``body``."""
    return write_section(doc, PREFIX, name, body, HEADER)


def section(name: str, doc: Path = DOC) -> str | None:
    """The current body of section ``name`` in ``doc`` (None if absent)."""
    return read_section(Path(doc).read_text(), PREFIX, name)


def write(name: str, figdir: Path = FIG_DIR, doc: Path = DOC) -> Path:
    """Render section ``name`` from the committed data files and write it into ``doc``."""
    return update_section(name, render(name, figdir), doc)


def rel(path) -> str:
    """``path`` relative to the repository's root (``../shared/...`` for the data beside the
    checkout): no absolute path goes into a committed file."""
    return Path(os.path.relpath(Path(path).resolve(), ROOT)).as_posix()
