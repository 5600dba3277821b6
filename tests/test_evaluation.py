"""Evaluation: the wall of death, the motionless score, determinism and robustness."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import SineController, sine_targets
from rem2d_mj.evaluation import EvalConfig, Evaluator, evaluate
from rem2d_mj.fitness import FAILURE_FITNESS, fitness
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.simulation import SimConfig, Trajectory
from tests.strategies import random_blueprint

WALKER = Blueprint(
    (
        Node(Rectangle(0.8, 0.6), template=0),
        Node(Disc(0.35), SineController(1.0, 0.0, 5.0, 0.0), parent=0, site=Site.LEFT, template=4),
        Node(Rectangle(0.7, 0.5), SineController(1.0, 1.0, 5.0, 0.0), parent=0, site=Site.RIGHT, template=1),
    )
)


def test_motionless_root_scores_its_start_x() -> None:
    result = evaluate(Blueprint((Node(Rectangle(0.6, 1.0)),)))
    assert result.caught and not result.flags
    assert result.fitness == pytest.approx(5.0, abs=0.01)
    # the wall (0.04 m per step from 0) passes x = 5 after 125 steps
    assert result.steps == 125


def test_same_blueprint_same_fitness_bit_for_bit() -> None:
    a, b = evaluate(WALKER), evaluate(WALKER)
    assert a == b
    ev = Evaluator()
    assert ev(WALKER) == a and ev(Blueprint((Node(Rectangle()),))) != a and ev(WALKER) == a


def test_reused_data_gives_identical_results() -> None:
    rng = np.random.default_rng(3)
    bps = [random_blueprint(rng, max_modules=4) for _ in range(12)]
    ev = Evaluator()
    assert [ev(b) for b in bps] == [evaluate(b) for b in bps]


def test_sine_targets_are_the_originals_and_clipped() -> None:
    c = SineController(amplitude=1.0, phase=0.3, frequency=2.5, offset=1.2)
    t = sine_targets([c], 200)
    k = np.arange(1, 201)
    expected = np.clip(np.sin(k * 0.05 + 0.3) + 1.2, -math.pi / 2, math.pi / 2)  # 2.5 rad/s = 0.05 rad/step
    assert np.allclose(t[:, 0], expected)
    assert t.max() == pytest.approx(math.pi / 2)


def test_servo_tracks_like_the_original_velocity_motor() -> None:
    # one light module on a fixed target: speed ~ 1.9 (target - angle), settling within a second
    bp = Blueprint((Node(Rectangle(1.0, 1.0)), Node(Rectangle(0.5, 0.5), parent=0, site=Site.TOP)))
    from rem2d_mj.evaluation import prepare

    model = prepare(bp).model
    model.opt.gravity[:] = 0
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, nstep=10)
    q, qd = data.qpos[3], data.qvel[3]
    assert qd == pytest.approx(1.9 * (1.0 - q), rel=0.1)
    mujoco.mj_step(model, data, nstep=300)
    assert data.qpos[3] == pytest.approx(1.0, abs=0.02)


def test_fitness_rules() -> None:
    xs = np.array([5.0, 5.5, 6.0, 3.0])
    assert fitness(Trajectory(xs, 4, caught=True)) == 6.0  # the step the wall passed does not count
    assert fitness(Trajectory(xs[:3], 3, caught=False)) == 6.0
    assert fitness(Trajectory(xs, 4, caught=False, flags=("bad_state",))) == FAILURE_FITNESS
    far = np.array([99.0, 100.5])
    assert fitness(Trajectory(far, 2, caught=False)) == pytest.approx(100.5 + (10000 - 1) / 10000)


def test_step_cap() -> None:
    result = evaluate(WALKER, EvalConfig(simulation=SimConfig(max_steps=50)))
    assert result.steps == 50 and not result.caught


def test_numerical_trouble_is_flagged_not_raised() -> None:
    # an absurdly stiff, unclipped servo on a light tower at the coarsest timestep blows up;
    # the evaluation ends flagged with the failure fitness instead of raising
    from rem2d_mj.evaluation import prepare, run

    cfg = EvalConfig(simulation=SimConfig(timestep=0.02))
    heavy = Blueprint(
        (Node(Rectangle(1.0, 1.0)),)
        + tuple(Node(Disc(0.25), SineController(1.0, 0.0, 5.0, 0.0), parent=i, site=Site.TOP) for i in range(7))
    )
    prepared = prepare(heavy, cfg)
    model = prepared.model
    model.actuator_gainprm[:, 0] = 1e7
    model.actuator_biasprm[:, 1] = -1e7
    model.actuator_forcelimited[:] = 0
    result = run(prepared, mujoco.MjData(model), cfg)
    assert result.flags and result.flags[0] in ("exploded", "bad_state")
    assert result.fitness == FAILURE_FITNESS
    assert not evaluate(heavy).flags  # the default settings are stable


def test_500_random_blueprints_simulate_without_crash_or_nan() -> None:
    rng = np.random.default_rng(2024)
    ev = Evaluator()
    fits = []
    for _ in range(500):
        result = ev(random_blueprint(rng))
        assert not result.flags, result
        assert math.isfinite(result.fitness) and math.isfinite(result.final_x)
        fits.append(result.fitness)
    # random creatures barely move: on average they score about their start x, as in the original
    assert 4.0 < float(np.mean(fits)) < 7.0
