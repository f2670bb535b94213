"""docs/reproduction.md cannot drift from the data it reports.

* Every ``<!-- repro:NAME -->`` section equals its renderer (``analysis/_reprodoc.py``)
  applied to the committed data files in docs/figures/.
* The committed data files agree with each other and with what they were made from, where
  that is cheap to check (ratios against their columns, the same theta in every file, the
  chosen lambda at the validation minimum, ...).
* The text outside the sections carries no number of any form (figures, multipliers, number
  words), only references to the paper's figures, equations and sections and a few quoted
  published values; it narrates no history of the project.
* The comparisons the readings draw are computed in the sections, their words chosen from the
  numbers: raising a committed value by 0.07 turns the statement that depends on it (and the
  committed section then no longer equals its rendering). The statements that were once false
  by hand (the damped iteration "within 3%", R_best "always exceeds R_AC except at n = 2") are
  computed from the data; so are the Fig 8 files' summaries (R_best exact the better end point,
  the AC search's mean and spread over seeds, the simulated ratio's interval).

Nothing here fits or refines: only csv and json files are read.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "analysis"))

import _benchdoc  # noqa: E402
import _reprodoc as rd  # noqa: E402

FIG = rd.FIG_DIR
DOC_TEXT = rd.DOC.read_text()


def _json(name: str) -> dict:
    return json.loads((FIG / name).read_text())


def _csv(name: str) -> pd.DataFrame:
    return pd.read_csv(FIG / name)


# ------------------------------------------------------------------------------ sections
@pytest.mark.parametrize("name", sorted(rd.SECTIONS))
def test_section_equals_renderer_of_committed_data(name):
    body = rd.section(name)
    assert body is not None, f"docs/reproduction.md has no <!-- repro:{name} --> section"
    assert body == rd.render(name).strip(), (
        f"section {name} differs from analysis/_reprodoc.py's rendering of its data files; "
        f"rerun the script that writes it")


def test_every_marked_section_has_a_renderer_once():
    names = _benchdoc.section_names(DOC_TEXT, rd.PREFIX)
    assert sorted(names) == sorted(set(names)), "a section appears twice"
    assert set(names) == set(rd.SECTIONS)


def test_data_files_exist_and_are_small():
    files = {f for _, _, fs in rd.SECTIONS.values() for f in fs}
    for f in files:
        assert (FIG / f).is_file(), f
    for p in list(FIG.glob("*.csv")) + list(FIG.glob("*.json")):
        assert p.stat().st_size < 100_000, f"{p.name}: {p.stat().st_size} bytes"


def test_no_absolute_paths_in_the_document_or_its_data():
    """No path of the machine that made them: the folder holding this checkout (where the
    published data sit beside it) or the temporary folder."""
    machine = [str(ROOT.resolve().parent).rstrip("/") + "/", tempfile.gettempdir().rstrip("/") + "/"]
    for p in [rd.DOC, *FIG.glob("*.csv"), *FIG.glob("*.json")]:
        text = p.read_text()
        assert not any(m in text for m in machine), p.name
    assert not Path(rd.rel(ROOT.parent / "elsewhere")).is_absolute()


# ------------------------------------------------------------------------------ hand text
def _hand_text(text: str) -> str:
    return re.sub(r"<!-- repro:([\w.-]+) -->.*?<!-- /repro:\1 -->", "", text, flags=re.S)


def _hand_prose(text: str) -> str:
    """The hand-written prose of ``text``: without the computed sections, the fenced command
    blocks (commands, not readings) and the targets of image links (file names)."""
    hand = _hand_text(text)
    hand = re.sub(r"```.*?```", "", hand, flags=re.DOTALL)
    return re.sub(r"\]\([^)]*\)", "]()", hand)


#: What the hand-written text may say with a digit, removed before the scan, and why:
#: - references to numbered parts of the paper and of the conventions: figures ("Fig 8", "Fig 6b",
#:   "Figs 8-9"), equations ("Eq. 11", "Eq. (11)", "Eqs. 9-10"), tables ("Table 1"), and sections of
#:   reference-conventions.md ("section 10") and of this document ("section fig6"): names, not measurements;
#: - the feature names OSD(0) and OSD(0.5): the paper's thresholds p are part of the name;
#: - the paper's published values the readings quote, each attributed to the paper in the text and
#:   tied to ``_reprodoc.PAPER`` by :func:`test_quoted_paper_values_are_the_papers`.
_REFERENCES = re.compile(r"\bFigs? \d+[a-z]?(?:\([a-z]\))?(?:-\d+[a-z]?)?|\bEqs?\. \(?\d+\)?(?:-\d+)?"
                         r"|\bTable \d+|\bsection (?:\d+|" + "|".join(sorted(rd.SECTIONS, key=len, reverse=True))
                         + r")\b|\bOSD\((?:0|0\.5)\)")
#: The paper's published values, as the hand-written text writes them -> the value in _reprodoc.PAPER.
_PAPER_QUOTED = {"0.0053": ("lambda", 0.0053), "30%": ("within_best", 0.30), "60%": ("gain", 0.60),
                 "1/48": ("density_hi", 1 / 48), "1/432": ("density_lo", 1 / 432)}
_QUOTED = re.compile("|".join(re.escape(q) for q in sorted(_PAPER_QUOTED, key=len, reverse=True)))
#: A digit in any script, a vulgar fraction or a superscript: a number written with figures.
_FIGURES = re.compile(r"[\d\u00b2\u00b3\u00b9\u00bc-\u00be\u2070-\u2079\u2150-\u215f]")
#: Numbers written as words (cardinals, ordinals, multiples and fractions) and multipliers.
_NUMBER_WORDS = re.compile(
    r"\b(?:zero|one|two|three|four|five|six|seven|eight|nine|ten|eleven|twelve|thirteen|fourteen|fifteen"
    r"|sixteen|seventeen|eighteen|nineteen|twenty|thirty|forty|fifty|sixty|seventy|eighty|ninety"
    r"|hundreds?|thousands?|millions?|billions?|dozens?|first|second|thirds?|fourth|fifth|sixth|seventh"
    r"|eighth|ninth|tenth|once|twice|thrice|single|half|halves|quarters?|doubled?|doubles|tripled?|treble"
    r"|quadrupled?|percent|times|\w*-?fold(?:ed)?)\b", re.IGNORECASE)


def _numbers_in(prose: str) -> list[str]:
    """Every number of any form in ``prose`` outside the allowed references and quoted paper values."""
    rest = _QUOTED.sub(" ", _REFERENCES.sub(" ", prose))
    words = [m.group(0) for m in _NUMBER_WORDS.finditer(rest) if m.group(0).lower() not in ("unfold", "manifold")]
    figures = [rest[max(0, m.start() - 20):m.end() + 20].replace("\n", " ") for m in _FIGURES.finditer(rest)]
    return words + figures


def test_hand_written_paragraphs_carry_no_measured_numbers():
    """Outside the computed sections and the command blocks the text holds no number of any form:
    no figures ("n = 4", "3x", "0.07"), no number words ("three", "twice", "half", "tenfold"), only
    the references and the paper's quoted values allowed above."""
    found = _numbers_in(_hand_prose(DOC_TEXT))
    assert not found, f"numbers in the hand-written text: {found}"


