"""Every message speaks to the user in one voice (issue 28, items 15 and 19).

* no message the package raises or warns names one of its own functions or classes, or says
  "The 'x' parameter": it names the flag, file, field or value the user gave (a scan of
  every message template in ``mothfit/``, and the lines of representative bad values);
* a warning of a command line is one line, ``mothfit.X: warning: ...``, without the source
  line Python prints;
* every install hint is ``pip install 'mothfit[EXTRA]'``;
* ``mothfit.forests`` takes ``--runs 8`` alone (``--top`` defaults to at most ``--runs``) and
  refuses ``--top 12 --runs 8`` naming both; its ``--help`` and ``mothfit.path``'s show their
  defaults, and forests takes ``--max-memory`` and ``--cell-size``.
"""

from __future__ import annotations

import ast
import functools
import os
import re
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import pytest
from forest_cases import MOTH, STD

from mothfit.core.errors import InputError, run_cli
from mothfit.data.dataset import DEFAULT_DATA_DIR, fingerprint
from mothfit.data.samples import SAMPLE_COLUMNS
from mothfit.data.tables import TRAJECTORY_COLUMNS
from mothfit.features import DEFAULT_FEATURES
from mothfit.refine.protocols import search_counts

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mothfit"
#: Words of the user's vocabulary that are also names in the package (data columns).
VOCABULARY = set(SAMPLE_COLUMNS) | set(TRAJECTORY_COLUMNS)


# ---- (a) the message templates ---------------------------------------------------------------

@functools.cache
def _trees() -> tuple:
    """(path, parsed module) of every file of the package, parsed once."""
    return tuple((f, ast.parse(f.read_text())) for f in sorted(PACKAGE.rglob("*.py")))


@functools.cache
def _package_names() -> frozenset[str]:
    """The package's function, method and class names that read as code, not as words:
    with an underscore (``make_samples``) or an inner capital (``SimulationConfig``)."""
    names = {node.name for _, tree in _trees() for node in ast.walk(tree)
             if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    return frozenset(n for n in names if not n.startswith("__")
                     and ("_" in n.strip("_") or re.search(r"[a-z][A-Z]", n))) - VOCABULARY


def _messages():
    """(file:line, the literal text) of the first argument of every ``...Error(...)``,
    ``...Warning(...)`` and ``warnings.warn(...)`` call in the package (f-strings: their
    literal parts, the placeholders as ``{}``)."""
    for f, tree in _trees():
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and node.args):
                continue
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if not (name.endswith(("Error", "Warning")) or name == "warn"):
                continue
            arg = node.args[0]
            parts = arg.values if isinstance(arg, ast.JoinedStr) else [arg]
            text = "".join(p.value if isinstance(p, ast.Constant) and isinstance(p.value, str) else "{}"
                           for p in parts)
            if text.strip("{}"):
                yield f"{f.relative_to(ROOT)}:{node.lineno}", text


def _code_words(text: str) -> set[str]:
    """The identifiers of a text, not counting the tail of a flag (``--max-iter``) or of a
    dotted name (``mothfit.evaluate``)."""
    return set(re.findall(r"(?<![\w.-])[A-Za-z_]\w*", text))


def _module_level_names() -> set[str]:
    """Every function and class defined at the top of a module (``simulate`` too)."""
    return {node.name for _, tree in _trees() for node in tree.body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))} - VOCABULARY


def test_no_message_names_an_internal_function_or_class():
    """No template names a function or class of the package as a word of code, none says
    "The 'x' parameter", none opens with a function's name (``name: ...``)."""
    names, plain = _package_names(), _module_level_names()
    assert {"SimulationConfig", "run_sweep", "make_samples", "RewardConfig", "artificial_forest"} <= names
    bad = []
    for where, text in _messages():
        found = sorted(_code_words(text) & names)
        if found:
            bad.append(f"{where}: {found}: {text!r}")
        if re.search(r"\bThe '[^']*' parameter|\bparameter of\b", text):
            bad.append(f"{where}: 'The ... parameter': {text!r}")
        lead = re.match(r"\s*([A-Za-z_]\w*)(?:\.\w+)?\s*:", text)
        if lead and lead.group(1) in plain:  # "simulate: ..." as much as "make_samples: ..."
            bad.append(f"{where}: starts with {lead.group(1)!r}: {text!r}")
    assert not bad, "\n".join(bad)


