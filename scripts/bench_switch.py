"""What an exact speed-up saves (not a test): evaluations with one switch on against off.

Two switches leave every result the same bit for bit and only change the time
(``docs/performance.md``):

* ``static-ground``: the scene's MuJoCo sleep flag (every creature tree set to never sleep), with
  which ``mj_kinematics`` poses the static ground's boxes once per ``MjData`` instead of at every
  step; off: the flag cleared in the base spec;
* ``c-loop``: the evaluation's control-step loop in C (:mod:`rem2d_mj._c_loop`); off: the Python
  loop (``_c_loop.disabled()``).

On the benchmark's random creatures (``scripts/bench.py``'s ``small`` set), as an A/B in one
process: the creatures are first evaluated with the switch on and off (the results must be
identical, asserted; this also compiles every structure, so the timed evaluations are
re-parametrised ones), then each creature is evaluated both ways in a random order, ``--rounds``
times, and for ``static-ground`` its bare stepping is timed the same way (the world's
``Stepper`` on the compiled model, the motors driven, nothing else). Alternating creature by
creature cancels the machine's drift, which on a shared machine is larger than the effects.

Prints the mean time per evaluation with the switch on and off and their ratio, as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext

import mujoco
import numpy as np
from bench import bare_seconds, developed, small_set  # scripts/ is on sys.path when this runs

from rem2d_mj import _c_loop, mjcf
from rem2d_mj.evaluation import EvalConfig, Evaluator, prepare

SLEEP = int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def _with_flag(model: mujoco.MjModel, on: bool) -> mujoco.MjModel:
    model.opt.enableflags = model.opt.enableflags | SLEEP if on else model.opt.enableflags & ~SLEEP
    return model


@contextmanager
def _scene_sleep(on: bool) -> Iterator[None]:
    """Inside the block, specs are built from a scene with the sleep flag on or off."""
    base = mjcf._base_spec(EvalConfig().terrain)
    flags = base.option.enableflags
    base.option.enableflags = flags | SLEEP if on else flags & ~SLEEP
    try:
        yield
    finally:
        base.option.enableflags = flags


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--switch", choices=("static-ground", "c-loop"), required=True)
    parser.add_argument("--per-encoding", type=int, default=50, help="creatures per encoding (default 50)")
    parser.add_argument("--rounds", type=int, default=5, help="passes over the creatures (default 5)")
    args = parser.parse_args(argv)
    if args.per_encoding < 1 or args.rounds < 1:
        parser.error("--per-encoding and --rounds must be at least 1")
    if args.switch == "c-loop" and _c_loop.loop() is None:
        print("error: the C loop is not available (no C compiler, or REM2D_MJ_C_LOOP=0)", file=sys.stderr)
        return 1

    config = EvalConfig()
    creatures = small_set(args.per_encoding)
    blueprints = developed(creatures)
    static_ground = args.switch == "static-ground"
    evaluators: dict[bool, Evaluator] = {}
    results = {}
    for on in (True, False):  # (the first pass compiles each structure, with the scene of ``on``)
        with _scene_sleep(on) if static_ground else nullcontext(), _context(static_ground, on)():
            evaluators[on] = Evaluator(config)
            results[on] = [evaluators[on](bp) for bp in blueprints]
    if results[True] != results[False]:
        print(f"error: {args.switch} changed a result", file=sys.stderr)
        return 1

    whole = {True: 0.0, False: 0.0}
    bare = {True: 0.0, False: 0.0}
    if static_ground:
        steps = [r.steps for r in results[True]]
        targets = [prepare(bp, config).targets(0, n) for bp, n in zip(blueprints, steps, strict=True)]
        models = {on: [_with_flag(prepare(bp, config).model, on) for bp in blueprints]
                  for on in (True, False)}
    rng = np.random.default_rng(0)
    for _ in range(args.rounds):
        for i, (encoding, genome) in enumerate(creatures):
            for on in (True, False) if rng.random() < 0.5 else (False, True):
                with _context(static_ground, on)():
                    started = time.perf_counter()
                    evaluators[on](encoding.develop(genome))
                    whole[on] += time.perf_counter() - started
                if static_ground:
                    bare[on] += bare_seconds([models[on][i]], [targets[i]], [steps[i]])
    n = args.rounds * len(creatures)
    out: dict[str, object] = {
        "switch": args.switch,
        "creatures": len(creatures),
        "rounds": args.rounds,
        "whole_ms": {"on": whole[True] / n * 1e3, "off": whole[False] / n * 1e3},
        "whole_on_over_off": whole[True] / whole[False],
    }
    if static_ground:
        out["bare_ms"] = {"on": bare[True] / n * 1e3, "off": bare[False] / n * 1e3}
        out["bare_on_over_off"] = bare[True] / bare[False]
    print(json.dumps(out, indent=1))
    return 0


def _context(static_ground: bool, on: bool) -> Callable[[], AbstractContextManager[None]]:
    """What evaluating with the switch ``on`` needs around the call (the C loop's switch is a
    context; the sleep flag's is in each evaluator's models)."""
    if static_ground or on:
        return nullcontext
    return _c_loop.disabled


if __name__ == "__main__":
    sys.exit(main())
