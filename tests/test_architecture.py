"""The package's architecture: every module imports on Linux, and imports follow an allow-list of layers.

Every module of ``rem2d_mj`` sits on one layer of :data:`LAYERS`, bottom first; a layer's rank is
its place there. A module imports, from the package, only modules on the layers its layer
``uses``, all of them lower, and a module of its own layer only where the layer allows ``peers``
(then only within one package, and the cycle check keeps that one way). Only the layers marked
``mujoco`` import MuJoCo. The whole package's import graph has no cycle. Imports are read
statically with ``ast``, those inside functions and ``TYPE_CHECKING`` blocks included; ``from
package import submodule`` is an import of the submodule.

A new module must be given a layer: ``test_every_module_has_one_layer`` fails until it is.
"""

from __future__ import annotations

import ast
import importlib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pytest

import rem2d_mj

PACKAGE = Path(rem2d_mj.__file__).parent
ROOT = "rem2d_mj"


@dataclass(frozen=True, slots=True)
class Layer:
    """One layer of the package.

    Attributes:
        name: What the layer is.
        modules: Its modules, relative to ``rem2d_mj`` (``""`` is the package itself).
        uses: The names of the lower layers whose modules these may import.
        peers: Whether a module may import another module of this layer in the same package.
        mujoco: Whether these modules may import MuJoCo.
    """

    name: str
    modules: tuple[str, ...]
    uses: tuple[str, ...] = field(default=())
    peers: bool = False
    mujoco: bool = False


LAYERS: tuple[Layer, ...] = (
    Layer("core", ("errors", "_version", "_registration", "controller", "modules")),
    # what reads MuJoCo's compiled models and nothing of ours: the C fast paths, the motors, the episode,
    # the impact rule's physics step
    Layer("bindings", ("_libmujoco", "servo", "episode", "impacts"), mujoco=True),
    Layer("files", ("atomic", "inputs", "lock"), uses=("core",), peers=True),
    Layer("course", ("terrain",), uses=("core",)),
    Layer("blueprint", ("blueprint",), uses=("core", "files")),
    Layer(
        "genome",
        (
            "encodings._activations",
            "encodings.compat",
            "encodings.templates",
            "encodings._network",
            "encodings._json",
            "encodings.direct",
            "encodings.lsystem",
            "encodings.cellular",
            "encodings.cppn",
            "encodings",
        ),
        uses=("core", "blueprint"),
        peers=True,
    ),
    Layer("body", ("morphology", "diversity"), uses=("core", "course", "blueprint")),
    Layer(
        "model",
        ("mjcf", "_model_cache", "export"),
        uses=("core", "bindings", "files", "course", "blueprint", "body"),
        peers=True,
        mujoco=True,
    ),
    # below the model and the evaluation, beside them: stepping a compiled model needs no MJCF
    # the episode's step loop, and the same loop in C (rem2d_mj._c_loop) that it runs where it can
    Layer("simulation", ("_c_loop", "simulation"), uses=("core", "bindings"), peers=True, mujoco=True),
    Layer("fitness", ("fitness",), uses=("core", "simulation")),
    Layer(
        "evaluation",
        ("evaluation", "creature_file", "render"),
        uses=("core", "bindings", "files", "course", "blueprint", "body", "model", "simulation", "fitness"),
        peers=True,
        mujoco=True,
    ),
    # optional: a population on MuJoCo Warp (the warp extra), grouped by structure; nothing imports it
    Layer(
        "batched",
        ("_warp_kernels", "batched"),
        uses=("core", "bindings", "blueprint", "body", "model", "simulation", "fitness", "evaluation"),
        peers=True,
        mujoco=True,
    ),
    Layer(
        "environment",
        ("env",),
        uses=("core", "bindings", "files", "course", "blueprint", "body", "model", "simulation", "fitness",
              "evaluation"),
        mujoco=True,
    ),
    Layer(
        "backends",
        (
            "parallel.base",
            "parallel.ledger",
            "parallel.chunking",
            "parallel.serial",
            "parallel.pool",
            "parallel.process",
            "parallel.dask",
            "parallel.factory",
            "parallel",
        ),
        uses=("core",),
        peers=True,
    ),
    Layer("store", ("store",), uses=("core", "files"), mujoco=True),  # MuJoCo: its version, in run.json
    Layer("presets", ("evolution.presets",), uses=("core",)),
    Layer(
        "configuration",
        ("config", "genome_file", "schema"),
        uses=("core", "files", "course", "blueprint", "genome", "simulation", "evaluation", "presets"),
        peers=True,
    ),
    # the run skeleton (evolution.run) and the protocol its strategies keep (evolution.strategy)
    Layer(
        "skeleton",
        ("evolution._progress", "evolution._worker", "evolution.toolbox", "evolution.strategy",
         "evolution.run"),
        uses=("core", "files", "blueprint", "genome", "body", "evaluation", "fitness", "backends", "store",
              "presets", "configuration"),
        peers=True,
    ),
    # the optimisers plug into the skeleton and never import each other
    Layer(
        "optimisers",
        ("evolution.loop", "evolution.map_elites"),
        uses=("core", "files", "blueprint", "genome", "body", "evaluation", "fitness", "backends", "store",
              "presets", "configuration", "skeleton"),
    ),
    # starting, resuming and finishing runs (evolution.driver picks the optimiser), sweeps, the CLI
    Layer(
        "runs",
        ("evolution.driver", "evolution.sweep", "evolution", "evolution.cli"),
        uses=("core", "files", "blueprint", "genome", "evaluation", "backends", "store", "presets",
              "configuration", "skeleton", "optimisers"),
        peers=True,
    ),
    Layer(
        "analysis",
        (
            "analysis._plotting",
            "analysis.stats",
            "analysis.runs",
            "analysis.comparison",
            "analysis.curves",
            "analysis.heatmaps",
            "analysis.hybrid",
            "analysis.qd",
            "analysis.trees",
            "analysis.media",
            "analysis.patterns",
            "analysis.report",
            "analysis",
            "analysis.cli",
        ),
        uses=(
            "core", "files", "blueprint", "genome", "body", "evaluation", "store", "presets", "configuration"
        ),
        peers=True,
    ),
    # the public API re-exported at the top; no module of the package imports it but the command line
    Layer(
        "api",
        ("",),
        uses=("core", "bindings", "files", "course", "blueprint", "genome", "body", "model", "simulation",
              "fitness", "evaluation", "configuration"),
    ),
    Layer(
        "command line",
        ("cli",),
        uses=("core", "bindings", "files", "course", "blueprint", "genome", "body", "model", "simulation",
              "fitness", "evaluation", "configuration", "runs", "analysis", "api"),
    ),
)