def test_the_scan_sees_the_old_messages():
    """The scan would have caught the messages of the issue (it reads what it should)."""
    names = _package_names()
    for old in ("The 'burn_in' parameter of SimulationConfig must be an int >= 0. Got {} instead.",
                "The 'seed' parameter of run_sweep must be an int >= 0.", "make_samples: no rows"):
        assert _code_words(old) & names, old


@pytest.mark.parametrize("command, args, line", [
    ("forests", ["--alpha", "-1"], "--alpha must be a float > 0. Got -1.0 instead."),
    ("forests", ["--alpha", "100"], "--alpha 100 must be below gamma = --beta / sin(pi/72) = 22.93 (--beta 1)"),
    ("forests", ["--pgtol", "0"], "--pgtol must be a float > 0. Got 0.0 instead."),
    ("forests", ["--simulate", "4:10", "--burn-in", "-1"], "--burn-in must be an int >= 0"),
    ("forests", ["--cell-size", "0.3"], "--cell-size 0.3: the artificial forests have 0.23 m cells"),
    ("evaluate", ["--alpha", "0"], "--alpha must be a float > 0. Got 0.0 instead."),
])
def test_bad_values_are_named_by_their_flag(command, args, line, tmp_path, capsys):
    """A representative bad value of each kind: one line naming the flag, exit 2, nothing written."""
    import importlib

    main = importlib.import_module(f"mothfit.cli.{command}").main
    first = ["--policies"] if command == "forests" else ["--theta"]
    argv = [*first, str(tmp_path / "missing.json"), *args, "--out", str(tmp_path / "out")]
    assert run_cli(main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].split(": error: ", 1)[1].startswith(line), err
    assert list(tmp_path.iterdir()) == []


def _theta_file(path: Path, data=None, **extra) -> Path:
    """A theta.json of the moth weights (``data``: the data set it names; default one that is nowhere)."""
    from mothfit.fit.theta import ThetaFile, save_theta

    data = data or {"dir": "nowhere", "fingerprint": "0"}
    save_theta(ThetaFile(tuple(DEFAULT_FEATURES), tuple(float(t) for t in MOTH), 0.0, STD.to_dict(), "test",
                         data=data, **extra), path)
    return path


def test_a_policy_fitted_on_other_cells_is_refused_by_the_forests(tmp_path, capsys):
    from mothfit.cli import forests

    coarse = _theta_file(tmp_path / "coarse.json", grid={"cell_size": 0.3})
    assert run_cli(forests.main, ["--policies", str(coarse), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(
        f"error: --policies {coarse}: fitted on 0.3 m cells, but the artificial forests have 0.23 m cells; "
        "evaluate it in the forest of its data (python -m mothfit.evaluate --data)"), err
    assert not (tmp_path / "out" / "forests.csv").exists()


# ---- (b) a warning of a command line: one line -----------------------------------------------

def test_a_command_line_warning_is_one_line(tmp_path):
    """The parsed-data cache cannot be written (its folder is under a regular file): the
    command still runs, and says so in one line of its own voice, no source line."""
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder\n")
    out = tmp_path / "samples.csv"
    r = subprocess.run([sys.executable, "-m", "mothfit.samples", "--out", str(out)], capture_output=True, text=True,
                       env={**os.environ, "MOTHFIT_CACHE": str(blocked / "cache")})
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "warn" in ln.lower() or "not writable" in ln]
    assert len(lines) == 1, r.stderr
    assert re.fullmatch(r"mothfit\.samples: warning: mothfit cache .*: not writable \(.*\); parsed data is not "
                        r"cached \(set MOTHFIT_CACHE to another folder, or off\)", lines[0]), lines[0]
    assert "UserWarning" not in r.stderr and "warnings.warn(" not in r.stderr and out.is_file()


def test_run_cli_leaves_the_warning_display_as_it_was(capsys):
    """A message of several lines is folded into one; Python's display is back after the run."""
    before = warnings.showwarning

    def main(argv):
        warnings.warn("two\nlines", RuntimeWarning)
        return 0

    assert run_cli(main, []) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].endswith(": warning: two lines"), err
    assert warnings.showwarning is before


