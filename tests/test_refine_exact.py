"""``python -m mothfit.refine --method exact`` on the embedded synthetic data set.

L-BFGS-B on the exact Eq. (11) reward (``mothfit.refine.exact_refine``): its outputs, their
agreement with ``evaluate_policy``, the certificate (projected gradient) of the best start,
starts read from an actor-critic runs.csv, the kept-moth rule and the refusals. The
state-space table (the 8 evaluation headings only) is built once for the module and handed
to every command; the box ``--bound 2`` (no weight of the moth theta reaches it) keeps the
climb to a few dozen evaluations.
"""

import contextlib
import io
import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from mothfit.cli.refine import main
from mothfit.core.errors import InputError, run_cli
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.fit.theta import load_theta
from mothfit.refine.held_fence import HOLD_TOL

MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)
#: The climb the main test runs: two starts in the box |theta_j| <= 2.
EXACT = ["--method", "exact", "--starts", "2", "--bound", "2", "--max-iter", "60", "--seed", "3"]


@pytest.fixture(scope="module")
def world(theta_file):
    """The synthetic forest as the command sees it, built here independently: weights and
    occupancy from the samples, the table of the 8 evaluation headings at fog 6.6."""
    from mothfit.data.samples import samples_from_dataset
    from mothfit.features import Standardization, state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import action_frequencies, empirical_occupancy, eval_headings
    from mothfit.world.reward import RewardConfig, reward_map

    _, tf = theta_file
    ds = load_dataset(DEFAULT_DATA_DIR)
    s = samples_from_dataset(ds)
    table = state_space_table(ds.forest, ds.grid, fog=6.6, headings=eval_headings())
    pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
    return SimpleNamespace(ds=ds, table=table, pf=pf, R=reward_map(ds.forest, ds.grid, RewardConfig()),
                           w=action_frequencies(s["action"].to_numpy()),
                           occ=empirical_occupancy(s["cell_x"].to_numpy(), s["cell_y"].to_numpy(), ds.grid))


@contextlib.contextmanager
def _reuse_table(world):
    """Hand the command the module's table; the command must ask for the 8 headings only."""
    import mothfit.features as features
    from mothfit.world.builder import eval_headings

    asked = []

    def table(forest, grid, fog, headings=None, **kw):
        assert grid == world.ds.grid and fog == 6.6 and len(forest) == len(world.ds.forest)
        asked.append(headings)
        assert headings is not None and np.array_equal(headings, eval_headings())
        return world.table

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(features, "state_space_table", table)
        yield asked


def _run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = run_cli(main, argv)
    return code, out.getvalue(), err.getvalue()


def _trace(cell) -> np.ndarray:
    return np.array([float(v) for v in str(cell).split(";")])


@pytest.fixture(scope="module")
def exact_out(theta_file, world, tmp_path_factory):
    path, _ = theta_file
    out = tmp_path_factory.mktemp("exact") / "out"
    with _reuse_table(world) as asked:
        code, stdout, stderr = _run(["--theta", str(path), *EXACT, "--out", str(out)])
    assert code == 0, stderr
    assert len(asked) == 1
    return out, stdout, stderr


