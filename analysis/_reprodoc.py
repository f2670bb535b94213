"""The numbers of docs/reproduction.md: committed data files in, markdown sections out.

Every number the document reports about our runs sits between ``<!-- repro:NAME -->`` and
``<!-- /repro:NAME -->`` and is written here, by a pure renderer ``render_NAME(data) -> str``
from small data files in ``docs/figures/`` that the analysis scripts commit.  Each script
writes its data files, then calls :func:`write` (load the files back, render, replace the
section), so the section always equals the renderer applied to the committed files, and
``tests/test_reproduction.py`` checks exactly that.  Every comparison a reading draws (our
numbers against each other or against the paper's: above or below, overlapping or not,
reproduced or not) is a statement computed here, its words chosen from the numbers, so that a
change of a committed value turns the statement instead of leaving a stale reading.  The
paragraphs outside the markers are written by hand: they say what the paper reports, point to
the computed statements and give explanations marked as readings; they carry no number of any
form beyond the paper's references and quoted published values (tested).

After a change of a renderer, ``python analysis/_reprodoc.py`` rewrites every section in place
from the committed data files (:func:`write_all`; ``--check`` only lists the stale ones).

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
study       study_policies.json                               analysis/study_policies.py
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
    "train_share": 0.8,
    "gain": 0.60,
    "reward_range": (-0.1, 1.0),
}

#: The published code's settings where they differ from the paper's text (its one random split).
PUBLISHED_CODE = {"train_share": 0.7}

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


# ------------------------------------------------------------------------------ comparisons in words
# The readings of the document compare numbers; these helpers let a renderer choose the words
# from the numbers, so that a reading turns with the data instead of going stale.
def _than(a: float, b: float, more: str = "above", less: str = "below", same: str = "equal to") -> str:
    """The word comparing ``a`` with ``b``."""
    return more if a > b else (less if a < b else same)


def _count_word(a: int, b: int) -> str:
    """``"fewer"``, ``"more"`` or ``"as many"``: a count against another."""
    return "fewer" if a < b else ("more" if a > b else "as many")


def overlap_word(m1: float, c1: float, m2: float, c2: float) -> str:
    """Whether the intervals ``m1 ± c1`` and ``m2 ± c2`` share a point: ``"overlap"`` or
    ``"do not overlap"``."""
    return "overlap" if abs(m1 - m2) <= c1 + c2 else "do not overlap"


def _every(mask, index, var: str, every: str, some: str, none: str) -> str:
    """``every`` when ``mask`` holds everywhere, ``none`` nowhere, else ``some`` followed by where."""
    mask = np.asarray(mask, bool)
    if mask.all():
        return every
    if not mask.any():
        return none
    return f"{some} {var} = {ranges(np.asarray(index)[mask])}"


def _monotone(values, index, var: str, rising: str = "rises", falling: str = "falls") -> str:
    """How a sequence moves along ``index``: ``"rises at every step"``, ``"falls at every step"``,
    or its prevailing direction and the steps that go the other way (or stay)."""
    v, ix = np.asarray(values, float), list(np.asarray(index))
    dv = np.diff(v)
    if (dv > 0).all():
        return f"{rising} at every step"
    if (dv < 0).all():
        return f"{falling} at every step"
    up = int((dv > 0).sum()) >= int((dv < 0).sum())
    steps = [f"{var} = {ix[i]:g} to {ix[i + 1]:g}" for i, d in enumerate(dv) if (d <= 0 if up else d >= 0)]
    return f"{rising if up else falling} at every step but {_join(steps)}"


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
    bad = [p for p, v in fit["agreement"].items() if not v["ok"]]
    verdict = ("every pair within the tolerances of `mothfit.fit.audit.solver_agreement`" if not bad
               else f"outside the tolerances of `mothfit.fit.audit.solver_agreement`: {_join(bad)}")
    out += [
        f"Solver agreement at the chosen lambda on all {_int(d['n_samples'])} samples ({pairs}; {verdict}):",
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
        *_moth_readings(fit, rows, cvs, col, names, pl),
    ]
    return "\n".join(out)


def _moth_readings(fit: dict, rows: pd.DataFrame, cvs: pd.DataFrame, col: list[str], names: list[str],
                   pl) -> list[str]:
    """The comparisons the hand-written reading of section moth points to: our data, split, lambdas,
    uncertainty and ranking of the features against the paper's, in words chosen from the numbers."""
    d, boot = fit["data"], fit["bootstrap"]
    th = np.asarray(fit["theta"], float)
    out = [f"* The data against the paper's: {d['n_moths']} moths against its {PAPER['n_moths']} "
           f"({_count_word(d['n_moths'], PAPER['n_moths'])}), {_int(d['n_samples'])} samples against its "
           f"{_int(PAPER['n_samples'])} ({_count_word(d['n_samples'], PAPER['n_samples'])}; "
           f"{_pct(d['n_samples'] / PAPER['n_samples'])} of them)."]
    spec = fit["cv"]["spec"]
    if spec.startswith("split:"):
        tr, pt, ct = float(spec.split(":")[1]), PAPER["train_share"], PUBLISHED_CODE["train_share"]
        name = lambda t: f"{t:.0%}/{1 - t:.0%}"  # noqa: E731
        out.append(f"* The reported cv splits the samples {name(tr)} (training / validation): "
                   + ("the paper's proportions" if np.isclose(tr, pt) else f"not the paper's {name(pt)}")
                   + (", the published code's" if np.isclose(tr, ct) else f", not the published code's {name(ct)}")
                   + f"; its random draw is its own (seed {fit['cv']['seed']}).")
    lam = cvs["lambda"].to_numpy(float)
    nb = int((lam < PAPER["lambda"]).sum())
    where = ("every one lies below" if nb == lam.size else "none lies below" if nb == 0
             else f"{nb} of the {lam.size} lie below")
    out.append(f"* The lambdas chosen by the {lam.size} cross-validations span {_g(lam.min())} to {_g(lam.max())} "
               f"(largest / least {lam.max() / lam.min():.1f}); {where} the paper's {PAPER['lambda']}. Over them no "
               f"weight moves by more than {(cvs[col].max() - cvs[col].min()).max() / np.abs(th).max():.1%} of the "
               "largest weight in absolute value.")
    osd = [j for j, n in enumerate(names) if n.startswith("OSD")]
    if pl is not None:
        smaller = [names[j] for j in osd if abs(pl[j]) < abs(th[j])]
        other = [names[j] for j in osd if abs(pl[j]) >= abs(th[j])]
        out.append("* At the paper's lambda the OSD weights are smaller in absolute value than at the chosen "
                   "lambda for " + (_join(smaller) or "none of them")
                   + (f", not for {_join(other)}." if other else "."))
    se = np.asarray(fit["standard_errors"], float)
    q = (np.asarray(boot["hi"]) - np.asarray(boot["lo"])) / (2 * 1.96 * se)
    wide = [n for n, v in zip(names, q) if v > 1]
    out.append(f"* The bootstrap intervals over whole {boot['resampling']} are {_span(q.min(), q.max(), '.1f')} "
               "times as wide as the unpenalized fit's ± 1.96 se: wider "
               + ("for every feature" if len(wide) == len(names) else f"for {_join(wide) or 'no feature'} only")
               + ".")
    # the paper's ranking of the features (Fig 4 and Table 1): OF, History and Energy most important, OSD least
    share, pshare = _share(th), np.asarray(PAPER["moth_share"])
    big = [names.index(n) for n in ("OF", "History", "Energy")]
    order = [n for n, _ in entry_lambdas(fit["path"]["coef_lambda"], fit["path"]["coefs"], names)]
    checks = {
        "OF, History and Energy carry more than half of the sum of |theta_j|": share[big].sum() > 0.5,
        "each of them a larger share than every OSD feature": share[big].min() > share[osd].max(),
        "every OSD feature enters the path after OF, History and Energy":
            max(order.index(names[j]) for j in big) < min(order.index(names[j]) for j in osd),
    }
    paper_ok = pshare[big].sum() > 0.5 and pshare[big].min() > pshare[osd].max()
    fails = [k for k, v in checks.items() if not v]
    top = int(np.argmax(np.abs(th)))
    ptop = int(np.argmax(np.abs(PAPER["moth"])))
    low, plow = int(np.argmin(share)), int(np.argmin(pshare))
    out.append("* Against the paper's reading of Fig 4 and Table 1 (optical flow, control history and energy the "
               "most important features, obstacle spatial density the least): in our fit "
               + _join([k if v else "not " + k[0].lower() + k[1:] for k, v in checks.items()])
               + ("; so the reading holds in our fit" if not fails else "; so the reading does not hold in our fit")
               + (" as in the paper's Table 1" if paper_ok else " (nor in the paper's Table 1 shares)")
               + f". The largest weight in absolute value is {names[top]}'s in ours and "
               f"{PAPER['features'][ptop]}'s in the paper's ("
               + ("the same feature" if names[top] == PAPER["features"][ptop] else "different features")
               + f"); the smallest share is {names[low]}'s in ours and {PAPER['features'][plow]}'s in the paper's ("
               + ("the same feature" if names[low] == PAPER["features"][plow] else "different features") + ").")
    return out


# ------------------------------------------------------------------------------ refined
#: The actor-critic of every result made before the variant and the protocol were recorded
#: (``mothfit.refine`` and ``mothfit.forests`` then ran only today's natural variant, and chose
#: as the paper protocol does; docs/refine.md).
AC_DEFAULT = {"variant": "natural", "protocol": "paper"}
_VARIANT_TEXT = {"natural": "the natural variant (`--variant natural`, the default; its critic takes the current "
                            "trace and climbs; `docs/refine.md`)",
                 "published": "the published variant (`--variant published`, the step-4 script's timing: a random "
                              "search; `docs/refine.md`)"}