# ---- (c) install hints ----------------------------------------------------------------------

def test_every_install_hint_has_one_form():
    """``pip install 'mothfit[EXTRA]'`` for an extra of pyproject.toml, everywhere; the README's
    set-up of a checkout aside."""
    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    files = [*PACKAGE.rglob("*.py"), ROOT / "README.md", *(ROOT / "docs").glob("*.md"),
             *(ROOT / "analysis").glob("*.py")]
    setup = {"pip install -e .", "pip install -e '.[test]'", "pip install ."}  # README: installing a checkout
    seen, bad = 0, []
    for f in files:
        for i, line in enumerate(f.read_text().splitlines(), 1):
            for m in re.finditer(r"pip install (?:-e )?('[^']*'|\"[^\"]*\"|[^\s`)]+)", line):
                hint = m.group(0)
                form = re.fullmatch(r"pip install 'mothfit\[(\w+)\]'", hint)
                seen += 1
                if form and form.group(1) in extras | {"EXTRA"}:  # EXTRA: the form itself, in the docs
                    continue
                if f.name == "README.md" and hint in setup:
                    continue
                bad.append(f"{f.relative_to(ROOT)}:{i}: {m.group(0)!r}")
    assert seen >= 8 and not bad, "\n".join(bad)


# ---- (d) --top defaults to at most --runs -----------------------------------------------------

def test_search_counts_default_top_never_exceeds_the_runs():
    assert search_counts(None, None, 400, 10) == (400, 10)
    assert search_counts(8, None, 400, 10) == (8, 8)
    assert search_counts(8, 3, 400, 10) == (8, 3)
    with pytest.raises(InputError, match=r"^--top 12 exceeds --runs 8: .*give --top 8 or less, or --runs 12 or more$"):
        search_counts(8, 12, 400, 10)
    with pytest.raises(InputError, match=r"^--top 500 exceeds the default --runs 400"):
        search_counts(None, 500, 400, 10)
    with pytest.raises(InputError, match=r"^--runs must be an int >= 1. Got 0 instead.$"):
        search_counts(0, None, 400, 10)


