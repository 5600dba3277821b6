"""The batched evaluator (MuJoCo Warp, the optional ``warp`` extra) against the default path.

Skipped where ``mujoco_warp`` is not installed (CI does not install it). Warp runs on its CPU
device here, which is slow (about 20-50 ms a control step for a group of worlds, and a few minutes
to compile its kernels the first time on a machine), so the population is small: creatures of all
four encodings, each with a sibling of its structure, i.e. several creatures per structure.

The engines differ (Warp is float32 and solves its own way), so the fitness is compared within a
tolerance: ``docs/performance.md`` ("A batched path") gives what was measured.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rem2d_mj import Evaluator, SineController, load_blueprint
from rem2d_mj.batched import group_by_structure, is_available
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.evaluation import EvalConfig, Prepared, prepare, run
from rem2d_mj.impacts import FLIGHT_NUMERIC, MOMENTUM_NUMERIC, Stepper
from rem2d_mj.mjcf import build_spec
from rem2d_mj.modules import Disc, Rectangle
from rem2d_mj.morphology import place
from rem2d_mj.simulation import substeps_for
from tests._scripts import load_script

MEAN_ABS_TOLERANCE = 0.05  # m: mean |batched - default| fitness over the population
MAX_ABS_TOLERANCE = 0.5  # m: any one creature's (a chaotic gait may part further; none did here)

bench = load_script("bench_batched")
CHAIN = Path(__file__).with_name("data") / "saturated_chain.json"
ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"  # the original's, with their blueprints


def _population() -> list:
    return bench.population(8, siblings=2, seed=3)


def test_grouping_puts_siblings_together() -> None:
    blueprints = _population()
    groups = group_by_structure([place(bp) for bp in blueprints])
    assert sorted(i for members in groups.values() for i in members) == list(range(len(blueprints)))
    assert len(groups) < len(blueprints)  # siblings share their founder's structure


needs_warp = pytest.mark.skipif(not is_available(), reason="mujoco_warp (the 'warp' extra) is not installed")


@pytest.fixture(scope="module")
def batched_evaluator():
    from rem2d_mj.batched import BatchedEvaluator

    return BatchedEvaluator(device="cpu")


@needs_warp
def test_fitness_agrees_with_the_default_path(batched_evaluator) -> None:
    blueprints = _population()
    reference = [Evaluator()(bp) for bp in blueprints]
    results = batched_evaluator(blueprints)
    assert batched_evaluator.last_timing.groups < len(blueprints)
    stats = bench.agreement(reference, results)
    assert stats["mean_abs_diff"] <= MEAN_ABS_TOLERANCE, stats
    assert stats["max_abs_diff"] <= MAX_ABS_TOLERANCE, stats
    for r, b in zip(reference, results, strict=False):
        assert (b.expressed, b.culled) == (r.expressed, r.culled)
        assert b.flags == () and math.isfinite(b.fitness)
    again = batched_evaluator(blueprints)
    assert [r.fitness for r in again] == [r.fitness for r in results]  # deterministic


@needs_warp
def test_closed_loop_creatures_are_refused(batched_evaluator) -> None:
    blueprint = _population()[0]
    if len(blueprint) < 2:
        pytest.skip("the founder has no joint")
    node = blueprint.nodes[1]
    gains = SineController(node.controller.amplitude, angle_gain=0.5)
    nodes = list(blueprint.nodes)
    nodes[1] = dataclasses.replace(node, controller=gains)
    with pytest.raises(ValueError, match="closed-loop"):
        batched_evaluator([type(blueprint)(tuple(nodes), blueprint.limits)])


def test_rem2d_mj_does_not_import_warp() -> None:
    import subprocess
    import sys

    code = (
        "import sys, rem2d_mj, rem2d_mj.batched; print('warp' in sys.modules or 'mujoco_warp' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_sibling_keeps_the_tree() -> None:
    rng = np.random.default_rng(0)
    founder = _population()[0]
    child = bench.sibling(founder, rng)
    assert [(n.parent, n.site, n.module.type) for n in child.nodes] == [
        (n.parent, n.site, n.module.type) for n in founder.nodes
    ]


@needs_warp
def test_the_impact_rule_takes_the_same_landing_steps_again_as_the_default_path(batched_evaluator) -> None:
    # lone modules dropped from the start height: most land fast enough to trigger the rule; the
    # rectangles (and the discs) share a structure, so a group holds worlds that take a step
    # again and worlds that keep theirs. Warp collides the discs as spheres (batched.py says
    # why), and they rest where they fell.
    shapes = [Rectangle(0.5, 0.5), Rectangle(1.0, 0.76), Rectangle(0.75, 1.0), Disc(0.25), Disc(0.5)]
    blueprints = [Blueprint((Node(shape),)) for shape in shapes]
    expected = []
    for bp in blueprints:
        model = prepare(bp).model
        data = mujoco.MjData(model)
        stepper = Stepper(model, data, substeps_for(model))
        for _ in range(126):  # the episode's length, and more: the landings are over by then
            stepper()
        expected.append(stepper.impacts)
    results = batched_evaluator(blueprints)
    assert batched_evaluator.last_timing.groups == 2
    assert 0 in expected and sum(count > 0 for count in expected) >= 3  # both kinds of world
    assert batched_evaluator.last_impacts == expected, (batched_evaluator.last_impacts, expected)
    for result in results:
        assert abs(result.fitness - 5.0) < 1e-3 and result.flags == ()


def _contact_rows(pos: np.ndarray, margin: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The distinct contact rows (distance, margin, change of reference acceleration), rounded: the
    engines make different numbers of contact points for one contact (C's cylinder-box two, Warp's
    sphere-box one) in their own order."""
    return np.unique(np.c_[pos, margin, delta].round(4), axis=0)