@pytest.mark.slow
def test_exact_writes_the_outputs(theta_file, exact_out):
    path, tf = theta_file
    out, stdout, stderr = exact_out
    for name in ("theta.json", "runs.csv", "evaluation.json", "traces.png", "stationary.npz"):
        assert (out / name).stat().st_size > 0, name
    refined = load_theta(out / "theta.json")
    assert refined.solver == "exact-gradient"
    assert refined.features == tf.features and refined.standardization == tf.standardization
    prov = refined.certificates["refinement"]
    assert prov["starts"] == 2 and prov["bound"] == 2.0 and prov["seed"] == 3 and prov["kept"] == "refined"
    assert prov["start_origins"] == ["moth", "perturbed 1"] and prov["source_theta_values"] == list(MOTH)
    assert prov["optimizer"]["max_iter"] == 60 and prov["pg_norm"] < 1e-6
    assert prov["reward_exact"]["refined"] > prov["reward_exact"]["moth"]

    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 2 and runs["best"].sum() == 1 and list(runs["origin"]) == ["moth", "perturbed 1"]
    assert {"n_iter", "n_newton", "n_restarts", "n_eval", "seconds", "converged", "J0", "J", "pg_norm", "n_rejected", "n_untrusted",
            "trace_J", "trace_pg", "trace_seconds"} <= set(runs)
    best = runs[runs["best"]].iloc[0]
    assert best["J"] == runs["J"].max() and best["start"] == prov["best_start"]
    assert best["pg_norm"] < 1e-6 and best["J"] > best["J0"]
    np.testing.assert_array_equal([best[f"theta_{n}"] for n in tf.features], refined.theta)
    assert (np.abs(refined.theta) <= 2.0).all()
    moth_row = runs[runs["origin"] == "moth"].iloc[0]
    np.testing.assert_array_equal([moth_row[f"theta0_{n}"] for n in tf.features], MOTH)
    for _, r in runs.iterrows():
        tj, tp, ts = _trace(r["trace_J"]), _trace(r["trace_pg"]), _trace(r["trace_seconds"])
        assert tj.size == tp.size == ts.size >= 2 and tj[0] == r["J0"] and tj[-1] == r["J"] and tp[-1] == r["pg_norm"]
        assert ts[0] == 0.0 and (np.diff(ts) >= 0).all() and ts[-1] <= r["seconds"]
        assert 0 <= r["n_untrusted"] <= r["n_rejected"] and 0 <= r["n_newton"] <= r["n_iter"]
        assert tj.size <= r["n_iter"] + 2 and tj[-1] >= tj[0]

    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["method"] == "exact" and ev["kept"] == "refined" and ev["kept_theta"] == list(refined.theta)
    assert ev["refined"]["theta"] == list(refined.theta) and ev["refined"]["exact"] == pytest.approx(best["J"], abs=1e-15)
    assert ev["moth"]["exact"] == pytest.approx(moth_row["J0"], abs=1e-12)
    assert [s["origin"] for s in ev["starts"]] == ["moth", "perturbed 1"]
    assert ev["optimizer"]["bound"] == 2.0 and ev["forest"]["fingerprint"] == tf.data["fingerprint"]
    assert ev["optimizer"]["fence"] == "hold" and ev["optimizer"]["max_condition"] == 1e10  # the default
    assert (runs["condition"] < 1e10).all() and (runs["multiplier"] >= 0).all()
    assert ((runs["mu"] >= 0) & (runs["mu"] <= runs["multiplier"] * HOLD_TOL)).all()  # complementarity gap
    # well-conditioned end points: the arithmetic resolves the certificate far below pgtol
    assert ((runs["certificate_floor"] >= 0) & (runs["certificate_floor"] < 1e-9)).all()
    assert ev["refined"]["certificate_floor"] == best["certificate_floor"] and ev["seconds"]["certificate_floor"] > 0
    assert "(its rounding there " in stderr and ev["stationary_method"].startswith("sparse direct LU (superlu)")
    st = np.load(out / "stationary.npz")
    assert st["pi_refined"].sum() == pytest.approx(1.0)
    assert "kept the exact optimum" in stdout
    assert "refine: start 2/2 (perturbed 1)" in stderr and "8 headings" in stderr
    from mothfit.refine.optimize import BARRIER_MU0

    assert f"refine: start 1/2: stage 1, mu {BARRIER_MU0:.0e}, iteration 1: J " in stderr  # one progress line per iteration


@pytest.mark.slow
def test_exact_evaluation_is_evaluate_policy(exact_out, world):
    """evaluation.json's exact and damped rewards (computed through assess, with the gradient)
    are evaluate_policy's on the same table, reward, weights and occupancy."""
    from mothfit.evaluate.evaluation import evaluate_policy

    out, _, _ = exact_out
    ev = json.loads((out / "evaluation.json").read_text())
    refined = load_theta(out / "theta.json")
    for who, theta in (("moth", MOTH), ("refined", refined.theta)):
        e = evaluate_policy(world.pf, theta, world.R, world.w, start=world.occ)
        assert abs(ev[who]["exact"] - e.exact) <= 1e-12, who
        assert abs(ev[who]["damped"] - e.damped) <= 1e-12, who
    st = np.load(out / "stationary.npz")
    np.testing.assert_allclose(st["reward"], world.R, rtol=0, atol=0)


def _ac_runs_csv(path, names, thetas):
    """A runs.csv of an actor-critic refinement: run 0 diverged, runs 1-2 among the top
    runs (exact reward), run 3 with an estimate only."""
    rows = pd.DataFrame({"run": [0, 1, 2, 3], "seed": 0, "estimate": [9.0, 0.1, 0.3, 0.5],
                         "diverged": [True, False, False, False]})
    for j, n in enumerate(names):
        rows[f"theta_{n}"] = [t[j] for t in thetas]
    rows["top"] = [False, True, True, False]
    rows["exact"] = [np.nan, 0.4, 0.2, np.nan]
    rows.to_csv(path, index=False)
    return path