_A0_TEXT = {"exact": "the moth policy's exact value", "damped": "the moth policy's damped value", "zero": "0"}


def ac_label(variant: str | None = None, protocol: str | None = None) -> str:
    """``"natural variant, paper protocol"``: the actor-critic that made a result (defaults:
    :data:`AC_DEFAULT`, for results made before the two were recorded)."""
    return f"{variant or AC_DEFAULT['variant']} variant, {protocol or AC_DEFAULT['protocol']} protocol"


def refined_label(refined: dict) -> str:
    """What made a refined policy, from the ``refined`` entry of a figure's json (``solver``,
    ``variant``, ``protocol``; the actor-critic of :data:`AC_DEFAULT` when not recorded)."""
    solver = refined.get("solver", "lstd-actor-critic")
    if solver == "exact-gradient":
        return "the exact optimizer, `--method exact`"
    if solver != "lstd-actor-critic":
        return f"solver `{solver}`"
    return "actor-critic, " + ac_label(refined.get("variant"), refined.get("protocol"))


def _protocol_name(p) -> str:
    """The protocol's name from a summary (a dict with ``name``, a name, or None: the default)."""
    if isinstance(p, dict):
        return p.get("name") or AC_DEFAULT["protocol"]
    return p or AC_DEFAULT["protocol"]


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
    ac = ev["actor_critic"]
    variant = ac.get("variant") or AC_DEFAULT["variant"]
    protocol = _protocol_name(ev.get("protocol"))
    a0 = ac.get("a0") or ("exact" if variant == "natural" else "zero")
    evaluated = [t for t in top if t.get("exact") is not None and np.isfinite(t["exact"])]
    t_rows = [[str(t["run"]), _f(t["estimate"])] + ([_f(t["exact"]), "yes" if t["exact"] > m["exact"] else "no"]
                                                   if t in evaluated else ["-", "-"]) for t in top]
    rw_, fo = ev["reward"], ev["forest"]
    beat = sum(t["exact"] > m["exact"] for t in evaluated)
    zero = sum(t["exact"] < 1e-3 for t in evaluated)
    sh_m, sh_r = np.asarray(m["percentages"]), np.asarray(r["percentages"])
    order = np.argsort(-sh_r)[:2]
    porder = np.argsort(-np.asarray(PAPER["refined_share"]))[:2]
    h = names.index("History") if "History" in names else None
    flip = [n for j, n in enumerate(names) if np.sign(r["theta"][j]) * np.sign(PAPER["refined"][j]) < 0]
    ours_top = _join([f"{names[j]} {_pct(sh_r[j])}" for j in order])
    paper_top = _join([f"{PAPER['features'][j]} {_pct(PAPER['refined_share'][j])}" for j in porder])
    kept_moth = ev.get("kept") == "moth"
    best = (f"run {r['run']} (final estimate {_f(r['estimate'])}), the best by exact reward of the top "
            f"{c['top']} runs by final estimate" if protocol == "paper" else
            f"run {r['run']} (final estimate {_f(r['estimate'])}), the largest final estimate of the {c['runs']} "
            "runs, no evaluation in the choice")
    kept = (f"the moth policy itself: no run reached its exact reward (the best run, {best}, is the "
            "column 'ours refined')" if kept_moth else best)
    nd = ev.get("n_diverged")
    diverged = ("" if nd is None else
                f" Runs that diverged (non-finite theta; excluded): {nd} of {c['runs']}.")
    opts = "".join(f" --{k} {c[k]}" for k in ("variant", "protocol", "a0") if c.get(k))
    out = [
        f"Written by `analysis/refine_experimental.py` from `figures/refine_experimental.json` (its "
        f"summary of `python -m mothfit.refine --theta {c['theta']} --runs {c['runs']} --steps "
        f"{c['steps']} --top {c['top']} --seed {c['seed']}{opts} --out {c['out']}`). Moth "
        f"theta: `{c['theta']}`. Data: the forest of {fo['n_trees']} trees, grid {fo['n_x']} x "
        f"{fo['n_y']}, fog {fo['fog']}, reward alpha = {rw_['alpha']:g}, beta = {rw_['beta']:g}, "
        f"P = {rw_['peak']:g}, f(0) = {rw_['f0']:g}. Actor-critic: {_VARIANT_TEXT.get(variant, variant)}"
        + ("" if "variant" in ac else ", made before the variants had names, when it was the only one")
        + f"; its estimate starts at {_A0_TEXT.get(a0, a0)} (`--a0 {a0}`); actor rule `{ac['actor']}`"
        + (" (the code's: theta += eta Gamma ||psi||^2 r)" if ac["actor"] == "code" else "")
        + ", critic r = -A^{-1} b; protocol "
        + (f"`paper` (the top {c['top']} of {c['runs']} runs by final estimate evaluated exactly, the best kept)."
           if protocol == "paper" else f"`{protocol}` (the largest final estimate of {c['runs']} runs kept, no "
                                       "evaluation in the choice)."),
        "",
        _table(["feature", "paper moth", "ours moth (share)", "paper refined (share)",
                f"ours refined, {variant} variant (share)"], rows),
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
        f"{m['exact'] / m['damped'] - 1:+.1%} from the damped one "
        f"({_than(m['exact'], m['damped'], 'higher', 'lower', 'equal')}).",
        "* " + _nearer_statement(m, r),
        "* " + _gain_statement(m, r),
        (f"* {beat} of the top {len(top)} runs beat the moth policy exactly; {zero} collapsed to a "
         "reward below 0.001." + _selection_statement(top, r) if evaluated else
         f"* The kept run {'beats' if r['exact'] > m['exact'] else 'falls short of'} the moth policy exactly."),
        f"* The refined policy's two largest shares: {ours_top} (paper: {paper_top}; "
        + ("the same two features in the same order" if list(order) == list(porder) else
           "the same two features in another order" if set(order) == set(porder) else "not the paper's two")
        + ")."
        + (f" History's share {_than(sh_r[h], sh_m[h], 'rises', 'falls', 'stays')} from {_pct(sh_m[h])} to "
           f"{_pct(sh_r[h])} (paper: "
           f"{_than(PAPER['refined_share'][h], PAPER['moth_share'][h], 'rises', 'falls', 'stays')}"
           f" from {_pct(PAPER['moth_share'][h])} to {_pct(PAPER['refined_share'][h])})." if h is not None else "")
        + (f" Weights of the opposite sign to the paper's refined ones: {_join(flip)}." if flip
           else " Every weight has the sign of the paper's refined one."),
    ]
    return "\n".join(out)


def _nearer_statement(m: dict, r: dict) -> str:
    """Which of our two values of each policy, exact or damped, lies nearer the paper's reward."""
    pairs = [("the moth policy", m, PAPER["reward_moth"], "Table 1 reward"), ("the moth policy", m, PAPER["a0"], "a_0"),
             ("the refined policy", r, PAPER["reward_refined"], "Table 1 reward")]
    near = ["damped" if abs(p["damped"] - v) < abs(p["exact"] - v) else "exact" for _, p, v, _ in pairs]
    what = _join([f"{lab}'s to the paper's {name} {v}" for lab, _, v, name in pairs])
    if len(set(near)) == 1:
        return f"Nearer the paper's rewards: our {near[0]} value in each case ({what})."
    return ("Nearer the paper's rewards: " + _join([f"the {w} value for {lab}'s {name}" for w, (lab, _, _, name)
                                                    in zip(near, pairs)]) + ".")


def _gain_statement(m: dict, r: dict) -> str:
    """The refined policy's gain over the moth policy on both scales, against the paper's "more than 60%"."""
    gd, ge = r["damped"] / m["damped"] - 1, r["exact"] / m["exact"] - 1
    word = lambda g: "above" if g > PAPER["gain"] else "not above"  # noqa: E731
    return (f"The refined policy's gain over the moth policy: {gd:+.1%} on the damped scale, {word(gd)} the paper's "
            f'"more than {PAPER["gain"]:.0%}"; {ge:+.1%} on the exact scale, {word(ge)} it'
            + (f", {ge / gd:.1f} times the damped gain." if gd > 0 else "."))


def _selection_statement(top: list[dict], r: dict) -> str:
    """Whether evaluating the top runs exactly changed the choice from the largest final estimate."""
    lead = max(top, key=lambda t: t["estimate"])
    if lead["run"] == r["run"]:
        return (" The run with the largest final estimate is the run kept: the exact evaluation did not change "
                "the choice.")
    return (f" The run with the largest final estimate (run {lead['run']}, exact reward {_f(lead['exact'])}) is not "
            "the run kept: the exact evaluation changed the choice.")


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
        f"{_pct(d['share_zero'])} are beyond every tree's reach (reward 0); the range lies "
        + ("inside" if PAPER["reward_range"][0] - 1e-12 <= d["min"] and d["max"] <= PAPER["reward_range"][1] + 1e-12
           else "outside")
        + f" the paper's normalization range [{PAPER['reward_range'][0]:g}, {PAPER['reward_range'][1]:g}].",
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
        f"`{d.get('refine_out', 'out/real/refine')}/stationary.npz`). The refined policy: "
        f"{refined_label(d.get('refined_by') or {})} (section refined).",
        "",
        _table(["", "exact R", "mass in the top 100 cells", "cells above 1e-6",
                f"mass in the trees' bounding box ({_pct(d['box_share_cells'])} of the cells)",
                "largest pi / uniform"], rows),
        "",
        "Compared (computed from the file above):",
        "",
        *_fig6_statements(d),
    ])


