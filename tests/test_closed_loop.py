"""Closed-loop controllers: sensory feedback gains on the sine generator (beyond the paper)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rem2d_mj import simulation
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.cli import main
from rem2d_mj.config import EAConfig, RunConfig, load_config
from rem2d_mj.controller import SineController, sine_targets
from rem2d_mj.encodings import ENCODING_NAMES, MutationRates, get_encoding
from rem2d_mj.encodings.templates import mutate_controller, random_controller
from rem2d_mj.errors import BlueprintError, ConfigError, RenderError
from rem2d_mj.evaluation import EvalConfig, Evaluator, evaluate, prepare
from rem2d_mj.evolution import evolve
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.simulation import SimConfig, simulate
from rem2d_mj.store import read_run_info

SHORT = EvalConfig(simulation=SimConfig(max_steps=200))
WALKER = Blueprint(
    (
        Node(Rectangle(0.8, 0.6), template=0),
        Node(Disc(0.35), SineController(1.0, 0.0, 5.0, 0.0), parent=0, site=Site.LEFT, template=4),
        Node(Rectangle(0.7, 0.5), SineController(1.0, 1.0, 5.0, 0.0), parent=0, site=Site.RIGHT, template=1),
    )
)
GAINS = ((0.4, -0.3, 0.5), (-0.6, 0.7, -0.2))
# digests of a random genome and 25 mutations per encoding, computed before feedback gains existed
OPEN_LOOP_DIGESTS = {"direct": "186d7632fcf3d172", "lsystem": "e818decf43ec07b6",
                     "cppn": "5ad25efbc5345c04", "ce": "80118d4e0c44ee11"}


def _with_gains(blueprint: Blueprint, gains: tuple[tuple[float, float, float], ...]) -> Blueprint:
    nodes = [blueprint[0]] + [
        replace(node, controller=node.controller.with_gains(g)) for node,
        g in zip(blueprint.nodes[1:], gains, strict=True)
    ]
    return Blueprint(tuple(nodes), blueprint.limits)


def _stream_digest(name: str, **options: bool) -> str:
    encoding = get_encoding(name, **options)  # type: ignore[arg-type]
    rng = np.random.default_rng(12)
    genome = encoding.random_genome(rng)
    out = [encoding.to_json(genome)]
    for _ in range(25):
        genome = encoding.mutate(genome, MutationRates(0.3, 0.3, 0.2), rng)
        out.append(encoding.to_json(genome))
    out.append(encoding.develop(genome).to_dict())
    return hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest()[:16]


# --- open loop is the paper's, bit for bit ----------------------------------------------------------


@pytest.mark.parametrize("name", ENCODING_NAMES)
def test_open_loop_encodings_keep_their_genomes_and_random_streams(name: str) -> None:
    assert _stream_digest(name) == OPEN_LOOP_DIGESTS[name]
    assert _stream_digest(name, closed_loop=False) == OPEN_LOOP_DIGESTS[name]
    assert _stream_digest(name, closed_loop=True) != OPEN_LOOP_DIGESTS[name]


def test_open_loop_blueprints_take_the_precomputed_path(monkeypatch: pytest.MonkeyPatch) -> None:
    assert prepare(WALKER).gains is None
    expected = evaluate(WALKER, SHORT)

    def no_feedback(*args: object) -> None:
        raise AssertionError("an open-loop creature reached the closed-loop path")

    monkeypatch.setattr(simulation, "_Feedback", no_feedback)
    assert evaluate(WALKER, SHORT) == expected
    with pytest.raises(AssertionError, match="closed-loop path"):
        evaluate(_with_gains(WALKER, GAINS), SHORT)


def test_zero_gains_on_the_closed_loop_path_are_bit_identical_to_open_loop() -> None:
    # sensing (mj_kinematics, mj_collision) never changes the dynamics
    prepared = prepare(WALKER)
    model, root = prepared.model, prepared.morphology.modules[0]
    config = SimConfig(max_steps=300, wall_speed=0.0)
    open_loop = simulate(model, mujoco.MjData(model), prepared.targets, config, root_x0=root.x)

    def sine(start: int, n: int) -> np.ndarray:
        return sine_targets(prepared.controllers, n, start=start)

    zero = np.zeros((len(prepared.controllers), 3))
    closed = simulate(model, mujoco.MjData(model), sine, config, root_x0=root.x, gains=zero)
    assert closed.steps == open_loop.steps == 300
    assert np.array_equal(closed.root_x, open_loop.root_x)


def test_open_loop_json_is_unchanged_and_gains_round_trip() -> None:
    assert all(
        set(
            n["controller"]
        ) == {"amplitude", "phase", "frequency", "offset"} for n in WALKER.to_dict()["nodes"]
    )
    closed = _with_gains(WALKER, ((0.0, 0.25, 0.0), GAINS[1]))
    nodes = closed.to_dict()["nodes"]
    assert nodes[1]["controller"]["contact_gain"] == 0.25 and "angle_gain" not in nodes[1]["controller"]
    again = Blueprint.from_json(closed.to_json())
    assert again == closed and again.nodes[2].controller.gains == GAINS[1]
    assert hash(Blueprint.from_json(WALKER.to_json())) == hash(WALKER)
    bad = closed.to_dict()
    bad["nodes"][1]["controller"]["orientation_gain"] = 1.5
    with pytest.raises(
        BlueprintError, match=r"^blueprint.nodes\[1\].controller.orientation_gain: 1.5 is outside"
    ):
        Blueprint.from_dict(bad)
    bad["nodes"][1]["controller"] = {
        **bad["nodes"][1]["controller"], "orientation_gain": 0.0, "contact_gian": 1
    }
    with pytest.raises(BlueprintError, match="did you mean 'contact_gain'"):
        Blueprint.from_dict(bad)


# --- closed loop ---------------------------------------------------------------------------------


def test_non_zero_gains_change_the_trajectory_deterministically() -> None:
    closed = _with_gains(WALKER, GAINS)
    result = evaluate(closed, SHORT)
    assert not result.flags
    assert result != evaluate(WALKER, SHORT)
    assert evaluate(closed, SHORT) == result
    ev = Evaluator(SHORT)
    assert [ev(b) for b in (closed, WALKER, closed)] == [result, evaluate(WALKER, SHORT), result]


def test_contact_feedback_reacts_to_ground_contact() -> None:
    # a still joint (no sine) whose disc lands on the ground: the target is 0.8 rad exactly while it touches
    still = SineController(amplitude=0.0, phase=0.0, frequency=0.0, offset=0.0, contact_gain=0.8)
    bp = Blueprint((Node(Rectangle(0.8, 0.6), template=0), Node(Disc(0.35), still, parent=0, site=Site.LEFT)))
    targets: list[float] = []
    evaluate(bp, SHORT, on_step=lambda k, d, wall: targets.append(float(d.userdata[0])))
    assert set(targets) == {0.0, 0.8}
    assert targets[0] == 0.0  # built in the air
    landed = targets.index(0.8)
    assert 5 < landed < 60


def test_the_law_reads_the_state_before_each_control_step() -> None:
    closed = _with_gains(WALKER, GAINS)
    prepared = prepare(closed)
    model = prepared.model
    hinges = [model.joint(f"m{m.index}_hinge").qposadr[0] for m in prepared.morphology.modules[1:]]
    geoms = [model.geom(f"m{m.index}_geom").id for m in prepared.morphology.modules[1:]]
    ground = {i for i in range(model.ngeom) if model.geom(i).name.startswith("terrain_")}
    root_rot = model.joint("root_rot").qposadr[0]

    def sense(d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, float]:
        """The state's sensors; contact from the list the last physics substep found."""
        pairs = [set(g) for g in d.contact.geom.tolist()]
        touching = np.array([float(any(g in p and p & ground for p in pairs)) for g in geoms])
        return d.qpos[hinges].copy(), touching, math.remainder(float(d.qpos[root_rot]), 2 * math.pi)

    build_pose = mujoco.MjData(model)
    mujoco.mj_forward(model, build_pose)
    sensed = [sense(build_pose)]
    ctrl: list[np.ndarray] = []

    def record(k: int, d: mujoco.MjData, wall: float) -> None:
        ctrl.append(d.userdata[: len(hinges)].copy())
        sensed.append(sense(d))

    evaluate(closed, SHORT, on_step=record)
    sine = sine_targets(prepared.controllers, len(ctrl))
    gains = np.array(GAINS)
    for k, applied in enumerate(ctrl):
        q, c, theta = sensed[k]
        law = sine[k] + gains[:, 0] * q + gains[:, 1] * c + gains[:, 2] * theta
        np.testing.assert_allclose(applied, law, rtol=0, atol=1e-12)
    contacts = np.array([s[1] for s in sensed])
    assert contacts.min() == 0.0 and contacts.max() == 1.0  # the contact sense was exercised
    assert max(abs(s[2]) for s in sensed) > 0.01  # and so was the root's orientation


