"""The physics settings the timestep study chose are the ones the code uses, and they are stable."""

from __future__ import annotations

import mujoco
import numpy as np

from rem2d_mj.evaluation import EvalConfig, Evaluator, prepare
from rem2d_mj.simulation import substeps_for
from rem2d_mj.terrain import generate_terrain
from tests.strategies import random_blueprint

CHOSEN_TIMESTEP = 0.02  # s: the original's Box2D step (docs/fidelity.md)
CHOSEN_SUBSTEPS = 1
MOTOR_TORQUE = 50.0  # N m
# m: Box2D's skin less its slop
# Box2D's skins: contacts are made there (and rest rem2d_skin, 0.005 m, lower)
CONTACT_MARGIN = {int(mujoco.mjtGeom.mjGEOM_BOX): 0.02, int(mujoco.mjtGeom.mjGEOM_CYLINDER): 0.01}


def test_the_scene_uses_the_chosen_settings() -> None:
    model = prepare(random_blueprint(np.random.default_rng(0), max_modules=3)).model
    assert model.opt.timestep == CHOSEN_TIMESTEP and substeps_for(model) == CHOSEN_SUBSTEPS
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert np.all(model.tendon_frictionloss == MOTOR_TORQUE)
    # "1e-6" time constants mean 2 timesteps
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_REFSAFE
    for g in range(model.ngeom):
        if model.geom(g).name.startswith("m"):
            assert model.geom_margin[g] == CONTACT_MARGIN[int(model.geom_type[g])]


def test_stability_criteria_on_a_sample() -> None:
    # the study's criteria: no flagged evaluation, no module centre below the ground, no blow-up
    terrain = generate_terrain()
    rng = np.random.default_rng(99)
    ev = Evaluator(EvalConfig())
    worst = {"below": 0.0, "speed": 0.0}  # of the current blueprint
    for _ in range(40):
        bp = random_blueprint(rng)
        worst.update(below=0.0, speed=0.0)

        def check(step: int, d: mujoco.MjData, wall: float) -> None:
            xyz = d.xpos[2:]  # world and the wall come first
            inside = (xyz[:, 0] > terrain.x[0]) & (xyz[:, 0] < terrain.x[-1])
            ground = np.interp(xyz[inside, 0], terrain.x, terrain.z)
            if inside.any():
                worst["below"] = max(worst["below"], float((ground - xyz[inside, 2]).max()))
            worst["speed"] = max(worst["speed"], float(np.abs(d.qvel[:2]).max()))

        result = ev(bp, on_step=check)
        assert not result.flags
        assert worst["below"] < 0.05 and worst["speed"] < 50.0


def test_the_speed_flags_change_nothing() -> None:
    # the scene enables MuJoCo's sleep flag for its static-body optimisation alone (every tree of a
    # creature, its root's and its clocks', never sleeps) and disables island discovery; the
    # results are those with MuJoCo's defaults for both
    sleep, island = int(mujoco.mjtEnableBit.mjENBL_SLEEP), int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
    rng = np.random.default_rng(5)
    for _ in range(12):
        bp = random_blueprint(rng)
        on = prepare(bp).model
        assert on.opt.enableflags & sleep and on.opt.disableflags & island
        assert np.all(on.tree_sleep_policy == int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER))
        off = prepare(bp).model
        off.opt.enableflags &= ~sleep
        off.opt.disableflags &= ~island
        results = []
        for model in (on, off):
            data = mujoco.MjData(model)
            for _ in range(150):
                mujoco.mj_step(model, data)
            assert not np.any(data.tree_asleep >= 0)  # no tree asleep
            results.append((data.qpos.copy(), data.qvel.copy(), data.geom_xpos.copy()))
        for a, b in zip(*results, strict=True):
            assert np.array_equal(a, b)