def _fig6_statements(d: dict) -> list[str]:
    """Which of the two stationary distributions is the more concentrated, and where their mass lies."""
    m, r = d["moth"], d["refined"]
    tests = [("more mass in the top 100 cells", r["top100_mass"] > m["top100_mass"]),
             ("fewer cells above 1e-6", r["share_above_1e-6"] < m["share_above_1e-6"]),
             ("a larger largest pi / uniform", r["max_over_uniform"] > m["max_over_uniform"])]
    yes, no = [t for t, v in tests if v], [t for t, v in tests if not v]
    box = d["box_share_cells"]
    return [
        "* The refined policy's distribution is the more concentrated "
        + ("by every measure of the table: " + _join(yes) if not no else
           f"by {_join(yes) or 'no measure'} of the table, not by {_join(no)}") + ".",
        f"* In the trees' bounding box ({_pct(box)} of the cells): the refined policy's mass "
        f"{_pct(r['mass_in_forest_box'], 2)}, the moth policy's {_pct(m['mass_in_forest_box'], 2)}, "
        f"{m['mass_in_forest_box'] / box:.2f} times the box's share of cells (a uniform distribution: 1.00); the "
        f"moth policy's largest pi is {m['max_over_uniform']:.1f} times the uniform value, the refined policy's "
        f"{r['max_over_uniform']:,.1f} times.",
    ]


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


def best_statement(df: pd.DataFrame, var: str = "n", col: str = "R_best", label: str = "R_best") -> str:
    """Where R_best (column ``col``, named ``label``) exceeds R_AC, computed from ``df``."""
    m = df[col] / df["R_AC"] - 1
    m.index = df["n"].to_numpy()
    above, below = m[m > 0], m[m <= 0]
    if not len(below):
        k = int(above.idxmin())
        return (f"{label} exceeds R_AC at every {var} (by {above.min():.1%} at {var} = {k}, the smallest "
                f"margin, up to {above.max():.1%})")
    s = f"{label} exceeds R_AC for {var} = {ranges(above.index)}" if len(above) else f"{label} never exceeds R_AC"
    return s + f", except at {var} = {ranges(below.index)} ({label} / R_AC {_join([f'{1 + v:.3f}' for v in below])})"


def _num(r, col: str) -> float:
    """``r[col]`` as a float, nan where the column is missing or empty."""
    v = r.get(col, np.nan) if hasattr(r, "get") else np.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _dash(x: float, d: int = 4) -> str:
    return "-" if not np.isfinite(x) else _f(x, d)


def _pm(m: float, c: float, d: int = 4) -> str:
    """``m ± c`` (a 95% interval), ``-`` where not measured."""
    return "-" if not np.isfinite(m) else f"{m:.{d}f} ± {c:.{d}f}"


def _fig8_var(code: bool) -> str:
    return "k" if code else "n"


def _fig8_lead(r, code: bool) -> list[str]:
    dens = f"1/{1 / r['density']:.0f}" if not code else _f(r["density"], 3)
    return [str(int(r["n"]))] + ([r["block_m"]] if code else []) + [dens]


def _fig8_rows(df: pd.DataFrame, code: bool) -> list[list[str]]:
    """Rows of the rewards table: exact R of both policies, R_best both ways, R_mean."""
    rows = []
    for _, r in df.iterrows():
        ac = "-" if not np.isfinite(_num(r, "R_best_AC_mean")) else (
            f"{_f(r['R_best_AC_mean'])} [{_f(r['R_best_AC_min'])}, {_f(r['R_best_AC_max'])}]")
        starts = "-" if not np.isfinite(_num(r, "R_best_exact")) else (
            f"{_f(r['R_best_exact_from_moth'])} / {_f(r['R_best_exact_from_AC'])}")
        rows.append(_fig8_lead(r, code) + [_f(r["R_moth"]), _f(r["R_AC"]), _dash(_num(r, "R_best_exact")), starts,
                                           ac, _f(r["R_mean_cells"])])
    return rows


def _fig8_ratio_rows(df: pd.DataFrame) -> list[list[str]]:
    """Rows of the ratios table: exact and simulated R_moth / R_AC, R_moth / R_best both ways, simulated R."""
    rows = []
    for _, r in df.iterrows():
        rows.append([str(int(r["n"])), _f(r["moth_over_AC"], 3),
                     _pm(_num(r, "moth_over_AC_sim"), _num(r, "moth_over_AC_sim_ci95"), 3),
                     _dash(_num(r, "moth_over_best_exact"), 3), _dash(_num(r, "moth_over_best_AC"), 3)]
                    + [_pm(_num(r, f"R_{k}_sim"), _num(r, f"R_{k}_sim_ci95")) for k in ("moth", "AC", "best_exact")])
    return rows


def _fig8_tables(df: pd.DataFrame, code: bool) -> list[str]:
    var = _fig8_var(code)
    head = [var] + (["block (m)"] if code else []) + ["density (trees/m^2)"]
    return [
        _table(head + ["R_moth", "R_AC", "R_best exact", "end points from moth / from AC",
                       "R_best AC search: mean [min, max] over seeds", "R_mean"],
               _fig8_rows(df, code), ("rl" if code else "r") + "r" * 7),
        "",
        "Ratios, and the rewards simulated in the full MDP (mean ± 95% interval):",
        "",
        _table([var, "R_moth / R_AC", "R_moth / R_AC simulated", "R_moth / R_best exact",
                "R_moth / R_best AC (mean)", "simulated R_moth", "simulated R_AC", "simulated R_best exact"],
               _fig8_ratio_rows(df), "r" * 8),
    ]


def _fig8_head(run: dict, which: str) -> str:
    var = _fig8_var(run["layout"] == "code")
    opt, sim = run.get("optimizer"), run.get("simulation")

    def where(key):
        b = run.get(key)
        return f"{var} = {ranges(range(b[0], b[1] + 1))}" if b else "no forest"

    s = (f"Written by `analysis/fig_artificial_forests.py{' --layout code' if run['layout'] == 'code' else ''}` "
         f"({run['seconds']:.0f} s) to `figures/{which}.csv` and `.json`, from the moth theta "
         f"(`{run['moth']['path']}`) and the policy refined in the experimental forest "
         f"(`{run['refined']['path']}`; {refined_label(run['refined'])}). Fog {run['fog']}, reward alpha = {run['reward']['alpha']:g}, "
         f"beta = {run['reward']['beta']:g}. R is the exact expected average reward of the reduced "
         f"chain (Eq. 11), {var} = {run['n'][0]}-{run['n'][1]}. ")
    if opt:
        s += (f"R_best exact: {opt['method']} on that average reward with its exact gradient, box |theta_j| <= "
              f"{opt['bound']:g}, projected-gradient tolerance {opt['pgtol']:g}, at most {opt['max_iter']} "
              f"iterations, started from the moth theta and from the refined one, the better end point "
              f"({where('optimize_n')}). ")
    protocol = _protocol_name(run.get("protocol"))
    choice = (f"the top {run['top']} by final estimate evaluated exactly (the start policy a candidate too)"
              if protocol == "paper" else "the largest final estimate kept, no evaluation in the choice, its exact "
                                          "reward reported")
    s += (f"R_best AC search ({ac_label(run.get('variant'), protocol)}): {run['runs']} actor-critic runs of "
          f"{run['steps']} steps from the moth policy, {choice}, repeated with {run.get('seeds', 1)} root seeds per forest (seed {run['seed']} + {var} + "
          f"1000 j) ({where('study_n')}): their mean, least and largest. ")
    if sim:
        s += (f"Simulated: the full MDP by {sim['agents']} independent agents starting uniformly over the block, "
              f"{sim['steps']:,} steps each after a burn-in of {sim['burn_in']:,}, 95% interval 1.96 sd / "
              f"sqrt(agents) (of a ratio by the delta method) ({where('study_n')}). ")
    return s + "R_mean: the mean reward over the forest's cells."


def _near_best(df: pd.DataFrame, col: str) -> pd.Series:
    """The n (or k) where the moth policy is within the paper's 30% of R_best (column ``col``)."""
    s = df.dropna(subset=[col])
    return s["n"][s[col] >= 1 - PAPER["within_best"]]


def _within_best(df: pd.DataFrame, col: str, var: str) -> str:
    s = df.dropna(subset=[col])
    near = _near_best(df, col)
    if not len(near):
        return f"no {var}"
    densest = list(near) == list(s["n"].iloc[:len(near)])
    return f"{var} = {ranges(near)}" + (" (the densest blocks measured, from the smallest on)" if densest else "")


def _fig8a_against_paper(df: pd.DataFrame, var: str) -> str:
    """The paper's Fig 8a finding (values of n at which R_moth > R_AC) against ``df``, exact and simulated."""
    win = df["n"][df["moth_over_AC"] > 1]
    s = "* Against the paper's Fig 8a (values of n at which the moth policy beats the refined one): " + (
        f"reproduced by the exact reward, at {var} = {ranges(win)}" if len(win) else
        f"not reproduced by the exact reward (at no {var})")
    if "moth_over_AC_sim" in df and df["moth_over_AC_sim"].notna().any():
        m = df.dropna(subset=["moth_over_AC_sim"])
        sw = m["n"][m["moth_over_AC_sim"] - m["moth_over_AC_sim_ci95"] > 1]
        ew = m["n"][m["moth_over_AC"] > 1]
        s += ("; by the simulation (its interval above 1) "
              + (f"at {var} = {ranges(sw)}" if len(sw) else f"at no {var}")
              + (", the same blocks as the exact reward among those simulated" if list(sw) == list(ew) else
                 ", not the same blocks as the exact reward among those simulated"))
    return s + "."


