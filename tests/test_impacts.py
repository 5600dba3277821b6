"""The impact rule (a physics step that drives a module deep into the ground is taken again in
sub-steps), the contacts' skin and the momentum rule (a step in flight against a joint limit keeps
the creature's momentum), and the flight rule before it (such a step taken in sub-steps)."""

from __future__ import annotations

import importlib.util
import json
from functools import cache
from pathlib import Path
from types import ModuleType

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings

from rem2d_mj import EvalConfig, SimConfig, load_blueprint
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.evaluation import Prepared, prepare, run
from rem2d_mj.impacts import (
    FLIGHT_NUMERIC,
    IMPACTS_NUMERIC,
    MOMENTUM_NUMERIC,
    SKIN_NUMERIC,
    Stepper,
    apply_skin,
    contact_skin,
    creature_momentum,
    flight_rule,
    impact_rule,
    momentum_rule,
)
from rem2d_mj.mjcf import build_spec
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import place
from tests.strategies import blueprints

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"
REPLAY = Path(__file__).resolve().parent.parent / "docs" / "examples" / "replay_mjcf.py"
STATE = mujoco.mjtState.mjSTATE_INTEGRATION
CONTACT = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)  # and above: contact rows


@cache
def _replay_example() -> ModuleType:
    """``docs/examples/replay_mjcf.py``: the rule as plainly as it can be written, with plain MuJoCo."""
    spec = importlib.util.spec_from_file_location("replay_mjcf", REPLAY)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reference_step(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> str | None:
    """One physics step of the model's rules as the replay example takes it; the rule that took it
    ("flight", "impact", "landed": a flight taken again by the impact rule) or None."""
    substeps, depth = impact_rule(model)
    example = _replay_example()
    skin, flight, creature = contact_skin(model), flight_rule(model), example.creature_of(model)
    rule: str | None = example.physics_step(model, data, substeps, depth, skin, flight, creature, state)
    return rule


def _drive(model: mujoco.MjModel, data: mujoco.MjData, k: int) -> None:
    """Some motor commands that make creatures move (the clocks' speeds)."""
    clocks = model.jnt_dofadr[model.wrap_objid[model.tendon_adr + 1]]
    data.qvel[clocks] = 5.0 * np.sin(0.2 * k + np.arange(len(clocks)))


def _lone_disc_with(numeric: str, values: list[float]) -> mujoco.MjModel:
    """A lone disc's model with the scene's custom numeric ``numeric`` set to ``values``."""
    spec = prepare(Blueprint((Node(Disc(0.3)),))).spec
    assert spec is not None
    spec.numeric(numeric).data = values
    return spec.compile()


def _elite(index: int) -> Blueprint:
    return Blueprint.from_dict(json.loads(ELITES.read_text().splitlines()[index])["blueprint"])


def test_the_scene_carries_the_rule() -> None:
    model = prepare(Blueprint((Node(Rectangle(1.0, 0.8)),))).model
    assert impact_rule(model) == (4, 0.01)


def test_the_scene_carries_box2ds_skins() -> None:
    # contacts are made at Box2D's skins (0.02 m for a box, 0.01 m for a disc) and rest 0.005 m lower
    model = prepare(Blueprint((Node(Rectangle(1.0, 0.8)), Node(Disc(0.3), parent=0, site=Site.TOP)))).model
    modules = model.geom_contype == 2
    box, disc = modules & (model.geom_type == mujoco.mjtGeom.mjGEOM_BOX), modules & (
        model.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER
    )
    assert (model.geom_margin[box] == 0.02).all() and (model.geom_margin[disc] == 0.01).all()
    assert contact_skin(model) == 0.005


def _set_numeric(model: mujoco.MjModel, name: str, value: float) -> None:
    """Set the first value of the model's custom numeric ``name``."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    model.numeric_data[model.numeric_adr[index]] = value


def _no_skin(model: mujoco.MjModel) -> None:
    """Set the model's contact skin to 0 (the margin is then the resting distance)."""
    _set_numeric(model, SKIN_NUMERIC, 0)


def _module_above_ground(shape: Rectangle | Disc, height: float) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    """A lone module at rest with its lowest point ``height`` above the flat start (at z 5)."""
    model = prepare(Blueprint((Node(shape),))).model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    root = int(model.jnt_bodyid[0])
    half = shape.height / 2 if isinstance(shape, Rectangle) else shape.radius
    data.qpos[1] += 5.0 + height - (data.xpos[root][2] - half)
    return model, data, root


def _height(model: mujoco.MjModel, data: mujoco.MjData, root: int, half: float) -> float:
    mujoco.mj_kinematics(model, data)
    return float(data.xpos[root][2] - half - 5.0)


@pytest.mark.parametrize("shape", [Rectangle(1.0, 0.8), Disc(0.4)], ids=["box", "disc"])
def test_a_module_within_its_skin_stays_and_one_below_it_is_pushed_to_rest(shape: Rectangle | Disc) -> None:
    # as Box2D's contacts: within the skin a contact only stops the approach (no push up, no sinking
    # to rest), below the resting distance it pushes back to it
    half = shape.height / 2 if isinstance(shape, Rectangle) else shape.radius
    rest = 0.015 if isinstance(shape, Rectangle) else 0.005
    for start, end in ((rest + 0.003, rest + 0.003), (rest - 0.004, rest)):
        model, data, root = _module_above_ground(shape, start)
        stepper = Stepper(model, data)
        for _ in range(100):
            stepper()
        assert data.ncon > 0 and abs(_height(model, data, root, half) - end) < 1e-4, (start, end)
    # without the skin the first one sinks to its (then) resting distance, the margin
    model, data, root = _module_above_ground(shape, rest + 0.003)
    _no_skin(model)
    model.geom_margin[model.geom_contype == 2] = rest
    model.body_margin[model.body_margin > 0] = rest  # the compiler's per-body copy of the margin
    stepper = Stepper(model, data)
    for _ in range(100):
        stepper()
    assert abs(_height(model, data, root, half) - rest) < 1e-4


def test_the_skin_leaves_a_row_within_it_no_position_feedback() -> None:
    model, data, _ = _module_above_ground(Rectangle(1.0, 0.8), 0.017)
    mujoco.mj_fwdPosition(model, data)
    rows = slice(data.ne + data.nf + data.nl, data.nefc)
    pos, margin = data.efc_pos[rows].copy(), data.efc_margin[rows].copy()
    assert len(pos) and (margin == 0.02).all()
    apply_skin(data, 0.005)
    assert np.array_equal(data.efc_margin[rows], np.maximum(margin - 0.005, pos))
    assert np.array_equal(data.efc_margin[rows], pos)  # all within the skin: their own distance


@pytest.mark.parametrize("values", [[-0.001], [float("nan")], [0.005, 0.0]])
def test_a_malformed_skin_is_refused(values: list[float]) -> None:
    with pytest.raises(ValueError, match=SKIN_NUMERIC):
        contact_skin(_lone_disc_with(SKIN_NUMERIC, values))


@settings(max_examples=15, deadline=None)
@given(blueprints(max_modules=10))
def test_the_stepper_is_the_plain_rule_bit_for_bit(bp: Blueprint) -> None:
    # the stepper reuses the position stage it computed after a step; that must change nothing
    model = prepare(bp).model
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    stepper, state = Stepper(model, a), np.empty(mujoco.mj_stateSize(model, STATE))
    redone, flights = 0, 0
    for k in range(150):
        _drive(model, a, k)
        _drive(model, b, k)
        stepper()
        # the stepper reads the contacts' rows as the last ones (MuJoCo's order)
        rows = a.ne + a.nf + a.nl
        assert (a.efc_type[:rows] < CONTACT).all() and (a.efc_type[rows : a.nefc] >= CONTACT).all()
        rule = reference_step(model, b, state)
        redone, flights = redone + (rule in ("impact", "landed")), flights + (rule in ("flight", "landed"))
        assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel), k
    assert stepper.impacts == redone and stepper.flights == flights


