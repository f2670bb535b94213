"""The refine CLI and library on the embedded synthetic data set (small runs)."""

import contextlib
import dataclasses
import io
import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from mothfit.cli.refine import main
from mothfit.core.errors import InputError, run_cli
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.fit.theta import ThetaFile, load_theta
from mothfit.world.builder import make_world

MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)
#: The small refinement the CLI tests run.
ARGS = ["--runs", "6", "--steps", "3000", "--top", "3", "--seed", "4"]


@pytest.fixture(scope="module")
def world(theta_file):
    """The synthetic forest evaluated here as the command does, but independently of it:
    weights and occupancy from the samples, the table at fog 6.6, the default reward."""
    from mothfit.data.samples import samples_from_dataset
    from mothfit.features import Standardization, state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import FOG_EVAL, action_frequencies, empirical_occupancy
    from mothfit.world.reward import RewardConfig, reward_map

    path, tf = theta_file
    ds = load_dataset(DEFAULT_DATA_DIR)
    s = samples_from_dataset(ds)
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL)
    pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
    return SimpleNamespace(ds=ds, table=table, pf=pf, R=reward_map(ds.forest, ds.grid, RewardConfig()),
                           w=action_frequencies(s["action"].to_numpy()),
                           occ=empirical_occupancy(s["cell_x"].to_numpy(), s["cell_y"].to_numpy(), ds.grid))


def _reuse_table(monkeypatch, world):
    """Hand the command this module's table instead of building the same one again."""
    import mothfit.features as features

    def table(forest, grid, fog, **kw):
        assert grid == world.ds.grid and fog == 6.6 and len(forest) == len(world.ds.forest)
        return world.table

    monkeypatch.setattr(features, "state_space_table", table)