def test_forests_runs_8_alone_is_a_study_of_top_8(tmp_path, capsys):
    """``--runs 8`` without ``--top``: the searches keep their top 8 (the options as the command
    resolves them, before any file is read); ``--top 12 --runs 8`` is one line naming both."""
    from mothfit.cli import forests

    policy = _theta_file(tmp_path / "moth.json")

    def plan(*extra):
        return forests._plan(forests._parser().parse_args(["--policies", str(policy), "--out", "o", *extra]))

    assert plan("--runs", "8")["search"] == (8, 5000, 8)
    assert plan("--runs", "8", "--protocol", "code")["search"] == (8, 5000, 1)
    assert plan()["search"] == (400, 5000, 10)
    argv = ["--policies", str(policy), "--out", str(tmp_path / "o"), "--runs", "8", "--top", "12"]
    assert run_cli(forests.main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --top 12 exceeds --runs 8" in err[0], err
    assert not (tmp_path / "o").exists()


def test_refine_runs_alone_keeps_the_top_of_them():
    """The same rule in ``mothfit.refine``: ``--runs 2`` alone keeps the top 2 (default 10)."""
    from mothfit.cli import refine

    args = refine._parser().parse_args(["--theta", "t.json", "--out", "o", "--runs", "2"])
    opts = refine._method_options(args)
    assert (opts["runs"], opts["top"]) == (2, 2)


# ---- (e) --help shows the defaults --------------------------------------------------------------

def _help_blocks(parser, monkeypatch) -> dict[str, str]:
    """``--option`` -> its help text on one line, as ``--help`` prints it."""
    monkeypatch.setenv("COLUMNS", "200")
    blocks, key = {}, None
    for line in parser.format_help().splitlines():
        m = re.match(r"  (--[\w-]+)", line)
        if m:
            key = m.group(1)
            blocks[key] = line
        elif key and line.startswith("   "):
            blocks[key] += " " + line.strip()
        else:
            key = None
    return {k: " ".join(v.split()) for k, v in blocks.items()}


def test_forests_help_shows_its_defaults(monkeypatch):
    from mothfit.cli import forests

    p = forests._parser()
    blocks = _help_blocks(p, monkeypatch)
    for option, shown in (("--variant", "default natural"), ("--protocol", "default paper"),
                          ("--pgtol", f"default {p.get_default('pgtol'):g}"), ("--max-iter", "default 300"),
                          ("--burn-in", "default 20000"), ("--runs", "default 400"),
                          ("--top", "default 10, at most --runs"),
                          ("--cell-size", "default 0.23"), ("--max-memory", "default: the memory available"),
                          ("--seed", "default 0")):
        assert shown in blocks[option], blocks[option]
    assert str(p.get_default("max_iter")) == "300" and str(p.get_default("burn_in")) == "20000"
    _every_option_says_its_default(p, blocks)


def test_path_help_shows_its_defaults(monkeypatch):
    from mothfit.cli import path

    p = path._parser()
    blocks = _help_blocks(p, monkeypatch)
    assert f"(default {p.get_default('seed')})" in blocks["--seed"]
    assert f"default {p.get_default('bootstrap')}: none" in blocks["--bootstrap"]
    _every_option_says_its_default(p, blocks)


def _every_option_says_its_default(parser, blocks):
    """Every option that takes a value and is not required says its default."""
    missing = []
    for action in parser._actions:
        opts = [o for o in action.option_strings if o.startswith("--")]
        if not opts or action.required or action.nargs == 0 or opts[0] in ("--help", "--scheduler"):
            continue
        if "default" not in blocks[opts[0]]:
            missing.append(opts[0])
    assert not missing, missing


def test_forests_max_memory_is_checked_before_any_file_is_read(tmp_path, capsys):
    """``--max-memory`` too small for the largest forest (n = 20): one line, before the
    policies (missing here) are read."""
    from mothfit.cli import forests

    argv = ["--policies", str(tmp_path / "missing.json"), "--out", str(tmp_path / "o"), "--max-memory", "1MB"]
    assert run_cli(forests.main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(r"error: the state-space table and the simulation's state scores of paper "
                                       r"n = 20 \(348 x 261 cells, 72 headings\) needs [0-9.]+ GB, more than "
                                       r"--max-memory \(1 MB\); study smaller forests", err[0]), err


def test_forests_max_memory_reaches_the_units(tmp_path, monkeypatch):
    """The limit given is the one the units build their tables under."""
    import mothfit.forests.study as fs
    from mothfit.cli import forests

    seen = []

    def spy(unit, seed, **kw):
        seen.append(kw.get("max_memory"))
        raise InputError("stop here")

    monkeypatch.setattr(fs, "forest_unit", spy)
    policy = _theta_file(tmp_path / "moth.json",
                         data={"dir": str(DEFAULT_DATA_DIR), "fingerprint": fingerprint(DEFAULT_DATA_DIR)})
    with pytest.raises(InputError, match="stop here"):
        forests.main(["--policies", str(policy), "--out", str(tmp_path / "o"), "--layout", "code", "--n", "1",
                      "--best", "none", "--simulate", "none", "--backend", "threads", "--n-jobs", "1",
                      "--max-memory", "3GB"])
    assert seen and set(seen) == {3 * 10**9}
