"""Features: registry, fast path == per-state oracle, standardization, the state-space table."""

from __future__ import annotations

import json

import feature_oracle as oracle
import numpy as np
import pandas as pd
import pytest

from mothfit import features as fe
from mothfit.core.errors import InputError
from mothfit.mdp.grid import Grid

GEOMETRIC = ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "OF")
CHEAP = ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "History", "Energy(linear)", "Energy(logistic)", "Energy")
PAPER_OSD = ("OSD[paper]", "OSD[paper](0)", "OSD[paper](0.1)", "OSD[paper](0.5)")


def random_forest(rng, n, lo=-8.0, hi=8.0, r=(0.03, 0.4)) -> pd.DataFrame:
    return pd.DataFrame({"x": rng.uniform(lo, hi, n), "y": rng.uniform(lo, hi, n), "r": rng.uniform(*r, n)})


def random_states(rng, grid, n):
    return (rng.integers(0, grid.n_x, n), rng.integers(0, grid.n_y, n), rng.integers(0, 72, n),
            rng.integers(0, 19, n))


def oracle_many(forest, grid, cx, cy, k, prev, fog, names, wrap=False):
    return np.stack([oracle.features(forest, grid, int(a), int(b), int(c), int(d), float(f), names, wrap)
                     for a, b, c, d, f in zip(cx, cy, k, prev, np.broadcast_to(fog, np.shape(cx)))])


# --------------------------------------------------------------------------- registry
def test_registry():
    assert fe.FEATURE_NAMES == ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "OF", "History", "Energy(linear)",
                                "Energy(logistic)", "Energy", "OF(Eq4)") + PAPER_OSD
    assert fe.DEFAULT_FEATURES == ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy")
    assert fe.OSD_FAMILY == ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)") + PAPER_OSD
    for spec in fe.FEATURES.values():
        assert spec.symbol and spec.definition and spec.raw_range[0] <= spec.raw_range[1]
    assert fe.check_names(None) == fe.DEFAULT_FEATURES
    assert fe.check_names("OSD, OF") == ("OSD", "OF")
    with pytest.raises(InputError, match="valid names: OSD, OSD\\(0\\).*feature sets: table1, paper"):
        fe.check_names(["OSD", "Flow"])
    with pytest.raises(InputError, match="distinct"):
        fe.check_names(["OSD", "OSD"])


def test_feature_sets_expand():
    assert fe.FEATURE_SETS["table1"] == fe.DEFAULT_FEATURES
    assert fe.FEATURE_SETS["paper"] == ("OSD[paper]", "OSD[paper](0)", "OSD[paper](0.5)", "OF(Eq4)", "History",
                                        "Energy")
    assert fe.check_names(["paper"]) == fe.FEATURE_SETS["paper"]
    assert fe.check_names("table1") == fe.DEFAULT_FEATURES
    assert fe.check_names(["table1", "OSD[paper](0.1)"]) == fe.DEFAULT_FEATURES + ("OSD[paper](0.1)",)
    assert fe.resolve_feature_names("OF, paper")[:2] == ("OF", "OSD[paper]")
    with pytest.raises(InputError, match="distinct"):
        fe.check_names(["paper", "History"])
    with pytest.raises(InputError, match="feature sets: table1, paper"):
        fe.check_names(["papers"])


def test_path_cli_expands_feature_sets():
    from mothfit.cli import path
    from mothfit.fit.design import load_design  # what mothfit.fit.estimation loads --features with

    args = path._parser().parse_args(["--features", "paper"])
    d = load_design(args.data, args.features)
    assert d.names == fe.FEATURE_SETS["paper"] and d.F.shape[2] == 6
    assert np.isfinite(d.F).all() and d.standardization.shift[:3] == (0.5, 0.5, 0.5)
    assert load_design(None, path._parser().parse_args(["--features", "table1"]).features).names == fe.DEFAULT_FEATURES
    assert load_design(None, ["OSD[paper]", "History"]).names == ("OSD[paper]", "History")