def _fig8b_against_paper(df: pd.DataFrame, var: str, sel: pd.Series, where: str) -> str:
    """The paper's Fig 8b finding (the moth policy within 30% of each forest's best over its densities)
    against the rows ``sel`` of ``df`` (described by ``where``), for both measures of R_best."""
    parts = []
    for col, lab in (("moth_over_best_exact", "R_best exact"), ("moth_over_best_AC", "the AC search's mean")):
        s = df[sel].dropna(subset=[col]) if col in df else df.iloc[:0]
        if not len(s):
            continue
        near = s["n"][s[col] >= 1 - PAPER["within_best"]]
        verdict = ("over the whole range: reproduced" if len(near) == len(s) else
                   f"at {var} = {ranges(near)} only: reproduced in part" if len(near) else "nowhere: not reproduced")
        parts.append(f"against {lab} ({var} = {ranges(s['n'])} measured; R_moth / R_best at most "
                     f"{s[col].max():.3f}) {verdict}")
    return (f"* Against the paper's Fig 8b (the moth policy within {PAPER['within_best']:.0%} of each forest's best "
            f"over densities 1/{1 / PAPER['density_hi']:.0f} to 1/{1 / PAPER['density_lo']:.0f}), {where}: "
            + ("; ".join(parts) if parts else "no R_best measured") + ".")


def _in_paper_densities(df: pd.DataFrame) -> pd.Series:
    """Rows of ``df`` whose density lies in the paper's interval [1/432, 1/48]."""
    return (df["density"] >= PAPER["density_lo"] * (1 - 1e-9)) & (df["density"] <= PAPER["density_hi"] * (1 + 1e-9))


def _sim_statements(df: pd.DataFrame, var: str) -> list[str]:
    """The simulated ratio against the exact one, and the simulated rewards against the exact ones."""
    if "moth_over_AC_sim" not in df or df["moth_over_AC_sim"].isna().all():
        return []
    s = df.dropna(subset=["moth_over_AC_sim"])
    n, r, c = s["n"].to_numpy(), s["moth_over_AC_sim"].to_numpy(), s["moth_over_AC_sim_ci95"].to_numpy()
    above, below = n[r - c > 1], n[r + c < 1]
    mid = n[(r - c <= 1) & (r + c >= 1)]
    parts = [f"{lab} for {var} = {ranges(ns)}" for lab, ns in
             (("above 1", above), ("below 1", below), ("containing 1", mid)) if ns.size]
    rel = s["moth_over_AC_sim"] / s["moth_over_AC"]
    gap = {k: s[f"R_{k}_sim"] / s[f"R_{k}"] - 1 for k in ("moth", "AC")}
    dist = np.abs(r - 1)
    narrow = _every(c < dist, n, var, "narrower than its distance from 1 at every " + var,
                    "narrower than its distance from 1 only at", "narrower than its distance from 1 at no " + var)
    side = _every(rel.to_numpy() > 1, n, var, f"above the exact one at every {var}", "above the exact one at",
                  f"above the exact one at no {var}")
    further = _every((gap["AC"] < gap["moth"]).to_numpy(), n, var, f"at every {var}", "at", f"at no {var}")
    out = [
        f"* Simulated in the full MDP ({var} = {ranges(n)}), R_moth / R_AC goes from {r[0]:.3f} ± {c[0]:.3f} "
        f"({var} = {n[0]}) to {r[-1]:.3f} ± {c[-1]:.3f} ({var} = {n[-1]}); its interval lies " + "; ".join(parts)
        + (" (never above 1)" if not above.size else "") + f", and is {narrow} (at most ± {c.max():.3f}, the "
        f"ratio at least {dist.min():.3f} from 1). The simulated ratio is {_span(rel.min(), rel.max(), '.2f')} times "
        f"the exact one: {side}.",
        "* Simulated against exact: " + "; ".join(
            f"R_{k} {_span(100 * g.min(), 100 * g.max(), '+.1f')}% ("
            + _every((g < 0).to_numpy(), n, var, f"below it at every {var}", "below it at", f"below it at no {var}")
            + ")" for k, g in gap.items()) + f"; R_AC the further below its exact value {further}.",
    ]
    if "R_best_exact_sim" in s and s["R_best_exact_sim"].notna().any():
        b = s.dropna(subset=["R_best_exact_sim"])
        g = b["R_best_exact_sim"] / b["R_best_exact"] - 1
        out[-1] = out[-1][:-1] + (f"; the exact optimum {_span(100 * g.min(), 100 * g.max(), '+.1f')}% "
                                  f"({var} = {ranges(b['n'])}; it simulates to "
                                  f"{_span(b['R_best_exact_sim'].min(), b['R_best_exact_sim'].max(), '.3f')}).")
        if "best_exact_History" in b:
            h = b["best_exact_History"]
            share = b["R_best_exact_sim"] / b["R_best_exact"]
            parts = [f"{lab} ({var} = {ranges(b['n'][m])}; History weight {_span(h[m].min(), h[m].max(), '.2g')}) it "
                     f"simulates to {_span(100 * share[m].min(), 100 * share[m].max(), '.0f')}% of its exact value"
                     for lab, m in (("where it is below -1", h < -1), ("elsewhere", h >= -1))
                     if m.any()]
            neg = (h < -1).to_numpy()
            if neg.any() and not neg.all():
                lower = share[neg].max() < share[~neg].min()
                sparser = b["n"][neg].min() > b["n"][~neg].max()
                parts.append(("every share where it is below -1 is below every share elsewhere" if lower else
                              "the shares of the two groups overlap")
                             + (f", and those {var} are all sparser than the others" if sparser else ""))
            out.append("* The exact optimum and its History weight: " + "; ".join(parts) + ".")
    return out


def _held_limit(cfg: dict | None) -> float | None:
    """The condition number the held fence keeps to: kappa_max e^-hold_margin (None without a fence)."""
    if not cfg or not cfg.get("max_condition"):
        return None
    return float(cfg["max_condition"]) * float(np.exp(-(cfg.get("hold_margin") or 0.0)))


#: Two climbs whose end values differ by less than this are said to reach the same value of J.
SAME_J = 1e-4


def _best_statements(df: pd.DataFrame, var: str, cfg: dict | None = None) -> list[str]:
    """R_best exact and the AC search over seeds: their levels, spreads and order, computed from ``df``
    (``cfg``: the optimizer's settings of the run, for its fence)."""
    out = []
    opt = df.dropna(subset=["R_best_exact"]) if "R_best_exact" in df else df.iloc[:0]
    ac = df.dropna(subset=["R_best_AC_mean"]) if "R_best_AC_mean" in df else df.iloc[:0]
    if len(opt):
        e = opt["R_best_exact"]
        from_moth = opt["n"][opt["best_exact_start"] == "moth"]
        from_ac = opt["n"][opt["best_exact_start"] == "AC"]
        pg = opt[["pg_from_moth", "pg_from_AC"]].to_numpy().max()
        out.append(
            f"* R_best exact lies between {e.min():.3f} and {e.max():.3f} over {var} = {ranges(opt['n'])} (largest "
            f"/ least {e.max() / e.min():.2f}); the better end point is the moth start's for "
            + (f"{var} = {ranges(from_moth)}" if len(from_moth) else f"no {var}")
            + (f", the refined start's for {var} = {ranges(from_ac)}" if len(from_ac) else "")
            + f". The largest certificate (KKT residual) at an end point is {pg:.1e}"
            + (" (every start converged)" if bool(opt["best_exact_converged"].all()) and pg <= 1e-6 else "")
            + (f", the largest end condition {opt[['condition_from_moth', 'condition_from_AC']].to_numpy().max():.1e}"
               if "condition_from_moth" in opt else "") + _fence_words(opt, cfg, var) + ". "
            + best_statement(opt, var, "R_best_exact", "R_best exact") + ".")
        apart = (opt["R_best_exact_from_moth"] - opt["R_best_exact_from_AC"]).abs()
        differ = (apart > SAME_J).to_numpy()
        out.append(f"* The two climbs of a forest end {_span(apart.min(), apart.max(), '.4f')} apart in J: at "
                   + _every(differ, opt["n"], var, f"different values at every {var}", "different values at",
                            f"the same value at every {var}")
                   + f" (more than {SAME_J:g} apart)"
                   + (", so the reward has more than one local maximum there." if differ.any() else "."))
    if len(ac):
        m = ac["R_best_AC_mean"]
        spread = (ac["R_best_AC_max"] - ac["R_best_AC_min"]) / m
        kept = int(ac["search_runs_kept_start"].sum())
        out.append(
            f"* R_best AC search: the mean over seeds lies between {m.min():.3f} and {m.max():.3f} over {var} = "
            f"{ranges(ac['n'])} (largest / least {m.max() / m.min():.2f}; single seeds from "
            f"{ac['R_best_AC_min'].min():.3f} to {ac['R_best_AC_max'].max():.3f}); within one forest the seeds "
            f"span (max - min) / mean = {_pct(spread.min(), 0)} to {_pct(spread.max(), 0)}"
            + (f"; in {kept} of the {len(ac) * int(ac.filter(like='R_best_AC_seed').shape[1])} searches no run "
               "beat the moth policy (the start kept)." if kept else "."))
        if len(ac) > 1:
            within, between = (ac["R_best_AC_max"] - ac["R_best_AC_min"]).max(), m.max() - m.min()
            word = _than(within, between, "larger than", "smaller than", "equal to")
            out[-1] = out[-1][:-1] + (f". The seeds' largest span in one forest, {within:.3f}, is {word} the range "
                                      f"of their mean over the forests, {between:.3f}.")
    both = opt.dropna(subset=["R_best_AC_max"]) if len(opt) and "R_best_AC_max" in opt else opt.iloc[:0]
    if len(both):
        q = both["R_best_exact"] / both["R_best_AC_max"]
        beat = both["n"][q > 1]
        lose = both["n"][q <= 1]
        out.append(
            f"* R_best exact exceeds every AC seed's R_best "
            + (f"at every {var} ({var} = {ranges(both['n'])})" if not len(lose) else
               f"for {var} = {ranges(beat)}, not for {var} = {ranges(lose)}")
            + f"; R_best exact / the best seed's R_best goes from {q.min():.2f} to {q.max():.2f}.")
    return out