def test_render_and_hooks_see_the_same_closed_loop_run(tmp_path: Path) -> None:
    from rem2d_mj.render import VideoConfig, render_video

    closed = _with_gains(WALKER, GAINS)
    expected = evaluate(closed, SHORT)
    model = prepare(closed).model
    # a hook that refreshes the contact list cannot change what the joints sensed
    assert evaluate(closed, SHORT, on_step=lambda k, d, w: mujoco.mj_forward(model, d)) == expected
    try:
        rendered = render_video(closed, tmp_path / "c.mp4", SHORT, VideoConfig(width=64, height=48, every=50))
    except RenderError as exc:
        pytest.skip(str(exc))
    assert rendered == expected


# --- evolving the gains --------------------------------------------------------------------------


def test_closed_loop_controllers_get_and_mutate_gains_within_range() -> None:
    rng = np.random.default_rng(0)
    module = Rectangle()
    assert random_controller(
        np.random.default_rng(1), module
    ) == random_controller(np.random.default_rng(1), module)
    controllers = [random_controller(rng, module, feedback=True) for _ in range(200)]
    gains = np.array([c.gains for c in controllers])
    assert gains.min() >= -1.0 and gains.max() <= 1.0 and gains.std() > 0.4
    assert all(c.has_feedback for c in controllers)
    edge = replace(controllers[0], angle_gain=0.99, contact_gain=-0.99)
    mutated = [mutate_controller(edge, 1.0, 1.0, rng, module, feedback=True) for _ in range(100)]
    assert all(-1.0 <= g <= 1.0 for c in mutated for g in c.gains)
    assert all(c.gains != edge.gains for c in mutated)
    assert any(abs(g) == 1.0 for c in mutated for g in c.gains)  # clipped, not wrapped or rejected
    # an open-loop mutation keeps the gains as they are
    assert all(mutate_controller(edge, 1.0, 0.5, rng, module).gains == edge.gains for _ in range(20))


