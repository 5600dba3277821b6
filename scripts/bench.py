"""Benchmark the evaluation path (not a test): the compiling path against the model-reusing one, and
both against bare MuJoCo and (optionally) the original, measured side by side.

Paths, on the same creatures in the same sitting, interleaved (each repetition runs them in turn,
and the figures are medians over the repetitions of each path's time and of the ratios taken
within a repetition):

* ``compile``: ``Evaluator(reuse_models=False)``, every creature built and compiled (the path
  before the model cache);
* ``reuse, first sight``: ``Evaluator()`` with an empty model cache: every structure is new, so
  every creature is compiled (as the first creature of a structure in evolution is), but for the
  few creatures of the set that share a structure (counted);
* ``reuse, seen``: the same creatures again: every structure was compiled before, so each model is
  a copy with the creature's values written in (``rem2d_mj._model_cache``; the work is the same
  whether the values differ or not, and ``tests/test_model_cache.py`` checks both);
* ``seen_blueprints``: the same from the developed blueprints (no develop in the loop): a
  blueprint in, a fitness out, timed as such (``over_bare_without_develop`` of the paths above
  subtracts develop timed on its own, whose caches are warmer than inside an evaluation's loop);
  ``over_bare_interleaved`` is the same ratio taken creature by creature, each evaluation timed
  next to its creature's bare stepping (``interleaved_over_bare``), which the machine's drift
  between the paths does not move;
* ``bare``: the world's physics step (``mj_step`` with the impact rule) over the same compiled
  models for the same control steps with the motors driven as in an evaluation, profiling timers
  off, in the loop evaluations use: the C loop (``rem2d_mj._c_loop``, with the episode's rules
  unable to end it early) where it builds, else the Python one: the least any evaluation of this
  world does;
* ``bare python``: the same in Python (``rem2d_mj.impacts.Stepper`` and ``Servo.driver``);
* ``bare mj_step``: the Python loop with plain ``mj_step`` (no impact rule; not this world, so
  not the same results): what the impact rule costs, against ``bare python``.

A whole evaluation is develop, place, build and compile (or re-parametrise), simulate and score.
All paths must give identical results (checked). ``--pieces`` adds a per-piece timing table.

With ``--original DIR --original-python PY`` (the original's checkout and its own interpreter, as
``scripts/original_driver.py`` describes) the original is timed on the same ``small`` blueprints in
each repetition, through that driver, in both of its fair variants (its matplotlib colormap
cached, as the authors' pinned matplotlib behaved, and its per-step recolouring switched off, its
physics-plus-Python floor: the same fitness and steps), and the ratios to both are reported.
Its time comes only from running it side by side: without ``--original`` the figures say it was
not timed. The original is timed like for like: its evaluations are given trees (the driver's
JSON and tree conversion is not counted), so they lack its own develop step (``genome.create``),
which is timed in each repetition on random genomes of its EA mutated as the ``small`` set's are
(``original_driver.py develop``, 50 per encoding, 3 mutations). Two ratios are reported per
variant: ``speedup_over_original*``, a whole evaluation against the original's evaluation plus
its mean develop; and ``blueprint_speedup_over_original*``, an evaluation less develop on both
sides (a blueprint in, a fitness out).

Blueprint sets (fixed seeds):
* ``small``: 200 random creatures, 50 per encoding, each a random genome mutated 3 times at its
  Table 1 rates (the set the original is timed on);
* ``large``: 10 random 20-module creatures evaluated over the whole course: the wall of death is
  stopped (speed 0) and the evaluation runs 2,500 control steps, the time the wall needs to reach
  x = 100, i.e. what a creature that outruns the wall to the end costs.

Usage: python scripts/bench.py [--quick] [--repeats N] [--pieces] [--json OUT.json]
       [--original DIR --original-python PY]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import mujoco
import numpy as np

from rem2d_mj import Blueprint, EvalConfig, SimConfig, _c_loop, get_encoding
from rem2d_mj._libmujoco import compile_into, timers_off
from rem2d_mj._model_cache import ModelCache
from rem2d_mj.encodings import ENCODING_NAMES, Encoding, MutationRates
from rem2d_mj.evaluation import DATA_POOL_SIZE, Evaluator, Prepared, prepare, run
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.impacts import Stepper
from rem2d_mj.mjcf import build_spec
from rem2d_mj.morphology import place
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import loop_plan, substeps_for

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


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    started = time.perf_counter()
    out = fn()
    return time.perf_counter() - started, out


def bare_seconds(
    models: list[mujoco.MjModel], targets: list[np.ndarray], steps: list[int], impacts: bool = True
) -> float:
    """Bare MuJoCo: the motors driven and the physics stepped (with the impact rule unless
    ``impacts`` is false: plain ``mj_step``), nothing else (no checks, no wall)."""
    total = 0.0
    for model, target, n in zip(models, targets, steps, strict=True):
        data = mujoco.MjData(model)
        servo, substeps = Servo.of(model), substeps_for(model)
        drive = servo.driver(data) if servo.n else None
        step = Stepper(model, data, substeps) if impacts else partial(mujoco.mj_step, model, data, substeps)
        with timers_off():
            started = time.perf_counter()
            for k in range(n):
                if drive is not None:
                    drive(target[k])
                step()
            total += time.perf_counter() - started
    return total


def evaluation_bare_seconds(
    models: list[mujoco.MjModel], targets: list[np.ndarray], steps: list[int]
) -> float:
    """Bare stepping in the loop evaluations use: :func:`bare_c_seconds` where the C loop builds,
    else :func:`bare_seconds`."""
    in_c = bare_c_seconds(models, targets, steps)
    return bare_seconds(models, targets, steps) if math.isnan(in_c) else in_c


def bare_c_seconds(models: list[mujoco.MjModel], targets: list[np.ndarray], steps: list[int]) -> float:
    """Bare MuJoCo in C (``rem2d_mj._c_loop``, which evaluations use where it builds): the motors
    driven and the physics stepped with the impact rule for exactly each creature's steps, the
    episode's rules made unable to end it early (its root x offset by 1e9 m, no wall, no bonus
    line; their checks in C cost next to nothing). ``nan`` where the C loop is not available."""
    fast = _c_loop.loop()
    if fast is None:
        return math.nan
    total = 0.0
    for model, target, n in zip(models, targets, steps, strict=True):
        data = mujoco.MjData(model)
        plan = loop_plan(model, SimConfig(max_steps=n))
        setup = plan.setup
        setup.x0, setup.wall_speed, setup.bonus_x = setup.x0 + 1e9, 0.0, 1e18
        x_adr = setup.x_adr
        state = _c_loop.LoopState(x=setup.x0 + data.qpos[x_adr], last_time=math.nan)
        chunk = np.ascontiguousarray(target[:n], dtype=np.float64).reshape(n, setup.nu)
        xs = np.empty(n)
        with timers_off():
            started = time.perf_counter()
            fast.run_chunk(model, data, setup, state, chunk, xs)
            total += time.perf_counter() - started
        assert state.step == n and not state.flag, "bare C stepping ended early"
    return total


def interleaved_over_bare(
    evaluator: Evaluator,
    blueprints: list[Blueprint],
    models: list[mujoco.MjModel],
    targets: list[np.ndarray],
    steps: list[int],
    rounds: int,
) -> float:
    """Whole evaluation ÷ bare stepping, creature by creature: each creature's evaluation from its
    blueprint (by ``evaluator``, whose cache holds its structure) timed next to the bare C stepping
    of its model (:func:`bare_c_seconds`), the two in alternating order, summed over ``rounds``
    passes. A drift of the machine's speed over seconds or minutes, which moves the ratios of the
    paths timed one after another, moves both sides alike here. ``nan`` without the C loop."""
    if _c_loop.loop() is None:
        return math.nan
    whole = bare = 0.0
    for r in range(rounds):
        for i, (bp, model, target, n) in enumerate(zip(blueprints, models, targets, steps, strict=True)):
            for side in ((r + i) % 2, 1 - (r + i) % 2):
                if side == 0:
                    started = time.perf_counter()
                    evaluator(bp)
                    whole += time.perf_counter() - started
                else:
                    bare += bare_c_seconds([model], [target], [n])
    return whole / bare


def holding_all(config: EvalConfig, n: int) -> ModelCache:
    """A model cache as an ``Evaluator`` makes it (its re-parametrisation in C where the library
    builds), but holding ``n`` structures: a benchmark set's, so none is dropped between passes."""
    return ModelCache(config.terrain, config.simulation.timestep, capacity=n, native=_c_loop.library)