def _fence_words(opt: pd.DataFrame, cfg: dict | None, var: str) -> str:
    """Whether an end point of the climbs lies at the held fence (within 1% of its condition number)."""
    lim = _held_limit(cfg)
    if lim is None or "condition_from_moth" not in opt:
        return ""
    at = (opt[["condition_from_moth", "condition_from_AC"]].to_numpy() >= 0.99 * lim).any(axis=1)
    return f" (the held fence keeps the condition below {lim:.1e}: " + _every(
        at, opt["n"], var, "it binds in every forest", "it binds at", "it binds in no forest") + ")"


def _common_fig8(df: pd.DataFrame, var: str, run: dict | None = None) -> list[str]:
    oa = df["moth_over_AC"].to_numpy()
    n = df["n"].to_numpy()
    win = n[oa > 1]
    rm = (df["R_moth"] / df["R_mean_cells"]).to_numpy()
    out = [
        f"* R_moth / R_AC goes from {oa[0]:.3f} ({var} = {n[0]}) to {oa[-1]:.3f} ({var} = {n[-1]}); "
        + (f"it exceeds 1 (the moth policy beats the refined one) for {var} = {ranges(win)}."
           if win.size else "it never exceeds 1."),
        *_sim_statements(df, var),
        *_best_statements(df, var, (run or {}).get("optimizer")),
    ]
    for col, label in (("moth_over_best_exact", "R_best exact"), ("moth_over_best_AC", "the AC search's mean R_best")):
        if col in df and df[col].notna().any():
            s = df.dropna(subset=[col])
            out.append(f"* R_moth / {label} goes from {s[col].iloc[0]:.3f} ({var} = {int(s['n'].iloc[0])}) to "
                       f"{s[col].iloc[-1]:.3f} ({var} = {int(s['n'].iloc[-1])}); the moth policy is within "
                       f"{PAPER['within_best']:.0%} of it (ratio >= {1 - PAPER['within_best']:.1f}) for "
                       f"{_within_best(df, col, var)}.")
    if all(c in df and df[c].notna().any() for c in ("moth_over_best_exact", "moth_over_best_AC")):
        common = df.dropna(subset=["moth_over_best_exact", "moth_over_best_AC"])
        ne, na = len(_near_best(common, "moth_over_best_exact")), len(_near_best(common, "moth_over_best_AC"))
        out[-1] = out[-1][:-1] + (f"; where both were measured ({var} = {ranges(common['n'])}) the search's mean puts "
                                  f"the moth policy within {PAPER['within_best']:.0%} of the best in "
                                  f"{_than(na, ne, 'more', 'fewer', 'as many')} blocks {'as' if na == ne else 'than'} "
                                  f"R_best exact ({na} against {ne}).")
    above = rm > 1
    out += [
        f"* R_moth / R_mean lies between {rm.min():.2f} and {rm.max():.2f}: R_moth is "
        + _every(above, n, var, f"above R_mean at every {var}", "above R_mean at", f"above R_mean at no {var}")
        + f". As the blocks grow (the density falls) R_moth {_monotone(df['R_moth'], n, var)}.",
        "* Damped against exact: " + damped_statement(df, "moth", "moth policy", var) + "; "
        + damped_statement(df, "AC", "AC policy", var) + ".",
    ]
    return out


def render_fig8(data: dict) -> str:
    """Fig 8 in the paper's layout: the tables and the measured statements."""
    df, run = data["table"], data["run"]
    names = run["features"]
    ac = np.asarray(run["refined"]["theta"], float)
    sh = _share(ac)
    order = np.argsort(-sh)[:2]
    n = df["n"].to_numpy()
    inner = df[_in_paper_densities(df)]
    fm = df["R_moth"].iloc[0] / df["R_moth"].iloc[-1]
    porder = np.argsort(-np.asarray(PAPER["refined_share"]))[:2]
    out = [
        _fig8_head(run, "fig8_artificial_forests")
        + " Forests: the paper's layout, blocks of 4n x 3n m with one tree of radius "
        f"{run['tree_radius']:g} m, tiled periodically.",
        "",
        *_fig8_tables(df, code=False),
        "",
        "Measured (computed from the files above):",
        "",
        *_common_fig8(df, "n", run),
        f"* R_AC lies between {df['R_AC'].min():.3f} and {df['R_AC'].max():.3f} over n = {ranges(n)} "
        f"({_join([f'{v:.3f} at n = {k}' for k, v in zip(n[[0, -1]], df['R_AC'].iloc[[0, -1]])])}); R_moth "
        f"{'falls' if fm > 1 else 'rises'} {max(fm, 1 / fm):.0f}-fold from n = {n[0]} to n = {n[-1]} and the density "
        f"falls {df['density'].iloc[0] / df['density'].iloc[-1]:.0f}-fold. "
        f"The range of R_AC is {_pct(rr(df['R_AC']))} of its mean, R_moth's {_pct(rr(df['R_moth']), 0)} of its own: "
        f"R_AC varies the {_than(rr(df['R_AC']), rr(df['R_moth']), 'more', 'less', 'same')} over the forests. "
        "The AC policy's largest weights: "
        + _join([f"{names[j]} ({ac[j]:+.1f})" for j in order])
        + (f"; the paper's refined policy's two largest are {_join([PAPER['features'][j] for j in porder])} ("
           + ("the same features" if {names[j] for j in order} == {PAPER['features'][j] for j in porder}
              else "not the same features") + ")" if tuple(names) == PAPER["features"] else "") + ".",
        _fig8a_against_paper(df, "n"),
        _fig8b_against_paper(df, "n", _in_paper_densities(df), f"which are n = {ranges(inner['n'])} in this layout"),
    ]
    return "\n".join(out)


def rr(x) -> float:
    """The relative range of a series: (largest - least) / mean."""
    x = np.asarray(x, float)
    return float((x.max() - x.min()) / x.mean())


def render_fig8_code(data: dict) -> str:
    """Fig 8 in the published code's layout, and its density against the paper's layout."""
    df, run, paper = data["table"], data["run"], data["paper_table"]
    both = df.merge(paper[["n", "density"]], on="n", suffixes=("", "_paper"))
    ratio = both["density"] / both["density_paper"]
    win = df[df["moth_over_AC"] > 1]
    gaps = "; ".join(f"k = {int(r['n'])}: "
                     + " and ".join(f"{1 - _num(r, c):.0%} ({lab})" for c, lab in
                                    (("moth_over_best_exact", "exact"), ("moth_over_best_AC", "AC search's mean"))
                                    if np.isfinite(_num(r, c)))
                     for _, r in win.iterrows())
    out = [
        _fig8_head(run, "fig8_artificial_forests_code")
        + " Forests: the published code's layout, blocks of 3k x 4k cells of the experimental "
        "forest's widths, the tree at the centre of cell (0, 0).",
        "",
        *_fig8_tables(df, code=True),
        "",
        "Measured (computed from the files above):",
        "",
        *_common_fig8(df, "k", run),
        f"* Where the moth policy beats the refined one, its shortfall from the best, 1 - R_moth / R_best: "
        f"{gaps or 'none'}.",
        f"* At the same n = k these forests are {_span(ratio.min(), ratio.max(), '.1f')} times denser than "
        f"the paper's layout (block k = {int(df['n'].iloc[0])}: {df['block_m'].iloc[0]} m; "
        f"k = {int(df['n'].iloc[-1])}: {df['block_m'].iloc[-1]} m).",
        *_spread_against_paper_layout(df, paper),
        _fig8a_against_paper(df, "k"),
        _fig8b_against_paper(df, "k", df["n"].isin(paper["n"][_in_paper_densities(paper)]),
                             "at the same k as the n of those densities in the paper's layout"),
        _fig8b_against_paper(df, "k", _in_paper_densities(df), "at this layout's own densities in that interval"),
        _layout_reading(df, paper),
    ]
    return "\n".join(out)


def _spread_against_paper_layout(df: pd.DataFrame, paper: pd.DataFrame) -> list[str]:
    """The AC search's spread over seeds within one forest, here and in the paper's layout."""
    if not all("R_best_AC_mean" in t and t["R_best_AC_mean"].notna().any() for t in (df, paper)):
        return []
    span = lambda t: ((t["R_best_AC_max"] - t["R_best_AC_min"]) / t["R_best_AC_mean"]).max()  # noqa: E731
    a, b = span(df), span(paper)
    return [f"* Within one forest the AC search's seeds span at most {_pct(a, 0)} of their mean here, at most "
            f"{_pct(b, 0)} in the paper's layout (section fig8): {_than(a, b, 'more', 'less', 'as much')} here."]