def test_a_landing_is_taken_in_sub_steps_and_changes_the_trajectory() -> None:
    # a creature dropped from the start height lands deep within one 0.02 s step
    model = prepare(_elite(40)).model
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    stepper = Stepper(model, a)
    for k in range(100):
        _drive(model, a, k)
        _drive(model, b, k)
        stepper()
        mujoco.mj_step(model, b)
    assert stepper.impacts >= 1
    assert not np.array_equal(a.qpos, b.qpos)


def test_without_the_rules_and_the_skin_the_stepper_is_mj_step() -> None:
    model = prepare(_elite(3)).model
    _set_numeric(model, IMPACTS_NUMERIC, 1.0)  # substeps 1: off
    _set_numeric(model, MOMENTUM_NUMERIC, 0.0)
    _no_skin(model)
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    stepper = Stepper(model, a, nstep=2)
    assert not stepper.active
    for k in range(60):
        _drive(model, a, k)
        _drive(model, b, k)
        stepper()
        mujoco.mj_step(model, b, 2)
    assert np.array_equal(a.qpos, b.qpos) and stepper.impacts == 0


def test_state_written_between_calls_is_stepped_from() -> None:
    # a reset (new time) makes the stepper recompute the position stage instead of reusing it
    model = prepare(_elite(7)).model
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    stepper, state = Stepper(model, a), np.empty(mujoco.mj_stateSize(model, STATE))
    for k in range(30):
        _drive(model, a, k)
        stepper()
    mujoco.mj_resetData(model, a)
    for k in range(40):
        _drive(model, a, k)
        _drive(model, b, k)
        stepper()
        reference_step(model, b, state)
    assert np.array_equal(a.qpos, b.qpos)