@needs_warp
def test_the_skin_lowers_the_contact_rows_as_the_default_path(batched_evaluator) -> None:
    # a lone module at rest (its contacts within the skin: no position feedback) and pushed deeper
    # than its resting distance with a speed (a position term towards margin - skin): Warp's rows
    # after its forward (with the skin's callback) are MuJoCo's after apply_skin. The change of the
    # reference acceleration is compared (with less without the skin), which the skin alone makes.
    from rem2d_mj.batched import _Group, _warp
    from rem2d_mj.episode import root_joints
    from rem2d_mj.impacts import apply_skin, contact_skin

    wp, mjw, _ = _warp()
    pos_stage = int(mujoco.mjtStage.mjSTAGE_POS)
    for shape in (Rectangle(1.0, 0.76), Disc(0.5)):
        blueprint = Blueprint((Node(shape),))
        model = prepare(blueprint).model
        skin = contact_skin(model)
        assert skin > 0
        data = mujoco.MjData(model)
        stepper = Stepper(model, data, substeps_for(model))
        for _ in range(60):  # landed and at rest
            stepper()
        qpos, qvel, *_ = root_joints(model)
        group = _Group([model.__copy__()], [place(blueprint)], EvalConfig(), "cpu", None, None)
        for deeper in (0.0, 0.008):
            if deeper:  # into the ground, moving down and forward
                data.qpos[qpos[1]] -= deeper
                data.qvel[qvel[0]], data.qvel[qvel[1]] = 0.2, -0.3
            expected = []
            for s in (skin, 0.0):
                mujoco.mj_fwdPosition(model, data)
                apply_skin(data, s)
                mujoco.mj_forwardSkip(model, data, pos_stage, 0)
                first = data.ne + data.nf + data.nl
                expected.append((data.efc_pos[first:].copy(), data.efc_margin[first:].copy(),
                                 data.efc_aref[first:].copy()))
            got = []
            with wp.ScopedDevice("cpu"):
                group.data.qpos.assign(data.qpos[None].astype(np.float32))
                group.data.qvel.assign(data.qvel[None].astype(np.float32))
                for control in (group.model.callback.control, None):
                    group.model.callback.control = control
                    mjw.forward(group.model, group.data)
                    d = group.data
                    first = int(d.ne.numpy()[0] + d.nf.numpy()[0] + d.nl.numpy()[0])
                    rows = slice(first, int(d.nefc.numpy()[0]))
                    efc = d.efc
                    got.append(tuple(x.numpy()[0, rows].copy() for x in (efc.pos, efc.margin, efc.aref)))
                group.model.callback.control = group._apply_skin
            (pos, margin, aref), (_, margin0, aref0) = expected
            (wpos, wmargin, waref), (_, _, waref0) = got
            assert len(pos) and len(wpos)
            if deeper:  # below the resting distance: that is the margin
                assert np.all(pos < margin0 - skin)
                np.testing.assert_allclose(margin, margin0 - skin)
            else:  # within the skin: the margin is the distance (no position feedback)
                assert np.all(pos > margin0 - skin)
                np.testing.assert_array_equal(margin, pos)
            cpu = _contact_rows(pos, margin, aref - aref0)
            warp = _contact_rows(wpos, wmargin, waref - waref0)
            np.testing.assert_allclose(warp, cpu, atol=2e-4)


