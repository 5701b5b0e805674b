"""The package's import layers (docs/architecture/index.md): imports run one way, and there are no circles.

Every ``import``/``from ... import`` of a ``ucat_twin`` module, at module level or inside a function,
is read with the standard library's :mod:`ast` (nothing is imported). A module may import its own
layer and the layers it is allowed below it; nothing else.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ucat_twin"

#: layer -> the layers it may import (besides itself). Lower layers never import higher ones.
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "plant": {"core"},
    "control": {"core"},
    "sim": {"core", "plant", "control"},
    "viz": {"core", "plant", "control", "sim"},
    "report": {"core", "sim"},
    "campaign": {"core", "plant", "control", "sim", "report"},
    "envs": {"core", "plant", "control", "sim", "viz", "report"},
    "app": {"core", "plant", "control", "sim", "viz", "report", "campaign", "envs"},
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, mod: str | None = None) -> set[str]:
    """Absolute names of the ucat_twin modules (or names in them) that ``path`` (module ``mod``) imports."""
    mod = mod or _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "ucat_twin")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != "ucat_twin":
                continue
            out.add(name)
            out.update(f"{name}.{a.name}" for a in node.names)
    return out


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


MODULES = _modules()


def test_every_module_sits_in_a_known_layer():
    top = {m for m in MODULES if _layer(m) not in ALLOWED and m not in ("ucat_twin", "ucat_twin.__main__")}
    assert not top, f"modules outside the layers {sorted(ALLOWED)}: {sorted(top)}"


def _violations(mod: str, names: set[str]) -> list[str]:
    layer = _layer(mod)
    return sorted(n for n in names if _layer(n) is not None and _layer(n) != layer and _layer(n) not in ALLOWED[layer])


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if _layer(m) in ALLOWED))
def test_imports_run_down_the_layers(mod):
    layer = _layer(mod)
    bad = _violations(mod, _imports(MODULES[mod]))
    assert not bad, f"{mod} (layer {layer!r}) imports {bad}; {layer!r} may import only {sorted(ALLOWED[layer])}"


def test_no_import_circles():
    graph = {m: {n for n in _imports(p) if n in MODULES and n != m} for m, p in MODULES.items()}
    # A package's __init__ is imported by its children implicitly; only explicit edges count here.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                cyc = visit(n)
                if cyc:
                    return cyc
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            cyc = visit(m)
            assert cyc is None, "import circle: " + " -> ".join(cyc)


def test_the_checker_sees_upward_and_relative_imports(tmp_path):
    """The check itself: upward imports, at module level, inside a function or relative, are caught."""
    p = tmp_path / "fake.py"
    p.write_text("from ucat_twin.core import errors\n"
                 "def _f():\n    from ucat_twin.app import cli\n"
                 "def _g():\n    from ..sim.loop import Simulation\n"
                 "import ucat_twin.viz.render\n")
    names = _imports(p, "ucat_twin.control.fake")
    assert _violations("ucat_twin.control.fake", names) == [
        "ucat_twin.app", "ucat_twin.app.cli", "ucat_twin.sim.loop", "ucat_twin.sim.loop.Simulation",
        "ucat_twin.viz.render"]
    assert _violations("ucat_twin.app.fake", names) == []