def _run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = run_cli(main, argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def cli_out(theta_file, tmp_path_factory):
    """One run of the command (its own table), with its stdout and stderr."""
    path, tf = theta_file
    out = tmp_path_factory.mktemp("refine") / "out"
    code, stdout, stderr = _run(["--theta", str(path), *ARGS, "--out", str(out), "--n-jobs", "2"])
    assert code == 0, stderr
    return out, stdout, stderr


def _variant(tf, path, **kw):
    d = tf.to_dict()
    d.update(kw)
    path.write_text(json.dumps(d))
    return path


@pytest.mark.slow
def test_cli_writes_outputs(theta_file, cli_out, tmp_path):
    path, tf = theta_file
    out, stdout, stderr = cli_out
    refined = load_theta(out / "theta.json")
    assert refined.features == tf.features and refined.standardization == tf.standardization
    assert refined.solver == "lstd-actor-critic"
    prov = refined.certificates["refinement"]
    assert prov["runs"] == 6 and prov["seed"] == 4 and prov["source_theta_values"] == list(MOTH)
    assert prov["kept"] == "refined" and prov["n_diverged"] == 0 and "note" not in prov
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 6 and runs["top"].sum() == 3 and runs["best"].sum() == 1
    assert {"run", "seed", "estimate", "seconds", "diverged"} <= set(runs.columns)
    assert not runs["diverged"].any()
    assert all(f"theta_{n}" in runs.columns for n in tf.features)
    best = runs[runs["best"]].iloc[0]
    np.testing.assert_allclose([best[f"theta_{n}"] for n in tf.features], refined.theta)
    ev = json.loads((out / "evaluation.json").read_text())
    for who in ("moth", "refined"):
        assert ev[who]["residual"] < 1e-10
    assert ev["refined"]["exact"] == pytest.approx(runs["exact"].max())
    assert ev["kept"] == "refined" and ev["n_diverged"] == 0 and ev["diverged_runs"] == []
    assert ev["refined"]["exact"] >= ev["moth"]["exact"]
    assert ev["reward"]["alpha"] == 1.0 and ev["forest"]["fingerprint"] == tf.data["fingerprint"]
    assert (out / "estimates.png").stat().st_size > 0
    st = np.load(out / "stationary.npz")
    assert st["pi_moth"].sum() == pytest.approx(1.0)
    assert "kept the refined policy" in stdout and "diverged" not in stderr
    # the same seed gives the same runs
    out2 = tmp_path / "out2"
    assert _run(["--theta", str(path), *ARGS, "--out", str(out2), "--n-jobs", "1"])[0] == 0
    runs2 = pd.read_csv(out2 / "runs.csv")
    pd.testing.assert_frame_equal(runs.drop(columns="seconds"), runs2.drop(columns="seconds"))


@pytest.mark.slow
def test_evaluation_json_is_evaluate_policy(cli_out, world):
    """evaluation.json's exact and damped rewards of the moth and the refined policy are
    evaluate_policy's, called here on the same table, reward, weights and occupancy."""
    from mothfit.evaluate.evaluation import evaluate_policy

    out, _, _ = cli_out
    ev = json.loads((out / "evaluation.json").read_text())
    refined = load_theta(out / "theta.json")
    np.testing.assert_array_equal(ev["refined"]["theta"], refined.theta)
    for who, theta in (("moth", MOTH), ("refined", refined.theta)):
        e = evaluate_policy(world.pf, theta, world.R, world.w, start=world.occ)
        assert abs(ev[who]["exact"] - e.exact) <= 1e-12, who
        assert abs(ev[who]["damped"] - e.damped) <= 1e-12, who
        assert ev[who]["residual"] == pytest.approx(e.residual, abs=1e-14)
    st = np.load(out / "stationary.npz")
    np.testing.assert_allclose(st["reward"], world.R, rtol=0, atol=0)


def _fake_runs(monkeypatch, make):
    """Replace the actor-critic runs of mothfit.refine by ``make(pf, theta0, ...)``."""
    import mothfit.refine.ac_refine as refine

    def fake(pf, theta0, R, a0, n_runs, config, seed=0, **kw):
        return make(pf, np.asarray(theta0, float), R, a0, n_runs, config, seed, kw)

    monkeypatch.setattr(refine, "run_many", fake)


def test_no_run_beats_the_moth_policy_keeps_the_moth_theta(theta_file, world, tmp_path, monkeypatch):
    """Runs that all end worse than the moth policy (optic flow turned against the trees):
    theta.json keeps the moth theta and its solver, evaluation.json says "kept": "moth",
    and the command says so on stdout and stderr."""
    from mothfit.refine.actor_critic import RunResult

    path, tf = theta_file
    _reuse_table(monkeypatch, world)

    def make(pf, theta0, R, a0, n_runs, config, seed, kw):
        n_trace = config.steps // config.record_every
        return [RunResult(i, seed, theta0 * np.array([1, 1, 1, -1 - i, 1, 1]), a0 + 0.1 * (i + 1),
                          np.full(n_trace, a0), 0.0, 0) for i in range(n_runs)]

    _fake_runs(monkeypatch, make)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["--theta", str(path), *ARGS, "--out", str(out)])
    assert code == 0, stderr
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["refined"]["exact"] < ev["moth"]["exact"]  # the case is genuine
    assert ev["kept"] == "moth" and ev["kept_theta"] == list(MOTH)
    assert "moth theta is kept" in ev["note"]
    kept = load_theta(out / "theta.json")
    assert kept.theta == MOTH and kept.solver == tf.solver == "test"
    assert kept.certificates["refinement"]["kept"] == "moth"
    assert "moth theta is kept" in kept.certificates["refinement"]["note"]
    assert "kept the moth policy, not the refined one: no refined run reached" in stdout
    assert ": warning: no refined run reaches the moth policy's exact reward" in stderr
    assert "the moth theta is kept" in stderr
    runs = pd.read_csv(out / "runs.csv")
    assert runs["best"].sum() == 1 and not runs["diverged"].any()


