"""The package's layout: layers import only downwards, the flat layout's names are aliases of
their new homes (the same module objects), and the old ``python -m`` forms still run."""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from dualarm_env._aliases import MOVED

PKG = Path(__file__).resolve().parents[1] / "dualarm_env"

#: low to high; a module may import its own layer and the ones before it
LAYERS = [
    ("exceptions", "_aliases", "_version"),
    ("common",),
    ("robot", "planning", "control"),
    ("envs",),
    ("views", "analysis"),
    ("learning",),
    ("evaluation", "datasets"),
    ("sweep",),
]
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def package_imports(path: Path) -> set[str]:
    """Every dualarm_env module that ``path`` imports (at any depth, lazy imports included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "dualarm_env":
                found |= {f"dualarm_env.{a.name}" for a in node.names}
            elif node.module.startswith("dualarm_env."):
                found.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{path}: relative import (the package uses absolute imports)")
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("dualarm_env.")}
    return found


MODULES = sorted(p for p in PKG.rglob("*.py") if p.name != "__init__.py" or p.parent != PKG)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_a_layer_imports_only_the_layers_below_it(path):
    me = path.relative_to(PKG).parts[0].removesuffix(".py")
    for target in package_imports(path):
        layer = layer_of(target)
        assert layer in RANK, f"{path.relative_to(PKG)} imports {target}: no layer (an old flat name?)"
        assert RANK[layer] <= RANK[me], f"{path.relative_to(PKG)} ({me}) imports {target} ({layer}), a higher layer"


def test_the_layer_check_sees_a_violation(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from dualarm_env.learning import train\n")
    assert package_imports(bad) == {"dualarm_env.learning"}  # a lazy import is seen too
    assert RANK[layer_of("dualarm_env.learning")] > RANK["envs"]  # and would fail an envs module


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_names_are_the_new_modules(old):
    assert importlib.import_module(f"dualarm_env.{old}") is importlib.import_module(f"dualarm_env.{MOVED[old]}")


def test_old_python_m_forms_run(tmp_path):
    for old in ("benchmark", "train", "seed_stats", "sweep"):
        r = subprocess.run(
            [sys.executable, "-m", f"dualarm_env.{old}", "--help"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0 and "usage:" in r.stdout, (old, r.stderr[-2000:])


def test_every_moved_file_has_an_alias_and_nothing_else_is_flat():
    flat = {p.stem for p in PKG.glob("*.py")} - {"__init__"}
    assert flat == {"exceptions", "_aliases", "_version"}, flat
    for old, new in MOVED.items():
        assert (PKG / (new.replace(".", "/") + ".py")).is_file(), (old, new)


def _private_names_defined(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.name.startswith("_"):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and node.attr.startswith("_"):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store) and node.id.startswith("_"):
            names.add(node.id)
    return {n for n in names if not n.startswith("__")}


def private_reads(sources: dict[str, str]) -> list[str]:
    """``module: expression`` for every read of a private name that another package module defines
    (``obj._x`` outside ``self``/``cls``, or ``from m import _x``); a module's own privates are its own."""
    trees = {name: ast.parse(text) for name, text in sources.items()}
    defined = {name: _private_names_defined(tree) for name, tree in trees.items()}
    found = []
    for name, tree in trees.items():
        others = set().union(*(d for n, d in defined.items() if n != name)) - defined[name]
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in others:
                if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                    found.append(f"{name}: {ast.unparse(node)}")
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dualarm_env"):
                found += [f"{name}: from {node.module} import {a.name}" for a in node.names if a.name in others]
    return found


def test_no_module_reads_another_modules_private_names():
    sources = {str(p.relative_to(PKG)): p.read_text() for p in PKG.rglob("*.py")}
    assert private_reads(sources) == []


def test_the_private_check_sees_a_read():
    a = "class Env:\n    def __init__(self):\n        self._site = 1\n"
    b = "def f(env):\n    return env._site\n\nfrom dualarm_env.x import _helper\n"
    c = "def _helper():\n    pass\n"
    assert sorted(private_reads({"a.py": a, "b.py": b, "c.py": c})) == [
        "b.py: env._site",
        "b.py: from dualarm_env.x import _helper",
    ]


def test_no_file_over_600_lines():
    for path in PKG.rglob("*.py"):
        rel = str(path.relative_to(PKG))
        n = len(path.read_text().splitlines())
        assert n <= 600, f"{rel}: {n} lines, over the house limit of 600 (split it)"


#: Functions allowed over 80 lines besides the compiled kernels (``@jit``), with the reason.
LONG_FUNCTIONS = {
    # a copy of SB3's SAC.train with the CAPS terms added; a test diffs it against the installed one
    "learning/algos/caps.py:train": 123,
}


def _sizes(kind) -> list[tuple[str, int, ast.AST]]:
    out = []
    for path in PKG.rglob("*.py"):
        rel = str(path.relative_to(PKG))
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, kind):
                out.append((f"{rel}:{node.name}", node.end_lineno - node.lineno + 1, node))
    return out


def _compiled(node) -> bool:
    return any(isinstance(d, ast.Name) and d.id in ("jit", "njit") for d in node.decorator_list)


def test_no_class_is_over_400_lines():
    big = [(name, n) for name, n, _ in _sizes(ast.ClassDef) if n > 400]
    assert big == [], f"classes over 400 lines (docstring included): {big}"


def test_no_function_is_over_80_lines_outside_the_compiled_kernels():
    found = _sizes((ast.FunctionDef, ast.AsyncFunctionDef))
    big = [(name, n) for name, n, node in found if n > LONG_FUNCTIONS.get(name, 80) and not _compiled(node)]
    assert big == [], f"functions over 80 lines: {big}"
    assert [name for name, n, _ in found if name in LONG_FUNCTIONS and n > 80] == list(LONG_FUNCTIONS)


def test_the_size_checks_see_a_big_class_and_function(tmp_path, monkeypatch):
    body = "\n".join(f"        x{i} = {i}" for i in range(90))
    (tmp_path / "big.py").write_text(f"class Big:\n    def f(self):\n{body}\n" + "    y = 1\n" * 320)
    monkeypatch.setattr(sys.modules[__name__], "PKG", tmp_path)
    with pytest.raises(AssertionError, match=r"Big"):
        test_no_class_is_over_400_lines()
    with pytest.raises(AssertionError, match=r"big.py:f"):
        test_no_function_is_over_80_lines_outside_the_compiled_kernels()
