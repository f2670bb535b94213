"""An install outside the checkout: the wheel carries the embedded data set; nothing writes into it.

* A wheel built offline from a copy of the sources holds ``mothfit/data/synthetic`` (package
  data); installed into a fresh folder and run from another working folder, the main job reads
  that copy (the checkout's fingerprint, the installed folder), says once that numba compiles,
  and ``mothfit/Forest-v0`` is made there.
* ``python -m mothfit.synthetic`` writes into a new folder of the working folder by default,
  never into the package, and refuses a folder that holds files.
* The compile notice: one line when a mothfit kernel compiles, none when numba's cache has it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

import mothfit.data.dataset as dataset
from mothfit.cli.synthetic import run as synthetic_run
from mothfit.core.reporting import COMPILE_NOTICE, COMPILE_NOTICE_SHOWN
from mothfit.data.dataset import DEFAULT_DATA_DIR, default_data_dir, fingerprint

#: The checkout whose sources the wheel is built from.
CHECKOUT = Path(dataset.__file__).resolve().parents[2]
#: The embedded set's files (name -> bytes), as the checkout holds them.
EMBEDDED = {p.name: p.read_bytes() for p in sorted(DEFAULT_DATA_DIR.iterdir()) if p.is_file()}
#: The small path of the main job (as tests/test_path.py's command-line tests), one process.
MAIN_JOB = ["-m", "mothfit.path", "--lambdas", "1e-3:1:6", "--n-jobs", "1", "--check", "none"]


def _setuptools_version() -> str:
    try:
        return metadata.version("setuptools")
    except metadata.PackageNotFoundError:
        return "none"


def _setuptools_builds_wheels() -> bool:
    """setuptools >= 70.1 has bdist_wheel of its own: a wheel is built with no network."""
    return tuple(int(x) for x in re.findall(r"\d+", _setuptools_version())[:2]) >= (70, 1)


def _child_env(install: Path, tmp: Path) -> dict:
    """The environment of a process that imports the installed copy (PYTHONPATH first on
    sys.path), with numba's and mothfit's caches of its own (so numba's is empty at first)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", COMPILE_NOTICE_SHOWN)}
    env.update(PYTHONPATH=str(install), NUMBA_CACHE_DIR=str(tmp / "numba-cache"), MOTHFIT_CACHE=str(tmp / "cache"))
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel, install folder, working folder, env): the wheel of a copy of the sources, built
    and installed offline (``pip install --no-deps --target``), and a folder outside both."""
    if not _setuptools_builds_wheels():
        pytest.skip(f"building a wheel offline needs setuptools>=70.1 (have {_setuptools_version()}): "
                    "pip install -e '.[test]'")
    tmp = tmp_path_factory.mktemp("install")
    src, dist, target, work = tmp / "src", tmp / "dist", tmp / "site", tmp / "elsewhere"
    shutil.copytree(CHECKOUT / "mothfit", src / "mothfit", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(CHECKOUT / name, src / name)
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    built = subprocess.run([*pip, "wheel", str(src), "--no-deps", "--no-build-isolation", "--no-index",
                            "-w", str(dist)], capture_output=True, text=True, cwd=tmp)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = dist.glob("mothfit-*.whl")
    done = subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", str(target), str(wheel)],
                          capture_output=True, text=True, cwd=tmp)
    assert done.returncode == 0, done.stderr[-3000:]
    work.mkdir()
    return wheel, target.resolve(), work, _child_env(target.resolve(), tmp)


def test_the_wheel_ships_the_embedded_data_set(installed):
    wheel, target, _, _ = installed
    with zipfile.ZipFile(wheel) as z:
        shipped = {Path(n).name: z.read(n) for n in z.namelist() if n.startswith("mothfit/data/synthetic/")}
    assert shipped == EMBEDDED  # every file, byte for byte (README.md, forest.mat, moth-N, theta_true.json)
    assert {p.name for p in (target / "mothfit" / "data" / "synthetic").iterdir()} == set(EMBEDDED)


def test_the_checkout_finds_the_embedded_set_as_package_data():
    assert DEFAULT_DATA_DIR == default_data_dir() == CHECKOUT / "mothfit" / "data" / "synthetic"
    assert {"forest.mat", "theta_true.json", "moth-1-speed-2.mat"} <= set(EMBEDDED)


@pytest.mark.slow  # a fresh install: numba compiles the kernels of the main job (~1-2 min on 2 cores)
def test_the_installed_copy_runs_the_main_job_from_another_folder(installed):
    _, target, work, env = installed
    probe = subprocess.run([sys.executable, "-c", "import mothfit, mothfit.data.dataset as d; "
                            "print(mothfit.__file__); print(d.DEFAULT_DATA_DIR)"],
                           capture_output=True, text=True, cwd=work, env=env)
    assert probe.returncode == 0, probe.stderr
    here = target / "mothfit" / "data" / "synthetic"
    assert probe.stdout.split("\n")[:2] == [str(target / "mothfit" / "__init__.py"), str(here)]  # not the checkout

    job = subprocess.run([sys.executable, *MAIN_JOB, "--out", "run"], capture_output=True, text=True, cwd=work,
                         env=env)
    assert job.returncode == 0, job.stderr[-3000:]
    assert f"data: {here} (2999 samples, fingerprint {fingerprint(DEFAULT_DATA_DIR)})" in job.stdout
    doc = json.loads((work / "run" / "theta.json").read_text())
    assert doc["data"]["dir"] == str(here) and doc["data"]["fingerprint"] == fingerprint(DEFAULT_DATA_DIR)
    assert job.stderr.count(COMPILE_NOTICE) == 1  # numba's cache of this install was empty: said once
    assert sorted(p.name for p in work.iterdir()) == ["run"]


def test_the_installed_copy_makes_the_gymnasium_env(installed):
    pytest.importorskip("gymnasium")
    _, target, work, env = installed
    code = ("import gymnasium as gym, mothfit.env; e = gym.make('mothfit/Forest-v0'); e.reset(seed=0); "
            "print(e.unwrapped.world.data_dir)")
    made = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=work, env=env)
    assert made.returncode == 0, made.stderr[-3000:]
    assert made.stdout.strip() == str(target / "mothfit" / "data" / "synthetic")


# ------------------------------------------------------------------ python -m mothfit.synthetic


def _embedded_untouched():
    assert {p.name: p.read_bytes() for p in sorted(DEFAULT_DATA_DIR.iterdir()) if p.is_file()} == EMBEDDED


def test_synthetic_writes_a_new_folder_of_the_working_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    stamps = {p.name: p.stat().st_mtime_ns for p in DEFAULT_DATA_DIR.iterdir()}
    assert synthetic_run([]) == 0
    out = tmp_path / "synthetic"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["synthetic"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == {n: b for n, b in EMBEDDED.items() if n != "README.md"}
    assert {p.name: p.stat().st_mtime_ns for p in DEFAULT_DATA_DIR.iterdir()} == stamps  # the package's set unwritten
    capsys.readouterr()

    # a second run finds its folder full: one line, exit 2, nothing written over
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert synthetic_run([]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert err.endswith(": error: --out synthetic: already holds forest.mat; choose a new or empty folder")
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


@pytest.mark.parametrize("where", ["user", "embedded"])
def test_synthetic_refuses_a_folder_that_holds_files(tmp_path, capsys, where):
    if where == "user":
        out = tmp_path / "my_data"
        out.mkdir()
        (out / "notes.txt").write_text("mine\n")
    else:
        out = DEFAULT_DATA_DIR
    listing = sorted(p.name for p in out.iterdir())
    assert synthetic_run(["--out", str(out)]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert err.endswith(f": error: --out {out}: already holds {listing[0]}; choose a new or empty folder")
    assert sorted(p.name for p in out.iterdir()) == listing
    _embedded_untouched()


# ------------------------------------------------------------------ the compile notice


def test_compile_notice_once_when_numba_compiles_none_from_its_cache(tmp_path):
    """A mothfit kernel compiled in a fresh numba cache: the notice, once; the same call in a
    next process loads it from the cache: no notice; a worker of a process that said it: none."""
    code = ("import numpy as np; from mothfit.policy.compiled import raw_feature; "
            "print(int(raw_feature(3, 0.0, 0.0, 0.0, 8, 0, np.zeros(19))))")  # History |u - u'| = 8
    env = {k: v for k, v in os.environ.items() if k != COMPILE_NOTICE_SHOWN}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")

    def run(extra=None):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**env, **(extra or {})})
        assert r.returncode == 0 and r.stdout.strip() == "8", r.stderr
        return r.stderr

    assert run().count(COMPILE_NOTICE) == 1  # compiled: said once
    assert COMPILE_NOTICE not in run()  # loaded from numba's cache: quiet
    assert COMPILE_NOTICE not in run({"NUMBA_CACHE_DIR": str(tmp_path / "other"), COMPILE_NOTICE_SHOWN: "1"})