@pytest.mark.parametrize("values", [[0.0, 0.01], [2.5, 0.01], [4.0, -0.1], [4.0, float("nan")]])
def test_a_malformed_rule_is_refused(values: list[float]) -> None:
    with pytest.raises(ValueError, match=IMPACTS_NUMERIC):
        impact_rule(_lone_disc_with(IMPACTS_NUMERIC, values))


def test_the_depth_check_on_plain_floats_is_numpys() -> None:
    from rem2d_mj.impacts import _too_deep

    rng = np.random.default_rng(0)
    for _ in range(2000):
        n = int(rng.integers(0, 30))
        first = int(rng.integers(0, n + 1))
        pos = rng.normal(0.0, 0.02, n)
        margin = rng.choice([0.0, 0.005, 0.015], n)
        if n and rng.random() < 0.3:  # on the edge: exactly depth below the margin
            pos[-1] = margin[-1] - 0.01
        expected = bool((pos[first:] < margin[first:] - 0.01).any())
        assert _too_deep(pos.tolist(), margin.tolist(), first, 0.01) == expected


def test_a_skin_on_a_model_whose_stages_it_cannot_enter_is_refused() -> None:
    # RK4 recomputes the position stage inside its integration, where the skin cannot be applied
    spec = prepare(Blueprint((Node(Disc(0.3)),))).spec
    assert spec is not None
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model = spec.compile()
    with pytest.raises(ValueError, match=SKIN_NUMERIC):
        Stepper(model, mujoco.MjData(model))


# -- the momentum rule (and the flight rule before it)

CHAIN = Path(__file__).with_name("data") / "saturated_chain.json"


def test_the_scene_carries_the_momentum_rule() -> None:
    model = prepare(Blueprint((Node(Rectangle(1.0, 0.8)),))).model
    assert momentum_rule(model) and flight_rule(model) == 1


@pytest.mark.parametrize("values", [[2.0], [0.5], [1.0, 1.0], [float("nan")]])
def test_a_malformed_momentum_rule_is_refused(values: list[float]) -> None:
    with pytest.raises(ValueError, match=MOMENTUM_NUMERIC):
        momentum_rule(_lone_disc_with(MOMENTUM_NUMERIC, values))


@pytest.mark.parametrize("values", [[0.0], [2.5], [4.0, 1.0], [float("nan")]])
def test_a_malformed_flight_rule_is_refused(values: list[float]) -> None:
    with pytest.raises(ValueError, match=FLIGHT_NUMERIC):
        flight_rule(_with_flight_rule(values))


