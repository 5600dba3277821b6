"""rem2d-mj: evolving the body and controller of 2D modular virtual creatures in MuJoCo.

A reimplementation of the testbed of Veenstra & Glette (ALIFE 2020), "How different encodings
affect performance and diversification when evolving the morphology and control of 2D virtual
creatures". Data flows one way: genome -> encodings -> Blueprint -> morphology -> mjcf ->
simulation -> fitness -> evolution.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING, Any

# MuJoCo picks its OpenGL backend when it is first imported; off-screen EGL (Mesa on a CPU-only
# machine) is the default here, before any submodule imports mujoco. Set MUJOCO_GL to override.
os.environ.setdefault("MUJOCO_GL", "egl")


if TYPE_CHECKING:  # the names, for type checkers and editors (the same as _EXPORTS)
    from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits, Node, load_blueprint, save_blueprint
    from rem2d_mj.config import RunConfig, load_config
    from rem2d_mj.controller import SineController, sine_targets
    from rem2d_mj.creature_file import creature_xml, write_creature
    from rem2d_mj.encodings import ENCODING_NAMES, Encoding, MutationRates, get_encoding
    from rem2d_mj.errors import (
        BlueprintError,
        ConfigError,
        GenomeError,
        OutputError,
        Rem2dError,
        RenderError,
        StoreError,
    )
    from rem2d_mj.evaluation import EvalConfig, EvaluationResult, Evaluator, evaluate, prepare
    from rem2d_mj.fitness import FAILURE_FITNESS, fitness
    from rem2d_mj.impacts import Stepper, impact_rule
    from rem2d_mj.mjcf import build_model, build_spec
    from rem2d_mj.modules import Disc, ModuleType, Rectangle, Site
    from rem2d_mj.morphology import Morphology, PlacedModule, place
    from rem2d_mj.servo import Servo
    from rem2d_mj.simulation import SimConfig, Trajectory, simulate
    from rem2d_mj.terrain import Terrain, TerrainConfig, generate_terrain

_EXPORTS: dict[str, str] = {  # public name -> the module that defines it (imported on first use)
    "Blueprint": "rem2d_mj.blueprint",
    "BlueprintError": "rem2d_mj.errors",
    "build_model": "rem2d_mj.mjcf",
    "build_spec": "rem2d_mj.mjcf",
    "ConfigError": "rem2d_mj.errors",
    "creature_xml": "rem2d_mj.creature_file",
    "DEFAULT_LIMITS": "rem2d_mj.blueprint",
    "Disc": "rem2d_mj.modules",
    "Encoding": "rem2d_mj.encodings",
    "ENCODING_NAMES": "rem2d_mj.encodings",
    "EvalConfig": "rem2d_mj.evaluation",
    "evaluate": "rem2d_mj.evaluation",
    "EvaluationResult": "rem2d_mj.evaluation",
    "Evaluator": "rem2d_mj.evaluation",
    "FAILURE_FITNESS": "rem2d_mj.fitness",
    "fitness": "rem2d_mj.fitness",
    "generate_terrain": "rem2d_mj.terrain",
    "GenomeError": "rem2d_mj.errors",
    "get_encoding": "rem2d_mj.encodings",
    "Limits": "rem2d_mj.blueprint",
    "load_blueprint": "rem2d_mj.blueprint",
    "load_config": "rem2d_mj.config",
    "ModuleType": "rem2d_mj.modules",
    "Morphology": "rem2d_mj.morphology",
    "MutationRates": "rem2d_mj.encodings",
    "Node": "rem2d_mj.blueprint",
    "OutputError": "rem2d_mj.errors",
    "place": "rem2d_mj.morphology",
    "PlacedModule": "rem2d_mj.morphology",
    "prepare": "rem2d_mj.evaluation",
    "Rectangle": "rem2d_mj.modules",
    "Rem2dError": "rem2d_mj.errors",
    "RenderError": "rem2d_mj.errors",
    "RunConfig": "rem2d_mj.config",
    "save_blueprint": "rem2d_mj.blueprint",
    "Servo": "rem2d_mj.servo",
    "Stepper": "rem2d_mj.impacts",
    "impact_rule": "rem2d_mj.impacts",
    "SimConfig": "rem2d_mj.simulation",
    "simulate": "rem2d_mj.simulation",
    "sine_targets": "rem2d_mj.controller",
    "SineController": "rem2d_mj.controller",
    "Site": "rem2d_mj.modules",
    "StoreError": "rem2d_mj.errors",
    "Terrain": "rem2d_mj.terrain",
    "TerrainConfig": "rem2d_mj.terrain",
    "Trajectory": "rem2d_mj.simulation",
    "write_creature": "rem2d_mj.creature_file",
}

# gymnasium.make("rem2d_mj:Rem2d-v0") imports this package: the ids are registered here, by
# string entry points (rem2d_mj.env is imported only when an environment is made).
from rem2d_mj._registration import register_envs  # noqa: E402
from rem2d_mj._version import __version__  # noqa: E402

register_envs()

__all__ = [
    "Blueprint",
    "BlueprintError",
    "ConfigError",
    "DEFAULT_LIMITS",
    "Disc",
    "ENCODING_NAMES",
    "Encoding",
    "EvalConfig",
    "EvaluationResult",
    "Evaluator",
    "FAILURE_FITNESS",
    "GenomeError",
    "Limits",
    "ModuleType",
    "Morphology",
    "MutationRates",
    "Node",
    "OutputError",
    "PlacedModule",
    "Rectangle",
    "Rem2dError",
    "RenderError",
    "RunConfig",
    "Servo",
    "SimConfig",
    "SineController",
    "Site",
    "Stepper",
    "StoreError",
    "Terrain",
    "TerrainConfig",
    "Trajectory",
    "__version__",
    "build_model",
    "build_spec",
    "creature_xml",
    "evaluate",
    "fitness",
    "generate_terrain",
    "get_encoding",
    "impact_rule",
    "load_blueprint",
    "load_config",
    "place",
    "prepare",
    "save_blueprint",
    "simulate",
    "sine_targets",
    "write_creature",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562), so that ``import rem2d_mj`` is light.

    Reading stored runs (``rem2d_mj.store``, ``rem2d_mj.analysis``) then needs neither MuJoCo nor
    DEAP; the physics is imported by the first name that needs it.
    """
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
