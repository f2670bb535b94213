"""The package's shape: packages along the data flow, imports one way, no circle, files small.

``docs/architecture.md`` draws the data flow trajectories -> samples -> features -> fit ->
theta.json -> refine / evaluate -> forests. ``mothfit/`` holds one package per step of it
(:data:`PACKAGES`, in order) and a handful of top-level files: the package's ``__init__``, the
Gymnasium environment and the launchers of ``python -m mothfit.path | samples | synthetic``.

A module may import only from its own package or from packages before it, never one after
it; every import counts, the ``if __name__ == "__main__":`` footers included, so no circle
closes through a command line. Only a launcher or a package's ``__main__.py`` runs a command
line; no library module imports ``mothfit.cli``, nor a private name of another package, and
``analysis/`` imports no ``mothfit.cli``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mothfit"

#: The packages of mothfit in the order of the data flow (docs/architecture.md); "" is the
#: package root (``__version__``, the lazy API), the launchers stand on top with ``cli``.
PACKAGES: tuple[str, ...] = ("", "core", "sweep", "mdp", "data", "features", "policy", "fit", "world", "evaluate",
                             "refine", "forests", "env", "cli")
#: ``python -m mothfit.X`` of the modules that are no package: files that hold only the call.
LAUNCHERS: tuple[str, ...] = ("path", "samples", "synthetic")
RANK = {unit: i for i, unit in enumerate(PACKAGES)} | {name: len(PACKAGES) for name in (*LAUNCHERS, "__main__")}
#: Largest number of lines of one file of the package.
MAX_LINES = 450


def _module_name(path: Path) -> str:
    path = path.resolve()
    parts = list((path.relative_to(ROOT) if path.is_relative_to(ROOT) else Path(path.name)).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_main_guard(node: ast.stmt) -> bool:
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


def _exists(module: str) -> bool:
    rel = Path(*module.split("."))
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


def _import_nodes(path: Path):
    """(source module, imported names) of every mothfit import of a file, footers included."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "mothfit":
                    yield a.name, ()
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            if src.split(".")[0] == "mothfit":
                yield src, tuple(a.name for a in node.names)


def _imports(path: Path) -> set[str]:
    """mothfit modules a file imports (``from . import visibility`` imports a module)."""
    out: set[str] = set()
    for src, names in _import_nodes(path):
        subs = {f"{src}.{n}" for n in names if _exists(f"{src}.{n}")}
        out |= subs or {src}
        if names and len(subs) < len(names):
            out.add(src)
    out.discard(_module_name(path))
    return out


def _files() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in _files()}


def _unit(module: str) -> str:
    """The package of a module; a package's ``__main__`` is an entry point, with the launchers."""
    parts = module.split(".")
    if parts[-1] == "__main__":
        return "__main__"
    return parts[1] if len(parts) > 1 else ""


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_mothfit_holds_packages_and_a_handful_of_files():
    top = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert top == sorted(["__init__", "env", *LAUNCHERS]), f"top-level files of mothfit/: {top}"
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert packages == sorted(u for u in PACKAGES if u not in ("", "env")), f"packages of mothfit/: {packages}"


@pytest.mark.parametrize("name", [u for u in PACKAGES if u not in ("", "env")])
def test_every_package_names_its_api_and_concern(name):
    tree = ast.parse((PACKAGE / name / "__init__.py").read_text())
    assert ast.get_docstring(tree), f"mothfit/{name}/__init__.py: no docstring saying the package's concern"
    if name != "cli":  # the command lines are run, not imported
        assert any(isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in n.targets)
                   for n in tree.body), f"mothfit/{name}/__init__.py names no __all__"


@pytest.mark.parametrize("name", [u for u in PACKAGES if u not in ("", "env", "cli")])
def test_no_package_name_hides_one_of_its_modules(name):
    """``mothfit.X.m`` is the module m, never a function of X's API of the same name (which
    would break ``import mothfit.X.m as m`` and monkeypatching)."""
    import importlib
    import types

    pkg = importlib.import_module(f"mothfit.{name}")
    for p in sorted((PACKAGE / name).glob("*.py")):
        if p.stem.startswith("__"):
            continue
        mod = importlib.import_module(f"mothfit.{name}.{p.stem}")
        assert isinstance(getattr(pkg, p.stem), types.ModuleType) and getattr(pkg, p.stem) is mod, (
            f"mothfit.{name}.{p.stem} names {getattr(pkg, p.stem)!r}, not its module")