def test_energy_profiles_equal_quadrature():
    prof = fe.energy_profiles()
    for name in ("Energy(linear)", "Energy(logistic)", "Energy"):
        np.testing.assert_allclose(prof[name], oracle.energy(name), rtol=1e-11, atol=1e-14)
        np.testing.assert_allclose(prof[name], prof[name][::-1], rtol=1e-12)  # symmetric in u
    assert prof["Energy"][9] > 0.999999 and prof["Energy"].min() > 0.33
    assert prof["Energy(linear)"].min() > 0  # nonzero everywhere: all values are z-scored


def test_history():
    g = Grid(0, 1, 0, 1, 2, 2)
    F = fe.states_features(pd.DataFrame({"x": [], "y": [], "r": []}, dtype=float), g, [0, 1], [0, 0], [0, 5],
                           [3, -1], 6.6, ["History"])
    np.testing.assert_array_equal(F[0, :, 0], np.abs(np.arange(19) - 3))
    assert np.isnan(F[1, :, 0]).all()


def test_input_validation():
    g = Grid(0, 1, 0, 1, 2, 2)
    f = pd.DataFrame({"x": [0.5], "y": [0.5], "r": [0.1]})
    with pytest.raises(InputError, match="cell_x must lie"):
        fe.states_features(f, g, [2], [0], [0], [0])
    with pytest.raises(InputError, match="heading_bin"):
        fe.states_features(f, g, [0], [0], [72], [0])
    with pytest.raises(InputError, match="fog"):
        fe.states_features(f, g, [0], [0], [0], [0], fog=-1.0)
    with pytest.raises(InputError, match="grid"):
        fe.sample_features(pd.DataFrame(), f)
    with pytest.raises(InputError, match="lack columns"):
        fe.sample_features(pd.DataFrame({"cell_x": [0]}), f, None, g)


