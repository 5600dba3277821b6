"""The "lanes" alternative to rem2d_mj.batched, measured on plain MuJoCo (a study, not a test).

A population as lanes of one world: every creature's bodies, clocks and motor tendons in one
model on one copy of the ground. Modules collide only with the ground (contype 2 / conaffinity 1
against the ground's 1 / 2), so the creatures share the same space without touching each other.
Each lane is run under the default episode rules (its own wall of death, its own end; a lane
that has ended keeps moving with the rest, unrecorded) and scored with ``rem2d_mj.fitness``.

Reports, for lane worlds of each ``--lanes`` size: the stepping time per lane-control-step
(ended lanes included, as they keep costing) against bare one-by-one stepping of the same
creatures for their own numbers of steps (``scripts/bench.py``'s bare loop), alternated
``--repeats`` times, and how far the lane fitness is from each creature's own (the constraint
problem is solved for the whole world at once, so lanes change each other's results).

Usage: python scripts/lanes_study.py [--population 40] [--lanes 1 5 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from xml.etree import ElementTree

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench import bare_seconds, developed, small_set
from bench_batched import agreement

from rem2d_mj import Blueprint, EvalConfig, EvaluationResult, Evaluator
from rem2d_mj._libmujoco import timers_off
from rem2d_mj.evaluation import Prepared, prepare
from rem2d_mj.fitness import fitness
from rem2d_mj.mjcf import to_xml
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import SimConfig, Trajectory, substeps_for

LANE_MEMORY = "16M"  # the arena of the lane world (one creature's scene uses 512K)


def lane_xml(prepared: list[Prepared]) -> str:
    """One MJCF of the scene with every creature of ``prepared``, lane ``j``'s names prefixed ``l{j}_``."""
    root: ElementTree.Element | None = None
    for j, p in enumerate(prepared):
        assert p.spec is not None
        tree = ElementTree.fromstring(to_xml(p.spec))
        creature = [
            b for b in tree.find("worldbody") if b.tag == "body" and b.get("name", "").startswith("m")
        ]
        tendons = list(tree.find("tendon")) if tree.find("tendon") is not None else []
        for element in [e for top in creature + tendons for e in top.iter()]:
            for attr in ("name", "joint"):  # the elements' names and the tendons' joints
                value = element.get(attr)
                if value is not None:
                    element.set(attr, f"l{j}_{value}")
        if root is None:
            root = tree
            world = root.find("worldbody")
            for body in creature:
                world.remove(body)
            if root.find("tendon") is not None:
                root.remove(root.find("tendon"))
            ElementTree.SubElement(root, "tendon")
            root.find("size").set("memory", LANE_MEMORY)
        root.find("worldbody").extend(creature)
        root.find("tendon").extend(tendons)
    assert root is not None
    root.find("size").set("nuserdata", str(sum(len(p.controllers) for p in prepared)))
    return ElementTree.tostring(root, encoding="unicode")


def run_lanes(blueprints: list[Blueprint], config: EvalConfig) -> tuple[list[EvaluationResult], float, int]:
    """Evaluate ``blueprints`` as lanes of one world: results, seconds stepping, control steps."""
    prepared = [prepare(bp, config) for bp in blueprints]
    model = mujoco.MjModel.from_xml_string(lane_xml(prepared))
    data = mujoco.MjData(model)
    sim = config.simulation
    servo, substeps = Servo.of(model), substeps_for(model)
    root_x = [
        model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"l{j}_root_x")]
        for j in range(len(prepared))
    ]
    x0 = np.array([p.morphology.modules[0].x for p in prepared])
    targets = [p.targets(1, sim.max_steps) for p in prepared]
    n = len(prepared)
    xs = np.zeros((n, sim.max_steps))
    steps = np.zeros(n, dtype=int)
    caught = np.zeros(n, dtype=bool)
    done = np.zeros(n, dtype=bool)
    drive = servo.driver(data)
    step = 0
    with timers_off():
        started = time.perf_counter()
        step = _lane_loop(model, data, drive, substeps, targets, root_x, x0, xs, steps, caught, done, sim)
        seconds = time.perf_counter() - started
    steps[~done] = step
    results = []
    for j, p in enumerate(prepared):
        trajectory = Trajectory(xs[j, : steps[j]].copy(), int(steps[j]), bool(caught[j]))
        results.append(
            EvaluationResult(
                fitness(trajectory, sim),
                int(steps[j]),
                float(xs[j, steps[j] - 1]),
                bool(caught[j]),
                (),
                p.morphology.expressed,
                p.morphology.culled,
            )
        )
    return results, seconds, step


