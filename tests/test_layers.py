"""Layers point down (issue 11, item 4): configuration at the bottom, then model, estimators,
control, sim, codegen, firmware, bench, report, CLI. A module imports only from its own layer or
below, at the top of the file; the configuration floor imports nothing above it; a function-local
import of a pneugen module (the usual way to hide a cycle) is allowed only in the CLI (where
the commands load what they need, for start-up time)."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "pneugen"

# lowest first; a module may import from its own layer and the ones before it
LAYERS = [
    {"errors", "util", "symbolic", "budgets", "signals", "signal_io", "toolchain", "config",
     "__init__", "__version__"},
    {"model"},
    {"identify", "verify", "estimators"},
    {"control"},
    {"sim"},
    {"calibration"},
    {"codegen"},
    {"firmware"},
    {"bench"},
    {"report"},
    {"cli", "__main__"},
]


def _layer(top: str) -> int:
    for i, names in enumerate(LAYERS):
        if top in names:
            return i
    raise AssertionError(f"pneugen.{top}: not in any layer of tests/test_layers.py")


def _imports(path: Path):
    """(imported top-level pneugen package, line, is it inside a function) per import."""
    rel = path.relative_to(PKG).with_suffix("")
    parts = list(rel.parts)
    tree = ast.parse(path.read_text())
    funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    inner = {id(s) for f in funcs for s in ast.walk(f) if s is not f}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # parts holds the module's name last ("__init__" for a package)
                base = parts[:len(parts) - node.level]
                mod = base + (node.module.split(".") if node.module else [])
            elif (node.module or "").startswith("pneugen"):
                mod = node.module.split(".")[1:]
            else:
                continue
            if not mod:  # `from . import x` at the package root
                mod = [node.names[0].name]
            yield mod[0], node.lineno, id(node) in inner
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("pneugen."):
                    yield a.name.split(".")[1], node.lineno, id(node) in inner


def _modules():
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _top(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def test_every_import_points_down():
    bad = []
    for path in _modules():
        own = _layer(_top(path))
        for target, line, _ in _imports(path):
            if _layer(target) > own:
                bad.append(f"{path.relative_to(PKG.parent)}:{line} imports pneugen.{target} "
                           f"(layer {_layer(target)} above {own})")
    assert not bad, "\n".join(bad)


def test_configuration_floor_imports_nothing_above_it():
    for path in (PKG / "config").rglob("*.py"):
        for target, line, _ in _imports(path):
            assert target in ("config", "errors"), f"{path}:{line} imports pneugen.{target}"


def test_no_function_local_import_outside_the_cli():
    local = [f"{path.relative_to(PKG.parent)}:{line} pneugen.{target}"
             for path in _modules() if _top(path) not in ("cli", "__main__")
             for target, line, inside in _imports(path) if inside]
    assert not local, "\n".join(local)


def test_the_control_modules_import_without_a_cycle():
    """Each control module imports on its own in a fresh interpreter (the selection helpers and
    P0 sit below the transient law and the observer, `control.select`, `control.kalman`)."""
    import subprocess
    import sys
    for mod in ("select", "kalman", "observer", "transient", "board", "laws"):
        r = subprocess.run([sys.executable, "-c", f"import pneugen.control.{mod}"],
                           capture_output=True, text=True, cwd=PKG.parent)
        assert r.returncode == 0, f"pneugen.control.{mod}: {r.stderr.strip().splitlines()[-1:]}"