def test_diverged_runs_are_counted_and_reported(theta_file, world, tmp_path, monkeypatch):
    """Runs 1, 2 and 4 of six end non-finite (theta or estimate): runs.csv marks them, they
    are not among the top runs, evaluation.json counts them, stderr has one line for them."""
    import mothfit.refine.ac_refine as refine

    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    real = refine.run_many

    def make(pf, theta0, R, a0, n_runs, config, seed, kw):
        runs = real(pf, theta0, R, a0, n_runs, config, seed=seed, **kw)
        bad = {1: dict(theta=np.full(theta0.size, np.nan)), 2: dict(estimate=float("nan")),
               4: dict(theta=np.r_[theta0[:-1], np.inf], estimate=1e9)}
        return [dataclasses.replace(r, **bad[i]) if i in bad else r for i, r in enumerate(runs)]

    _fake_runs(monkeypatch, make)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["--theta", str(path), *ARGS, "--out", str(out), "--n-jobs", "1"])
    assert code == 0, stderr
    runs = pd.read_csv(out / "runs.csv")
    assert runs["diverged"].tolist() == [False, True, True, False, True, False]
    assert not (runs["diverged"] & runs["top"]).any() and runs["top"].sum() == 3
    lines = [ln for ln in stderr.splitlines() if "diverged" in ln]
    assert len(lines) == 1 and lines[0].endswith(": warning: 3 of 6 runs diverged (non-finite theta); they are excluded")
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["n_diverged"] == 3 and ev["diverged_runs"] == [1, 2, 4]
    assert load_theta(out / "theta.json").certificates["refinement"]["n_diverged"] == 3
    assert "3 of 6 runs diverged" in stdout


def test_other_feature_names_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    bad = _variant(tf, tmp_path / "t.json",
                   features=["OSD", "OSD(0)", "OSD(0.5)", "OF(Eq4)", "History", "Energy"])
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "feature 'OF(Eq4)' cannot be computed by the refiner" in err
    assert len(err.strip().splitlines()) == 1


def test_standardization_for_other_features_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    std = json.loads(json.dumps(tf.standardization))
    std["features"]["Sparkle"] = std["features"].pop("Energy")
    bad = _variant(tf, tmp_path / "t.json", standardization=std)
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    assert "standardization is for features" in capsys.readouterr().err


def test_different_standardization_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    std = json.loads(json.dumps(tf.standardization))
    std["features"]["OF"]["scale"] *= 1.5
    bad = _variant(tf, tmp_path / "t.json", standardization=std)
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "standardization of 'OF'" in err and "differs from the one the feature library fits" in err
    assert not (tmp_path / "o" / "theta.json").exists()