def test_every_module_has_a_package():
    missing = sorted({_unit(m) for m in _graph()} - set(RANK))
    assert not missing, f"modules outside PACKAGES (and docs/architecture.md): {missing}"


def test_no_import_cycle_footers_included():
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_no_cycle_between_packages():
    graph: dict[str, set[str]] = {}
    for m, deps in _graph().items():
        graph.setdefault(_unit(m), set()).update(_unit(d) for d in deps if _unit(d) != _unit(m))
    cycle = _cycle(graph)
    assert cycle is None, "packages import each other in a circle: " + " -> ".join(cycle or [])


def test_imports_run_along_the_data_flow():
    backwards = sorted(f"{m} imports {d}" for m, deps in _graph().items() for d in deps
                       if RANK.get(_unit(d), -1) > RANK.get(_unit(m), -1))
    assert not backwards, "imports against the data flow: " + "; ".join(backwards)


def test_only_launchers_and_package_mains_run_a_command_line():
    footers = sorted(str(p.relative_to(ROOT)) for p in _files()
                     if any(_is_main_guard(n) for n in ast.parse(p.read_text()).body)
                     and p.stem not in LAUNCHERS)
    assert not footers, f"__main__ footers in modules that others import: {footers}"
    for name in LAUNCHERS:
        body = ast.parse((PACKAGE / f"{name}.py").read_text()).body
        assert len(body) == 2 and _is_main_guard(body[1]), f"mothfit/{name}.py holds more than its call"
    importers = sorted(m for m, deps in _graph().items() if _unit(m) not in ("cli", "__main__", *LAUNCHERS)
                       and any(_unit(d) == "cli" for d in deps))
    assert not importers, f"library modules importing mothfit.cli: {importers}"


def test_no_library_module_imports_a_private_name_of_another_package():
    bad = []
    for p in _files():
        me = _unit(_module_name(p))
        for src, names in _import_nodes(p):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and _unit(src) != me:
                    bad.append(f"{_module_name(p)} imports {n} from {src}")
    assert not bad, "private names imported across packages: " + "; ".join(sorted(bad))


def test_analysis_imports_no_command_line():
    bad = []
    for p in sorted((ROOT / "analysis").glob("*.py")):
        for src, names in _import_nodes(p):
            if src.startswith("mothfit.cli") or (src == "mothfit" and "cli" in names):
                bad.append(f"{p.name} imports {src}")
    assert not bad, "analysis/ imports mothfit.cli: " + "; ".join(bad)


def test_the_walker_sees_imports_footers_and_privates(tmp_path):
    # the checks above would pass vacuously if the walker found nothing
    graph = _graph()
    assert "mothfit.mdp.grid" in graph["mothfit.mdp.kernel"]
    assert "mothfit.features.visibility" in graph["mothfit.features.assembly"]
    assert "mothfit.cli.path" in graph["mothfit.path"]  # a launcher's footer is counted
    assert "mothfit.cli.refine" in graph["mothfit.refine.__main__"]
    assert "mothfit.fit.path" in graph["mothfit.cli.path"]
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    f = tmp_path / "m.py"
    f.write_text("from mothfit.policy.kms import _x\nif __name__ == '__main__':\n    import mothfit.cli\n")
    nodes = list(_import_nodes(f))
    assert ("mothfit.policy.kms", ("_x",)) in nodes and ("mothfit.cli", ()) in nodes


@pytest.mark.parametrize("path", _files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_files_are_small_and_say_their_concern(path):
    text = path.read_text()
    n = text.count("\n")
    assert n < MAX_LINES, f"{path.name}: {n} lines (at most {MAX_LINES - 1})"
    doc = ast.get_docstring(ast.parse(text))
    assert doc and doc.strip(), f"{path.name}: no opening docstring saying its concern"