# -- the momentum rule, and the flight rule of older files


def _chain_model(flight: int | None = None) -> tuple[Prepared, mujoco.MjModel]:
    """The saturated chain with the scene's momentum rule, or (``flight``) with the flight rule of
    files written before it instead (``rem2d_flight = [flight]``, the momentum rule off; 1: no rule
    for steps in flight against a limit)."""
    morphology = place(load_blueprint(CHAIN))
    spec = build_spec(morphology)
    if flight is not None:
        spec.numeric(MOMENTUM_NUMERIC).data = [0.0]
        spec.add_numeric(name=FLIGHT_NUMERIC, data=[float(flight)])
    model = spec.compile()
    return Prepared(morphology, spec, model), model


def _python_loop_counts(prepared: Prepared, monkeypatch: pytest.MonkeyPatch) -> tuple[float, int, int]:
    """The default path's fitness of a creature and its ``Stepper``'s flights and impacts (the
    Python loop, which a hook selects, takes the episode with a Stepper; the C loop counts alike)."""
    from rem2d_mj import simulation

    made: list[Stepper] = []

    class Counted(Stepper):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

    with monkeypatch.context() as patched:
        patched.setattr(simulation, "Stepper", Counted)
        result = run(prepared, mujoco.MjData(prepared.model), EvalConfig(), on_step=lambda *_: None)
    (stepper,) = made
    return result.fitness, stepper.flights, stepper.impacts


