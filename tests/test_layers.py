"""Imports go one way: each stage of the package imports only stages below it.

The layers, lowest first (docs/layout.md). A module may import its own layer and any layer
below; importing a higher layer is a cycle waiting to happen and fails here. Every import
statement counts, also those inside functions (lazy imports still couple the layers).
"""

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGE_DIR = PYPROJECT["tool"]["setuptools"]["package-dir"]

LAYERS = [
    {"trfc.errors", "trfc.atomic", "trfc.version", "trfc.defaults"},
    {"trfc.parsers"},
    {"trfc.identification", "trfc.simulation"},
    {"trfc.friction"},
    {"trfc.pipeline"},
    {"trfc.reports"},
    {"trfc.viewer"},
    {"trfc.cli", "trfc.__main__"},
    {"trfc"},  # the public API at the top re-exports from every layer
]


def _layer(module: str) -> int:
    """Index of the layer `module` belongs to (its longest matching prefix)."""
    best, best_len = None, -1
    for index, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best_len:
                best, best_len = index, len(name)
    assert best is not None, f"{module} is in no layer of tests/test_layers.py"
    return best


def _module_files() -> dict[str, Path]:
    """Every module of the installed package, by its import name."""
    modules: dict[str, Path] = {}
    for package, folder in PACKAGE_DIR.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if package == "trfc" and parts[0] in {"parsers", "reports", "viewer"}:
                continue
            name = ".".join((package, *parts)).removesuffix(".__init__")
            modules[name] = path
    return modules


MODULES = _module_files()


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module == "trfc" and node.level == 0:
            found |= {f"trfc.{alias.name}" for alias in node.names}  # submodules of trfc
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return {name for name in found if name == "trfc" or name.startswith("trfc.")}


def test_every_folder_with_modules_is_a_declared_package():
    declared = set(PYPROJECT["tool"]["setuptools"]["packages"])
    packages = {name for name, path in MODULES.items() if path.name == "__init__.py"}
    assert packages == declared


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down_the_layers(module):
    own = _layer(module)
    upward = sorted(name for name in _imports(MODULES[module]) if _layer(name) > own)
    assert not upward, f"{module} (layer {own}) imports higher layers: {upward}"


def test_the_check_sees_an_upward_import():
    """The rule is live: the report module does import the pipeline below it."""
    assert _layer("trfc.reports.text") > _layer("trfc.pipeline.analyze")
    assert "trfc.pipeline.analyze" in _imports(MODULES["trfc.reports.text"])
