"""The control-step loop in C (rem2d_mj._c_loop) gives the Python loop's results, bit for bit."""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rem2d_mj import _c_loop
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import sine_targets_of
from rem2d_mj.encodings import ENCODING_NAMES, get_encoding
from rem2d_mj.evaluation import EvalConfig, EvaluationResult, Evaluator, Prepared, prepare, run
from rem2d_mj.impacts import FLIGHT_NUMERIC, IMPACTS_NUMERIC, MOMENTUM_NUMERIC, SKIN_NUMERIC
from rem2d_mj.mjcf import build_spec
from rem2d_mj.modules import Rectangle
from rem2d_mj.morphology import place
from rem2d_mj.simulation import SimConfig, loop_plan
from tests.strategies import blueprints, random_blueprint

HAS_COMPILER = shutil.which(os.environ.get("CC", "cc")) is not None
needs_loop = pytest.mark.skipif(
    not HAS_COMPILER or os.environ.get("REM2D_MJ_C_LOOP") == "0", reason="no C compiler, or the C loop is off"
)


@pytest.fixture
def c_loop() -> _c_loop.CLoop:
    loop = _c_loop.loop()
    assert loop is not None, "a C compiler is here, so the C loop must build"
    return loop


def _both(prepared: Callable[[], Prepared], config: EvalConfig = EvalConfig()) -> tuple[
    EvaluationResult, EvaluationResult, mujoco.MjData, mujoco.MjData
]:
    """The same creature run by the C loop and by the Python loop, each from a fresh state."""
    a = prepared()
    data_c = mujoco.MjData(a.model)
    in_c = run(a, data_c, config)
    # still on: a first-episode check that failed would have turned it off, and the rest would
    # compare the Python loop with itself
    assert _c_loop.loop() is not None, "the C loop was turned off (its first-episode check failed)"
    b = prepared()
    data_py = mujoco.MjData(b.model)
    with _c_loop.disabled():
        in_python = run(b, data_py, config)
    return in_c, in_python, data_c, data_py


def _assert_same(pair: tuple[EvaluationResult, EvaluationResult, mujoco.MjData, mujoco.MjData]) -> None:
    in_c, in_python, data_c, data_py = pair
    assert in_c == in_python
    for name in ("qpos", "qvel", "qacc_warmstart", "userdata"):
        assert getattr(data_c, name).tobytes() == getattr(data_py, name).tobytes(), name
    assert data_c.time == data_py.time


@needs_loop
def test_the_loop_is_built_and_passes_its_first_episode_check(c_loop: _c_loop.CLoop) -> None:
    Evaluator()(random_blueprint(np.random.default_rng(0)))
    assert c_loop.checked and _c_loop.loop() is c_loop and c_loop.path.exists()


@needs_loop
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bp=blueprints())
def test_random_blueprints_score_the_same_in_c_and_in_python(bp: Blueprint) -> None:
    assert _c_loop.loop() is not None
    _assert_same(_both(lambda: prepare(bp)))


@needs_loop
@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_every_encodings_creatures_score_the_same_in_c_and_in_python(encoding: str) -> None:
    enc = get_encoding(encoding)
    rng = np.random.default_rng(11)
    for _ in range(6):
        bp = enc.develop(enc.random_genome(rng))
        _assert_same(_both(lambda bp=bp: prepare(bp)))  # type: ignore[misc]


@needs_loop
@pytest.mark.parametrize(
    "config",
    [
        EvalConfig(simulation=SimConfig(timestep=0.01)),  # two physics steps per control step
        EvalConfig(simulation=SimConfig(max_steps=37)),  # truncated
        EvalConfig(simulation=SimConfig(bonus_x=5.3, wall_speed=0.0)),  # over past the bonus line
        EvalConfig(simulation=SimConfig(wall_speed=0.1)),  # caught early
    ],
    ids=["two-substeps", "truncated", "bonus-line", "fast-wall"],
)
def test_the_episodes_ends_and_substeps_are_the_same(config: EvalConfig) -> None:
    rng = np.random.default_rng(4)
    ended = set()
    for _ in range(8):
        bp = random_blueprint(rng)
        pair = _both(lambda bp=bp: prepare(bp, config), config)  # type: ignore[misc]
        _assert_same(pair)
        ended.add((pair[0].caught, pair[0].steps == config.simulation.max_steps))
    assert ended  # (each configuration ends its episodes its own way; the comparison is the test)


@needs_loop
def test_a_creature_without_joints_scores_the_same() -> None:
    lone = Blueprint((Node(Rectangle(0.76, 0.8)),))
    _assert_same(_both(lambda: prepare(lone)))


def _with_model(bp: Blueprint, change: Callable[[mujoco.MjSpec], None]) -> Callable[[], Prepared]:
    def make() -> Prepared:
        morphology = place(bp)
        spec = build_spec(morphology)
        change(spec)
        return Prepared(morphology, spec, spec.compile())

    return make