def measure(
    creatures: list[Creature], config: EvalConfig, repeats: int, original: tuple[str, str] | None = None
) -> dict[str, Any]:
    """Time the paths side by side on ``creatures`` (see the module docstring); medians of ``repeats``."""
    blueprints = developed(creatures)
    compiling, reusing = Evaluator(config, reuse_models=False), Evaluator(config)
    cache = reusing.model_cache = holding_all(config, len(creatures))

    def whole(ev: Evaluator) -> list[Any]:
        return [ev(enc.develop(g)) for enc, g in creatures]

    models = [prepare(bp, config).model for bp in blueprints]
    results = whole(compiling)  # also warms the pools of MjData and model wrappers, as in a long run
    assert whole(reusing) == results
    steps = [r.steps for r in results]
    targets = [prepare(bp, config).targets(1, n) for bp, n in zip(blueprints, steps, strict=True)]
    paths = ("compile", "first", "seen", "seen_blueprints", "bare", "bare_python", "bare_mj_step", "develop",
             "original", "original_no_recolour", "original_develop")
    original_develop: list[dict[str, float]] = []
    times: dict[str, list[float]] = {k: [] for k in paths}
    for _ in range(repeats):
        t, out = _timed(lambda: whole(compiling))
        times["compile"].append(t)
        assert out == results
        cache.forget()  # the compiled structures; the pools stay warm
        hits = cache.hits
        t, out = _timed(lambda: whole(reusing))
        times["first"].append(t)
        assert out == results
        first_hits = cache.hits - hits  # creatures of the set that share a structure
        t, out = _timed(lambda: whole(reusing))
        times["seen"].append(t)
        assert out == results and cache.hits == hits + first_hits + len(creatures)
        t, out = _timed(lambda: [reusing(bp) for bp in blueprints])  # the same, blueprints in
        times["seen_blueprints"].append(t)
        assert out == results
        times["bare_python"].append(bare_seconds(models, targets, steps))
        times["bare"].append(evaluation_bare_seconds(models, targets, steps))
        times["bare_mj_step"].append(bare_seconds(models, targets, steps, impacts=False))
        times["develop"].append(_timed(lambda: [enc.develop(g) for enc, g in creatures])[0])
        if original is not None:
            times["original"].append(time_original(blueprints, *original) * len(creatures) / 1e3)
            times["original_no_recolour"].append(
                time_original(blueprints, *original, "--no-recolour") * len(creatures) / 1e3
            )
            per_encoding = original_develop_ms(*original, len(creatures) // len(ENCODING_NAMES))
            original_develop.append(per_encoding)
            # the set's mix: as many creatures of each encoding (seconds for the whole set)
            times["original_develop"].append(statistics.fmean(per_encoding.values()) * len(creatures) / 1e3)
    n = len(creatures)
    med = {k: statistics.median(v) for k, v in times.items() if v}

    def ratio(a: str, b: str) -> float:  # median over repetitions of a / b within a repetition
        return statistics.median(x / y for x, y in zip(times[a], times[b], strict=True))

    def ratio_without_develop(a: str) -> float:
        rows = zip(times[a], times["develop"], times["bare"], strict=True)
        return statistics.median((x - d) / y for x, d, y in rows)

    def over_original(variant: str, path: str, *, develop: bool) -> float:
        """The original's time over ``path``'s within each repetition: both with develop
        (the original's own, timed on its genomes) or both without."""
        rows = zip(times[variant], times["original_develop"], times[path], times["develop"], strict=True)
        if develop:
            return statistics.median((o + od) / x for o, od, x, _ in rows)
        return statistics.median(o / (x - d) for o, _, x, d in rows)

    physics_steps = sum(steps) * substeps_for(models[0])
    out: dict[str, Any] = {
        "creatures": n,
        "repeats": repeats,
        "modules_mean": float(np.mean([len(b) for b in blueprints])),
        "control_steps_mean": float(np.mean(steps)),
        "mean_fitness": float(np.mean([r.fitness for r in results])),
        "us_per_physics_step_bare": 1e6 * med["bare"] / physics_steps,
        "develop_ms": 1e3 * med["develop"] / n,
        "first_sight_structure_hits": first_hits,
    }
    for path in ("compile", "first", "seen"):
        out[path] = {
            "ms_per_evaluation": 1e3 * med[path] / n,
            "evaluations_per_s": n / med[path],
            "over_bare": ratio(path, "bare"),
            "over_bare_without_develop": ratio_without_develop(path),
            "speedup_over_compile": ratio("compile", path),
        }
        for variant in ("original", "original_no_recolour"):
            suffix = variant.removeprefix("original")
            timed = original is not None
            out[path][f"speedup_over_original{suffix}"] = (
                over_original(variant, path, develop=True) if timed else "not timed"
            )
            out[path][f"blueprint_speedup_over_original{suffix}"] = (
                over_original(variant, path, develop=False) if timed else "not timed"
            )
    # an evaluation from its blueprint (structure seen), timed as such rather than less develop
    out["seen_blueprints"] = {
        "ms_per_evaluation": 1e3 * med["seen_blueprints"] / n,
        "over_bare": ratio("seen_blueprints", "bare"),
        "speedup_over_original": (
            ratio("original", "seen_blueprints") if original is not None else "not timed"
        ),
        "speedup_over_original_no_recolour": (
            ratio("original_no_recolour", "seen_blueprints") if original is not None else "not timed"
        ),
        "over_bare_interleaved": interleaved_over_bare(
            reusing, blueprints, models, targets, steps, max(repeats, 3)
        ),
    }
    out["bare_is"] = "the C loop" if _c_loop.loop() is not None else "the Python loop"
    out["bare_ms_per_evaluation"] = 1e3 * med["bare"] / n
    out["bare_python_ms_per_evaluation"] = 1e3 * med["bare_python"] / n
    out["bare_mj_step_ms_per_evaluation"] = 1e3 * med["bare_mj_step"] / n
    # the world's step over plain mj_step, both stepped from Python
    out["impact_rule_cost"] = ratio("bare_python", "bare_mj_step")
    out["c_loop_over_python_bare"] = ratio("bare", "bare_python")
    out["original_ms_per_evaluation"] = 1e3 * med["original"] / n if original is not None else "not timed"
    out["original_no_recolour_ms_per_evaluation"] = (
        1e3 * med["original_no_recolour"] / n if original is not None else "not timed"
    )
    out["original_develop_ms"] = (
        {k: statistics.median(d[k] for d in original_develop) for k in original_develop[0]}
        if original is not None else "not timed"
    )
    return out


def pieces(creatures: list[Creature], config: EvalConfig) -> dict[str, float]:
    """Mean ms per evaluation of each piece of both paths, timed creature by creature in one pass."""
    compiling, reusing = Evaluator(config, reuse_models=False), Evaluator(config)
    cache = reusing.model_cache = holding_all(config, len(creatures))
    timestep = config.simulation.timestep
    for bp in developed(creatures):  # warm the pools (MjData, model wrappers), as in a long run
        compiling(bp)
        reusing(bp)
    cache.forget()
    total: dict[str, float] = {}
    morphologies = []

    def add(name: str, seconds: float) -> None:
        total[name] = total.get(name, 0.0) + seconds

    clock = time.perf_counter
    for enc, g in creatures:
        t = clock()
        bp = enc.develop(g)
        add("develop", clock() - t)
        t = clock()
        morphology = place(bp)
        add("place", clock() - t)
        t = clock()
        spec = build_spec(morphology, config.terrain, timestep=timestep)
        add("build the MjSpec", clock() - t)
        t = clock()
        model = compile_into(spec, compiling._models, DATA_POOL_SIZE)
        add("compile (into a kept wrapper)", clock() - t)
        t = clock()
        data = compiling.data_for(model)
        add("MjData from the pool", clock() - t)
        prepared = Prepared(morphology, spec, model)
        t = clock()
        result = run(prepared, data, config)
        add("simulate and score", clock() - t)
        targets = [prepared.targets(1, result.steps)]
        add("of which bare stepping", evaluation_bare_seconds([model], targets, [result.steps]))
        t = clock()
        cache.model(morphology, reusing.data_for)
        add("reuse, first sight: build, compile, MjData", clock() - t)
        morphologies.append(morphology)
    for morphology in morphologies:  # as in an evaluation pass: the wrappers hold other structures
        t = clock()
        cache.model(morphology, reusing.data_for)
        add("reuse, seen: copy, write, mj_setConst, statistics, MjData", clock() - t)
    return {k: 1e3 * v / len(creatures) for k, v in total.items()}


def time_original(blueprints: list[Blueprint], folder: str, python: str, *options: str) -> float:
    """The original's mean time per evaluation (ms) on ``blueprints``, through the driver
    (``options``: its ``evaluate`` options, e.g. ``--no-recolour``): its own evaluations alone."""
    from transfer_check import Original  # scripts/ is on sys.path when this runs as a script

    _, seconds = Original(folder, python).evaluate([b.to_dict() for b in blueprints], *options)
    return 1e3 * seconds / len(blueprints)


def original_develop_ms(folder: str, python: str, n: int) -> dict[str, float]:
    """The original's own develop step, ms per genome per encoding (``Original.develop_ms``)."""
    from transfer_check import Original  # scripts/ is on sys.path when this runs as a script

    return Original(folder, python).develop_ms(n)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smaller sets, one repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of every path (default 5)")
    parser.add_argument("--pieces", action="store_true", help="also time each piece of an evaluation")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument(
        "--original", help="the original's ModularER_2D folder: time it on the same blueprints"
    )
    parser.add_argument("--original-python", default=sys.executable, help="the original's interpreter")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    small = small_set(10 if args.quick else 50)
    large = large_set(3 if args.quick else 10)
    original = (args.original, args.original_python) if args.original else None
    if original is None:
        print("bench: the original was not timed (give --original DIR --original-python PY to compare "
              "side by side)", file=sys.stderr)
    out: dict[str, Any] = {
        "mujoco": mujoco.__version__,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "small": measure(small, EvalConfig(), repeats, original),
        "large": measure(large, EvalConfig(simulation=SimConfig(wall_speed=0.0, max_steps=2500)), repeats),
    }
    if args.pieces:
        out["pieces_small"] = pieces(small, EvalConfig())
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