# --------------------------------------------------------------------------- fast == oracle
def _random_case(rng, n_trees, n=1000):
    """A random forest on a 40 x 40 grid and n random states with random fog."""
    grid = Grid(-4.6, 4.6, -4.6, 4.6, 40, 40)
    forest = random_forest(rng, n_trees)
    cx, cy, k, prev = random_states(rng, grid, n)
    return grid, forest, cx, cy, k, prev, rng.uniform(1.0, 12.0, n)


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_equals_oracle_random_forests(seed):
    grid, forest, cx, cy, k, prev, fog = _random_case(np.random.default_rng(seed), 60 + 40 * seed)
    ours = fe.states_features(forest, grid, cx, cy, k, prev, fog, CHEAP)
    ref = oracle_many(forest, grid, cx, cy, k, prev, fog, CHEAP)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    assert (ours[..., 0] == 1).all(axis=1).any()  # some states stand inside a tree
    # optical flow (five views per next state in the oracle) on a subset
    m = 80
    ours = fe.states_features(forest, grid, cx[:m], cy[:m], k[:m], prev[:m], fog[:m], ["OF", "OF(Eq4)"])
    ref = oracle_many(forest, grid, cx[:m], cy[:m], k[:m], prev[:m], fog[:m], ["OF", "OF(Eq4)"])
    np.testing.assert_allclose(ours[..., 0], ref[..., 0], rtol=0, atol=1e-9)
    # Eq. (4) divides by density differences: compare relative to the size of the ratio
    np.testing.assert_allclose(ours[..., 1], ref[..., 1], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_osd_equals_oracle_random_forests(seed):
    grid, forest, cx, cy, k, prev, fog = _random_case(np.random.default_rng(100 + seed), 60 + 40 * seed)
    ours = fe.states_features(forest, grid, cx, cy, k, prev, fog, PAPER_OSD)
    ref = oracle_many(forest, grid, cx, cy, k, prev, fog, PAPER_OSD)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    assert (ours[..., 0] == 1).all(axis=1).any() and (ours[..., 0] == 0).all(axis=1).any()
    assert ((ours[..., 0] > 0) & (ours[..., 0] < 1)).any()
    # the code's OSD does not change when the paper's is asked for at the same time
    both = fe.states_features(forest, grid, cx, cy, k, prev, fog, ("OSD",) + PAPER_OSD)
    np.testing.assert_array_equal(both[..., 1:], ours)
    np.testing.assert_array_equal(both[..., 0], fe.states_features(forest, grid, cx, cy, k, prev, fog, ["OSD"])[..., 0])


@pytest.mark.realdata
@pytest.mark.slow
def test_fast_equals_oracle_real_forest(real_dataset, real_samples):
    ds = real_dataset
    rng = np.random.default_rng(5)
    s = real_samples[real_samples["prev_action"] >= 0]
    names = ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy", "OSD[paper]", "OSD[paper](0)",
             "OSD[paper](0.5)")
    clear = s[s["fog"] < 20]  # the oracle's optical flow loops over every tree in the fog
    sub = pd.concat([clear.iloc[rng.choice(len(clear), 120, replace=False)],
                     s.iloc[rng.choice(len(s), 30, replace=False)]])
    ours = fe.sample_features(sub, ds.forest, names, ds.grid)
    ref = oracle_many(ds.forest, ds.grid, sub["cell_x"], sub["cell_y"], sub["heading_bin"], sub["prev_action"],
                      sub["fog"].to_numpy(), names)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # random states anywhere in the forest at random fog levels (OSD only: cheap)
    n = 1500
    cx, cy, k, prev = random_states(rng, ds.grid, n)
    fog = rng.choice([1.667, 6.6, 13.33, 26.67, 53.33], n)
    cheap = ["OSD", "OSD(0.1)", "OSD[paper]", "OSD[paper](0.1)"]
    ours = fe.states_features(ds.forest, ds.grid, cx, cy, k, prev, fog, cheap)
    ref = oracle_many(ds.forest, ds.grid, cx, cy, k, prev, fog, cheap)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # Eq. (4) on the paper's segments, data samples at their trials' fog
    sub = clear.iloc[rng.choice(len(clear), 40, replace=False)]
    ours = fe.sample_features(sub, ds.forest, ["OF(Eq4)"], ds.grid)
    ref = oracle_many(ds.forest, ds.grid, sub["cell_x"], sub["cell_y"], sub["heading_bin"], sub["prev_action"],
                      sub["fog"].to_numpy(), ["OF(Eq4)"])
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-9)


def test_single_state_equals_batch():
    rng = np.random.default_rng(8)
    grid = Grid(-4.6, 4.6, -4.6, 4.6, 40, 40)
    forest = random_forest(rng, 80)
    cx, cy, k, prev = random_states(rng, grid, 300)  # > the serial cut-off: parallel kernel
    batch = fe.states_features(forest, grid, cx, cy, k, prev, 6.6, fe.FEATURE_NAMES)
    for i in (0, 17, 299):
        one = fe.state_features(forest, grid, cx[i], cy[i], k[i], prev[i], 6.6, fe.FEATURE_NAMES)
        np.testing.assert_array_equal(one, batch[i])


# --------------------------------------------------------------------------- standardization
def test_standardization_rule_by_hand():
    raw = np.zeros((3, 19, 3))
    raw[:, :, 0] = 0.25  # OSD
    raw[0, :2, 1] = [1.0, 3.0]  # OF: nonzero values 1, 3, 5
    raw[1, 0, 1] = 5.0
    raw[:, :, 2] = np.arange(19)  # History: zeros are excluded from the fit
    st = fe.Standardization.fit(raw, ["OSD", "OF", "History"])
    assert st.shift[0] == 0.5 and st.scale[0] == 1.0
    assert st.shift[1] == pytest.approx(3.0) and st.scale[1] == pytest.approx(2.0)  # ddof = 1
    assert st.shift[2] == pytest.approx(9.5) and st.scale[2] == pytest.approx(np.std(np.tile(np.arange(1, 19), 3), ddof=1))
    z = st.apply(raw)
    assert z[0, 0, 0] == -0.25 and z[2, 5, 1] == pytest.approx(-1.5)  # zeros are transformed too
    np.testing.assert_allclose(st.invert(z), raw, atol=1e-12)


