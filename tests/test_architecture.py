"""Every module imports on Linux, and data flows one way (checked on the import graph with ast)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import rem2d_mj

PACKAGE = Path(rem2d_mj.__file__).parent
MODULES = sorted(
    ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in PACKAGE.rglob("*.py")
)

# module (prefix) -> modules (prefixes) it must never import
FORBIDDEN = {
    "rem2d_mj.encodings": (
        "mujoco", "rem2d_mj.mjcf", "rem2d_mj.simulation", "rem2d_mj.evaluation", "rem2d_mj.evolution"
    ),
    "rem2d_mj.modules": ("mujoco", "rem2d_mj.encodings"),
    "rem2d_mj.blueprint": ("mujoco", "rem2d_mj.encodings"),
    "rem2d_mj.morphology": ("mujoco", "rem2d_mj.encodings", "rem2d_mj.evolution"),
    "rem2d_mj.mjcf": ("rem2d_mj.encodings", "rem2d_mj.evolution"),
    "rem2d_mj.simulation": ("rem2d_mj.encodings", "rem2d_mj.evolution", "rem2d_mj.mjcf"),
    "rem2d_mj._libmujoco": ("rem2d_mj",),  # a leaf: MuJoCo's C API only
    "rem2d_mj._model_cache": ("rem2d_mj.encodings", "rem2d_mj.evolution", "rem2d_mj.simulation"),
    "rem2d_mj.fitness": ("rem2d_mj.encodings", "rem2d_mj.evolution", "mujoco"),
    "rem2d_mj.evaluation": ("rem2d_mj.encodings", "rem2d_mj.evolution"),
    "rem2d_mj.diversity": ("mujoco", "rem2d_mj.encodings", "rem2d_mj.evolution"),
    "rem2d_mj.store": ("rem2d_mj.encodings", "rem2d_mj.evolution", "rem2d_mj.analysis"),
    "rem2d_mj.evolution": ("rem2d_mj.simulation", "rem2d_mj.analysis"),
    "rem2d_mj.analysis": ("rem2d_mj.evolution.loop", "rem2d_mj.simulation"),
}


def _imports(module: str) -> set[str]:
    path = PACKAGE.parent / (module.replace(".", "/") + ".py")
    if not path.exists():
        path = PACKAGE.parent / module.replace(".", "/") / "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


@pytest.mark.parametrize("module", MODULES)
def test_every_module_imports(module: str) -> None:
    importlib.import_module(module)


@pytest.mark.parametrize("module", MODULES)
def test_data_flows_one_way(module: str) -> None:
    imports = _imports(module)
    for owner, banned in FORBIDDEN.items():
        if module == owner or module.startswith(owner + "."):
            bad = sorted(i for i in imports if any(i == b or i.startswith(b + ".") for b in banned))
            assert not bad, f"{module} imports {bad}"


@pytest.mark.parametrize("module", MODULES)
def test_only_cli_modules_parse_argv(module: str) -> None:
    if not module.endswith("cli"):
        assert "argparse" not in _imports(module), module


def test_public_api_is_sorted_and_exported() -> None:
    assert list(rem2d_mj.__all__) == sorted(rem2d_mj.__all__)
    for name in rem2d_mj.__all__:
        assert hasattr(rem2d_mj, name), name
