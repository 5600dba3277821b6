"""What an exact speed-up saves (not a test): evaluations with one switch on against off.

Two switches leave every result the same bit for bit and only change the time
(``docs/performance.md``):

* ``static-ground``: the scene's MuJoCo sleep flag (every creature tree set to never sleep), with
  which ``mj_kinematics`` poses the static ground's boxes once per ``MjData`` instead of at every
  step; off: the flag cleared in the base spec;
* ``no-islands``: the scene's ``island="disable"`` (MuJoCo finds no islands to split a creature
  and its clocks into); off: island discovery on, MuJoCo's default;
* ``c-loop``: the evaluation's control-step loop in C (:mod:`rem2d_mj._c_loop`); off: the Python
  loop (``_c_loop.disabled()``).

On the benchmark's random creatures (``scripts/bench.py``'s ``small`` set), as an A/B in one
process: the creatures are first evaluated with the switch on and off (the results must be
identical, asserted; this also compiles every structure, so the timed evaluations are
re-parametrised ones), then each creature is evaluated both ways in a random order, ``--rounds``
times, and for a scene flag its bare stepping is timed the same way (the world's ``Stepper`` on
the compiled model, the motors driven, nothing else). Alternating creature by
creature cancels the machine's drift, which on a shared machine is larger than the effects.

Prints the mean time per evaluation with the switch on and off and their ratio, as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext

import mujoco
import numpy as np
from bench import bare_seconds, developed, small_set  # scripts/ is on sys.path when this runs

from rem2d_mj import _c_loop, mjcf
from rem2d_mj.evaluation import EvalConfig, Evaluator, prepare

# the scene's flags that only save time: (option field, bit) of each
SCENE_FLAGS = {
    "static-ground": ("enableflags", int(mujoco.mjtEnableBit.mjENBL_SLEEP)),
    "no-islands": ("disableflags", int(mujoco.mjtDisableBit.mjDSBL_ISLAND)),
}


def _with_flag(options: object, switch: str, on: bool) -> None:
    """Set (``on``) or clear a scene flag in a model's or a spec's options."""
    field, bit = SCENE_FLAGS[switch]
    value = getattr(options, field)
    setattr(options, field, value | bit if on else value & ~bit)


@contextmanager
def _scene_flag(switch: str, on: bool) -> Iterator[None]:
    """Inside the block, specs are built from a scene with the flag set (``on``) or cleared."""
    base = mjcf._base_spec(EvalConfig().terrain)
    field, _ = SCENE_FLAGS[switch]
    saved = getattr(base.option, field)
    _with_flag(base.option, switch, on)
    try:
        yield
    finally:
        setattr(base.option, field, saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--switch", choices=(*SCENE_FLAGS, "c-loop"), required=True)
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
    scene_flag = args.switch in SCENE_FLAGS
    evaluators: dict[bool, Evaluator] = {}
    results = {}
    for on in (True, False):  # (the first pass compiles each structure, with the scene of ``on``)
        with _scene_flag(args.switch, on) if scene_flag else nullcontext(), _context(scene_flag, on):
            evaluators[on] = Evaluator(config)
            results[on] = [evaluators[on](bp) for bp in blueprints]
    if results[True] != results[False]:
        print(f"error: {args.switch} changed a result", file=sys.stderr)
        return 1

    whole = {True: 0.0, False: 0.0}
    bare = {True: 0.0, False: 0.0}
    if scene_flag:
        steps = [r.steps for r in results[True]]
        targets = [prepare(bp, config).targets(0, n) for bp, n in zip(blueprints, steps, strict=True)]
        models = {on: [prepare(bp, config).model for bp in blueprints] for on in (True, False)}
        for on, compiled in models.items():
            for model in compiled:
                _with_flag(model.opt, args.switch, on)
    rng = np.random.default_rng(0)
    for _ in range(args.rounds):
        for i, (encoding, genome) in enumerate(creatures):
            for on in (True, False) if rng.random() < 0.5 else (False, True):
                with _context(scene_flag, on):
                    started = time.perf_counter()
                    evaluators[on](encoding.develop(genome))
                    whole[on] += time.perf_counter() - started
                if scene_flag:
                    bare[on] += bare_seconds([models[on][i]], [targets[i]], [steps[i]])
    n = args.rounds * len(creatures)
    out: dict[str, object] = {
        "switch": args.switch,
        "creatures": len(creatures),
        "rounds": args.rounds,
        "whole_ms": {"on": whole[True] / n * 1e3, "off": whole[False] / n * 1e3},
        "whole_on_over_off": whole[True] / whole[False],
    }
    if scene_flag:
        out["bare_ms"] = {"on": bare[True] / n * 1e3, "off": bare[False] / n * 1e3}
        out["bare_on_over_off"] = bare[True] / bare[False]
    print(json.dumps(out, indent=1))
    return 0


def _context(scene_flag: bool, on: bool) -> AbstractContextManager[None]:
    """What evaluating with the switch ``on`` needs around the call (the C loop's switch is a
    context; a scene flag is in each evaluator's models)."""
    return nullcontext() if scene_flag or on else _c_loop.disabled()


if __name__ == "__main__":
    sys.exit(main())
