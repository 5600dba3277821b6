"""Parallel evaluation benchmark (not a test).

Measures, on one population of 100 random creatures (25 per encoding, 3 Table-1 mutations each):
* the serial rate and the rate with N local worker processes (rem2d_mj.parallel "process");
* the rate on a Dask LocalCluster with N worker processes;
* the speed-up a trivially parallel MuJoCo stepping loop reaches with N processes (each process
  steps its own copy of the same models for the same number of steps, no Python per step);
and reports the process backend's speed-up as a fraction of the trivial loop's. Everything is
measured in interleaved rounds, one map of the population per backend and one trivial loop per
round, with the pools kept open, so that each round's ratios share the machine's load of the
moment; the median of the rounds and their range are reported.

Usage: python scripts/bench_parallel.py [--workers N] [--rounds R] [--no-dask]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import statistics
import sys
import time
from collections.abc import Callable

import mujoco

sys.path.insert(0, os.path.dirname(__file__))
from bench import developed, small_set  # noqa: E402

from rem2d_mj import EvalConfig  # noqa: E402
from rem2d_mj.creature_file import creature_xml  # noqa: E402
from rem2d_mj.evolution._worker import evaluate_task  # noqa: E402
from rem2d_mj.parallel import make_backend  # noqa: E402


def _step_models(args: tuple[list[str], list[int]]) -> float:
    xmls, steps = args
    models = [mujoco.MjModel.from_xml_string(x) for x in xmls]
    datas = [mujoco.MjData(m) for m in models]
    t0 = time.perf_counter()
    for m, d, n in zip(models, datas, steps, strict=True):
        mujoco.mj_step(m, d, nstep=2 * n)
    return time.perf_counter() - t0


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (the median is reported)")
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args(argv)
    population = developed(small_set(25))
    config = EvalConfig()
    tasks = [(config, bp) for bp in population]
    steps = [evaluate_task(t).steps for t in tasks]
    job = ([creature_xml(bp, config) for bp in population], steps)  # the creature files, as a run writes them
    n = args.workers
    kinds = ["serial", "process"] + ([] if args.no_dask else ["dask"])
    ctx = mp.get_context("spawn")
    rounds: list[dict[str, float]] = []
    with contextlib.ExitStack() as stack:
        backends = {
            k: stack.enter_context(
                make_backend(k, workers=1 if k == "serial" else n, timeout=600)
            ) for k in kinds
        }
        one, many = stack.enter_context(ctx.Pool(1)), stack.enter_context(ctx.Pool(n))
        for backend in backends.values():
            backend.map(evaluate_task, tasks[: 2 * n])  # warm up workers and their caches
        one.map(_step_models, [(job[0][:2], steps[:2])])
        many.map(_step_models, [(job[0][:2], steps[:2])] * n)
        for _ in range(args.rounds):
            seconds = {k: _timed(lambda b=b: b.map(evaluate_task, tasks)) for k, b in backends.items()}
            trivial_1 = _timed(lambda: one.map(_step_models, [job]))
            trivial_n = _timed(lambda: many.map(_step_models, [job] * n, chunksize=1))
            r = {f"{k}_evals_per_s": len(tasks) / t for k, t in seconds.items()}
            r["process_speedup"] = seconds["serial"] / seconds["process"]
            r["trivial_loop_speedup"] = n * trivial_1 / trivial_n
            r["process_fraction_of_trivial"] = r["process_speedup"] / r["trivial_loop_speedup"]
            if "dask" in seconds:
                r["dask_over_process"] = seconds["process"] / seconds["dask"]
            rounds.append(r)
    out: dict[str, object] = {"workers": n, "population": len(tasks), "rounds": len(rounds)}
    for key in rounds[0]:
        values = [r[key] for r in rounds]
        out[key] = statistics.median(values)
        out[key + "_range"] = [min(values), max(values)]
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