def test_standardization_round_trip_and_errors():
    rng = np.random.default_rng(0)
    raw = rng.random((50, 19, 3))
    st = fe.Standardization.fit(raw, ["OSD(0.5)", "Energy", "OF"])
    back = fe.Standardization.from_dict(json.loads(json.dumps(st.to_dict())))
    assert back == st
    np.testing.assert_array_equal(back.apply(raw), st.apply(raw))
    assert st.select(["OF", "OSD(0.5)"]).names == ("OF", "OSD(0.5)")
    with pytest.raises(InputError, match="no spread"):
        fe.Standardization.fit(np.zeros((4, 19, 1)), ["OF"])
    with pytest.raises(InputError, match="expected 3"):
        st.apply(raw[..., :2])
    with pytest.raises(InputError, match="standardization"):
        fe.Standardization.from_dict({"names": []})
    with pytest.raises(InputError, match="scale > 0"):
        fe.Standardization(("OF",), (0.0,), (0.0,))


# --------------------------------------------------------------------------- state-space table
@pytest.fixture(scope="module")
def small_forest():
    rng = np.random.default_rng(21)
    grid = Grid(0.0, 6.9, 0.0, 5.52, 30, 24)
    forest = random_forest(rng, 45, lo=-2.0, hi=9.0, r=(0.04, 0.2))
    return grid, forest


def test_table_float64_equals_states_bit_for_bit(small_forest):
    grid, forest = small_forest
    T = fe.state_space_table(forest, grid, 6.6, wrap=False, dtype=np.float64)
    assert T.osd.shape == (30, 24, 72, 19) and T.osd.dtype == np.float64 and T.headings is None
    cx, cy, k = (a.ravel() for a in np.meshgrid(np.arange(30), np.arange(24), np.arange(72), indexing="ij"))
    prev = np.full(cx.size, 4)
    names = ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "OF", "History", "Energy")
    np.testing.assert_array_equal(T.features(names, cx, cy, k, prev),
                                  fe.states_features(forest, grid, cx, cy, k, prev, 6.6, names))


def test_table_wrap_equals_oracle(small_forest):
    grid, forest = small_forest
    T = fe.state_space_table(forest, grid, 6.6, headings=[0, 13, 40, 71], wrap=True, dtype=np.float64)
    rng = np.random.default_rng(2)
    n = 60
    cx = np.concatenate([[0, 29, 0, 29], rng.integers(0, 30, n)])  # the corners wrap
    cy = np.concatenate([[0, 23, 23, 0], rng.integers(0, 24, n)])
    k = rng.choice([0, 13, 40, 71], cx.size)
    ours = T.features(GEOMETRIC, cx, cy, k, np.zeros_like(cx))
    ref = oracle_many(forest, grid, cx, cy, k, np.zeros_like(cx), 6.6, GEOMETRIC, wrap=True)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)


