"""Every command line checks its outputs before any work: one line on stderr, exit 2.

Each command is run as a user runs it (``python -m mothfit.X``, a fresh process) with its
output under a regular file, which no user (root included) can create a folder in. The data
folder given does not exist, so a command that read its data before checking its outputs
would name the data folder instead of the output.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

COMMANDS = {
    "mothfit.path": ["--out", "{blocked}/out"],
    "mothfit.samples": ["--out", "{blocked}/samples.csv"],
    "mothfit.features": ["--out", "{blocked}/features.csv"],
    "mothfit.synthetic": ["--out", "{blocked}/synthetic"],
    "mothfit.refine": ["--theta", "{missing}/theta.json", "--out", "{blocked}/refine"],
    "mothfit.forests": ["--policies", "{missing}/moth.json", "--out", "{blocked}/forests"],
}


@pytest.mark.parametrize("module", sorted(COMMANDS))
def test_output_under_a_file_is_refused_first(module, tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder\n")
    args = [a.format(blocked=blocked, missing=tmp_path / "missing") for a in COMMANDS[module]]
    if module not in ("mothfit.synthetic", "mothfit.refine"):
        args += ["--data", str(tmp_path / "missing")]
    r = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"{module}: error: --out {blocked}"), lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert blocked.read_text() == "not a folder\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # nothing written
