"""The C-level fast paths change nothing but speed: same models, same physics, same results."""

from __future__ import annotations

import sys
from collections import OrderedDict

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from rem2d_mj import Evaluator, evaluate
from rem2d_mj._libmujoco import AVAILABLE, compile_into, sizes, timers_off
from rem2d_mj.mjcf import build_spec
from rem2d_mj.morphology import place
from tests.strategies import blueprints, random_blueprint


def _saved(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="checked on the Linux wheel")
def test_fast_paths_are_available_on_linux() -> None:
    assert AVAILABLE


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blueprints())
def test_compile_into_a_reused_wrapper_is_the_compiled_model(blueprint) -> None:
    spec = build_spec(place(blueprint))
    pool: OrderedDict[bytes, mujoco.MjModel] = OrderedDict()
    first = compile_into(spec, pool)
    assert list(pool) == [sizes(first)]
    # a second, different spec of the same sizes overwrites the wrapper; compiling the first
    # spec into it again must give back exactly the first model
    other = build_spec(place(blueprint))
    other.option.timestep = 0.005
    assert compile_into(other, pool) is first and first.opt.timestep == 0.005
    again = compile_into(spec, pool)
    assert again is first
    assert _saved(again) == _saved(spec.compile())


def test_compile_into_adds_one_wrapper_per_size() -> None:
    rng = np.random.default_rng(3)
    pool: OrderedDict[bytes, mujoco.MjModel] = OrderedDict()
    specs = [build_spec(place(random_blueprint(rng))) for _ in range(30)]
    for spec in specs:
        model = compile_into(spec, pool)
        assert _saved(model) == _saved(spec.compile())
    assert len(pool) == len({sizes(spec.compile()) for spec in specs})


def test_compile_errors_are_the_bindings_errors() -> None:
    spec = mujoco.MjSpec.from_string(
        "<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    actuator = spec.add_actuator()
    actuator.target, actuator.trntype = "no_such_joint", mujoco.mjtTrn.mjTRN_JOINT
    with pytest.raises(ValueError):
        spec.compile()
    with pytest.raises(ValueError):
        compile_into(spec, OrderedDict())


def test_timers_off_stops_the_timers_and_nothing_else() -> None:
    spec = build_spec(place(random_blueprint(np.random.default_rng(0))))
    model = spec.compile()
    quiet, timed = mujoco.MjData(model), mujoco.MjData(model)
    with timers_off():
        mujoco.mj_step(model, quiet, 50)
    mujoco.mj_step(model, timed, 50)
    assert quiet.timer[mujoco.mjtTimer.mjTIMER_STEP].number == 50
    if AVAILABLE:
        assert quiet.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0.0
    assert timed.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0  # back on after the block
    np.testing.assert_array_equal(quiet.qpos, timed.qpos)
    np.testing.assert_array_equal(quiet.qvel, timed.qvel)


def test_evaluator_with_reused_models_equals_fresh_evaluations() -> None:
    rng = np.random.default_rng(7)
    creatures = [random_blueprint(rng) for _ in range(40)]
    evaluator = Evaluator()
    reused = [evaluator(bp) for bp in creatures + creatures[::-1]]
    fresh = [evaluate(bp) for bp in creatures + creatures[::-1]]
    assert reused == fresh


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")
def test_evaluator_fixes_the_mmap_threshold_on_linux() -> None:
    from rem2d_mj.evaluation import _fixed_mmap_threshold

    Evaluator()
    assert _fixed_mmap_threshold()