# Imports allowed against the layers for the time being, each with the issue that removes it; none
# today (the EA and MAP-Elites imported each other until both became strategies of evolution/run.py)
KNOWN_EXCEPTIONS: frozenset[tuple[str, str]] = frozenset()


def _full(relative: str) -> str:
    """``"parallel.base"`` -> ``"rem2d_mj.parallel.base"``; ``""`` -> ``"rem2d_mj"``."""
    return f"{ROOT}.{relative}" if relative else ROOT


def _path(module: str) -> Path:
    """The source file of a module of the package."""
    parts = module.split(".")[1:]
    path = PACKAGE.joinpath(*parts).with_suffix(".py") if parts else PACKAGE / "__init__.py"
    return path if path.exists() else PACKAGE.joinpath(*parts, "__init__.py")


MODULES = sorted(
    ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in PACKAGE.rglob("*.py")
)
LAYER_OF = {_full(module): layer for layer in LAYERS for module in layer.modules}
RANK = {layer.name: rank for rank, layer in enumerate(LAYERS)}


def _layer(module: str) -> Layer:
    """The layer of ``module``; a module without one fails the test that asks, with the fix."""
    if module not in LAYER_OF:
        pytest.fail(f"{module}: no layer; add it to LAYERS in tests/test_architecture.py")
    return LAYER_OF[module]


def _package(module: str) -> str:
    """The package a module belongs to (a package's ``__init__`` belongs to the package itself)."""
    return module if _path(module).name == "__init__.py" else module.rpartition(".")[0]