def test_bad_arguments_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--top", "3", "--out", str(tmp_path)]) == 2
    assert "--top 3 exceeds --runs 2" in capsys.readouterr().err
    assert run_cli(main, ["--theta", str(tmp_path / "none.json"), "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_recorded_data_folder_is_found_by_fingerprint(theta_file, tmp_path):
    """A theta fitted on the embedded data set in another checkout still finds its data."""
    from mothfit.core.errors import InputError
    from mothfit.fit.theta import recorded_data_dir

    path, tf = theta_file
    moved = ThetaFile(**{**tf.__dict__, "data": {**tf.data, "dir": "/elsewhere/data/synthetic"}})
    assert recorded_data_dir(moved, path) == DEFAULT_DATA_DIR
    lost = ThetaFile(**{**tf.__dict__, "data": {"dir": "/elsewhere/x", "fingerprint": "0" * 16}})
    with pytest.raises(InputError, match=r"/elsewhere/x\) is not here; pass --data DIR"):
        recorded_data_dir(lost, path)


def test_too_large_table_refused_before_any_work(theta_file, tmp_path, capsys):
    """--max-memory below the state-space table: one line, nothing written, no folder left (issue 28)."""
    path, tf = theta_file
    out = tmp_path / "out"
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--steps", "10", "--top", "1",
                          "--out", str(out), "--max-memory", "1MB"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "the state-space table (100 x 100 cells, 72 headings) needs" in err[0]
    assert "more than --max-memory (1 MB)" in err[0]
    assert not out.exists()


def test_out_under_a_file_refused_before_the_data_is_read(theta_file, tmp_path, capsys):
    path, tf = theta_file
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    # --data names no folder: reading the data first would fail with another message
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--steps", "10", "--top", "1",
                          "--data", str(tmp_path / "no_data"), "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"--out {blocker / 'out'}" in err[0] and "no_data" not in err[0]


def test_refine_policy_is_the_work_of_the_command_line(theta_file, world, monkeypatch):
    """The library function behind the CLI: its result holds what the CLI writes."""
    from mothfit.features import Standardization
    from mothfit.refine.ac_refine import Refinement, refine_policy
    from mothfit.refine.actor_critic import ActorCriticConfig

    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    forest = make_world("experimental", DEFAULT_DATA_DIR)
    std = Standardization.from_dict(tf.standardization)
    res = refine_policy(forest, tf.features, tf.theta_array, std, runs=4, top=2,
                        config=ActorCriticConfig(steps=2000, record_every=10), seed=4, n_jobs=1)
    assert isinstance(res, Refinement)
    assert len(res.runs) == 4 and len(res.top) == 2
    assert [r.run for r in res.runs] == [0, 1, 2, 3]
    estimates = [r.estimate for _, r in res.top]
    assert estimates == sorted(estimates, reverse=True)
    assert res.refined.exact == pytest.approx(max(e for e, _ in res.top), rel=1e-12)
    assert res.best.run in {r.run for _, r in res.top}
    np.testing.assert_array_equal(res.theta0, tf.theta_array)
    assert res.moth.residual < 1e-10 and res.reward.shape == forest.grid.shape
    assert res.n_samples > 0 and res.table_nbytes > 0 and set(res.seconds) == {"table", "runs"}
    assert res.n_diverged == 0
    assert res.kept == ("refined" if res.refined.exact >= res.moth.exact else "moth")
    np.testing.assert_array_equal(res.theta, res.best.theta if res.kept == "refined" else res.theta0)
    rows = res.runs_frame()
    assert list(rows.columns) == (["run", "seed", "variant", "a0", "protocol", "estimate", "seconds", "n_singular",
                                   "diverged"]
                                  + [f"theta_{n}" for n in tf.features] + ["top", "exact", "best"])
    assert rows["top"].sum() == 2 and rows["best"].sum() == 1 and rows["exact"].notna().sum() == 2
    assert (rows["seed"] == 4).all() and not rows["diverged"].any()
    assert (rows["variant"] == "natural").all() and (rows["a0"] == "exact").all() and (rows["protocol"] == "paper").all()
    assert res.protocol.name == "paper" and res.protocol.runs == 4 and res.protocol.top == 2


def test_refine_policy_warns_and_counts_diverged_runs(theta_file, world, monkeypatch):
    """The library says what it drops: a RuntimeWarning with the count, and n_diverged; when
    every run diverged there is nothing to keep and it refuses."""
    import mothfit.refine.ac_refine as refine
    from mothfit.core.errors import InputError
    from mothfit.features import Standardization
    from mothfit.refine.ac_refine import refine_policy
    from mothfit.refine.actor_critic import ActorCriticConfig

    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    real = refine.run_many
    spoil = {"which": {0, 3}}

    def make(pf, theta0, R, a0, n_runs, config, seed, kw):
        runs = real(pf, theta0, R, a0, n_runs, config, seed=seed, **kw)
        return [dataclasses.replace(r, theta=r.theta * np.nan) if i in spoil["which"] else r
                for i, r in enumerate(runs)]

    _fake_runs(monkeypatch, make)
    forest = make_world("experimental", DEFAULT_DATA_DIR)
    std = Standardization.from_dict(tf.standardization)
    kw = dict(runs=4, top=2, config=ActorCriticConfig(steps=500), seed=1, n_jobs=1)
    with pytest.warns(RuntimeWarning, match=r"^2 of 4 runs diverged \(non-finite theta\); they are excluded$"):
        res = refine_policy(forest, tf.features, tf.theta_array, std, **kw)
    assert res.n_diverged == 2 and {r.run for _, r in res.top} == {1, 2}
    spoil["which"] = {0, 1, 2, 3}
    with pytest.raises(InputError, match="every one of the 4 actor-critic runs diverged"):
        refine_policy(forest, tf.features, tf.theta_array, std, **kw)


# ------------------------------------------------------------------ variant, a0, protocol
def _count_evaluations(monkeypatch):
    """Count the calls of evaluate_policy made by mothfit.refine (the choice and the report)."""
    import mothfit.refine.ac_refine as refine

    calls, real = [], refine.evaluate_policy

    def spy(pf, theta, *a, **kw):
        calls.append(np.array(theta, float))
        return real(pf, theta, *a, **kw)

    monkeypatch.setattr(refine, "evaluate_policy", spy)
    return calls


def test_cli_default_records_natural_exact_paper(theta_file, world, tmp_path, monkeypatch):
    """Without the options: the natural variant from the moth policy's exact reward, the paper
    protocol (top 2 of 3 evaluated), all three recorded in runs.csv, evaluation.json, theta.json."""
    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["--theta", str(path), "--runs", "3", "--steps", "400", "--top", "2",
                                 "--seed", "2", "--out", str(out), "--n-jobs", "1"])
    assert code == 0, stderr
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["variant"] == ev["actor_critic"]["variant"] == "natural"
    assert ev["a0"] == ev["actor_critic"]["a0"] == "exact" and ev["a0_value"] == ev["moth"]["exact"]
    assert ev["protocol"] == {"name": "paper", "runs": 3, "top": 2, "evaluate": True}
    prov = load_theta(out / "theta.json").certificates["refinement"]
    assert (prov["variant"], prov["a0"], prov["protocol"]["name"]) == ("natural", "exact", "paper")
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs.columns[:5]) == ["run", "seed", "variant", "a0", "protocol"]
    assert set(runs["variant"]) == {"natural"} and set(runs["a0"]) == {"exact"} and set(runs["protocol"]) == {"paper"}
    assert runs["exact"].notna().sum() == 2
    assert "variant natural" in stdout and "protocol paper (3 runs, top 2)" in stdout


