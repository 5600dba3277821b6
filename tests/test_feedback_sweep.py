"""scripts/feedback_sweep.py: 'now' is rem2d-mj as it is, and its sub-steps scale as the safety rule."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

import rem2d_mj.impacts as impacts
from rem2d_mj import Blueprint, Node, Rectangle, _c_loop
from rem2d_mj.evaluation import prepare
from tests._scripts import load_script

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"


def test_now_scores_as_rem2d() -> None:
    script = load_script("feedback_sweep")
    rows = [json.loads(line) for line in ELITES.read_text().splitlines()[::60]]
    for row in rows:
        assert script.score(Blueprint.from_dict(row["blueprint"])) == row["rem2d_mj"]
    assert impacts.mujoco is mujoco  # the context put the module back


def test_a_sub_step_scales_direct_solrefs_and_puts_them_back() -> None:
    script = load_script("feedback_sweep")
    model = prepare(Blueprint((Node(Rectangle(1.0, 0.8)),))).model
    model.geom_solref[:] = (-200.0, -50.0)
    model.opt.timestep = 0.005  # a quarter step: k x 16, b x 4
    data, plain, unscaled = mujoco.MjData(model), mujoco.MjData(model), mujoco.MjData(model)
    for d in (data, plain, unscaled):
        d.qvel[1] = -6.0  # falling onto the ground: it lands within the 200 steps
    scaled = model.__copy__()
    scaled.geom_solref[:] = (-200.0 * 16, -50.0 * 4)
    for _ in range(200):
        script._ScaledSubsteps(0.02).mj_step(model, data)
        mujoco.mj_step(scaled, plain)
        mujoco.mj_step(model, unscaled)
    assert data.ncon > 0
    assert np.array_equal(data.qpos, plain.qpos) and np.array_equal(data.qvel, plain.qvel)
    assert not np.array_equal(data.qpos, unscaled.qpos)
    assert (model.geom_solref == (-200.0, -50.0)).all()


def test_a_lone_module_rests_with_the_scenes_own_feedback_in_direct_form() -> None:
    script = load_script("feedback_sweep")
    fitness = script.score(Blueprint((Node(Rectangle(1.0, 0.8)),)), "contacts", (-625.0, -50.0))
    assert abs(fitness - 5.0) < 1e-3


def test_the_scaled_sub_steps_take_the_python_stepper() -> None:
    # the scaling sits in impacts.Stepper's mj_step calls, which the C loop does not make
    script = load_script("feedback_sweep")
    with script.scaled_substeps():
        assert _c_loop.loop() is None
        assert isinstance(impacts.mujoco, script._ScaledSubsteps)


def test_sub_step_solref_applies_in_the_sub_steps_only_and_puts_them_back() -> None:
    script = load_script("feedback_sweep")
    model = prepare(Blueprint((Node(Rectangle(1.0, 0.8)),))).model
    own = model.geom_solref.copy()
    proxy = script._SubstepSolref((-300.0, -60.0), "geom_solref", 0.02)
    replaced = model.__copy__()
    rows = (replaced.geom_contype != 0) | (replaced.geom_conaffinity != 0)
    replaced.geom_solref[rows] = (-300.0, -60.0)
    for timestep, expect_changed in ((0.02, False), (0.005, True)):
        model.opt.timestep = replaced.opt.timestep = timestep
        data, same, other = mujoco.MjData(model), mujoco.MjData(model), mujoco.MjData(replaced)
        for d in (data, same, other):
            d.qvel[1] = -6.0  # falling onto the ground: it lands within the 200 steps
        for _ in range(200):
            proxy.mj_step(model, data)
            mujoco.mj_step(model, same)
            mujoco.mj_step(replaced, other)
        assert data.ncon > 0
        reference = other if expect_changed else same
        assert np.array_equal(data.qpos, reference.qpos) and np.array_equal(data.qvel, reference.qvel)
        assert np.array_equal(model.geom_solref, own)  # put back


def test_reverse_needs_the_original(capsys) -> None:
    script = load_script("feedback_sweep")
    assert script.main(["--reverse", "625,40"]) == 2
    assert "needs the original" in capsys.readouterr().err