def _layout_reading(df: pd.DataFrame, paper: pd.DataFrame) -> str:
    """Which layout shows the paper's Fig 8a finding, and the reading that follows from it."""
    here, there = bool((df["moth_over_AC"] > 1).any()), bool((paper["moth_over_AC"] > 1).any())
    if here and not there:
        return ("* The paper's Fig 8a finding appears in this layout and not in the paper's (section fig8): consistent "
                "with the reading that the paper's Fig 8 was computed with the code's layout, its densities named "
                "after the text's layout (a reading, not a fact we could check).")
    if here and there:
        return "* The paper's Fig 8a finding appears in both layouts: the layout does not decide it."
    if there:
        return "* The paper's Fig 8a finding appears in the paper's layout (section fig8) and not in this one."
    return "* The paper's Fig 8a finding appears in neither layout."


# ------------------------------------------------------------------------------ Fig 9
def fig9_sim_outcome(s: pd.DataFrame) -> np.ndarray:
    """Per row, the simulated contest: ``"win"`` (the moth policy ahead of the refined one beyond the
    intervals: the ratio's interval above 1, or R_AC below 0 and R_moth above it), ``"lose"`` (the
    ratio's interval below 1, R_AC positive) or ``"even"`` (neither)."""
    pos = (s["R_AC_sim"] - s["R_AC_sim_ci95"] > 0).to_numpy()
    neg = (s["R_AC_sim"] + s["R_AC_sim_ci95"] < 0).to_numpy()
    r, c = s["moth_over_AC_sim"].to_numpy(), s["moth_over_AC_sim_ci95"].to_numpy()
    moth_pos = (s["R_moth_sim"] - s["R_moth_sim_ci95"] > 0).to_numpy()
    win = (pos & (r - c > 1)) | (neg & moth_pos)
    lose = pos & (r + c < 1)
    return np.where(win, "win", np.where(lose, "lose", "even"))


def _first(values, mask) -> str:
    """The first of ``values`` where ``mask`` holds, ``"none"`` if nowhere."""
    v = np.asarray(values)[np.asarray(mask, bool)]
    return f"{v[0]:g}" if v.size else "none"


def _fig9_readings(a: pd.DataFrame, b: pd.DataFrame, simulated: bool) -> list[str]:
    """The comparisons the hand-written reading of Fig 9 points to: along alpha and beta, exact against
    simulated, and against the paper's two statements on Fig 9."""
    ra = a["moth_over_AC"].to_numpy()
    cross = [f"alpha = {a['alpha'].iloc[i]:g} and {a['alpha'].iloc[i + 1]:g}"
             for i in range(len(ra) - 1) if (ra[i] - 1) * (ra[i + 1] - 1) < 0]
    out = [f"* alpha: R_moth / R_AC {_monotone(ra, a['alpha'], 'alpha')}"
           + (f"; it crosses 1 between {_join(cross)}" if cross else "; it does not cross 1")
           + f". R_AC {_monotone(a['R_AC'], a['alpha'], 'alpha')}, "
           f"R_moth {_monotone(a['R_moth'], a['alpha'], 'alpha')}; "
           f"the range of R_moth is {_pct(rr(a['R_moth']))} of its mean, R_AC's {_pct(rr(a['R_AC']), 0)} of its own "
           f"(R_moth varies the {_than(rr(a['R_moth']), rr(a['R_AC']), 'more', 'less', 'same')})."]
    nb = b.iloc[int(np.argmin(np.abs(np.log(b["moth_over_AC"]))))]
    out.append(f"* beta: R_moth / R_AC is closest to 1 at beta = {nb['beta']:g} ({nb['moth_over_AC']:.3f}).")
    if simulated:
        ka, kb = fig9_sim_outcome(a), fig9_sim_outcome(b)
        fs, fe = _first(a["alpha"], ka == "win"), _first(a["alpha"], ra > 1)
        drop_s = a["R_AC_sim"].iloc[0] - a["R_AC_sim"].iloc[-1]
        drop_e = a["R_AC"].iloc[0] - a["R_AC"].iloc[-1]
        order = ("a smaller alpha than" if fs != "none" and (fe == "none" or float(fs) < float(fe)) else
                 "the same alpha as" if fs == fe else "a larger alpha than")
        out.append(f"* Simulated against exact along alpha: the moth policy beats the refined one from alpha = {fs} in "
                   f"the simulation, from alpha = {fe} by the exact ratio ({order} the exact ratio says); between the "
                   f"smallest and the largest alpha the simulated R_AC {'falls' if drop_s > 0 else 'rises'} by "
                   f"{abs(drop_s):.3f}, the exact one {'falls' if drop_e > 0 else 'rises'} by {abs(drop_e):.3f} "
                   f"(the simulated one by {_than(drop_s, drop_e, 'more', 'less', 'as much')}). At the largest "
                   f"beta, {b['beta'].iloc[-1]:g}: the simulation "
                   + {"win": "puts the moth policy ahead", "lose": "puts the refined policy ahead",
                      "even": "puts neither ahead beyond the intervals"}[kb[-1]] + ".")
        last = {"win": "the moth policy ahead: the two are not indistinguishable there",
                "lose": "the refined policy ahead: the two are not indistinguishable there",
                "even": "neither ahead beyond the intervals: the two are indistinguishable there"}[ka[-1]]
        out.append(f"* Against the paper's Fig 9a (when alpha becomes too large the two policies become "
                   f"indistinguishable): at the largest alpha, {a['alpha'].iloc[-1]:g}, the exact ratio is "
                   f"{ra[-1]:.2f} "
                   f"and the simulation puts {last}.")
        rs = b["moth_over_AC_sim"].to_numpy()
        ok = bool((np.diff(b["moth_over_AC"]) > 0).all())
        ok_s = bool((np.diff(rs) > 0).all()) if np.isfinite(rs).all() else False
        out.append("* Against the paper's Fig 9b (when beta becomes smaller the refined policy performs better): as "
                   f"beta becomes smaller R_moth / R_AC falls at every step {'' if ok else 'not '}by the exact reward "
                   f"and {'' if ok_s else 'not '}in the simulation: "
                   + ("as the paper reports." if ok and ok_s else "not everywhere as the paper reports."))
    return out


def _fig9_sim_statement(s: pd.DataFrame, key: str) -> str:
    """Where the simulated moth policy beats the refined one along ``key``, and the simulated ratio
    against the exact one (where the simulated R_AC is positive: the ratio means nothing otherwise)."""
    pos = (s["R_AC_sim"] - s["R_AC_sim_ci95"] > 0).to_numpy()
    neg = (s["R_AC_sim"] + s["R_AC_sim_ci95"] < 0).to_numpy()
    v = s[key].to_numpy()
    kind = fig9_sim_outcome(s)
    win, lose, even = v[kind == "win"], v[kind == "lose"], v[kind == "even"]
    fmt = lambda vs: _join([f"{x:g}" for x in vs])  # noqa: E731
    parts = [f"{lab} for {key} = {fmt(vs)}" for lab, vs in
             (("the moth policy beats the refined one", win), ("loses to it", lose),
              ("neither is ahead beyond the intervals", even)) if vs.size]
    out = "simulated, " + "; ".join(parts)
    if pos.any():
        rel = (s["moth_over_AC_sim"] / s["moth_over_AC"])[pos]
        out += (f" (where the simulated R_AC is positive, {key} = {fmt(v[pos])}, the simulated ratio is "
                f"{_span(rel.min(), rel.max(), '.2f')} times the exact one")
        out += (f"; the simulated R_AC is below 0 for {key} = {fmt(v[neg])})" if neg.any() else ")")
    return out


def render_fig9(data: dict) -> str:
    """Fig 9: the reward's alpha and beta varied in one forest, exact and simulated."""
    df, run = data["table"], data["run"]
    simulated = "moth_over_AC_sim" in df and df["moth_over_AC_sim"].notna().any()
    rows = [[r["vary"], f"{r['alpha']:g}", f"{r['beta']:g}", _f(r["R_moth"]), _f(r["R_AC"]),
             _f(r["R_mean_cells"]), _f(r["moth_over_AC"], 3)]
            + ([_pm(_num(r, "R_moth_sim"), _num(r, "R_moth_sim_ci95")), _pm(_num(r, "R_AC_sim"), _num(r, "R_AC_sim_ci95")),
                _pm(_num(r, "moth_over_AC_sim"), _num(r, "moth_over_AC_sim_ci95"), 3)
                if _num(r, "R_AC_sim") > 0 else "- (simulated R_AC < 0)"] if simulated else [])
            for _, r in df.iterrows()]
    a, b = df[df["vary"] == "alpha"], df[df["vary"] == "beta"]
    above = a[a["moth_over_AC"] > 1]["alpha"]
    near = a.iloc[int(np.argmin(np.abs(np.log(a["moth_over_AC"]))))]
    mono = bool(np.all(np.diff(b["moth_over_AC"]) > 0))
    sim = run.get("simulation")
    head = ["varied", "alpha", "beta", "R_moth", "R_AC", "R_mean", "R_moth / R_AC"] + (
        ["simulated R_moth", "simulated R_AC", "R_moth / R_AC simulated"] if simulated else [])
    out = [
        f"Written by `analysis/fig_artificial_forests.py` ({run['seconds']:.0f} s) to "
        f"`figures/fig9_reward_parameters.csv` and `.json`: the {run['layout']} layout's n = {run['n']} "
        f"forest ({run['block_m']} m block), exact rewards of the moth policy and of the policy refined in "
        f"the experimental forest (R_AC: `{run['refined']['path']}`; {refined_label(run['refined'])}), alpha "
        "varied with beta = 1 and beta varied with alpha = 1"
        + (f"; simulated in the full MDP as in Fig 8 ({sim['agents']} agents starting uniformly, "
           f"{sim['steps']:,} steps after a burn-in of {sim['burn_in']:,}, the same seeds for every reward, "
           "mean ± 95% interval)." if simulated and sim else "."),
        "",
        _table(head, rows, "l" + "r" * (len(head) - 1)),
        "",
        "Measured (computed from the files above):",
        "",
        f"* alpha: R_moth / R_AC goes from {a['moth_over_AC'].iloc[0]:.3f} (alpha = {a['alpha'].iloc[0]:g}) "
        f"to {a['moth_over_AC'].iloc[-1]:.2f} (alpha = {a['alpha'].iloc[-1]:g}); closest to 1 at alpha = "
        f"{near['alpha']:g} ({near['moth_over_AC']:.3f}); above 1 for alpha = "
        + (_join([f"{v:g}" for v in above]) if len(above) else "none") + "; "
        + (_fig9_sim_statement(a, "alpha") + ". " if simulated else "")
        + f"R_AC lies between {a['R_AC'].min():.4f} and {a['R_AC'].max():.3f}"
        + (f" (simulated between {a['R_AC_sim'].min():.4f} and {a['R_AC_sim'].max():.3f})" if simulated else "")
        + "; R_moth between "
        f"{a['R_moth'].min():.4f} and {a['R_moth'].max():.4f} (R_mean {a['R_mean_cells'].min():.4f} to "
        f"{a['R_mean_cells'].max():.4f}).",
        f"* beta: R_moth / R_AC goes from {b['moth_over_AC'].iloc[0]:.3f} (beta = {b['beta'].iloc[0]:g}) to "
        f"{b['moth_over_AC'].iloc[-1]:.3f} (beta = {b['beta'].iloc[-1]:g})"
        + (", rising with beta at every step" if mono else ", not monotonically")
        + ("; " + _fig9_sim_statement(b, "beta") if simulated else "") + ".",
        *_fig9_readings(a, b, simulated),
    ]
    return "\n".join(out)


