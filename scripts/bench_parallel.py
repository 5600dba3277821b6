"""Parallel evaluation benchmark (not a test).

Measures, on one population of 100 random creatures (25 per encoding, 3 Table-1 mutations each):
* the serial rate and the rate with N local worker processes (rem2d_mj.parallel "process");
* the rate on a Dask LocalCluster with N worker processes;
* the speed-up a trivially parallel MuJoCo stepping loop reaches with N processes (each process
  steps its own copy of the same models for the same number of steps, no Python per step);
and reports the process backend's speed-up as a fraction of the trivial loop's.

Usage: python scripts/bench_parallel.py [--workers N] [--repeats R] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time

import mujoco

sys.path.insert(0, os.path.dirname(__file__))
from bench import developed, small_set  # noqa: E402

from rem2d_mj import EvalConfig  # noqa: E402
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


def trivial_speedup(xmls: list[str], steps: list[int], workers: int) -> float:
    """Rate of N processes each stepping the whole set, over the rate of one process."""
    serial = _step_models((xmls, steps))
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(_step_models, [(xmls[:2], steps[:2])] * workers)  # warm up
        t0 = time.perf_counter()
        pool.map(_step_models, [(xmls, steps)] * workers)
        parallel = time.perf_counter() - t0
    return workers * serial / parallel


def rate(backend_kind: str, tasks: list, workers: int, repeats: int) -> float:
    with make_backend(backend_kind, workers=workers, timeout=600) as backend:
        backend.map(evaluate_task, tasks[:workers * 2])  # warm up workers and their caches
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            outcomes = backend.map(evaluate_task, tasks)
            best = min(best, time.perf_counter() - t0)
        assert all(o.value is not None for o in outcomes)
    return len(tasks) / best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args(argv)
    population = developed(small_set(25))
    config = EvalConfig()
    tasks = [(config, bp) for bp in population]
    serial = rate("serial", tasks, 1, args.repeats)
    process = rate("process", tasks, args.workers, args.repeats)
    out = {"workers": args.workers, "population": len(tasks), "serial_evals_per_s": serial,
           "process_evals_per_s": process, "process_speedup": process / serial}
    if not args.no_dask:
        dask = rate("dask", tasks, args.workers, args.repeats)
        out.update(dask_evals_per_s=dask, dask_over_process=dask / process)
    from rem2d_mj.evaluation import prepare

    steps = [evaluate_task(t).steps for t in tasks]
    xmls = [prepare(bp).spec.to_xml() for bp in population]
    trivial = trivial_speedup(xmls, steps, args.workers)
    out.update(trivial_loop_speedup=trivial, process_fraction_of_trivial=out["process_speedup"] / trivial)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