@pytest.mark.parametrize("name", ENCODING_NAMES)
def test_every_encoding_evolves_gains_when_closed_loop(name: str) -> None:
    encoding = get_encoding(name, closed_loop=True)
    rng = np.random.default_rng(5)
    genome = encoding.random_genome(rng)
    for _ in range(50):  # mutate until the creature has joints
        genome = encoding.mutate(genome, MutationRates(0.5, 0.5, 0.2), rng)
        if len(encoding.develop(genome)) > 1:
            break
    assert all(t.controller.has_feedback for t in genome.templates)
    blueprint = encoding.develop(genome)
    assert len(blueprint) > 1 and all(n.controller.has_feedback for n in blueprint.nodes[1:])
    if name in ("cppn", "ce", "lsystem"):  # these nodes take their gains from their template
        assert all(
            n.controller.gains == genome.templates[n.template].controller.gains for n in blueprint.nodes[1:]
        )
    assert encoding.from_json(json.loads(json.dumps(encoding.to_json(genome)))) == genome


def test_config_options_round_trip_and_are_validated(tmp_path: Path) -> None:
    config = RunConfig().replace(ea={"closed_loop": True, "lsystem_split_rate": 0.25})
    (tmp_path / "run.toml").write_text(config.to_toml())
    assert load_config(tmp_path / "run.toml") == config
    assert (RunConfig().ea.closed_loop, RunConfig().ea.lsystem_split_rate) == (False, 0.0)
    with pytest.raises(ConfigError, match=r"^config \[ea\] closed_loop: expected true or false"):
        EAConfig(closed_loop="yes")  # type: ignore[arg-type]
    with pytest.raises(
        ConfigError, match=r"^config \[ea\] lsystem_split_rate: expected a number in \[0, 1\]"
    ):
        EAConfig(lsystem_split_rate=1.5)


def test_a_short_closed_loop_evolution_run_completes(tmp_path: Path) -> None:
    config = RunConfig(encoding="lsystem", seed=3).replace(
        ea={"population": 8, "generations": 3, "closed_loop": True, "lsystem_split_rate": 0.5},
        evaluation={"backend": "serial"},
    )
    summary = evolve(config, tmp_path / "run")
    assert summary.generations == 3 and math.isfinite(summary.best_fitness)
    best = Blueprint.from_json((tmp_path / "run" / "best_blueprint.json").read_text())
    assert len(best) == 1 or any(n.controller.has_feedback for n in best.nodes[1:])
    saved = read_run_info(tmp_path / "run")["config"]["ea"]
    assert saved["closed_loop"] is True and saved["lsystem_split_rate"] == 0.5


def test_cli_flags_reach_the_run_config(tmp_path: Path) -> None:
    run = tmp_path / "cli"
    assert main(["evolve", "--encoding", "direct", "--generations", "2", "--population", "4",
                 "--backend", "serial", "--closed-loop", "--split-rate", "0.3", "--quiet",
                 "-o", str(run)]) == 0
    saved = read_run_info(run)["config"]["ea"]
    assert saved["closed_loop"] is True and saved["lsystem_split_rate"] == 0.3
    best = Blueprint.from_json((run / "best_blueprint.json").read_text())
    assert evaluate(best) == evaluate(Blueprint.from_dict(best.to_dict()))
