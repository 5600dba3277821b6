"""rem2d-mj: evolving the body and controller of 2D modular virtual creatures in MuJoCo.

A reimplementation of the testbed of Veenstra & Glette (ALIFE 2020), "How different encodings
affect performance and diversification when evolving the morphology and control of 2D virtual
creatures". Data flows one way: genome -> encodings -> Blueprint -> morphology -> mjcf ->
simulation -> fitness -> evolution.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when it is first imported; off-screen EGL (Mesa on a CPU-only
# machine) is the default here, before any submodule imports mujoco. Set MUJOCO_GL to override.
os.environ.setdefault("MUJOCO_GL", "egl")

# gymnasium.make("rem2d_mj:Rem2d-v0") imports this package: the ids are registered here, by
# string entry points (rem2d_mj.env is imported only when an environment is made).
from rem2d_mj._registration import register_envs  # noqa: E402
from rem2d_mj._version import __version__  # noqa: E402
from rem2d_mj.blueprint import (  # noqa: E402
    DEFAULT_LIMITS,
    Blueprint,
    Limits,
    Node,
    load_blueprint,
    save_blueprint,
)
from rem2d_mj.config import RunConfig, load_config  # noqa: E402
from rem2d_mj.controller import SineController, sine_targets  # noqa: E402
from rem2d_mj.creature_file import creature_xml, write_creature  # noqa: E402
from rem2d_mj.encodings import ENCODING_NAMES, Encoding, MutationRates, get_encoding  # noqa: E402
from rem2d_mj.errors import (  # noqa: E402
    BlueprintError,
    ConfigError,
    GenomeError,
    OutputError,
    Rem2dError,
    RenderError,
    StoreError,
)
from rem2d_mj.evaluation import EvalConfig, EvaluationResult, Evaluator, evaluate, prepare  # noqa: E402
from rem2d_mj.fitness import FAILURE_FITNESS, fitness  # noqa: E402
from rem2d_mj.mjcf import build_model, build_spec  # noqa: E402
from rem2d_mj.modules import Disc, ModuleType, Rectangle, Site  # noqa: E402
from rem2d_mj.morphology import Morphology, PlacedModule, place  # noqa: E402
from rem2d_mj.servo import Servo  # noqa: E402
from rem2d_mj.simulation import SimConfig, Trajectory, simulate  # noqa: E402
from rem2d_mj.terrain import Terrain, TerrainConfig, generate_terrain  # noqa: E402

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
    "load_blueprint",
    "load_config",
    "place",
    "prepare",
    "save_blueprint",
    "simulate",
    "sine_targets",
    "write_creature",
]
