"""The public API: each package's ``__all__`` names mothfit's own documented objects, the
package-level names of ``mothfit`` are those objects, docs/architecture.md names objects
that exist, and ``import mothfit`` stays light."""

import ast
import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import mothfit

ROOT = Path(mothfit.__file__).resolve().parent
#: The packages that name an API (``cli`` is run, not imported), in the order of the data flow.
PACKAGES = ["core", "sweep", "mdp", "data", "features", "policy", "fit", "world", "evaluate", "refine", "forests"]


def _definition(module: str, name: str) -> str | None:
    """The mothfit module that defines ``name`` (def, class or assignment at its top level),
    following ``from .x import name`` within mothfit; None when it comes from elsewhere."""
    path = ROOT.parent.joinpath(*module.split(".")) / "__init__.py"
    path = path if path.is_file() else path.parent.with_suffix(".py")
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == name:
            return module
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(name in {n.id for n in ast.walk(t) if isinstance(n, ast.Name)} for t in targets):
            return module
        if isinstance(node, ast.ImportFrom) and any((a.asname or a.name) == name for a in node.names):
            if not node.level:
                return None  # a third party's (or an absolute import)
            base = module.split(".")[: len(module.split(".")) - node.level + (path.name == "__init__.py")]
            return _definition(".".join(base + ([node.module] if node.module else [])), name)
    return None


def _own_doc(obj) -> str:
    """``obj``'s own docstring (a class's, not one inherited nor the signature a dataclass makes up)."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    doc = (doc or "").strip()
    return "" if inspect.isclass(obj) and doc.startswith(f"{obj.__name__}(") else doc


@pytest.mark.parametrize("name", PACKAGES)
def test_every_name_of_a_package_is_its_own_documented_object(name):
    """``__all__`` holds each name once, every public name the package's ``__init__`` imports
    (none hidden), and only mothfit's objects: each defined in a module of the package or of
    one below it (never a third party's), each function and class with a docstring of its own.
    The package docstring names each of its modules (its concern, module by module)."""
    pkg = importlib.import_module(f"mothfit.{name}")
    api = pkg.__all__
    assert len(api) == len(set(api)), [n for n in api if api.count(n) > 1]
    tree = ast.parse((ROOT / name / "__init__.py").read_text())
    imported = {a.asname or a.name for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert sorted(n for n in imported if not n.startswith("_") and n not in api) == []
    for n in api:
        obj = getattr(pkg, n)
        where = _definition(f"mothfit.{name}", n)
        assert where is not None and where.split(".")[1] in PACKAGES[: PACKAGES.index(name) + 1], (n, where)
        if inspect.isclass(obj) or inspect.isroutine(inspect.unwrap(obj)) or hasattr(obj, "py_func"):  # numba's too
            assert obj.__module__ == where, (n, obj.__module__, where)
            assert _own_doc(obj), f"mothfit.{name}.{n} has no docstring"
    modules = sorted(p.stem for p in (ROOT / name).glob("*.py") if not p.stem.startswith("__"))
    modules += sorted(p.name for p in (ROOT / name).iterdir() if (p / "__init__.py").is_file())
    doc = pkg.__doc__ or ""
    assert [m for m in modules if not re.search(rf"(``|:mod:`[~.\w]*\.){m}\b", doc)] == []


@pytest.mark.parametrize("name", PACKAGES)
def test_importing_a_package_exposes_its_api(name):
    """``import mothfit.X`` binds every name of X's ``__all__`` in the package itself (its
    ``__init__`` imports them: no lazy lookup, so ``from mothfit.X import *`` gets them all)."""
    pkg = importlib.import_module(f"mothfit.{name}")
    assert getattr(pkg, "__getattr__", None) is None
    assert [n for n in pkg.__all__ if n not in vars(pkg)] == []
    star = {}
    exec(f"from mothfit.{name} import *", star)
    assert set(star) - {"__builtins__"} == set(pkg.__all__)


def test_every_public_name_of_mothfit_is_its_package_object():
    """``mothfit.X`` (loaded on use) is the object the package that names it exports, in
    that package's ``__all__``; ``dir(mothfit)`` is ``__all__``; an unknown name raises."""
    assert mothfit.__all__[0] == "__version__" and isinstance(mothfit.__version__, str)
    for name, package in mothfit._API.items():
        pkg = importlib.import_module(f"mothfit.{package}")
        assert name in pkg.__all__, (name, package)
        assert getattr(mothfit, name) is getattr(pkg, name), name
    assert dir(mothfit) == sorted(mothfit.__all__)
    with pytest.raises(AttributeError, match="no attribute 'fit_everything'"):
        mothfit.fit_everything  # noqa: B018


def test_architecture_names_objects_that_exist():
    """docs/architecture.md's table "Who owns each step": every object its output column
    names (a backticked identifier) exists in one of the modules its row names, and the
    examples of the lazy API it gives (``mothfit.load_design``, ...) are in ``mothfit.__all__``."""
    text = (ROOT.parent / "docs" / "architecture.md").read_text()
    table = text.split("## Who owns each step", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in line.strip().strip("|").split(" | ")] for line in table.splitlines()
            if line.startswith("| ") and not line.startswith(("| step ", "| --- "))]
    assert len(rows) >= 30
    for step, owner, _, output in rows:
        modules, base = [], None
        for tok in re.findall(r"`([^`]+)`", owner):
            if tok.startswith("mothfit."):
                base = tok
            modules.append(tok if tok.startswith("mothfit.") else base.rsplit(".", 1)[0] + tok if tok.startswith(".")
                           else f"{base}.{tok}")
        modules = [importlib.import_module(m) for m in modules]
        assert modules, step
        for tok in re.findall(r"`([A-Za-z]\w*)`", output):
            assert any(hasattr(m, tok) for m in modules), (step, tok, [m.__name__ for m in modules])
    examples = re.findall(r"mothfit\.(\w+)", text.split("```", 2)[1].split("\n  core/", 1)[0])
    assert examples and set(examples) <= set(mothfit.__all__), examples


def test_import_does_not_load_the_solvers():
    code = "import sys, mothfit; print('cvxpy' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
