"""The package's shape: imports run one way along the data flow, files stay small.

The data flow of ``docs/architecture.md`` runs trajectories -> samples -> features -> fit ->
theta.json -> refine / evaluate -> forests. A module may import only modules of its own
stage or of stages before it, never one after it, and no library module imports a command
line (``mothfit.cli``): the command lines sit on top of everything. The one exception is the
entry point that makes ``python -m mothfit.X`` run ``mothfit.cli.X``: the two-line
``if __name__ == "__main__":`` footer of a module, or the ``__main__.py`` of a subpackage.
Python runs it only as a script; no import of the library reaches it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mothfit"

#: The stages of the data flow, in order (docs/architecture.md). Each entry is a top-level
#: module or subpackage of ``mothfit``; "" is the package root (``__version__``, lazy API).
STAGES: tuple[tuple[str, ...], ...] = (
    ("", "_io", "_prefetch", "plotting", "pardiso"),  # shared helpers
    ("sweep",),                                      # the sweep runner (imports only _io)
    ("grid",), ("kernel",), ("data", "tables", "cache"), ("samples",),  # trajectories -> samples
    ("visibility",), ("visibility_kernels",), ("features",), ("design",),  # -> features
    ("policy", "datafit", "penalty", "solvers"), ("path",), ("cv",), ("audit",),  # -> fit
    ("theta",),                                      # -> theta.json
    ("synthetic", "testing"),                        # data made from a known theta
    ("reward",), ("policy_features",), ("kms",), ("chain", "stationary", "full_chain"), ("gradient_kernels",), ("gradient",),
    ("actor_critic_kernels",), ("actor_critic",), ("protocols",), ("simulate",), ("evaluate",), ("objective",), ("newton",), ("held_fence",), ("optimize",),  # -> evaluate / refine
    ("refine",), ("refine_exact",), ("forests",), ("forest_study",), ("forest_units",), ("forest_sweep",), ("world",), ("env",),  # -> forests; the world of an evaluation
    ("cli",),                                        # the command lines, on top
)
RANK = {unit: i for i, stage in enumerate(STAGES) for unit in stage}
#: Largest number of lines of one file of the package.
MAX_LINES = 450


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_main_guard(node: ast.stmt) -> bool:
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


def _exists(module: str) -> bool:
    rel = Path(*module.split("."))
    return (PACKAGE.parent / rel).with_suffix(".py").is_file() or (PACKAGE.parent / rel / "__init__.py").is_file()


def _imports(path: Path) -> set[str]:
    """mothfit modules imported by a file (anywhere but its ``__main__`` footer)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    body = [n for n in tree.body if not _is_main_guard(n)]
    out: set[str] = set()
    for node in (n for top in body for n in ast.walk(top)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "mothfit"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            if src.split(".")[0] != "mothfit":
                continue
            for a in node.names:  # ``from . import visibility`` imports a module
                sub = f"{src}.{a.name}"
                out.add(sub if _exists(sub) else src)
    out.discard(me)
    return out


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py")) if p.name != "__main__.py"}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_has_a_stage():
    missing = sorted({_unit(m) for m in _graph()} - set(RANK))
    assert not missing, f"modules not placed in STAGES (and docs/architecture.md): {missing}"


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_imports_run_along_the_data_flow():
    backwards = []
    for m, deps in _graph().items():
        for d in deps:
            if RANK.get(_unit(d), -1) > RANK.get(_unit(m), -1):
                backwards.append(f"{m} imports {d}")
    assert not backwards, "imports against the data flow: " + "; ".join(sorted(backwards))


def test_the_walker_sees_imports_and_skips_the_footer(tmp_path):
    # the check above would pass vacuously if the walker found nothing
    graph = _graph()
    assert "mothfit.grid" in graph["mothfit.kernel"]
    assert "mothfit.visibility" in graph["mothfit.features.assembly"]
    assert not any(d.startswith("mothfit.cli") for d in graph["mothfit.path"])
    assert "mothfit.path" in graph["mothfit.cli.path"]


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_files_are_small_and_say_their_concern(path):
    text = path.read_text()
    n = text.count("\n")
    assert n < MAX_LINES, f"{path.name}: {n} lines (at most {MAX_LINES - 1})"
    doc = ast.get_docstring(ast.parse(text))
    assert doc and doc.strip(), f"{path.name}: no opening docstring saying its concern"