def test_cli_published_code_keeps_the_largest_estimate_unevaluated(theta_file, world, tmp_path, monkeypatch):
    """--variant published --protocol code: 20 runs by default (the protocol's), the estimate from
    0, the run of largest final estimate kept as theta.json, and evaluate_policy called only for
    the moth policy and that run (nothing evaluated to choose)."""
    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    calls = _count_evaluations(monkeypatch)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["--theta", str(path), "--variant", "published", "--protocol", "code",
                                 "--steps", "300", "--seed", "5", "--out", str(out), "--n-jobs", "1"])
    assert code == 0, stderr
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 20 and runs["top"].sum() == 1 and runs["exact"].isna().all()
    assert set(runs["variant"]) == {"published"} and set(runs["a0"]) == {"zero"} and set(runs["protocol"]) == {"code"}
    best = runs.loc[runs["estimate"].idxmax()]
    assert bool(best["best"]) and runs["best"].sum() == 1
    kept = load_theta(out / "theta.json")
    np.testing.assert_array_equal(kept.theta, [best[f"theta_{n}"] for n in tf.features])
    assert len(calls) == 2
    np.testing.assert_array_equal(calls[0], MOTH)
    np.testing.assert_array_equal(calls[1], kept.theta)
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["protocol"] == {"name": "code", "runs": 20, "top": 1, "evaluate": False}
    assert ev["variant"] == "published" and ev["a0"] == "zero" and ev["a0_value"] == 0.0
    assert ev["top_runs"] == [{"run": int(best["run"]), "estimate": best["estimate"], "exact": None}]
    assert ev["kept"] == "refined" and ev["refined"]["run"] == int(best["run"])
    prov = kept.certificates["refinement"]
    assert prov["variant"] == "published" and prov["protocol"]["name"] == "code" and prov["runs"] == 20
    assert "no evaluation in the choice" in prov["method"] and "largest final estimate" in stdout