def test_ac_run_starts_order(theta_file):
    from mothfit.core.errors import InputError
    from mothfit.refine.exact_refine import ac_run_starts

    _, tf = theta_file
    th = [np.full(6, float(i)) for i in range(4)]
    frame = pd.DataFrame({"run": [0, 1, 2, 3], "estimate": [9.0, 0.1, 0.3, 0.5],
                          "diverged": [True, False, False, False], "exact": [np.nan, 0.4, 0.2, np.nan],
                          **{f"theta_{n}": [t[j] for t in th] for j, n in enumerate(tf.features)}})
    got = ac_run_starts(frame, tf.features, 3)
    assert [lab for lab, _ in got] == ["ac run 1", "ac run 2", "ac run 3"]  # exact, then estimate
    np.testing.assert_array_equal(got[0][1], th[1])
    with pytest.raises(InputError, match="3 usable runs"):
        ac_run_starts(frame, tf.features, 4)
    with pytest.raises(InputError, match="no column 'theta_OF'"):
        ac_run_starts(frame.drop(columns="theta_OF"), tf.features, 1)


def test_exact_starts_from_ac_runs(theta_file, world, tmp_path):
    """--ac-runs: the starts after the moth theta are the best runs of the runs.csv."""
    path, tf = theta_file
    th = [np.array(MOTH) * (1 + 0.1 * i) for i in range(4)]
    csv = _ac_runs_csv(tmp_path / "runs.csv", tf.features, th)
    out = tmp_path / "out"
    with _reuse_table(world):
        code, stdout, stderr = _run(["--theta", str(path), "--method", "exact", "--starts", "3", "--ac-runs",
                                     str(csv), "--bound", "2", "--max-iter", "1", "--out", str(out)])
    assert code == 0, stderr
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs["origin"]) == ["moth", "ac run 1", "ac run 2"]
    for k, i in ((1, 1), (2, 2)):
        np.testing.assert_allclose([runs.loc[k, f"theta0_{n}"] for n in tf.features], th[i], rtol=0, atol=0)
    assert (runs["n_iter"] <= 1).all()
    prov = load_theta(out / "theta.json").certificates["refinement"]
    assert prov["ac_runs"] == str(csv.resolve()) and prov["start_origins"][1] == "ac run 1"


def test_exact_keeps_the_moth_theta_when_the_optimum_is_worse(theta_file, world, tmp_path, monkeypatch):
    """An end point below the moth policy (optic flow turned against the trees) is not kept."""
    import dataclasses

    import mothfit.refine.exact_refine as refine_exact
    from mothfit.evaluate.gradient import average_reward_gradient
    from mothfit.refine.optimize import ExactOptimum, StartResult

    path, tf = theta_file

    def fake(pf, starts, R, w, config, log=None, **kw):
        theta = np.asarray(starts[0], float) * np.array([1, 1, 1, -3, 1, 1])
        J = average_reward_gradient(pf, theta, R, w).value
        r = StartResult(0, np.asarray(starts[0], float), theta, J, J, np.array([J]), np.array([0.0]), 0, 1,
                        0.0, True, "fake")
        return ExactOptimum((dataclasses.replace(r),), config)

    monkeypatch.setattr(refine_exact, "optimize_exact", fake)
    out = tmp_path / "out"
    with _reuse_table(world):
        code, stdout, stderr = _run(["--theta", str(path), "--method", "exact", "--out", str(out)])
    assert code == 0, stderr
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["refined"]["exact"] < ev["moth"]["exact"]  # the case is genuine
    assert ev["kept"] == "moth" and ev["kept_theta"] == list(MOTH) and "moth theta is kept" in ev["note"]
    kept = load_theta(out / "theta.json")
    assert kept.theta == MOTH and kept.solver == "test" and kept.certificates["refinement"]["kept"] == "moth"
    assert "kept the moth policy, not the exact optimum" in stdout
    assert ": warning: no exact optimum reaches the moth policy's exact reward" in stderr