def test_the_number_scan_catches_every_form():
    """The scan is not vacuous: each form of number the issue names is caught, the allowed ones are not."""
    for bad in ("for n = 4", "k = 3, 5", "a 3x gain", "3.2x", "twice the reward", "a third of it", "a quarter",
                "half the runs", "ten runs", "a dozen", "a hundred steps", "a thousand", "doubled", "tenfold",
                "a 5-fold gain", "once more", "the first iterations", "several times larger", "½", "within 31%"):
        assert _numbers_in(bad), bad
    for fine in ("Fig 8", "Fig 6b", "Figs 8-9", "Eq. 11", "Eq. (11)", "Eqs. 9-10", "Table 1", "section 10",
                 "section fig6", "OSD(0) and OSD(0.5)", "within 30% of it", "more than 60%", "densities 1/48 to 1/432",
                 "lambda = 0.0053", "someone, none, gone, phone"):
        assert not _numbers_in(fine), fine


def test_quoted_paper_values_are_the_papers():
    """The values the hand-written text may quote are the paper's, as ``_reprodoc.PAPER`` holds them."""
    for text, (key, value) in _PAPER_QUOTED.items():
        assert rd.PAPER[key] == pytest.approx(value, rel=1e-12), text


def test_old_false_sentences_are_gone():
    hand = _hand_prose(DOC_TEXT)
    assert "within 3%" not in hand
    assert "except at n = 2" not in hand
    # readings once stated by hand and unchecked, now computed in the sections (or removed)
    for gone in ("their intervals overlap", "much narrower than the differences", "a little closer",
                 "of the same order", "about even", "far below the noise"):
        assert gone not in hand, gone


