"""What posing the static ground once saves (not a test): the scene's sleep flag on against off.

MuJoCo's sleep flag, which the scene turns on with every creature tree set to never sleep, makes
``mj_kinematics`` pose static geoms (the ground's boxes) once per ``MjData`` instead of at every
step; nothing else changes (``docs/performance.md``). This script measures it on the benchmark's
random creatures (``scripts/bench.py``'s ``small`` set) as an A/B in one process: two
``Evaluator``s, one built from the scene as it is and one with the flag cleared in the base spec,
first run over every creature (their results must be identical, asserted; this also compiles
every structure, so the timed evaluations are re-parametrised ones), then each creature is
evaluated by both in a random order, ``--rounds`` times, and its bare stepping timed the same
way (the world's ``Stepper`` on the compiled model, the motors driven, nothing else). Alternating
creature by creature cancels the machine's drift, which on a shared machine is larger than the
effect.

Prints per path the mean time per evaluation with the flag on and off and their ratio.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco
import numpy as np
from bench import bare_seconds, developed, small_set  # scripts/ is on sys.path when this runs

from rem2d_mj import mjcf
from rem2d_mj.evaluation import EvalConfig, Evaluator, prepare

SLEEP = int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def _with_flag(model: mujoco.MjModel, on: bool) -> mujoco.MjModel:
    if on:
        model.opt.enableflags |= SLEEP
    else:
        model.opt.enableflags &= ~SLEEP
    return model


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--per-encoding", type=int, default=50, help="creatures per encoding (default 50)")
    parser.add_argument("--rounds", type=int, default=5, help="passes over the creatures (default 5)")
    args = parser.parse_args(argv)
    if args.per_encoding < 1 or args.rounds < 1:
        parser.error("--per-encoding and --rounds must be at least 1")

    config = EvalConfig()
    creatures = small_set(args.per_encoding)
    blueprints = developed(creatures)
    base = mjcf._base_spec(config.terrain)
    scene_flags = base.option.enableflags
    evaluators, results = {}, {}
    try:
        for on in (True, False):
            base.option.enableflags = scene_flags | SLEEP if on else scene_flags & ~SLEEP
            evaluators[on] = Evaluator(config)
            results[on] = [evaluators[on](bp) for bp in blueprints]
    finally:
        base.option.enableflags = scene_flags
    if results[True] != results[False]:
        print("error: the sleep flag changed a result", file=sys.stderr)
        return 1
    steps = [r.steps for r in results[True]]
    targets = [prepare(bp, config).targets(0, n) for bp, n in zip(blueprints, steps, strict=True)]
    models = {on: [_with_flag(prepare(bp, config).model, on) for bp in blueprints] for on in (True, False)}

    whole = {True: 0.0, False: 0.0}
    bare = {True: 0.0, False: 0.0}
    rng = np.random.default_rng(0)
    for _ in range(args.rounds):
        for i, (encoding, genome) in enumerate(creatures):
            for on in (True, False) if rng.random() < 0.5 else (False, True):
                started = time.perf_counter()
                evaluators[on](encoding.develop(genome))
                whole[on] += time.perf_counter() - started
                bare[on] += bare_seconds([models[on][i]], [targets[i]], [steps[i]])
    n = args.rounds * len(creatures)
    out = {
        "creatures": len(creatures),
        "rounds": args.rounds,
        "whole_ms": {"flag_on": whole[True] / n * 1e3, "flag_off": whole[False] / n * 1e3},
        "bare_ms": {"flag_on": bare[True] / n * 1e3, "flag_off": bare[False] / n * 1e3},
        "whole_on_over_off": whole[True] / whole[False],
        "bare_on_over_off": bare[True] / bare[False],
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