@pytest.mark.parametrize("extra, message", [
    (["--starts", "0"], "--starts must be an int >= 1. Got '0' instead."),
    (["--starts", "two"], "--starts must be an int >= 1. Got 'two' instead."),
    (["--bound", "-1"], "--bound must be a number > 0 or 'none'. Got '-1' instead."),
    (["--bound", "inf"], "--bound must be a number > 0 or 'none'. Got 'inf' instead."),
    (["--bound", "wide"], "--bound must be a number > 0 or 'none'. Got 'wide' instead."),
    (["--max-iter", "0"], "--max-iter must be an int >= 1. Got '0' instead."),
    (["--max-eval", "1"], "--max-eval must be an int >= 2 (the start is one evaluation). Got '1' instead."),
    (["--max-condition", "0.5"], "--max-condition must be a number > 1. Got '0.5' instead."),
    (["--max-condition", "huge"], "--max-condition must be a number > 1. Got 'huge' instead."),
    (["--fence", "none", "--max-condition", "1e8"], "--max-condition has no effect with --fence none"),
    (["--newton-switch", "1"], "--newton-switch must be a number in (0, 1) or 'none'. Got '1' instead."),
    (["--newton-switch", "soon"], "--newton-switch must be a number in (0, 1) or 'none'. Got 'soon' instead."),
    (["--restart-tol", "0"], "--restart-tol must be a number in (0, 1) or 'none'. Got '0' instead."),
    (["--ac-runs", "runs.csv"], "--ac-runs gives the starts after the first: it needs --starts K >= 2"),
    (["--starts", "2", "--ac-runs", "none.csv"], "none.csv: no such file"),
    (["--runs", "5"], "--runs applies to --method ac only, not --method exact"),
])
def test_bad_exact_arguments_refused(theta_file, tmp_path, capsys, extra, message):
    path, _ = theta_file
    out = tmp_path / "o"
    assert run_cli(main, ["--theta", str(path), "--method", "exact", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (out / "theta.json").exists()


def test_exact_options_refused_with_the_actor_critic(theta_file, tmp_path, capsys):
    path, _ = theta_file
    for opt in (["--starts", "2"], ["--bound", "none"], ["--max-iter", "3"], ["--ac-runs", "r.csv"],
                ["--fence", "reject"], ["--max-condition", "1e8"], ["--max-eval", "9"], ["--barrier-mu0", "1e-3"],
                ["--newton-switch", "none"], ["--restart-tol", "1e-6"]):
        assert run_cli(main, ["--theta", str(path), *opt, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{opt[0]} applies to --method exact only, not --method ac" in err[0], err


def test_fence_options_give_the_optimizer_config():
    from mothfit.refine.optimize import MAX_CONDITION, OptimizeConfig
    from mothfit.refine.options import fence_config

    assert fence_config(None, None) == {"fence": "hold", "max_condition": MAX_CONDITION}  # the default
    assert fence_config("barrier", None) == {"fence": "barrier", "max_condition": MAX_CONDITION}
    assert fence_config("reject", "1e8") == {"fence": "reject", "max_condition": 1e8}
    assert fence_config("none", None) == {"max_condition": None}
    assert OptimizeConfig(**fence_config("reject", "1e8")).fence == "reject"
    assert OptimizeConfig(**fence_config(None, None, "1e-3")).barrier_mu0 == 1e-3
    assert OptimizeConfig(**fence_config(None, None, None, "none")).newton_switch is None
    assert OptimizeConfig(**fence_config("reject", None, None, "1e-4")).newton_switch == 1e-4
    assert OptimizeConfig(**fence_config(None, None)).newton_switch is None  # L-BFGS-B alone by default
    assert OptimizeConfig(**fence_config(None, None, None, None, "1e-6")).restart_tol == 1e-6
    assert OptimizeConfig(**fence_config(None, None, None, None, "none")).restart_tol is None
    assert OptimizeConfig(**fence_config(None, None)).restart_tol == 1e-6  # restarts by default
    for args, field in (((None, None, "x"), "--barrier-mu0"), ((None, None, "1e-9"), "--barrier-mu0"),
                        (("reject", None, "1e-3"), "--barrier-mu0"), ((None, "0.5"), "--max-condition"),
                        (("barrier", None, None, None, None, "0.1"), "--hold-margin"),
                        ((None, None, None, None, None, "-1"), "--hold-margin")):
        with pytest.raises(InputError, match=field):
            fence_config(*args)
    assert OptimizeConfig(**fence_config(None, None, None, None, None, "0.05")).hold_margin == 0.05


def test_bound_none_leaves_theta_free():
    from mothfit.cli.refine import _bound

    assert _bound("none") is None and _bound("None") is None and _bound("2.5") == 2.5
