"""Evaluation: the wall of death, the motionless score, determinism and robustness."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import (
    AMPLITUDE_RANGE,
    FREQUENCY_RANGE,
    OFFSET_RANGE,
    PHASE_RANGE,
    SineController,
    sine_parameters,
    sine_targets,
    sine_targets_of,
)
from rem2d_mj.evaluation import EvalConfig, Evaluator, evaluate, prepare
from rem2d_mj.fitness import FAILURE_FITNESS, fitness
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import SimConfig, Trajectory, substeps_for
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
    assert result.fitness == pytest.approx(5.0, abs=1e-9)
    # the wall (0.04 m per step from 0, a running sum: 5.0000000000000036 after 125 steps) passes
    # x = 5 after 125 steps; the landing leaves the root within 1e-11 m of 5, and that decides
    # whether the wall passes it at step 125 or 126
    assert result.steps in (125, 126)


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


def test_sine_targets_are_the_originals_unclipped() -> None:
    c = SineController(amplitude=1.0, phase=0.3, frequency=2.5, offset=1.2)
    t = sine_targets([c], 200)
    k = np.arange(1, 201)
    # 2.5 rad/s = 0.05 rad/step; past pi/2 the joint limit stops the joint
    expected = np.sin(k * 0.05 + 0.3) + 1.2
    assert np.allclose(t[:, 0], expected)
    assert t.max() > math.pi / 2


def _within(bounds: tuple[float, float]) -> st.SearchStrategy[float]:
    return st.floats(*bounds, allow_nan=False)


@given(
    st.lists(
        st.builds(SineController, _within(AMPLITUDE_RANGE), _within(PHASE_RANGE), _within(FREQUENCY_RANGE),
                  _within(OFFSET_RANGE)),
        min_size=1, max_size=19,
    ),
    st.integers(1, 10_000),
    st.integers(1, 200),
)
def test_the_targets_are_the_sine_expression_bit_for_bit(
    controllers: list[SineController], start: int, n: int
) -> None:
    params = sine_parameters(controllers)
    t = (np.arange(start, start + n, dtype=np.float64) * 0.02)[:, None]
    expected = params[:, 0] * np.sin(t * params[:, 2] + params[:, 1]) + params[:, 3]
    assert sine_targets_of(params, n, start=start).tobytes() == expected.tobytes()


def test_servo_is_the_originals_velocity_motor() -> None:
    # a light module in zero gravity: each control step it turns at exactly 1.9 (target - angle)
    # rad/s, the speed the step started with (as Box2D's motor), and it settles on the target
    bp = Blueprint((Node(Rectangle(1.0, 1.0)), Node(Rectangle(0.5, 0.5), parent=0, site=Site.TOP)))
    model = prepare(bp).model
    model.opt.gravity[:] = 0
    data = mujoco.MjData(model)
    servo = Servo.of(model)
    for _ in range(5):
        q = float(servo.angles(data)[0])
        servo.drive(data, np.array([1.0]))
        mujoco.mj_step(model, data, nstep=substeps_for(model))
        assert float(servo.angles(data)[0]) - q == pytest.approx(1.9 * (1.0 - q) * 0.02, rel=1e-3)
    for _ in range(150):
        servo.drive(data, np.array([1.0]))
        mujoco.mj_step(model, data, nstep=substeps_for(model))
    assert float(servo.angles(data)[0]) == pytest.approx(1.0, abs=5e-3)  # time constant 1 / 1.9 s


def test_servo_torque_is_limited_to_50_newton_metres() -> None:
    # an anchored root turning a long arm fast: the motor saturates at its 50 N m limit, so the arm
    # gains 50 N m x 0.02 s of angular momentum per step instead of the commanded speed
    arm = Blueprint(
        (
            Node(Rectangle(1.0, 1.0)),
        ) + tuple(Node(Rectangle(1.0, 1.0), parent=i, site=Site.TOP) for i in range(4))
    )
    model = prepare(arm).model
    model.opt.gravity[:] = 0
    root = model.body("m0").id
    model.body_mass[root], model.body_inertia[root] = 1e9, 1e9  # an anchor
    mujoco.mj_setConst(model, mujoco.MjData(model))
    data = mujoco.MjData(model)
    servo = Servo.of(model)
    servo.drive(data, np.array([1.5, 0.0, 0.0, 0.0]))
    mujoco.mj_step(model, data)
    torque = data.qfrc_constraint[servo.clock_dof]
    assert abs(torque[0]) == pytest.approx(50.0, rel=1e-3)
    assert np.all(np.abs(torque) <= 50.0 * (1 + 1e-6))
    hinge = model.jnt_dofadr[model.joint("m1_hinge").id]
    assert 0 < data.qvel[hinge] < 0.1 * 1.9 * 1.5  # far below the commanded 2.85 rad/s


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
    # absurd gravity blows the state up; the evaluation ends flagged with the failure fitness
    # instead of raising
    from rem2d_mj.evaluation import prepare, run

    cfg = EvalConfig()
    heavy = Blueprint(
        (Node(Rectangle(1.0, 1.0)),)
        + tuple(
            Node(Disc(0.25), SineController(1.0, 0.0, 5.0, 0.0), parent=i, site=Site.TOP) for i in range(7)
        )
    )
    prepared = prepare(heavy, cfg)
    model = prepared.model
    model.opt.gravity[2] = -1e12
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


def test_a_fatal_error_outside_the_steps_is_flagged_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    def fatal(*args: object) -> None:
        raise mujoco.FatalError("mj_resetData: a fatal error")

    evaluator = Evaluator()
    monkeypatch.setattr(evaluator, "data_for", fatal)
    result = evaluator(WALKER)
    assert (result.fitness, result.flags, result.steps) == (FAILURE_FITNESS, ("fatal_error",), 0)
