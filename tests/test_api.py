"""The package-level API: every advertised name resolves, and the import stays light."""

import subprocess
import sys

import mothfit


def test_every_public_name_resolves():
    for name in mothfit.__all__:
        assert getattr(mothfit, name) is not None


def test_import_does_not_load_the_solvers():
    code = "import sys, mothfit; print('cvxpy' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