@needs_loop
@pytest.mark.parametrize(
    "change",
    [
        lambda spec: setattr(spec.numeric(IMPACTS_NUMERIC), "data", [1.0, 0.01]),  # no impact rule
        lambda spec: setattr(spec.option, "integrator", mujoco.mjtIntegrator.mjINT_EULER),
        lambda spec: setattr(spec.numeric(SKIN_NUMERIC), "data", [0.0]),  # no skin
        lambda spec: setattr(spec.numeric(MOMENTUM_NUMERIC), "data", [0.0]),  # no momentum rule
        lambda spec: (  # the flight rule of files written before the momentum rule
            setattr(spec.numeric(MOMENTUM_NUMERIC), "data", [0.0]),
            spec.add_numeric(name=FLIGHT_NUMERIC, data=[4.0]),
        ),
        lambda spec: (  # the momentum rule without the impact rule
            setattr(spec.numeric(IMPACTS_NUMERIC), "data", [1.0, 0.01]),
            setattr(spec.numeric(SKIN_NUMERIC), "data", [0.0]),
        ),
        lambda spec: (  # no skin and no rule for flights: plain mj_step with the impact rule
            setattr(spec.numeric(SKIN_NUMERIC), "data", [0.0]),
            setattr(spec.numeric(MOMENTUM_NUMERIC), "data", [0.0]),
        ),
        lambda spec: (  # never skips (so it has no skin or rule for flights, which need to)
            setattr(spec.option, "integrator", mujoco.mjtIntegrator.mjINT_RK4),
            setattr(spec.numeric(SKIN_NUMERIC), "data", [0.0]),
            setattr(spec.numeric(MOMENTUM_NUMERIC), "data", [0.0]),
        ),
    ],
    ids=["no-rule", "euler", "no-skin", "no-momentum", "flight-rule", "momentum-alone", "plain", "rk4"],
)
def test_other_models_score_the_same(change: Callable[[mujoco.MjSpec], None]) -> None:
    rng = np.random.default_rng(6)
    for _ in range(5):
        _assert_same(_both(_with_model(random_blueprint(rng), change)))


@needs_loop
def test_a_mujoco_error_in_a_step_is_flagged_at_the_same_step() -> None:
    # an arena too small for the constraints: mj_step raises MuJoCo's error (mujoco.FatalError in
    # Python); the C loop catches it as the bindings do and flags the episode the same way
    rng = np.random.default_rng(3)
    flagged = 0
    for _ in range(6):
        pair = _both(_with_model(random_blueprint(rng), lambda spec: setattr(spec, "memory", 30_000)))
        assert pair[0] == pair[1]
        flagged += pair[0].flags == ("fatal_error",)
    assert flagged


