"""The package's layers import one way (docs/method.md, "The package's layers").

geometry -> model -> step -> gait -> planner -> applications, with results (the plan file) beside them: each
layer may import only the layers below it and the leaf utilities; no core layer imports an application.
Read from the source's import statements (every import, also the ones inside functions).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "handplan"

#: What each core layer may import from handplan (leaf utilities: exceptions, progress, signals, the version).
ALLOWED = {
    "geometry": {"exceptions"},
    "model": {"exceptions", "geometry"},
    "step": {"exceptions", "progress", "geometry", "model"},
    "results": {"exceptions"},
    "gait": {"exceptions", "signals", "geometry", "model", "step", "results"},
    "planner": {"exceptions", "signals", "__version__", "geometry", "model", "step", "results", "gait"},
}
APPLICATIONS = {"scenario", "cli", "viewer", "plots", "reproduce", "sweep", "simulation", "api", "paper"}


def _imports(path: Path) -> set[str]:
    """The handplan layers (or top-level modules) that ``path`` imports."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            if parts[0] == "handplan":
                if len(parts) > 1:
                    out.add(parts[1])
                else:
                    out.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "handplan" and len(parts) > 1:
                    out.add(parts[1])
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: relative import '{'.' * node.level}{node.module or ''}' (write it absolute)")
    return out


def _files(layer: str) -> list[Path]:
    return sorted((ROOT / layer).rglob("*.py"))  # every module of the layer's package, sub-packages too


def test_each_core_layer_imports_only_the_layers_below_it():
    for layer, allowed in ALLOWED.items():
        files = _files(layer)
        assert files, layer
        for path in files:
            wrong = _imports(path) - allowed - {layer}
            assert not wrong, (f"{path.relative_to(ROOT.parent)} imports {sorted(wrong)}; "
                               f"{layer} may import {sorted(allowed)}")


def test_no_core_layer_imports_an_application():
    for layer in ALLOWED:
        for path in _files(layer):
            assert not (_imports(path) & APPLICATIONS), path


def test_no_relative_imports_anywhere():
    for path in sorted(ROOT.rglob("*.py")):
        _imports(path)  # raises on a relative import


def test_every_module_belongs_to_a_layer_or_is_an_application_or_a_utility():
    utilities = {"__init__", "__main__", "exceptions", "progress", "signals", "nesting", "palette", "folders"}
    top = {p.stem for p in ROOT.glob("*.py")} | {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    unknown = top - set(ALLOWED) - APPLICATIONS - utilities
    assert not unknown, f"modules outside the layers: {sorted(unknown)} (docs/method.md lists the layers)"