def test_hand_written_text_narrates_no_history():
    """The readings describe the committed results, not the project's past runs."""
    hand = _hand_prose(DOC_TEXT)
    history = r"\b(?:now|since|earlier|no longer|anymore|used to|at first|git log|history of)\b"
    found = re.findall(history, hand, re.IGNORECASE)
    assert not found, found


# ------------------------------------------------------------------------------ computed statements
def _frame(gaps_moth, r_ac, r_best):
    n = np.arange(2, 2 + len(gaps_moth))
    return pd.DataFrame({"n": n, "R_moth": 1.0, "R_moth_damped": 1.0 + np.asarray(gaps_moth),
                         "R_AC": r_ac, "R_best": r_best})


def test_damped_statement_follows_the_data():
    df = _frame([0.0, -0.01, -0.045, -0.076], 1.0, 2.0)
    s = rd.damped_statement(df, "moth", "moth policy")
    assert s == ("for the moth policy, the damped iteration is within 3% of the exact value for "
                 "n = 2-3 (at most 1.0%) and 4.5% to 7.6% below it for n = 4-5")
    assert "within" not in rd.damped_statement(_frame([-0.05, -0.06], 1.0, 2.0), "moth", "m")


def test_committed_damped_statement_matches_the_csv():
    df = _csv("fig8_artificial_forests.csv")
    gap = (df["R_moth_damped"] / df["R_moth"] - 1).abs()
    s = rd.damped_statement(df, "moth", "moth policy")
    far = df["n"][gap > rd.DAMPED_TOL]
    if len(far):
        assert f"{gap[gap > rd.DAMPED_TOL].max():.1%}" in s and f"n = {rd.ranges(far)}" in s
    assert s in rd.section("fig8")


def test_best_statement_follows_the_data():
    assert "except at n = 2" in rd.best_statement(_frame([0, 0, 0], [1.0, 1.0, 1.0], [0.9, 1.2, 1.5]))
    s = rd.best_statement(_frame([0, 0, 0], [1.0, 1.0, 1.0], [1.04, 1.2, 1.5]))
    assert s.startswith("R_best exceeds R_AC at every n (by 4.0% at n = 2")
    df = _csv("fig8_artificial_forests.csv").dropna(subset=["R_best_exact"])
    s = rd.best_statement(df, col="R_best_exact", label="R_best exact")
    assert ("except" not in s) == bool((df["R_best_exact"] > df["R_AC"]).all())
    assert s in rd.section("fig8")


