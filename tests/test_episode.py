"""One episode: the evaluation and the gymnasium environment end a creature's run by the same rules."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import pytest

from rem2d_mj import _c_loop
from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.controller import SineController
from rem2d_mj.env import Rem2dEnv
from rem2d_mj.episode import ROOT_JOINTS, Episode, Root
from rem2d_mj.evaluation import EvalConfig, prepare
from rem2d_mj.impacts import Stepper
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.simulation import SimConfig, simulate

# a root with a stack of seven small discs swinging fast: stable under the paper's physics
TOWER = Blueprint(
    (Node(Rectangle(1.0, 1.0)),)
    + tuple(Node(Disc(0.25), SineController(1.0, 0.0, 5.0, 0.0), parent=i, site=Site.TOP) for i in range(7))
)
CONFIG = EvalConfig(simulation=SimConfig(max_steps=400))


def _gravity(x: float, z: float) -> Callable[[mujoco.MjModel], None]:
    def provoke(model: mujoco.MjModel) -> None:
        model.opt.gravity[:] = [x, 0.0, z]

    return provoke


# absurd gravity on the compiled model (a test's own mutation), and what it provokes
PROVOCATIONS = {
    "nan-bad-state": (_gravity(0.0, -1e12), "bad_state"),  # MuJoCo resets the state: seen at step 10
    "too-fast": (_gravity(0.0, -1e9), "exploded"),  # speeds above MAX_SPEED: seen at step 10
    "root-jump-first-step": (_gravity(1e5, -10.0), "exploded"),  # the root moves 40 m in step 1
    "root-jump-later": (_gravity(1e3, -10.0), "exploded"),  # ... more than 2 m in step 6
}


def _env_episode(
    env: Rem2dEnv, targets: Callable[[int, int], np.ndarray]
) -> tuple[list[str], int, list[float]]:
    """Drive ``env`` with the blueprint's own targets: the final flags, the steps taken, the root's x
    per step."""
    env.reset()
    xs: list[float] = []
    for k in range(1, CONFIG.simulation.max_steps + 1):
        _, _, terminated, truncated, info = env.step_targets(targets(k, 1)[0])
        xs.append(info["root_x"])
        if terminated or truncated:
            return info["flags"], k, xs
    raise AssertionError("the environment's episode did not end")


def _both(
    provoke: Callable[[mujoco.MjModel], None],
) -> tuple[tuple[str, ...], int, np.ndarray, list[str], int, list[float]]:
    prepared = prepare(TOWER, CONFIG)
    provoke(prepared.model)
    trajectory = simulate(prepared.model, mujoco.MjData(prepared.model), prepared.targets, CONFIG.simulation)
    env = Rem2dEnv(TOWER, CONFIG)
    provoke(env.model)
    flags, taken, xs = _env_episode(env, prepared.targets)
    return trajectory.flags, trajectory.steps, trajectory.root_x, flags, taken, xs


@pytest.mark.parametrize("name", PROVOCATIONS)
def test_an_exploding_creature_gets_the_same_flags_from_the_env_and_simulate(name: str) -> None:
    provoke, expected = PROVOCATIONS[name]
    sim_flags, steps, root_x, env_flags, taken, xs = _both(provoke)
    assert sim_flags == (expected,)
    assert tuple(env_flags) == sim_flags
    assert taken == steps + 1  # the flagged step ends the env's episode and does not count in simulate's
    assert xs[:steps] == root_x.tolist()  # the same states, bit for bit, up to the trouble


def test_a_fatal_error_in_a_step_gets_the_same_flag_from_the_env_and_simulate(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real_step, calls = Stepper.__call__, [0]

    def failing(self: Stepper) -> None:  # the 7th control step's physics fails
        calls[0] += 1
        if calls[0] == 7:
            raise mujoco.FatalError("mj_step: a fatal error")
        real_step(self)

    monkeypatch.setattr(Stepper, "__call__", failing)
    with _c_loop.disabled():  # the Python loop, whose Stepper fails (the C loop: tests/test_c_loop.py)
        sim_flags, steps, root_x, env_flags, taken, xs = _both(lambda model: calls.__setitem__(0, 0))
    assert sim_flags == ("fatal_error",) and steps == 6
    assert tuple(env_flags) == sim_flags and taken == 7
    assert xs[:steps] == root_x.tolist()


def test_a_quiet_creature_ends_alike_caught_by_the_wall() -> None:
    sim_flags, steps, root_x, env_flags, taken, xs = _both(lambda model: None)
    assert sim_flags == () and env_flags == []
    assert taken == steps and xs == root_x.tolist()


def test_the_root_is_read_by_its_joints_names_wherever_they_are() -> None:
    # another body with a joint comes first, so the root's joints are not qpos 0, 1 and 2
    x, z, rot = ROOT_JOINTS
    xml = f"""<mujoco><worldbody>
      <body name="other" pos="0 0 1"><joint type="slide" axis="0 0 1"/><geom size=".1"/></body>
      <body name="root" pos="5 0 7">
        <joint name="{x}" type="slide" axis="1 0 0"/><joint name="{z}" type="slide" axis="0 0 1"/>
        <joint name="{rot}" axis="0 1 0"/><geom size=".2"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:] = [9.0, 0.5, -0.25, 0.75]
    data.qvel[:] = [9.0, 1.0, 2.0, 3.0]
    root = Root(model, data)
    assert (root.x0, root.z0, root.body) == (5.0, 7.0, model.body("root").id)
    assert root.position() == (5.5, 6.75) and root.angle() == 0.75 and root.velocity() == (1.0, 2.0, 3.0)
    assert Episode(model, data, SimConfig()).x == 5.5


def test_a_model_without_the_root_joints_is_a_one_line_error() -> None:
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="no joint 'root_x'"):
        Root(model, mujoco.MjData(model))