@cache
def _imports(module: str) -> tuple[frozenset[str], frozenset[str]]:
    """The package's modules that ``module`` imports, and the top-level names of the others."""
    path = _path(module)
    inside: set[str] = set()
    outside: set[str] = set()

    def add(name: str) -> None:
        if name != ROOT and not name.startswith(ROOT + "."):
            outside.add(name.partition(".")[0])
            return
        while name not in MODULES:  # rem2d_mj.parallel.Backend -> rem2d_mj.parallel
            name = name.rpartition(".")[0]
        if name != module:
            inside.add(name)

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package, one level up per extra dot
                anchor = _package(module).split(".")
                base = ".".join([*anchor[: len(anchor) - node.level + 1], *([base] if base else [])])
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                add(submodule if submodule in MODULES else base)
    return frozenset(inside), frozenset(outside)


def _graph() -> dict[str, frozenset[str]]:
    """The package's import graph: each module and the package's modules it imports."""
    return {module: _imports(module)[0] for module in MODULES}


@pytest.mark.parametrize("module", MODULES)
def test_every_module_imports(module: str) -> None:
    importlib.import_module(module)


def test_every_module_has_one_layer() -> None:
    listed = [_full(module) for layer in LAYERS for module in layer.modules]
    missing = sorted(set(MODULES) - set(listed))
    assert not missing, (
        f"{', '.join(missing)}: no layer; add each to LAYERS in tests/test_architecture.py, on the layer "
        "whose concept it belongs to (its imports must be on layers that layer uses)"
    )
    twice = sorted({module for module in listed if listed.count(module) > 1})
    assert not twice, f"{', '.join(twice)}: on more than one layer of LAYERS"
    stale = sorted(set(listed) - set(MODULES))
    assert not stale, f"{', '.join(stale)}: in LAYERS but not in the package; remove them"


def test_layers_use_only_lower_layers() -> None:
    assert len(RANK) == len(LAYERS), "two layers share a name"
    for rank, layer in enumerate(LAYERS):
        for used in layer.uses:
            assert used in RANK, f"layer {layer.name!r} uses {used!r}, which is no layer"
            assert RANK[used] < rank, (
                f"layer {layer.name!r} (rank {rank}) uses {used!r} (rank {RANK[used]}), not below it"
            )


@pytest.mark.parametrize("module", MODULES)
def test_imports_follow_the_layers(module: str) -> None:
    layer = _layer(module)
    bad = []
    for imported in sorted(_imports(module)[0]):
        other = _layer(imported)
        if other.name in layer.uses or (module, imported) in KNOWN_EXCEPTIONS:
            continue
        if other is layer and layer.peers and _package(module) == _package(imported):
            continue
        bad.append(f"{imported} (layer {other.name!r}, rank {RANK[other.name]})")
    assert not bad, (
        f"{module} (layer {layer.name!r}, rank {RANK[layer.name]}) imports {', '.join(bad)}; "
        f"it may import the layers {', '.join(layer.uses) or 'none'}"
        + (" and same-package peers" if layer.peers else "")
    )


@pytest.mark.parametrize("module", MODULES)
def test_only_mujoco_layers_import_mujoco(module: str) -> None:
    layer = _layer(module)
    assert layer.mujoco or "mujoco" not in _imports(
        module
    )[1], f"{module} (layer {layer.name!r}) imports mujoco"


def test_the_import_graph_has_no_cycle() -> None:
    graph = {
        module: imports - {b for a, b in KNOWN_EXCEPTIONS if a == module} for module,
        imports in _graph().items()
    }
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            cycle = path[path.index(module) :] + [module]
            pytest.fail(f"import cycle: {' -> '.join(cycle)}")
        if module in done:
            return
        for imported in sorted(graph[module]):
            visit(imported, [*path, module])
        done.add(module)

    for module in MODULES:
        visit(module, [])


def test_known_exceptions_still_exist() -> None:
    graph = _graph()
    gone = sorted(f"{a} -> {b}" for a, b in KNOWN_EXCEPTIONS if b not in graph.get(a, frozenset()))
    assert not gone, f"KNOWN_EXCEPTIONS lists imports that are gone: {', '.join(gone)}; delete them"


@pytest.mark.parametrize("module", MODULES)
def test_only_cli_modules_parse_argv(module: str) -> None:
    if not module.endswith("cli"):
        assert "argparse" not in _imports(module)[1], module


def test_public_api_is_sorted_and_exported() -> None:
    assert list(rem2d_mj.__all__) == sorted(rem2d_mj.__all__)
    for name in rem2d_mj.__all__:
        assert hasattr(rem2d_mj, name), name
