"""The synthetic default data set: re-read equals simulated, bit-for-bit regeneration."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from mothfit.cli.synthetic import main as synthetic_main
from mothfit.data.dataset import default_data_dir, load_dataset
from mothfit.data.samples import SampleConfig, samples_from_dataset
from mothfit.features import states_features
from mothfit.fit import synthetic as sy
from mothfit.fit.design import load_design


@pytest.fixture(scope="module")
def generated():
    return sy.generate()


def test_default_dir():
    # package data of mothfit.data (shipped in the wheel: tests/test_install.py), found with importlib.resources
    assert sy.DEFAULT_DATA_DIR == default_data_dir() == sy.Path(sy.__file__).resolve().parents[1] / "data" / "synthetic"
    assert (sy.DEFAULT_DATA_DIR / "forest.mat").is_file()
    assert sum(p.stat().st_size for p in sy.DEFAULT_DATA_DIR.iterdir()) < 2**20


def test_reread_samples_equal_simulated(generated):
    ds = load_dataset(sy.DEFAULT_DATA_DIR)
    assert ds.grid == generated["grid"]  # the corner trees pin the re-derived extent
    assert ds.n_dropped == 0
    s = samples_from_dataset(ds)
    st = generated["steps"]
    assert len(s) == len(st) == 3000 and (s["n_rows"] == 1).all()
    for c in ("moth", "trial", "cell_x", "cell_y", "heading_bin", "action"):
        np.testing.assert_array_equal(s[c].to_numpy(), st[c].to_numpy(), err_msg=c)
    np.testing.assert_array_equal(s["prev_action"].to_numpy()[1:], st["prev_action"].to_numpy()[1:])
    np.testing.assert_array_equal(s["fog"].to_numpy(), st["fog_max"].to_numpy())
    assert sorted(set(np.round(st["fog_min"], 2))) == [0.83, 3.33, 6.67, 13.33, 26.67]
    per_trial = samples_from_dataset(ds, SampleConfig(cross_trials=False))
    assert len(per_trial) == 3000 and (per_trial["prev_action"] < 0).sum() == 30


def test_design_features_equal_simulation_features(generated):
    d = load_design()
    st = generated["steps"].iloc[1:]
    raw = states_features(generated["forest"], generated["grid"], st["cell_x"], st["cell_y"], st["heading_bin"],
                          st["prev_action"], st["fog_max"].to_numpy(), d.names)
    np.testing.assert_array_equal(d.raw, raw)


def test_theta_true_json(generated):
    doc = json.loads((sy.DEFAULT_DATA_DIR / "theta_true.json").read_text())
    assert doc["names"] == list(sy.THETA_TRUE) and doc["theta"] == sy.THETA_TRUE
    assert doc["standardization"] == generated["standardization"].to_dict()
    d = load_design()
    assert doc["design_standardization"] == d.standardization.to_dict()
    gen, fit = generated["standardization"], d.standardization
    for i, n in enumerate(doc["names"]):
        assert doc["theta_design"][n] == pytest.approx(doc["theta"][n] * fit.scale[i] / gen.scale[i], rel=1e-12)
    # same policy on both scales: the scores differ by a per-sample constant only
    th_g = np.array([doc["theta"][n] for n in doc["names"]])
    th_d = np.array([doc["theta_design"][n] for n in doc["names"]])
    diff = gen.apply(d.raw) @ th_g - d.F @ th_d
    np.testing.assert_allclose(diff - diff[:, :1], 0.0, atol=1e-10)


# recovery of the generating theta: tests/test_recovery.py (4 standard errors and a Wald bound)


def _committed():
    return {p.name: p.read_bytes() for p in sorted(sy.DEFAULT_DATA_DIR.iterdir()) if p.suffix in (".mat", ".json")}


def test_regeneration_is_bit_for_bit(tmp_path):
    assert synthetic_main(["--out", str(tmp_path)]) == 0
    for name, data in _committed().items():
        assert (tmp_path / name).read_bytes() == data, name


def _numpy_dispatch_targets() -> list[str]:
    """The SIMD targets numpy dispatches to on this CPU above its baseline (e.g. X86_V3, X86_V4)."""
    from numpy._core import _multiarray_umath as m

    return [t for t in m.__cpu_dispatch__ if m.__cpu_features__.get(t)]


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64") or not _numpy_dispatch_targets(),
                    reason="numpy dispatches to no SIMD target above its baseline on this CPU")
def test_regeneration_is_the_same_on_another_cpu(tmp_path):
    """The committed files come out of numpy's baseline kernels too (another CPU's, emulated).

    numpy's transcendental loops dispatch on the CPU (on an AVX-512 machine ``np.logspace``
    differs from the baseline kernels' by up to 4 ulps, which moved every recorded control:
    the set regenerated differently on an AMD EPYC). Here the generator runs in a child with
    every dispatch target switched off (``NPY_DISABLE_CPU_FEATURES``) and OpenBLAS on its
    SSE4.2 kernels (``OPENBLAS_CORETYPE=Nehalem``): the files must still equal the committed
    ones byte for byte. (Checked by hand once with ``NUMBA_CPU_NAME=haswell`` as well; that
    recompiles every kernel, too slow for the suite.)
    """
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(_numpy_dispatch_targets()),
               OPENBLAS_CORETYPE="Nehalem")
    out = tmp_path / "synthetic"
    child = subprocess.run([sys.executable, "-m", "mothfit.synthetic", "--out", str(out)], env=env,
                           capture_output=True, text=True)
    assert child.returncode == 0, child.stderr
    probe = subprocess.run([sys.executable, "-c", "from numpy._core import _multiarray_umath as m; "
                            "print(sorted(t for t in m.__cpu_dispatch__ if m.__cpu_features__.get(t)))"],
                           env=env, capture_output=True, text=True)
    assert probe.stdout.strip() == "[]", probe.stdout + probe.stderr  # the child really ran the baseline kernels
    for name, data in _committed().items():
        assert (out / name).read_bytes() == data, name