def test_comparison_words_follow_the_numbers():
    """The helpers that choose a reading's words from the numbers."""
    assert rd.overlap_word(0.30, 0.01, 0.315, 0.01) == "overlap"
    assert rd.overlap_word(0.30, 0.01, 0.33, 0.01) == "do not overlap"
    assert rd._monotone([3, 2, 1], [2, 3, 4], "n") == "falls at every step"
    assert rd._monotone([1, 3, 2, 4], [2, 3, 4, 5], "k") == "rises at every step but k = 3 to 4"
    assert rd._than(2, 1) == "above" and rd._than(1, 2) == "below" and rd._count_word(6, 8) == "fewer"


def _raise_by(d: dict, path: tuple, delta: float) -> None:
    """Add ``delta`` to the number at ``path`` (keys and list indices) of the json ``d``."""
    *head, last = path
    for k in head:
        d = d[k]
    d[last] += delta


def _exact_policy(name: str) -> int:
    return [p["key"] for p in _json("study_policies.json")["policies"]].index(name)


#: A committed value a reading depends on, raised by 0.07 (the issue's example), and the computed words
#: that must turn: (section, data file, path to the value, pattern, its group before, its group after).
_TURNS = [
    # the exact optimizer's simulated reward: its interval no longer overlaps the actor-critic policy's
    ("study", "study_policies.json", ("policies", _exact_policy("exact"), "simulated"),
     r"their intervals (overlap|do not overlap)", "overlap", "do not overlap"),
    # the moth policy's damped reward: the damped gain falls below the paper's "more than 60%"
    ("refined", "refine_experimental.json", ("moth", "damped"),
     r"on the damped scale, (above|not above) the paper's", "above", "not above"),
]


@pytest.mark.parametrize("name, file, path, pattern, before, after", _TURNS, ids=[t[0] for t in _TURNS])
def test_a_committed_value_raised_turns_a_computed_reading(tmp_path, name, file, path, pattern, before, after):
    """Raise one committed value by 0.07 in a copy of the section's data files: the reading the
    section states about it turns (its words are computed, not written by hand), and the committed
    section no longer equals the rendering, so test_section_equals_renderer_of_committed_data
    would fail on such a change."""
    for f in rd.SECTIONS[name][2]:
        shutil.copy(FIG / f, tmp_path / f)
    committed = rd.section(name)
    assert re.search(pattern, committed).group(1) == before
    d = json.loads((tmp_path / file).read_text())
    _raise_by(d, path, 0.07)
    (tmp_path / file).write_text(json.dumps(d))
    turned = rd.render(name, tmp_path).strip()
    assert re.search(pattern, turned).group(1) == after
    assert turned != committed


def test_ranges():
    assert rd.ranges([5, 2, 3, 4, 9, 11, 12]) == "2-5, 9, 11-12"
    assert rd.ranges([]) == ""


# ------------------------------------------------------------------------------ data consistency
def _in_range(df, bounds):
    """Rows of ``df`` whose n lies in the json's [lo, hi] ``key`` (none for None)."""
    return df["n"].between(*bounds) if bounds else pd.Series(False, index=df.index)