def test_cli_a0_damped_starts_the_estimate_at_the_damped_value(theta_file, world, tmp_path, monkeypatch):
    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    out = tmp_path / "out"
    code, _, stderr = _run(["--theta", str(path), "--a0", "damped", "--runs", "2", "--steps", "200",
                            "--top", "1", "--out", str(out), "--n-jobs", "1"])
    assert code == 0, stderr
    ev = json.loads((out / "evaluation.json").read_text())
    assert ev["a0"] == "damped" and ev["a0_value"] == ev["moth"]["damped"] != ev["moth"]["exact"]
    assert ev["variant"] == "natural" and ev["protocol"]["name"] == "paper"


@pytest.mark.parametrize("option", [["--variant", "published"], ["--protocol", "code"], ["--a0", "zero"]])
def test_ac_options_refused_with_method_exact(theta_file, tmp_path, capsys, option):
    path, tf = theta_file
    out = tmp_path / "out"
    assert run_cli(main, ["--method", "exact", "--theta", str(path), *option, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"error: {option[0]} applies to --method ac only, not --method exact")
    assert not out.exists()


def test_refine_policy_code_protocol_keeps_a_run_below_the_moth_policy(theta_file, world, monkeypatch):
    """The code protocol evaluates nothing in the choice, not even against the moth policy: when
    the run of largest final estimate is worse than the moth policy it is still kept (with a
    RuntimeWarning), where the paper protocol keeps the moth theta."""
    from mothfit.features import Standardization
    from mothfit.refine.ac_refine import refine_policy
    from mothfit.refine.actor_critic import ActorCriticConfig, RunResult

    path, tf = theta_file
    _reuse_table(monkeypatch, world)
    worse = np.array([1, 1, 1, -3, 1, 1])  # optic flow turned against the trees

    def make(pf, theta0, R, a0, n_runs, config, seed, kw):
        n_trace = config.steps // config.record_every
        return [RunResult(i, seed, theta0 * (worse if i == 2 else 1.0), [0.1, 0.2, 0.9][i], np.full(n_trace, a0),
                          0.0, 0) for i in range(n_runs)]

    _fake_runs(monkeypatch, make)
    forest = make_world("experimental", DEFAULT_DATA_DIR)
    std = Standardization.from_dict(tf.standardization)
    kw = dict(runs=3, top=1, config=ActorCriticConfig(steps=100), seed=0, n_jobs=1)
    with pytest.warns(RuntimeWarning, match="kept by the 'code' protocol .* falls short of the moth policy"):
        res = refine_policy(forest, tf.features, tf.theta_array, std, protocol="code", **kw)
    assert res.best.run == 2 and res.kept == "refined" and res.refined.exact < res.moth.exact
    np.testing.assert_array_equal(res.theta, tf.theta_array * worse)
    assert res.protocol.name == "code" and res.protocol.runs == 3 and np.isnan(res.top[0][0])
    with pytest.warns(RuntimeWarning, match="the moth theta is kept"):
        paper = refine_policy(forest, tf.features, tf.theta_array, std, protocol="paper", **kw)
    assert paper.best.run == 2 and paper.kept == "moth"
    np.testing.assert_array_equal(paper.theta, tf.theta_array)
    with pytest.raises(InputError, match="--protocol must be one of"):
        refine_policy(forest, tf.features, tf.theta_array, std, protocol="best", **kw)