@needs_warp
def test_a_saturated_chain_flies_with_the_momentum_rule_as_on_the_default_path(
    batched_evaluator, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a chain of 19 discs whose joints press on their limits: with the momentum rule the default
    # path scores it 3.38 m, without a rule for its flights (as the batched path did before it had
    # one) 12.15 m; the batched path takes the same steps by the rule, and lands within one of them
    # by the impact rule (a flight and an impact)
    chain = load_blueprint(CHAIN)
    reference = Evaluator()(chain)
    assert abs(reference.fitness - 3.3775) < 1e-3
    expected = _python_loop_counts(prepare(chain), monkeypatch)
    assert expected[0] == reference.fitness and expected[1] > 0 and expected[2] > 0
    (result,) = batched_evaluator([chain])
    assert abs(result.fitness - reference.fitness) <= MAX_ABS_TOLERANCE, (result.fitness, reference.fitness)
    assert result.flags == () and result.steps == reference.steps
    counts = (batched_evaluator.last_flights[0], batched_evaluator.last_impacts[0])
    assert counts == expected[1:], (counts, expected)


@needs_warp
def test_a_saturated_chain_of_an_older_file_flies_with_its_flight_rule(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a model that carries rem2d_flight = [4] instead takes the chain's steps in flight against a
    # limit as 4 sub-steps (3.72 m on the default path), as the batched path does for it
    from rem2d_mj.batched import BatchedEvaluator

    prepared, model = _chain_model(flight=4)
    expected = _python_loop_counts(prepared, monkeypatch)
    assert abs(expected[0] - 3.72) < 0.01 and expected[1] > 0
    evaluator = BatchedEvaluator(device="cpu")
    monkeypatch.setattr(evaluator, "_model", lambda morphology: model.__copy__())
    (result,) = evaluator([load_blueprint(CHAIN)])
    assert abs(result.fitness - expected[0]) <= MAX_ABS_TOLERANCE, (result.fitness, expected[0])
    assert result.flags == ()
    assert (evaluator.last_flights[0], evaluator.last_impacts[0]) == expected[1:]


_Steps = list[tuple[dict[str, np.ndarray], int, int, np.ndarray, np.ndarray]]


def _episode_steps(blueprint: Blueprint, n: int) -> tuple[Prepared, _Steps]:
    """The first ``n`` physics steps of a creature's episode on the default path (driven by its
    servo, taken by a ``Stepper``): per step, its start's state (``_Group._STATE``), the flights
    and impacts it counted and the qpos and qvel it ended with."""
    from rem2d_mj.batched import _Group
    from rem2d_mj.servo import Servo

    prepared = prepare(blueprint)
    model = prepared.model
    assert substeps_for(model) == 1
    data = mujoco.MjData(model)
    stepper = Stepper(model, data)
    drive = Servo.of(model).driver(data)
    targets = prepared.targets(1, n)
    steps = []
    for k in range(n):
        drive(targets[k])
        start = {name: getattr(data, name).copy() for name in _Group._STATE}
        flights, impacts = stepper.flights, stepper.impacts
        stepper()
        counts = (stepper.flights - flights, stepper.impacts - impacts)
        steps.append((start, *counts, data.qpos.copy(), data.qvel.copy()))
    return prepared, steps


@needs_warp
@pytest.mark.parametrize("elite", [63, 128])  # a CE and a CPPN creature that hop
def test_every_step_counts_the_rules_as_the_default_path(elite: int) -> None:
    # the first 160 steps of an original elite's episode, each a world of one group from its start's
    # state: one batched step takes each by the rules Stepper took it by (in flight against a limit
    # and kept, in flight and landed within the step (63's step 130), too deep, neither), and the
    # steps in flight end where Stepper's do (whole episodes part by the engines' contacts, which
    # moves a borderline trigger by a step: their counts are compared on the chain alone)
    from rem2d_mj.batched import _Group, _warp

    wp = _warp()[0]
    blueprint = Blueprint.from_dict(json.loads(ELITES.read_text().splitlines()[elite])["blueprint"])
    prepared, steps = _episode_steps(blueprint, 160)
    expected = [(flights, impacts) for _, flights, impacts, _, _ in steps]
    assert sum(f for f, _ in expected) >= 10 and sum(i for _, i in expected) >= 3
    n = len(steps)
    models = [prepared.model.__copy__() for _ in steps]
    group = _Group(models, [prepared.morphology] * n, EvalConfig(), "cpu", None, None)
    with wp.ScopedDevice("cpu"):
        for name in _Group._STATE:
            values = np.stack([start[name] for start, *_ in steps])
            getattr(group.data, name).assign(values.astype(np.float32))
        group._physics_step()
        qpos, qvel = group.data.qpos.numpy(), group.data.qvel.numpy()
    got = list(zip(group.flights.numpy().tolist(), group.impacts.numpy().tolist(), strict=True))
    assert got == expected
    kept = [w for w, (flights, impacts) in enumerate(expected) if flights and not impacts]
    np.testing.assert_allclose(qpos[kept], np.stack([steps[w][3] for w in kept]), atol=1e-5)
    np.testing.assert_allclose(qvel[kept], np.stack([steps[w][4] for w in kept]), atol=1e-3)


@needs_warp
@pytest.mark.parametrize("flight", [None, 4, 2, 1])  # the momentum rule; the flight rule: the impact
# rule's sub-steps (one pass), its own; no rule for steps in flight against a limit
def test_a_step_in_flight_against_a_limit_is_taken_by_the_models_rule(flight: int | None) -> None:
    # four worlds of the chain take one physics step: one in flight with its joints pressed past
    # their limits, the same falling into the ground within the step, one falling fast into the
    # ground from its start pose (the impact rule's) and one in flight at its start pose (no joint
    # at a limit). Each ends where the default path's Stepper takes it from the same state, with
    # the same rule counts: from a plain step, the momentum rule changes the flying chain's root
    # speeds by up to 0.9 m/s (rad/s) and the flight rule's sub-steps its joints' by up to 8; the
    # engines part by 1e-4 there and by 2e-3 where the chain lands in sub-steps.
    from rem2d_mj.batched import _Group, _warp
    from rem2d_mj.impacts import _STATE

    wp = _warp()[0]
    prepared, model = _chain_model(flight)
    clocks = model.jnt_dofadr[model.wrap_objid[model.tendon_adr + 1]]
    flying, landing, falling, start = (mujoco.MjData(model) for _ in range(4))
    stepper = Stepper(model, flying)
    for _ in range(16):  # every joint driven to its upper limit: in flight against them by then
        flying.qvel[clocks] = 5.0
        stepper()
    flying.qvel[clocks] = 5.0
    mujoco.mj_copyData(landing, model, flying)
    landing.qpos[1] -= 1.1  # the root's z: just above the ground, falling fast
    landing.qvel[1] = -4.0
    falling.qpos[1] -= 1.5
    falling.qvel[1] = -4.0
    worlds = (flying, landing, falling, start)
    expected = []
    for data in worlds:
        mujoco.mj_fwdPosition(model, data)
        copy = mujoco.MjData(model)
        state = np.empty(mujoco.mj_stateSize(model, _STATE))
        mujoco.mj_getState(model, data, state, _STATE)
        mujoco.mj_setState(model, copy, state, _STATE)
        stepper = Stepper(model, copy)
        stepper()
        expected.append((stepper.flights, stepper.impacts, copy.qpos.copy(), copy.qvel.copy()))
    assert not flying.ncon and flying.nl > 0 and not landing.ncon and not start.ncon and not start.nl
    ruled = flight is None or flight > 1
    landed = (1, 1) if flight is None else (int(ruled), int(not ruled))  # the flight rule's are unchecked
    assert [e[:2] for e in expected] == [(int(ruled), 0), landed, (0, 1), (0, 0)]
    models = [model.__copy__() for _ in worlds]
    group = _Group(models, [prepared.morphology] * len(worlds), EvalConfig(), "cpu", None, None)
    assert group.momentum == (flight is None)
    with wp.ScopedDevice("cpu"):
        for name in _Group._STATE:
            values = np.stack([getattr(data, name) for data in worlds])
            getattr(group.data, name).assign(values.astype(np.float32))
        group._physics_step()
        qpos, qvel = group.data.qpos.numpy(), group.data.qvel.numpy()
    for w, (_, _, cpu_qpos, cpu_qvel) in enumerate(expected):
        np.testing.assert_allclose(qpos[w], cpu_qpos, atol=1e-4)
        np.testing.assert_allclose(qvel[w], cpu_qvel, atol=5e-3 if w == 1 else 2e-3)
    assert list(zip(group.flights.numpy(), group.impacts.numpy(), strict=True)) == [e[:2] for e in expected]