@pytest.mark.parametrize("name", ["fig8_artificial_forests", "fig8_artificial_forests_code"])
def test_fig8_files_consistent(name):
    df, run = _csv(f"{name}.csv"), _json(f"{name}.json")
    np.testing.assert_allclose(df["moth_over_AC"], df["R_moth"] / df["R_AC"], rtol=1e-12)
    assert list(df["n"]) == list(range(run["n"][0], run["n"][1] + 1))
    wh = df["block_m"].str.split(" x ", expand=True).astype(float)
    np.testing.assert_allclose(df["density"], 1 / (wh[0] * wh[1]), rtol=5e-3)
    r = df[[c for c in df if c.startswith("R_")]]
    assert ((r >= -0.1) & (r <= 1) | r.isna()).all().all()
    # the exact optimizer: where it ran, the better of its two end points, each above its start
    opt = _in_range(df, run["optimize_n"])
    assert df["R_best_exact"].notna().eq(opt).all()
    o = df[opt]
    np.testing.assert_allclose(o["R_best_exact"], o[["R_best_exact_from_moth", "R_best_exact_from_AC"]].max(axis=1),
                               rtol=1e-12)
    assert (o["R_best_exact_from_moth"] >= o["R_moth"] - 1e-12).all() and (o["R_best_exact_from_AC"] >= o["R_AC"] - 1e-12).all()
    np.testing.assert_allclose(o["moth_over_best_exact"], o["R_moth"] / o["R_best_exact"], rtol=1e-12)
    assert run["optimizer"]["starts"] == ["moth", "AC"]
    # the AC searches: one column per seed, the start policy a candidate in each
    st = _in_range(df, run["study_n"])
    seeds = df[[f"R_best_AC_seed{j}" for j in range(run["seeds"])]]
    assert seeds.notna().all(axis=1).eq(st).all() and f"R_best_AC_seed{run['seeds']}" not in df
    s, v = df[st], seeds[st]
    np.testing.assert_allclose(s["R_best_AC_mean"], v.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(s["R_best_AC_min"], v.min(axis=1), rtol=1e-12)
    np.testing.assert_allclose(s["R_best_AC_max"], v.max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(s["R_best_AC_sd"], v.std(axis=1, ddof=1), rtol=1e-9)
    if run.get("protocol", "paper") == "paper":  # the start policy a candidate; "code" evaluates nothing
        assert (s["R_best_AC_min"] >= s["R_moth"] - 1e-12).all()
    np.testing.assert_allclose(s["moth_over_best_AC"], s["R_moth"] / s["R_best_AC_mean"], rtol=1e-12)
    # the simulated ratio and its delta-method interval
    if run["simulation"]:
        ratio = s["R_moth_sim"] / s["R_AC_sim"]
        np.testing.assert_allclose(s["moth_over_AC_sim"], ratio, rtol=1e-12)
        ci = ratio.abs() * np.hypot(s["R_moth_sim_ci95"] / s["R_moth_sim"], s["R_AC_sim_ci95"] / s["R_AC_sim"])
        np.testing.assert_allclose(s["moth_over_AC_sim_ci95"], ci, rtol=1e-9)
        assert (s["R_moth_sim_ci95"] > 0).all() and (s["R_AC_sim_ci95"] > 0).all()


def test_fig9_files_consistent():
    df = _csv("fig9_reward_parameters.csv")
    np.testing.assert_allclose(df["moth_over_AC"], df["R_moth"] / df["R_AC"], rtol=1e-12)
    f8, run9, run8 = _csv("fig8_artificial_forests.csv"), _json("fig9_reward_parameters.json"), \
        _json("fig8_artificial_forests.json")
    # alpha = beta = 1 in the n = 4 forest is Fig 8's n = 4 forest with the same two policies
    base = df[(df["alpha"] == 1) & (df["beta"] == 1)]
    row = f8[f8["n"] == run9["n"]].iloc[0]
    assert run9["layout"] == "paper" and len(base) == 2
    assert run9["moth"]["theta"] == run8["moth"]["theta"] and run9["refined"]["theta"] == run8["refined"]["theta"]
    for col in ("R_moth", "R_AC", "R_mean_cells"):
        np.testing.assert_allclose(base[col], row[col], rtol=1e-9)
    # simulated with the same budget and seeds as Fig 8's n = 4 forest: the same agents, the same means
    if run9.get("simulation") and run9["simulation"] == run8.get("simulation") and run9["seed"] == run8["seed"] \
            and np.isfinite(row.get("R_moth_sim", np.nan)):
        for col in ("R_moth_sim", "R_AC_sim", "R_moth_sim_ci95", "R_AC_sim_ci95"):
            np.testing.assert_allclose(base[col], row[col], rtol=1e-12)
    if "moth_over_AC_sim" in df:
        np.testing.assert_allclose(df["moth_over_AC_sim"], df["R_moth_sim"] / df["R_AC_sim"], rtol=1e-12)


def test_one_moth_theta_and_one_refined_theta_everywhere():
    fit, ref = _json("moth_fit.json"), _json("refine_experimental.json")
    t1 = _csv("table1_moth.csv").set_index("key")
    names = fit["features"]
    np.testing.assert_array_equal(t1.loc[fit["cv"]["spec"], [f"theta_{n}" for n in names]].to_numpy(float),
                                  fit["theta"])
    assert t1.loc[fit["cv"]["spec"], "lambda"] == fit["lambda"]
    np.testing.assert_allclose(ref["moth"]["theta"], fit["theta"], rtol=0, atol=0)
    for name in ("fig8_artificial_forests", "fig8_artificial_forests_code", "fig9_reward_parameters"):
        run = _json(f"{name}.json")
        assert run["features"] == names == ref["features"]
        np.testing.assert_allclose(run["moth"]["theta"], fit["theta"], rtol=0, atol=0)
        np.testing.assert_allclose(run["refined"]["theta"], ref["kept_theta"], rtol=0, atol=0)
    assert fit["data"]["fingerprint"] == ref["forest"]["fingerprint"]


def test_moth_fit_consistent():
    fit = _json("moth_fit.json")
    p, b = fit["path"], fit["bootstrap"]
    lam, val = np.asarray(p["lambda"]), np.asarray(p["val_nll"])
    assert lam[np.argmin(val)] == pytest.approx(fit["lambda"], rel=1e-12)  # chosen by least validation NLL
    row = _csv("table1_moth.csv").set_index("key").loc[fit["cv"]["spec"]]
    assert row["val_nll"] == pytest.approx(val.min(), rel=1e-12)
    np.testing.assert_allclose(b["theta"], fit["theta"], rtol=1e-12)
    assert all(lo <= hi for lo, hi in zip(b["lo"], b["hi"])) and all(0 <= f <= 1 for f in b["frequency"])
    assert all(v["ok"] for v in fit["agreement"].values())
    C, cl = np.asarray(p["coefs"]), np.asarray(p["coef_lambda"])
    assert C.shape == (len(fit["features"]), cl.size)
    assert (C[:, cl >= fit["lambda_max"]] == 0).all() and C[:, cl < fit["lambda_max"]].any(axis=0).all()


def test_refine_summary_consistent():
    ref = _json("refine_experimental.json")
    for key in ("moth", "refined"):
        th = np.abs(ref[key]["theta"])
        np.testing.assert_allclose(ref[key]["percentages"], th / th.sum(), rtol=1e-12)
    tops = [t["exact"] for t in ref["top_runs"]]
    assert len(tops) == ref["command"]["top"]
    r = ref["refined"]  # the best run, kept unless it falls short of the moth policy
    assert r["exact"] == pytest.approx(next(t["exact"] for t in ref["top_runs"] if t["run"] == r["run"]), rel=1e-9)
    assert r["exact"] == pytest.approx(max(tops), rel=1e-9)
    assert ref["kept"] == ("refined" if r["exact"] >= ref["moth"]["exact"] else "moth")
    assert ref["kept_theta"] == (r["theta"] if ref["kept"] == "refined" else ref["moth"]["theta"])
    assert ref["n_diverged"] is None or 0 <= ref["n_diverged"] <= ref["command"]["runs"]
    f6 = _json("fig6_stationary.json")
    for key in ("moth", "refined"):
        assert f6[key]["exact"] == ref[key]["exact"]
        assert f6[key]["total"] == pytest.approx(1.0, abs=1e-9)
    assert f6["n_cells"] == ref["forest"]["n_x"] * ref["forest"]["n_y"]


def test_study_summary_consistent():
    """The study's five policies: the same thetas as the other sections, the exact optimizer's
    own evaluation equal to the evaluator's, and the default budget's interval as documented."""
    d, fit, ref = _json("study_policies.json"), _json("moth_fit.json"), _json("refine_experimental.json")
    by = {p["key"]: p for p in d["policies"]}
    assert list(by) == ["paper_moth", "paper_refined", "moth", "ac", "exact"]
    assert d["features"] == fit["features"]
    np.testing.assert_array_equal(by["moth"]["theta"], fit["theta"])
    np.testing.assert_array_equal(by["ac"]["theta"], ref["kept_theta"])
    np.testing.assert_array_equal(by["paper_moth"]["theta"], rd.PAPER["moth"])
    np.testing.assert_array_equal(by["paper_refined"]["theta"], rd.PAPER["refined"])
    opt = d["exact_optimizer"]
    np.testing.assert_array_equal(by["exact"]["theta"], opt["theta"])
    assert by["exact"]["exact"] == pytest.approx(opt["refined_exact"], rel=1e-9)  # two processes, one value
    assert by["moth"]["exact"] == pytest.approx(opt["moth_exact"], rel=1e-9)
    assert by["moth"]["exact"] == pytest.approx(ref["moth"]["exact"], rel=1e-9)
    best = next(s for s in opt["starts"] if s["start"] == opt["best_start"])
    assert best["J"] == pytest.approx(opt["refined_exact"], rel=1e-9) and best["J"] >= best["J0"]
    if opt.get("max_condition"):  # every end point inside the conditioning fence
        assert all(s["condition"] <= opt["max_condition"] for s in opt["starts"])
    for p in d["policies"]:
        assert p["ci95"] > 0 and p["residual"] < 1e-12
    sim = d["simulation"]
    assert (sim["agents"], sim["steps"]) == (4096, 100_000)  # the default budget ...
    assert by["moth"]["ci95"] < 0.01 * by["moth"]["simulated"]  # ... gives the moth policy < 1 %


def test_exact_cliff_profile_consistent():
    """docs/evaluate.md's profile: made at the kept theta; fixing cell 0 the solve fails beyond
    t = 0, fixing the heaviest cell it stays at rounding level and J moves by about t |g|."""
    from mothfit.fit.theta import load_theta

    cliff = _json("exact_cliff.json")
    np.testing.assert_array_equal(cliff["theta"], load_theta(FIG / "exact_cliff_theta.json").theta)
    prof, g = cliff["profile"], np.linalg.norm(cliff["gradient"])
    # at t = 0 both solves agree to what the conditioning allows (about condition x 1e-16)
    assert prof[0]["t"] == 0 and abs(prof[0]["J_cell0"] - prof[0]["J_heavy"]) < 10 * prof[0]["condition_heavy"] * 1e-16
    for r in prof:
        assert r["residual_heavy"] < 1e-15
        assert abs(r["J_heavy"] - prof[0]["J_heavy"]) <= 1.05 * r["t"] * g + 1e-9
    assert all(not (r["residual_cell0"] < 1e-12) for r in prof[1:])


def test_pair_orders_follow_the_data():
    pols = [{"label": k, "exact": e, "simulated": s, "ci95": c} for k, e, s, c in
            (("a", 0.5, 0.20, 0.01), ("b", 0.4, 0.30, 0.01), ("c", 0.3, 0.10, 0.01), ("d", 0.2, 0.105, 0.01))]
    po = rd.pair_orders(pols)
    assert po["reversed"] == [("a", "b")] and po["unresolved"] == [("c", "d")]
    assert len(po["agree"]) == 4
    s = rd.ranking_statement(pols)
    assert s.startswith("Eq. 11's exact value ranks a > b > c > d; the simulated MDP ranks b > a > d > c.")
    assert s.endswith("the ranking does not hold in the MDP.")
    pols[1]["simulated"] = 0.15
    assert rd.ranking_statement(pols).endswith("the ranking holds in the MDP wherever the simulation resolves it.")


def test_fig5_summary_consistent():
    d = _json("fig5_reward.json")
    assert d["gamma"] == pytest.approx(d["beta"] / np.sin(np.pi / 72), rel=1e-12)
    assert d["min"] >= -0.1 - 1e-12 and d["max"] == pytest.approx(1.0)
    assert -0.1 - 1e-12 <= d["trunk_min"] <= d["trunk_max"] <= 1e-12


# ------------------------------------------------------------------------------ mechanism
def test_sections_replace_in_place_and_append(tmp_path):
    doc = tmp_path / "r.md"
    doc.write_text("# T\n\n<!-- repro:a -->\nold\n<!-- /repro:a -->\n\nhand text\n")
    rd.update_section("a", "new\n", doc)
    rd.update_section("b", "bee", doc)
    text = doc.read_text()
    assert text.startswith("# T\n\n<!-- repro:a -->\nnew\n<!-- /repro:a -->\n\nhand text\n")
    assert rd.section("a", doc) == "new" and rd.section("b", doc) == "bee"
    bench = tmp_path / "b.md"
    _benchdoc.update_section("x", "body", bench)
    assert _benchdoc.read_section(bench.read_text(), "bench", "x") == "body"
    assert bench.read_text().startswith("# Benchmarks")


def test_real_data_dir_honours_the_environment(monkeypatch, tmp_path):
    from mothfit.data.dataset import real_data_dir

    monkeypatch.setenv("MOTHFIT_REAL_DATA", str(tmp_path))
    assert real_data_dir() == tmp_path
    monkeypatch.delenv("MOTHFIT_REAL_DATA")
    assert real_data_dir().parts[-3:] == ("shared", "moth_navigation", "raw")


# ------------------------------------------------------------------------------ variant labels
def test_sections_name_the_variant_and_protocol_that_made_them():
    """Every section with a refined number names the actor-critic variant and protocol: the
    committed data, made before the variants had names, by the natural variant and the paper
    protocol; data that record another variant or protocol are labelled with it."""
    for name in ("fig6", "fig8", "fig8_code", "fig9"):
        assert "actor-critic, natural variant, paper protocol" in rd.section(name), name
    for name in ("fig8", "fig8_code"):
        assert "R_best AC search (natural variant, paper protocol)" in rd.section(name)
    refined = rd.section("refined")
    assert "Actor-critic: the natural variant" in refined and "protocol `paper`" in refined
    assert "made before the variants had names" in refined
    data = rd.load_fig8()
    run = data["run"]
    data["run"] = {**run, "variant": "published", "protocol": "code",
                   "refined": {**run["refined"], "solver": "lstd-actor-critic", "variant": "published",
                               "protocol": "code"}}
    text = rd.render_fig8(data)
    assert "R_best AC search (published variant, code protocol)" in text and "no evaluation in the choice" in text
    assert "actor-critic, published variant, code protocol" in text and "natural" not in text
    data["run"]["refined"] = {**run["refined"], "solver": "exact-gradient"}
    assert "the exact optimizer, `--method exact`" in rd.render_fig8(data)
    ev = rd.load_refined()
    ev = {**ev, "actor_critic": {**ev["actor_critic"], "variant": "published", "a0": "zero"},
          "protocol": {"name": "code", "runs": 20, "top": 1, "evaluate": False},
          "command": {**ev["command"], "runs": 20, "top": 1, "variant": "published", "protocol": "code"},
          "top_runs": [{**ev["top_runs"][0], "run": ev["refined"]["run"], "exact": None}]}
    text = rd.render_refined(ev)
    assert "--seed 0 --variant published --protocol code --out" in text
    assert "Actor-critic: the published variant" in text and "its estimate starts at 0 (`--a0 zero`)" in text
    assert "protocol `code` (the largest final estimate of 20 runs kept" in text
    assert "the largest final estimate of the 20 runs, no evaluation in the choice" in text
    assert "made before the variants had names" not in text and "ours refined, published variant" in text
