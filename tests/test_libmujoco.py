"""The C-level fast paths change nothing but speed: same models, same physics, same results."""

from __future__ import annotations

import subprocess
import sys
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from rem2d_mj import Blueprint, Evaluator, _libmujoco, evaluate
from rem2d_mj._libmujoco import available, compile_into, fix_mmap_threshold, sizes, timers_off
from rem2d_mj.mjcf import build_spec
from rem2d_mj.morphology import place
from tests.strategies import blueprints, random_blueprint

ROOT = Path(__file__).parents[1]


def _saved(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="checked on the Linux wheel")
def test_fast_paths_are_available_on_linux() -> None:
    assert available()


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
    if available():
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
    Evaluator()
    assert fix_mmap_threshold()


# ways the fast paths can go missing: a private member of the bindings renamed, or no library found
BREAKAGES = [f"{owner}.{name}" for owner, name in _libmujoco.PRIVATE_MEMBERS] + ["no-library"]
CREATURES = 12


@contextmanager
def _broken(breakage: str) -> Iterator[None]:
    """The fast paths as a MuJoCo release without one of their private members would leave them."""
    try:
        with pytest.MonkeyPatch.context() as patch:
            if breakage == "no-library":
                patch.setattr(_libmujoco, "_library_paths", list)
            else:
                owner, name = breakage.split(".")
                patch.delattr(getattr(mujoco, owner), name)
            _libmujoco._fast.cache_clear()  # the check runs again at the next use, with the member gone
            yield
    finally:
        _libmujoco._fast.cache_clear()  # and again once the member is back


def _creatures() -> list[Blueprint]:
    rng = np.random.default_rng(11)
    creatures = [random_blueprint(rng) for _ in range(CREATURES)]
    return creatures + creatures[:4]  # seen structures: the model cache's path, when there is one


def _results(creatures: list[Blueprint]) -> list[tuple[str, ...]]:
    """Each creature's evaluation by an Evaluator and (the first three) alone, numbers as exact hex."""
    evaluator = Evaluator()
    results = [evaluator(bp) for bp in creatures] + [evaluate(bp) for bp in creatures[:3]]
    return [(r.fitness.hex(), r.final_x.hex(), str(r.steps), str(r.flags), str(r.caught)) for r in results]


@lru_cache(maxsize=1)
def _with_fast_paths() -> list[tuple[str, ...]]:
    assert available()
    return _results(_creatures())


@pytest.mark.parametrize("breakage", BREAKAGES)
def test_without_a_private_binding_the_plain_bindings_give_identical_results(breakage: str) -> None:
    expected = _with_fast_paths()
    creatures = _creatures()
    spec = build_spec(place(creatures[0]))
    with _broken(breakage):
        assert not available()
        assert _results(creatures) == expected  # bit for bit
        assert Evaluator().model_cache is None and sizes(spec.compile()) is None
        pool: OrderedDict[bytes, mujoco.MjModel] = OrderedDict()
        assert _saved(compile_into(spec, pool)) == _saved(spec.compile()) and not pool
        model = spec.compile()
        data = mujoco.MjData(model)
        with timers_off():  # the timers stay on
            mujoco.mj_step(model, data)
        assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0
    assert available()


def test_import_survives_renamed_private_bindings() -> None:
    removed = "; ".join(f"del mujoco.{owner}.{name}" for owner, name in _libmujoco.PRIVATE_MEMBERS)
    code = (
        f"import mujoco; {removed}\n"
        "import numpy as np, rem2d_mj\n"
        "from rem2d_mj._libmujoco import available\n"
        "from tests.strategies import random_blueprint\n"
        "print(available(), rem2d_mj.Evaluator()(random_blueprint(np.random.default_rng(5))).fitness.hex())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    expected = evaluate(random_blueprint(np.random.default_rng(5))).fitness.hex()
    assert done.stdout.split() == ["False", expected]


def test_importing_does_not_run_the_check() -> None:
    code = "import rem2d_mj, rem2d_mj._libmujoco as f; print(f._fast.cache_info().currsize)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.split() == ["0"]
