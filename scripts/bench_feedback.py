"""Benchmark closed-loop against open-loop evaluation (not a test): ms per evaluation, us per control step.

The blueprint sets are those of ``scripts/bench.py`` (``small``: 200 random creatures, 50 per
encoding; ``large``: 10 random 20-module creatures over the whole course, wall stopped, 2,500
control steps). Each creature is evaluated three ways with one :class:`~rem2d_mj.Evaluator`:

* ``open``: as it is (open loop: the precomputed-target path);
* ``closed``: every joint given random feedback gains, uniform in [-1, 1] (a different trajectory);
* ``sensing``: the closed-loop path with all gains 0 (``simulate`` called directly), which gives
  the open-loop trajectory bit for bit, so its extra time is the cost of sensing alone.

The three are interleaved per creature and each keeps its fastest of 5 runs (1 with ``--quick``),
so a busy machine inflates the figures less.

Usage: python scripts/bench_feedback.py [--quick] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from functools import partial

import mujoco
import numpy as np
from bench import developed, large_set, small_set

from rem2d_mj import Blueprint, EvalConfig, SimConfig
from rem2d_mj.controller import sine_targets
from rem2d_mj.evaluation import Evaluator, prepare
from rem2d_mj.simulation import simulate


def with_random_gains(blueprint: Blueprint, rng: np.random.Generator) -> Blueprint:
    nodes = [blueprint[0]] + [
        replace(
            n, controller=n.controller.with_gains(tuple(rng.uniform(-1.0, 1.0, 3)))
        ) for n in blueprint.nodes[1:]
    ]
    return Blueprint(tuple(nodes), blueprint.limits)


def open_evaluation(ev: Evaluator, blueprint: Blueprint) -> int:
    """An ordinary evaluation (closed loop if the blueprint has gains); its steps."""
    return ev(blueprint).steps


def sensing_evaluation(ev: Evaluator, blueprint: Blueprint, config: EvalConfig) -> int:
    """An evaluation (build and compile included) on the closed-loop path with all gains 0; its steps."""
    prepared = prepare(blueprint, config)

    def sine(start: int, n: int) -> np.ndarray:
        return sine_targets(prepared.controllers, n, start=start)

    trajectory = simulate(
        prepared.model,
        ev.data_for(prepared.model),
        sine,
        config.simulation,
        gains=np.zeros((len(prepared.controllers), 3)),
    )
    return trajectory.steps


def measure(blueprints: list[Blueprint], config: EvalConfig, repeats: int) -> dict[str, float]:
    """Per creature, the three ways interleaved and the fastest of ``repeats`` runs each (robust to load)."""
    rng = np.random.default_rng(0)
    ev = Evaluator(config)
    seconds = {"open": 0.0, "closed": 0.0, "sensing": 0.0}
    steps = {"open": 0, "closed": 0, "sensing": 0}
    for blueprint in blueprints:
        closed = with_random_gains(blueprint, rng)
        ways = {
            "open": partial(open_evaluation, ev, blueprint),
            "closed": partial(open_evaluation, ev, closed),
            "sensing": partial(sensing_evaluation, ev, blueprint, config),
        }
        fastest = dict.fromkeys(ways, float("inf"))
        counted = dict.fromkeys(ways, 0)
        for _ in range(repeats):
            for name, run in ways.items():
                t0 = time.perf_counter()
                counted[name] = run()
                fastest[name] = min(fastest[name], time.perf_counter() - t0)
        for name in ways:
            seconds[name] += fastest[name]
            steps[name] += counted[name]
    out: dict[str, float] = {"creatures": len(blueprints)}
    for name, total in seconds.items():
        out[f"{name}_ms_per_evaluation"] = 1e3 * total / len(blueprints)
        out[f"{name}_us_per_control_step"] = 1e6 * total / steps[name]
        out[f"{name}_control_steps_mean"] = steps[name] / len(blueprints)
    out["sensing_over_open"] = seconds["sensing"] / seconds["open"]
    out["closed_over_open_per_step"] = out["closed_us_per_control_step"] / out["open_us_per_control_step"]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smaller sets, one repeat")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else 5
    out = {
        "mujoco": mujoco.__version__,
        "small": measure(developed(small_set(10 if args.quick else 50)), EvalConfig(), repeats),
        "large": measure(
            developed(large_set(3 if args.quick else 10)),
            EvalConfig(simulation=SimConfig(wall_speed=0.0, max_steps=2500)), repeats
        ),
    }
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