# ------------------------------------------------------------------------------ study
def load_study(figdir: Path = FIG_DIR) -> dict:
    return _json(figdir / "study_policies.json")


def pair_orders(pols: list[dict], by: str = "exact") -> dict:
    """Each pair of policies ordered by ``by``, against the simulated MDP: ``agree`` (the
    simulation orders it alike, beyond the two intervals combined), ``reversed`` (the other
    way, beyond them), ``unresolved`` (within them). Pairs are (label above, label below)."""
    order = sorted(range(len(pols)), key=lambda i: -pols[i][by])
    out = {"agree": [], "reversed": [], "unresolved": []}
    for a in range(len(order)):
        for b in range(a + 1, len(order)):
            i, j = order[a], order[b]
            d = pols[i]["simulated"] - pols[j]["simulated"]
            half = float(np.hypot(pols[i]["ci95"], pols[j]["ci95"]))
            kind = "agree" if d > half else ("reversed" if d < -half else "unresolved")
            out[kind].append((pols[i]["label"], pols[j]["label"]))
    return out


def _rank(pols: list[dict], by: str) -> str:
    return " > ".join(p["label"] for p in sorted(pols, key=lambda p: -p[by]))


def ranking_statement(pols: list[dict], by: str = "exact", name: str = "Eq. 11's exact value") -> str:
    """Whether the ranking by ``by`` holds in the simulated MDP, computed from ``pols``."""
    po = pair_orders(pols, by)
    n = sum(len(v) for v in po.values())
    pairs = lambda ps: _join([f"{a} over {b}" for a, b in ps])  # noqa: E731
    s = (f"{name[0].upper() + name[1:]} ranks {_rank(pols, by)}; the simulated MDP ranks "
         f"{_rank(pols, 'simulated')}. Of the {n} pairs, {len(po['agree'])} keep this order beyond the "
         "simulation's 95% intervals")
    if po["reversed"]:
        n_rev = len(po['reversed'])
        s += f", {n_rev} {'is' if n_rev == 1 else 'are'} reversed ({pairs(po['reversed'])})"
    if po["unresolved"]:
        n_un = len(po["unresolved"])
        s += f", {n_un} {'lies' if n_un == 1 else 'lie'} within the intervals ({pairs(po['unresolved'])})"
    if not po["reversed"] and not po["unresolved"]:
        verdict = "the ranking holds in the MDP"
    elif not po["reversed"]:
        verdict = "the ranking holds in the MDP wherever the simulation resolves it"
    else:
        verdict = "the ranking does not hold in the MDP"
    return s + f": {verdict}."


#: How close to its end value the exact optimizer's climb is said to have come.
CLIMB_TOL: float = 0.005


def _climb_statements(best: dict) -> list[str]:
    """How fast the exact optimizer's best start climbed (its trace of J)."""
    out = []
    trace = np.asarray(best.get("trace_J", []), float)
    if trace.size > 1:
        k = int(np.argmax(trace >= trace[-1] - CLIMB_TOL * abs(trace[-1])))
        h = (trace.size - 1) // 2
        gain = trace[-1] - trace[0]
        made = f"; by iteration {h}, half-way, it had made {_pct((trace[h] - trace[0]) / gain, 0)} of its gain" \
            if gain > 0 else ""
        out.append(f"* The climb: J came within {_pct(CLIMB_TOL)} of its end value at iteration {k} of "
                   f"{best['n_iter']}; the later iterations gained {_f(trace[-1] - trace[k])}{made}.")
    return out