def _lane_loop(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    drive: Callable[[np.ndarray], None],
    substeps: int,
    targets: list[np.ndarray],
    root_x: list[int],
    x0: np.ndarray,
    xs: np.ndarray,
    steps: np.ndarray,
    caught: np.ndarray,
    done: np.ndarray,
    sim: SimConfig,
) -> int:
    """Step the lane world until every lane has ended; the last control step."""
    wall = 0.0
    step = 0
    for step in range(1, sim.max_steps + 1):
        drive(np.concatenate([t[step - 1] for t in targets]))
        mujoco.mj_step(model, data, substeps)
        wall += sim.wall_speed
        for j in np.flatnonzero(~done):
            x = x0[j] + data.qpos[root_x[j]]
            xs[j, step - 1] = x
            if wall > x or x < 0.0:  # caught, as in rem2d_mj.episode
                caught[j], steps[j], done[j] = True, step, True
            elif x > sim.bonus_x:
                steps[j], done[j] = step, True
        if done.all():
            break
    return step


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--population", type=int, default=40)
    parser.add_argument("--lanes", type=int, nargs="+", default=[1, 5, 20], help="creatures per lane world")
    parser.add_argument("--repeats", type=int, default=3, help="alternated repetitions (medians reported)")
    args = parser.parse_args(argv)
    config = EvalConfig()
    blueprints = developed(small_set(-(-args.population // 4)))[: args.population]
    evaluator = Evaluator(config)
    reference = [evaluator(bp) for bp in blueprints]
    prepared = [prepare(bp, config) for bp in blueprints]
    models = [p.model for p in prepared]
    targets = [p.targets(1, r.steps) for p, r in zip(prepared, reference, strict=False)]
    creature_steps = sum(r.steps for r in reference)
    bare: list[float] = []
    lanes: dict[int, list[float]] = {k: [] for k in args.lanes}
    lane_results: dict[int, list[EvaluationResult]] = {}
    for _ in range(args.repeats):
        bare.append(bare_seconds(models, targets, [r.steps for r in reference]) / creature_steps)
        for k in args.lanes:
            results, seconds, world_steps = [], 0.0, 0
            for start in range(0, len(blueprints), k):
                part = blueprints[start : start + k]
                out, s, steps = run_lanes(part, config)
                results += out
                seconds += s
                world_steps += steps * len(part)
            lanes[k].append(seconds / world_steps)
            lane_results[k] = results
    print(
        f"population {len(blueprints)} ({creature_steps} creature-control-steps), medians of {args.repeats}"
    )
    print(f"one by one, bare stepping: {1e6 * statistics.median(bare):.1f} us per creature-control-step")
    for k in args.lanes:
        stats = agreement(reference, lane_results[k])
        identical = np.mean(
            [a.fitness == b.fitness for a, b in zip(reference, lane_results[k], strict=False)]
        )
        print(
            f"{k} per world: {1e6 * statistics.median(lanes[k]):.1f} us per lane-control-step "
            f"(ended lanes included), "
            f"{statistics.median(b / t for b, t in zip(bare, lanes[k], strict=False)):.2f}x bare; "
            f"fitness vs one by one: mean |diff| {stats['mean_abs_diff']:.2g}, "
            f"max {stats['max_abs_diff']:.2g}, identical "
            f"{identical:.0%}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
