"""A creature as one self-contained MJCF file: the model as simulated, its controllers and the rules.

Every creature file rem2d-mj writes (``rem2d-mj evaluate --mjcf``, ``best.xml`` in a run) comes
from :func:`creature_xml`. The file is the compiled model exactly (numbers at full precision,
:func:`rem2d_mj.mjcf.to_xml`; every simulation setting in its ``<option>``), and it carries what
a plain MuJoCo program needs to replay the evaluation, as ``<custom>`` numeric data:

* ``rem2d_episode``: ``[control_dt, servo_gain, wall_speed, max_steps, bonus_x, root_x0]``: the
  control step (s), the motors' gain (1/s), the wall of death's speed (m per control step), the
  step cap, the x past which a run ends with a time bonus, and the root's x in the build pose;
* ``rem2d_impacts`` (from the scene template): ``[substeps, depth]``, the impact rule of
  :mod:`rem2d_mj.impacts`;
* ``rem2d_skin`` (from the scene template): ``[skin]``, the contacts' skin in m
  (:func:`rem2d_mj.impacts.contact_skin`);
* ``rem2d_momentum`` (from the scene template): ``[1]``, the momentum rule for steps in flight
  against a joint limit (:func:`rem2d_mj.impacts.momentum_rule`; files written before it carry
  ``rem2d_flight = [substeps]``, the flight rule, :func:`rem2d_mj.impacts.flight_rule`, and
  replay with it);
* ``m{i}_controller`` for each motor (the tendon ``m{i}_servo``): ``[amplitude, phase,
  frequency, offset]`` of its sine (rad, rad, rad/s, rad), and ``m{i}_feedback``
  ``[k_angle, k_contact, k_orientation]`` for a closed-loop joint.

``docs/examples/replay_mjcf.py`` replays such a file with ``mujoco`` and ``numpy`` only and
prints the fitness rem2d-mj reported, bit for bit (tested in ``tests/test_creature_file.py``).
A ``.mjb`` path gets MuJoCo's binary model instead (the same model; no XML parsing on load).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco

from rem2d_mj.atomic import atomic_path, write_text_atomic
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.controller import CONTROL_DT
from rem2d_mj.evaluation import EvalConfig
from rem2d_mj.mjcf import build_spec, names, to_xml
from rem2d_mj.morphology import place
from rem2d_mj.servo import SERVO_GAIN

__all__ = ["EPISODE_NUMERIC", "creature_spec", "creature_xml", "write_creature"]

EPISODE_NUMERIC = "rem2d_episode"


def creature_spec(blueprint: Blueprint, config: EvalConfig = EvalConfig()) -> mujoco.MjSpec:
    """The creature's ``MjSpec`` as it is simulated, with its controllers and the episode's rules."""
    morphology = place(blueprint)
    sim = config.simulation
    spec = build_spec(morphology, config.terrain, timestep=sim.timestep)
    root_x0 = morphology.modules[0].x
    spec.add_numeric(
        name=EPISODE_NUMERIC,
        data=[CONTROL_DT, SERVO_GAIN, sim.wall_speed, float(sim.max_steps), sim.bonus_x, root_x0]
    )
    for placed in morphology.modules[1:]:
        c = placed.node.controller
        base = names(placed.index)["body"]
        spec.add_numeric(name=f"{base}_controller", data=[c.amplitude, c.phase, c.frequency, c.offset])
        if c.has_feedback:
            spec.add_numeric(name=f"{base}_feedback", data=list(c.gains))
    return spec


def creature_xml(blueprint: Blueprint, config: EvalConfig = EvalConfig()) -> str:
    """The creature file's MJCF text."""
    return to_xml(creature_spec(blueprint, config))


def write_creature(
    path: str | os.PathLike[str], blueprint: Blueprint, config: EvalConfig = EvalConfig()
) -> None:
    """Write the creature file to ``path`` atomically: MJCF, or MuJoCo's binary model for ``.mjb``."""
    path = Path(path)
    if path.suffix.lower() == ".mjb":
        model = creature_spec(blueprint, config).compile()
        with atomic_path(path) as tmp:
            mujoco.mj_saveModel(model, str(tmp), None)
    else:
        write_text_atomic(path, creature_xml(blueprint, config))