def _with_flight_rule(values: list[float], momentum: float = 0.0) -> mujoco.MjModel:
    """A lone disc's model with the flight rule of files written before the momentum rule."""
    spec = prepare(Blueprint((Node(Disc(0.3)),))).spec
    assert spec is not None
    spec.numeric(MOMENTUM_NUMERIC).data = [momentum]
    spec.add_numeric(name=FLIGHT_NUMERIC, data=values)
    return spec.compile()


def test_a_model_with_both_rules_for_flights_is_refused() -> None:
    model = _with_flight_rule([4.0], momentum=1.0)
    with pytest.raises(ValueError, match="not both"):
        Stepper(model, mujoco.MjData(model))


def _chain(timestep: float, momentum: float, flight: float | None = None) -> float:
    config = EvalConfig(simulation=SimConfig(timestep=timestep))
    morphology = place(load_blueprint(CHAIN))
    spec = build_spec(morphology, timestep=timestep)
    spec.numeric(MOMENTUM_NUMERIC).data = [momentum]
    if flight is not None:
        spec.add_numeric(name=FLIGHT_NUMERIC, data=[flight])
    prepared = Prepared(morphology, spec, spec.compile())
    return run(prepared, mujoco.MjData(prepared.model), config).fitness


def test_a_chain_turning_against_its_limits_flies_as_in_the_original() -> None:
    # a CE creature of 19 discs whose joints press on their limits (offsets of 2.8 rad): Box2D
    # scores it 3.18 m at 0.02 s and 3.09 m at a quarter step; MuJoCo's 0.02 s step without a rule
    # flies it to 12.15 m, its quarter step to 3.52 m; the flight rule's sub-steps to 3.72 m
    with_rule, without = _chain(0.02, 1.0), _chain(0.02, 0.0)
    assert abs(with_rule - 3.18) < 0.1 * 3.18
    assert without > 3 * 3.18
    assert abs(_chain(0.02, 0.0, flight=4.0) - 3.72) < 0.01  # the flight rule, for older files


def _flying_chain() -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    model = prepare(load_blueprint(CHAIN)).model
    return model, mujoco.MjData(model), model.jnt_dofadr[model.wrap_objid[model.tendon_adr + 1]]


def test_the_rule_takes_only_steps_in_flight_against_a_limit() -> None:
    model, data, clocks = _flying_chain()
    stepper = Stepper(model, data)
    taken = []
    for _ in range(150):
        data.qvel[clocks] = 5.0  # every joint driven to its upper limit
        mujoco.mj_fwdPosition(model, data)
        in_flight_at_a_limit = not data.ncon and data.nl > 0
        before = stepper.flights
        stepper()
        taken.append((in_flight_at_a_limit, stepper.flights - before))
    assert all(n == int(flag) for flag, n in taken)
    assert 0 < sum(n for _, n in taken) < len(taken)  # some steps, not all
    # a lone module has no joint limit: never
    model = prepare(Blueprint((Node(Disc(0.3)),))).model
    stepper = Stepper(model, mujoco.MjData(model))
    for _ in range(100):
        stepper()
    assert stepper.flights == 0


def test_a_flight_against_a_limit_keeps_the_momentum_box2d_keeps() -> None:
    # in flight the creature's centre of mass gains gravity's step and its angular momentum about
    # the centre of mass stays; without the rule MuJoCo's step adds momentum to a turning chain
    model, data, clocks = _flying_chain()
    root = int(model.jnt_bodyid[model.joint("root_rot").id])
    stepper, gz, h = Stepper(model, data), float(model.opt.gravity[2]), model.opt.timestep
    checked = 0
    for _ in range(40):
        data.qvel[clocks] = 5.0
        mujoco.mj_forward(model, data)
        before = creature_momentum(model, data, root)
        flights, impacts = stepper.flights, stepper.impacts
        stepper()
        if stepper.flights > flights and stepper.impacts == impacts:  # a flight step, not a landing
            mujoco.mj_forward(model, data)
            after = creature_momentum(model, data, root)
            assert after == pytest.approx((before[0], before[1] + gz * h, before[2]), abs=1e-9)
            checked += 1
    assert checked >= 10