def test_table_float32_keeps_thresholds(small_forest):
    grid, forest = small_forest
    T64 = fe.state_space_table(forest, grid, 6.6, headings=[5, 6], wrap=True, dtype=np.float64)
    T32 = fe.state_space_table(forest, grid, 6.6, headings=[5, 6], wrap=True)
    assert T32.osd.dtype == np.float32 and T32.headings.tolist() == [5, 6]
    np.testing.assert_allclose(T32.osd, T64.osd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(T32.of, T64.of, rtol=1e-6, atol=1e-7)
    for p in (0.0, 0.1, 0.5):
        np.testing.assert_array_equal(T32.osd.astype(np.float64) > p, T64.osd > p)
    with pytest.raises(InputError, match="not in the table"):
        T32.features(["OSD"], [0], [0], [7], [0])
    with pytest.raises(InputError, match="OF\\(Eq4\\)"):
        T32.features(["OF(Eq4)"], [0], [0], [5], [0])
    with pytest.raises(InputError, match="OSD\\[paper\\], .*OF\\(Eq4\\) not available from the state-space table"):
        T32.features(["paper"], [0], [0], [5], [0])
    with pytest.raises(InputError, match="headings"):
        fe.state_space_table(forest, grid, headings=[72])


def test_table_memory_checked_first(small_forest):
    from mothfit.core.memory import format_size

    grid, forest = small_forest
    need = fe.table_nbytes(grid)
    assert need == 2 * 30 * 24 * 72 * 19 * 4 + 30 * 24 * 72 * 8
    with pytest.raises(InputError) as err:
        fe.state_space_table(forest, grid, max_memory=10_000)
    msg = str(err.value)
    assert format_size(need) in msg and "--max-memory" in msg and "30 x 24 cells, 72 headings" in msg
    with pytest.raises(InputError, match="--max-memory"):
        fe.state_space_table(forest, grid, headings=[1, 2], max_memory="1kB")
    # the estimate is the table plus the float64 circle of the (bordered) grid
    for wrap, dtype, off in ((True, np.float32, 0), (False, np.float64, 1)):
        T = fe.state_space_table(forest, grid, 6.6, headings=[3, 9], wrap=wrap, dtype=dtype,
                                 max_memory=fe.table_nbytes(grid, 2, dtype, wrap))
        circle = np.empty((grid.n_x + 2 * off, grid.n_y + 2 * off, 72))
        assert fe.table_nbytes(grid, 2, dtype, wrap) == T.nbytes + circle.nbytes


# --------------------------------------------------------------------------- audit CLI
def test_cli_out_and_audit(tmp_path, capsys):
    from mothfit.cli.features import main
    from mothfit.core.errors import run_cli
    from mothfit.fit.design import load_design

    out = tmp_path / "feats.csv"
    assert main(["--out", str(out), "--audit", str(tmp_path / "audit"), "--features", "OSD,OF,History"]) == 0
    t = pd.read_csv(out)
    d = load_design(None, ["OSD", "OF", "History"])
    assert list(t.columns) == ["sample", "action", "OSD", "OF", "History"]
    assert len(t) == d.n_samples * 19 and t["sample"].iloc[0] == 1 and t["action"].iloc[18] == 18
    np.testing.assert_allclose(t[["OSD", "OF", "History"]].to_numpy(), d.raw.reshape(-1, 3), rtol=1e-15)
    audit = pd.read_csv(tmp_path / "audit" / "features_audit.csv")
    assert list(audit["feature"]) == ["OSD", "OF", "History"]
    for col in ("mean", "std", "share_zero", "corr_with_chosen", "mean_at_chosen"):
        assert audit[col].notna().all()
    assert (tmp_path / "audit" / "features_correlation.csv").is_file()
    assert (tmp_path / "audit" / "features_distribution.png").stat().st_size > 0
    assert (tmp_path / "audit" / "features_by_action.png").stat().st_size > 0
    assert run_cli(main, ["--out", str(tmp_path / "x.txt")]) == 2
    assert run_cli(main, ["--features", "OSD,Nope", "--out", str(out)]) == 2
    assert run_cli(main, []) == 2
    assert "valid names" in capsys.readouterr().err


def test_cli_checks_outputs_before_loading_data(tmp_path, capsys, monkeypatch):
    from mothfit.cli import features as cli
    from mothfit.core.errors import run_cli

    def no_data(*args, **kwargs):
        raise AssertionError("data loaded before the outputs were checked")

    monkeypatch.setattr(cli, "load_design", no_data)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert run_cli(cli.main, ["--out", str(blocker / "x.csv")]) == 2
    assert run_cli(cli.main, ["--audit", str(blocker)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and ": error: --out" in err[0] and ": error: --audit" in err[1]