def render_study(d: dict) -> str:
    """The five policies measured three ways; the exact optimizer against the actor-critic."""
    pols, names, opt, st = d["policies"], d["features"], d["exact_optimizer"], d["stationary"]
    by = {p["key"]: p for p in pols}
    sim, fo, rw = d["simulation"], d["forest"], d["reward"]
    rows = [[p["label"], f"`{p['theta_file']}`", _f(p["exact"]), _f(p["damped"]),
             f"{_f(p['simulated'])} +- {_f(p['ci95'])}", _f(p["simulated"] / p["exact"], 3)] for p in pols]
    starts = opt["starts"]
    s_rows = [[str(s["start"]), s["origin"], _f(s["J0"]), _f(s["J"]), str(s["n_iter"]),
               f"{s['n_eval']} ({s['n_rejected']})", f"{s['seconds']:.0f}", f"{s['condition']:.1e}",
               f"{s['multiplier']:.1e}", f"{s['pg_norm']:.1e}", "yes" if s["converged"] else f"no ({s['message']})"]
              for s in starts]
    best = next(s for s in starts if s["start"] == opt["best_start"])
    ex, ac, mo = by["exact"], by["ac"], by["moth"]
    th_ex, th_ac = np.asarray(ex["theta"], float), np.asarray(ac["theta"], float)
    sh_ex, sh_ac = _share(th_ex), _share(th_ac)
    w_rows = [[n, _f(PAPER["refined"][j]) if tuple(names) == PAPER["features"] else "", f"{th_ac[j]:.4f} ({sh_ac[j]:.3f})",
               f"{th_ex[j]:.4f} ({sh_ex[j]:.3f})"] for j, n in enumerate(names)]
    at_bound = [n for j, n in enumerate(names) if opt["bound"] is not None and abs(th_ex[j]) >= opt["bound"] * (1 - 1e-9)]
    flip = [n for j, n in enumerate(names) if np.sign(th_ex[j]) * np.sign(th_ac[j]) < 0]
    top2 = np.argsort(-sh_ex)[:2]
    labels = {"moth": mo["label"], "ac": ac["label"], "exact": ex["label"]}
    c_rows = [[labels[k], _f(by[k]["exact"]), _pct(st[k]["top100_mass"]), _pct(st[k]["share_above_1e-6"]),
               _pct(st[k]["mass_reward_above_half"]), _pct(st[k]["mass_trunk"], 2), _pct(st[k]["mass_zero_reward"])]
              for k in ("moth", "ac", "exact")]
    half = float(np.hypot(ex["ci95"], ac["ci95"]))
    dsim = ex["simulated"] - ac["simulated"]
    sim_cmp = "within" if abs(dsim) <= half else "beyond"
    fence = (f"the {opt['fence']} fence at condition {opt['max_condition']:.0e}" if opt.get("max_condition")
             else "no fence")
    budget = f"--max-iter {opt['max_iter']}" + (f", --max-eval {opt['max_eval']}" if opt.get("max_eval") else "")
    conv = (f"converged (KKT residual {best['pg_norm']:.1e} <= pgtol {opt['pgtol']:g}, {fence})" if best["converged"] else
            f"did not converge: it stopped with KKT residual {best['pg_norm']:.1e}, "
            f"{best['pg_norm'] / opt['pgtol']:.1f} times its tolerance (pgtol {opt['pgtol']:g}; "
            f"{best['message']}) after {best['n_iter']} iterations and {best['n_eval']} evaluations ({budget}; "
            f"{fence}, end condition {best['condition']:.1e}), so its J is a lower bound on the largest J inside "
            "the fence, not the optimum")
    ref = "optimum" if best["converged"] else "exact optimizer's end point"
    secs = opt["seconds"]
    n_eval = sum(s["n_eval"] for s in starts)
    ac_share = ac["exact"] / ex["exact"]
    top_beat = sum(t >= ex["exact"] for t in d["ac"]["top_exact"])
    out = [
        "Written by `analysis/study_policies.py` from `figures/study_policies.json` (its summary of "
        f"`{d['commands']['evaluate']}` and of `{d['commands']['exact']}`). Forest: the experimental one, "
        f"{fo['n_trees']} trees, grid {fo['n_x']} x {fo['n_y']}, fog {fo['fog']}; reward alpha = {rw['alpha']:g}, "
        f"beta = {rw['beta']:g}, f(0) = {rw['f0']:g}. The paper's Table 1 weights are evaluated on the "
        "standardization the feature library fits on the data (as `refine_experimental.py --table1`). "
        f"Simulated: {_int(sim['agents'])} independent agents x {_int(sim['steps'])} steps after a burn-in of "
        f"{_int(sim['burn_in'])} (start: the data's occupancy; seed {sim['seed']}; interval {sim['interval']}).",
        "",
        _table(["policy", "theta", "Eq. 11 exact", "Eq. 11 damped", "full MDP simulated (95%)", "simulated / exact"],
               rows, "llrrrr"),
        "",
        "Measured (computed from the file above):",
        "",
        "* " + ranking_statement(pols, "exact", "Eq. 11's exact value"),
        "* " + ranking_statement(pols, "damped", "the published damped iteration"),
        f"* Simulated over exact lies between {min(p['simulated'] / p['exact'] for p in pols):.3f} and "
        f"{max(p['simulated'] / p['exact'] for p in pols):.3f}: "
        + _join([f"{p['label']} {p['simulated'] / p['exact']:.3f}" for p in pols]) + ".",
        *_study_group_statements(pols),
        f"* The {ref}: J = {_f(ex['exact'])} (Eq. 11); the best actor-critic run "
        f"({ac_label(d['ac'].get('variant'), _protocol_name(d['ac'].get('protocol')))}; run {d['ac']['best_run']}, "
        f"the best by exact reward of the top {d['ac']['top']} of {d['ac']['runs']} runs): J = {_f(ac['exact'])}, "
        f"{_pct(ac_share)} of the {ref}'s ({_f(abs(ex['exact'] - ac['exact']))} {'below' if ac_share < 1 else 'above'} "
        f"it); {top_beat} of those top runs reach it. In the MDP the {ref} scores {_f(ex['simulated'])} +- "
        f"{_f(ex['ci95'])}, the actor-critic policy {_f(ac['simulated'])} +- {_f(ac['ci95'])}: their intervals "
        f"{overlap_word(ex['simulated'], ex['ci95'], ac['simulated'], ac['ci95'])}, and the difference "
        f"{dsim:+.4f} lies {sim_cmp} the combined interval +- {half:.4f}.",
        f"* The best start ({best['origin']}) {conv}. Box |theta_j| <= {opt['bound']:g}"
        + (f"; at the bound: {_join(at_bound)}." if at_bound else "; no weight at the bound."),
        *_climb_statements(best),
        "",
        f"Exact optimizer (L-BFGS-B, exact gradient, {fence}): {len(starts)} start{'' if len(starts) == 1 else 's'}, {n_eval} evaluations of J and its "
        f"gradient in {secs['optimize']:.0f} s ({secs['per_evaluation_mean']:.1f} s each on a shared machine), "
        f"table of the 8 evaluation headings {secs['table']:.0f} s, whole command {secs['total']:.0f} s.",
        "",
        _table(["start", "from", "J start", "J end", "iterations", "evaluations (rejected)", "seconds",
                "end condition", "multiplier", "KKT residual", "converged"], s_rows, "rlrrrrrrrrl"),
        "",
        "Weights (standardized features; share |theta_j| / ||theta||_1):",
        "",
        _table(["feature", "paper refined", "actor-critic (share)", "exact optimum (share)"], w_rows),
        "",
        f"* The exact optimum's two largest shares: {_join([f'{names[j]} {_pct(sh_ex[j])}' for j in top2])}"
        + _top_two_against(names, sh_ex, sh_ac)
        + (f"; weights of the opposite sign to the actor-critic policy's: {_join(flip)}." if flip
           else "; every weight has the sign of the actor-critic policy's."),
        "",
        f"Stationary distributions of the reduced chain (Eq. 11; cells with reward >= 0.5 are "
        f"{_pct(st['exact']['share_cells_above_half'])} of the cells):",
        "",
        _table(["policy", "exact R", "mass in the top 100 cells", "cells above 1e-6", "mass on reward >= 0.5",
                "mass on trunks (reward < 0)", "mass on reward 0"], c_rows),
        "",
        "* Ordered by " + _rank_by(labels, st, "mass_reward_above_half", "mass on cells of reward >= 0.5") + "; by "
        + _rank_by(labels, st, "top100_mass", "mass in the top 100 cells") + ".",
        "",
        "![stationary distributions](figures/study_stationary.png)",
    ]
    return "\n".join(out)


#: The moth policies of the study (fitted to the data); the others are refined (by a climb of Eq. 11).
MOTH_KEYS = ("paper_moth", "moth")


def _study_group_statements(pols: list[dict]) -> list[str]:
    """Eq. 11's exact value against the simulated MDP, between the moth and the refined policies and among
    the refined ones; and how much of its exact value each group earns in the simulation."""
    moth = [p for p in pols if p["key"] in MOTH_KEYS]
    ref = [p for p in pols if p["key"] not in MOTH_KEYS]
    po = pair_orders(pols, "exact")
    kinds = {(a, b): k for k, v in po.items() for a, b in v}
    ml, rl = {p["label"] for p in moth}, {p["label"] for p in ref}

    def count(sel):
        ks = [k for pair, k in kinds.items() if sel(pair)]
        n = len(ks)
        return (f"{ks.count('agree')} of {n} pairs" + ("" if ks.count("agree") == n else
                f" ({ks.count('reversed')} reversed, {ks.count('unresolved')} within the intervals)"))

    across = count(lambda ab: (ab[0] in ml) != (ab[1] in ml))
    among = count(lambda ab: ab[0] in rl and ab[1] in rl)
    q = {p["label"]: p["simulated"] / p["exact"] for p in pols}
    qm, qr = [q[p["label"]] for p in moth], [q[p["label"]] for p in ref]
    inside = [p["label"] for p in pols if abs(p["simulated"] - p["exact"]) <= p["ci95"]]
    above = [p["label"] for p in pols if p["exact"] > p["simulated"] + p["ci95"]]
    below = [p["label"] for p in pols if p["exact"] < p["simulated"] - p["ci95"]]
    where = "; ".join(f"{lab} for {_join(ls)}" for lab, ls in
                      (("inside it", inside), ("above it", above), ("below it", below)) if ls)
    return [
        f"* Between a moth policy and a refined one the simulation keeps the order of Eq. 11's exact value beyond "
        f"the intervals in {across}; among the refined policies in {among}.",
        f"* The exact value against the simulation's 95% interval: {where}. The moth policies simulate to "
        f"{_span(min(qm), max(qm), '.3f')} times their exact value, the refined ones to "
        f"{_span(min(qr), max(qr), '.3f')} times: "
        + ("every refined policy to less than every moth policy" if max(qr) < min(qm) else
           "not every refined policy to less than every moth policy") + ".",
    ]


def _top_two_against(names: list[str], sh_ex, sh_ac) -> str:
    """Whether the exact optimum's two largest shares are the features of the actor-critic policy's and of
    the paper's refined policy's two largest."""
    two = lambda sh: {names[j] for j in np.argsort(-np.asarray(sh))[:2]}  # noqa: E731
    ex, ac = two(sh_ex), two(sh_ac)
    pr = two(PAPER["refined_share"]) if tuple(names) == PAPER["features"] else None
    s = (f"; the actor-critic policy's two largest are {_join(sorted(ac))} ("
         + ("the same features" if ex == ac else "not the same features") + ")")
    if pr is not None:
        s += f", the paper's refined policy's {_join(sorted(pr))} (" + (
            "the same features" if ex == pr else "not the same features") + ")"
    return s


def _rank_by(labels: dict, st: dict, key: str, what: str) -> str:
    """``"WHAT: a x% > b y% > ..."``: the policies of the stationary table ordered by ``key``."""
    ks = sorted(labels, key=lambda k: -st[k][key])
    return f"{what}: " + " > ".join(f"{labels[k]} {_pct(st[k][key])}" for k in ks)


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
    "study": (load_study, render_study, ("study_policies.json",)),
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


def write_all(names=None, figdir: Path = FIG_DIR, doc: Path = DOC) -> list[str]:
    """Rewrite sections ``names`` (default: every one) of ``doc`` in place from the data files in
    ``figdir``; no analysis runs. Returns the names whose text changed."""
    changed = []
    for name in names or SECTIONS:
        before = section(name, doc) if Path(doc).exists() else None
        write(name, figdir, doc)
        if section(name, doc) != before:
            changed.append(name)
    return changed


def main(argv=None) -> int:
    """``python analysis/_reprodoc.py [NAME ...] [--check]``: re-render the sections of
    docs/reproduction.md from the committed files in docs/figures/ (after a change of a renderer),
    or with ``--check`` only list the sections that differ from their rendering (exit status 1)."""
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"sections (default: all of {', '.join(SECTIONS)})")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a section differs")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in SECTIONS]
    if unknown:
        ap.error(f"unknown section(s): {', '.join(unknown)}")
    names = args.names or list(SECTIONS)
    if args.check:
        stale = [n for n in names if section(n) != render(n).strip()]
        print("stale: " + (", ".join(stale) if stale else "none"))
        return 1 if stale else 0
    changed = write_all(names)
    print("rewritten: " + (", ".join(changed) if changed else "none (every section was up to date)"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def rel(path) -> str:
    """``path`` relative to the repository's root (``../shared/...`` for the data beside the
    checkout): no absolute path goes into a committed file."""
    return Path(os.path.relpath(Path(path).resolve(), ROOT)).as_posix()