@needs_loop
def test_a_failed_first_episode_check_turns_the_loop_off_and_keeps_pythons_result(
    c_loop: _c_loop.CLoop, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    unchecked = _c_loop.CLoop(c_loop.path)
    real = unchecked.run_chunk

    def wrong(*args: object) -> bool:
        ended = real(*args)  # type: ignore[arg-type]
        args[-1][0] += 1e-9  # type: ignore[index]  # the root's x after the first step, off
        return ended

    monkeypatch.setattr(unchecked, "run_chunk", wrong)
    monkeypatch.setattr(_c_loop, "_loop", unchecked)
    bp = random_blueprint(np.random.default_rng(8))
    with caplog.at_level(logging.WARNING, logger="rem2d_mj._c_loop"):
        result = Evaluator()(bp)
    with _c_loop.disabled():
        expected = Evaluator()(bp)
    assert result == expected
    assert _c_loop.loop() is None and "C loop is off" in caplog.text


@pytest.fixture
def fresh_build(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[Path]:
    """The loader state reset and the build cache in ``tmp_path`` (both restored afterwards)."""
    monkeypatch.setenv("REM2D_MJ_CACHE", str(tmp_path))
    monkeypatch.setattr(_c_loop, "_tried", False)
    monkeypatch.setattr(_c_loop, "_loop", None)
    monkeypatch.setattr(_c_loop, "_cache_folders", lambda: [tmp_path])
    yield tmp_path


def test_without_a_compiler_evaluations_use_the_python_loop(
    fresh_build: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", str(fresh_build / "no-such-compiler"))
    assert _c_loop.loop() is None
    bp = random_blueprint(np.random.default_rng(2))
    result = Evaluator()(bp)
    with _c_loop.disabled():
        assert Evaluator()(bp) == result


def test_the_switch_turns_the_loop_off(fresh_build: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("REM2D_MJ_C_LOOP", "0")
    assert _c_loop.loop() is None and not list(fresh_build.iterdir())


@needs_loop
def test_a_build_is_written_once_and_loaded_again(fresh_build: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = _c_loop.loop()
    assert first is not None and first.path.parent == fresh_build
    built = first.path.stat().st_mtime_ns
    assert [p.name for p in fresh_build.iterdir()] == [first.path.name]  # no build folder left
    monkeypatch.setattr(_c_loop, "_tried", False)
    again = _c_loop.loop()
    assert again is not None and again.path == first.path and again.path.stat().st_mtime_ns == built


def test_a_broken_build_falls_back(fresh_build: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", shutil.which("false") or "false")  # a "compiler" that fails
    assert _c_loop.loop() is None
    assert not list(fresh_build.iterdir())


@needs_loop
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bp=blueprints())
def test_a_structures_plan_gives_the_same_results(bp: Blueprint) -> None:
    Evaluator()(random_blueprint(np.random.default_rng(0)))  # the loop's first-episode check done
    loop = _c_loop.loop()
    assert loop is not None and loop.checked
    config = EvalConfig()
    a, b = prepare(bp, config), prepare(bp, config)
    data_a, data_b = mujoco.MjData(a.model), mujoco.MjData(b.model)
    planned = run(a, data_a, config, plan=loop_plan(a.model, config.simulation))
    _assert_same((planned, run(b, data_b, config), data_a, data_b))


@needs_loop
def test_a_warning_raised_after_the_last_check_flags_the_episode_in_every_loop(c_loop: _c_loop.CLoop) -> None:
    # an episode of 5 control steps ends before the first check of the warnings (every 10 steps):
    # Episode.finish's last check, which the C loop makes too, flags it, and its last step no longer counts
    Evaluator()(random_blueprint(np.random.default_rng(0)))
    config = EvalConfig(simulation=SimConfig(max_steps=5))
    bp = random_blueprint(np.random.default_rng(2))

    def flagged(plan: bool) -> EvaluationResult:
        prepared = prepare(bp, config)
        data = mujoco.MjData(prepared.model)
        data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
        made = loop_plan(prepared.model, config.simulation) if plan else None
        return run(prepared, data, config, plan=made)

    in_c, planned = flagged(False), flagged(True)
    with _c_loop.disabled():
        in_python = flagged(False)
    assert in_python.flags == ("bad_state",) and in_python.steps == 4
    assert in_c == planned == in_python


def test_a_plan_made_under_other_rules_or_for_another_structure_is_refused() -> None:
    config = EvalConfig()
    one = prepare(Blueprint((Node(Rectangle(0.76, 0.8)),)), config)
    other = prepare(random_blueprint(np.random.default_rng(5)), config)
    assert other.model.ntendon != one.model.ntendon
    for plan in (loop_plan(one.model, SimConfig(max_steps=9)), loop_plan(other.model, config.simulation)):
        with pytest.raises(ValueError, match="plan"):
            run(one, mujoco.MjData(one.model), config, plan=plan)


@needs_loop
def test_the_c_loop_steps_without_mujocos_clock_and_puts_it_back() -> None:
    Evaluator()(random_blueprint(np.random.default_rng(0)))
    config = EvalConfig()
    prepared = prepare(random_blueprint(np.random.default_rng(8)), config)
    data = mujoco.MjData(prepared.model)
    run(prepared, data, config, plan=loop_plan(prepared.model, config.simulation))
    # (with the contacts' skin a step is mj_step's parts, so the forward pass's timer counts it)
    forward = data.timer[int(mujoco.mjtTimer.mjTIMER_FORWARD)]
    assert forward.number > 0 and forward.duration == 0.0  # stepped, the clock never read
    mujoco.mj_step(prepared.model, data)  # the bindings' clock is back
    assert forward.duration > 0.0


@needs_loop
@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(*[st.floats(-1e3, 1e3, allow_nan=False)] * 4), min_size=1, max_size=19),
    st.integers(1, 10_000),
    st.integers(1, 200),
)
def test_the_c_targets_are_numpys_byte_for_byte(rows: list[tuple[float, ...]], start: int, n: int) -> None:
    fast = _c_loop.loop()
    assert fast is not None  # (in C where the sines agree, as they do on Linux with glibc; else numpy's)
    params = np.array(rows, dtype=np.float64)
    expected = sine_targets_of(params, n, start=start)
    assert fast.sine_targets(params, n, start=start).tobytes() == expected.tobytes()


@needs_loop
def test_targets_are_numpys_where_the_sines_differ(monkeypatch: pytest.MonkeyPatch) -> None:
    fast = _c_loop.loop()
    assert fast is not None
    monkeypatch.setattr(fast, "_sine", lambda *args: None)  # a C sine that would write nothing
    assert not fast._sine_agrees()
    monkeypatch.setattr(fast, "sine_in_c", False)
    params = np.array([[1.0, 0.5, 5.0, 0.2], [0.3, -1.0, -2.0, -3.0]])
    assert fast.sine_targets(params, 50, start=7).tobytes() == sine_targets_of(params, 50, start=7).tobytes()
