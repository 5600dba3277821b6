"""Benchmark the evaluation path (not a test): evaluations/s, physics steps/s, build+compile time,
and the ratio of a whole evaluation (develop included) to bare MuJoCo on the same compiled models:
a loop of ``mj_step`` with the motors' one ``qvel`` write per control step (the least any
evaluation of this world does), MuJoCo's profiling timers off.

With ``--original DIR --original-python PY`` (``shared/reference/running_the_original.md``) the
original is timed on the same ``small`` blueprints in the same sitting, through
``scripts/original_driver.py`` (its matplotlib colormap cached), and the ratio is reported.

Blueprint sets (fixed seeds):
* ``small``: 200 random creatures, 50 per encoding, each a random genome mutated 3 times at its
  Table 1 rates (the set the original was timed on in measurements.md);
* ``large``: 10 random 20-module creatures evaluated over the whole course: the wall of death is
  stopped (speed 0) and the evaluation runs 2,500 control steps, the time the wall needs to reach
  x = 100, i.e. what a creature that outruns the wall to the end costs.

Usage: python scripts/bench.py [--quick] [--json OUT.json] [--original DIR --original-python PY]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import mujoco
import numpy as np

from rem2d_mj import Blueprint, EvalConfig, SimConfig, get_encoding
from rem2d_mj._libmujoco import timers_off
from rem2d_mj.evaluation import Evaluator, prepare
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.encodings import ENCODING_NAMES, Encoding, MutationRates
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import substeps_for


Creature = tuple[Encoding, Any]  # an encoding and one of its genomes


def small_set(n_per_encoding: int, seed: int = 0) -> list[Creature]:
    rng = np.random.default_rng(seed)
    out = []
    for name in ENCODING_NAMES:
        enc = get_encoding(name)
        p = TABLE1[name]
        rates = MutationRates(p.controller_rate, p.morphology_rate, p.sigma)
        for _ in range(n_per_encoding):
            g = enc.random_genome(rng)
            for _ in range(3):
                g = enc.mutate(g, rates, rng)
            out.append((enc, g))
    return out


def large_set(n: int, seed: int = 1) -> list[Creature]:
    """Random 20-module L-System creatures (its growth often reaches the limit)."""
    rng = np.random.default_rng(seed)
    enc = get_encoding("lsystem")
    out: list[Creature] = []
    while len(out) < n:
        g = enc.random_genome(rng)
        if len(enc.develop(g)) == 20:
            out.append((enc, g))
    return out


def developed(creatures: list[Creature]) -> list[Blueprint]:
    """The blueprints of ``creatures``."""
    return [enc.develop(g) for enc, g in creatures]


def measure(creatures: list[Creature], config: EvalConfig, repeats: int) -> dict[str, float]:
    """Time the whole evaluation (develop, place, build, compile, simulate, score) against bare MuJoCo."""
    ev = Evaluator(config)
    for enc, g in creatures[:5]:
        ev(enc.develop(g))  # warm the pools and caches
    t_full = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        results = [ev(enc.develop(g)) for enc, g in creatures]
        t_full.append(time.perf_counter() - t0)
    steps = [r.steps for r in results]
    blueprints = developed(creatures)
    t_develop = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for enc, g in creatures:
            enc.develop(g)
        t_develop.append(time.perf_counter() - t0)
    t_build = []
    models = []
    for bp in blueprints:
        t0 = time.perf_counter()
        models.append(prepare(bp, config).model)
        t_build.append(time.perf_counter() - t0)
    # bare MuJoCo: the same models for the same control steps, the motors driven as in an evaluation
    # (no build, no checks, no wall, no profiling timers)
    t_bare = []
    for _ in range(repeats):
        total = 0.0
        for bp, model, n in zip(blueprints, models, steps, strict=True):
            data = mujoco.MjData(model)
            servo, substeps = Servo.of(model), substeps_for(model)
            targets = prepare(bp, config).targets(1, n)
            with timers_off():
                t0 = time.perf_counter()
                for k in range(n):
                    servo.drive(data, targets[k])
                    mujoco.mj_step(model, data, substeps)
                total += time.perf_counter() - t0
        t_bare.append(total)
    full, bare, develop = min(t_full), min(t_bare), min(t_develop)
    physics_steps = sum(steps) * substeps_for(models[0])
    return {
        "creatures": len(creatures),
        "modules_mean": float(np.mean([len(b) for b in blueprints])),
        "control_steps_mean": float(np.mean(steps)),
        "ms_per_evaluation": 1e3 * full / len(creatures),
        "evaluations_per_s": len(creatures) / full,
        "develop_ms_mean": 1e3 * develop / len(creatures),
        "physics_steps_per_s_full": physics_steps / full,
        "physics_steps_per_s_bare": physics_steps / bare,
        "us_per_physics_step_bare": 1e6 * bare / physics_steps,
        "build_compile_ms_median": 1e3 * statistics.median(t_build),
        "build_compile_ms_max": 1e3 * max(t_build),
        "full_over_bare": full / bare,
        "full_without_develop_over_bare": (full - develop) / bare,
        "mean_fitness": float(np.mean([r.fitness for r in results])),
    }


def time_original(blueprints: list[Blueprint], folder: str, python: str) -> float:
    """The original's mean time per evaluation (ms) on ``blueprints``, through the driver."""
    from transfer_check import Original  # scripts/ is on sys.path when this runs as a script

    _, seconds = Original(folder, python).evaluate([b.to_dict() for b in blueprints])
    return 1e3 * seconds / len(blueprints)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smaller sets, one repeat")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--original", help="the original's ModularER_2D folder: time it on the same blueprints")
    parser.add_argument("--original-python", default=sys.executable, help="the original's interpreter")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else 3
    small = small_set(10 if args.quick else 50)
    large = large_set(3 if args.quick else 10)
    out = {
        "mujoco": mujoco.__version__,
        "small": measure(small, EvalConfig(), repeats),
        "large": measure(large, EvalConfig(simulation=SimConfig(wall_speed=0.0, max_steps=2500)), repeats),
    }
    if args.original:
        out["original_ms_per_evaluation"] = time_original(developed(small), args.original, args.original_python)
        out["speedup_vs_original_per_core"] = out["original_ms_per_evaluation"] / out["small"]["ms_per_evaluation"]
    else:
        print("bench: the original was not timed (give --original DIR --original-python PY to compare side by side)",
              file=sys.stderr)
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
