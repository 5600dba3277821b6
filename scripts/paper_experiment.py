"""The paper's main experiment: 4 encodings x 20 seeds x 100,000 evaluations (Table 1 settings).

Prints an estimate of its cost before it starts (measured on this machine), then runs every
(encoding, seed) as a normal run directory OUT/<encoding>/seed<k>; finished runs are skipped and
interrupted ones resumed (``rem2d_mj.evolution.evolve_or_resume``), so the script can be killed and
started again. One evaluation backend serves every run. Make the figures with
``rem2d-mj report OUT/* -o OUT/report``.

Usage:
    python scripts/paper_experiment.py -o runs/paper [--backend process|dask] [--workers N]
        [--scheduler tcp://host:8786] [--seeds 20] [--evaluations 100000] [--dry-run]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from rem2d_mj import ENCODING_NAMES, RunConfig, get_encoding
from rem2d_mj.evaluation import Evaluator
from rem2d_mj.evolution import evolve_or_resume
from rem2d_mj.evolution.driver import evaluation_backend

# Evolved creatures outrun the wall for longer than random ones; in the original's runs the mean
# evaluation length grew from ~125 to ~250 steps within 30 generations. The estimate brackets the
# cost between random-creature speed and 4x that.
GROWTH_LOW, GROWTH_HIGH = 1.5, 4.0


def measured_seconds_per_evaluation(n: int = 40) -> float:
    rng = np.random.default_rng(0)
    ev = Evaluator()
    blueprints = []
    for name in ENCODING_NAMES:
        enc = get_encoding(name)
        blueprints += [enc.develop(enc.random_genome(rng)) for _ in range(n // len(ENCODING_NAMES))]
    t0 = time.perf_counter()
    for bp in blueprints:
        ev(bp)
    return (time.perf_counter() - t0) / len(blueprints)


def _config(args: argparse.Namespace, workers: int, encoding: str, seed: int) -> RunConfig:
    """One run's configuration: Table 1 settings at the script's budget."""
    return RunConfig(encoding=encoding, seed=seed).replace(
        ea={"population": args.population, "evaluations": args.evaluations},
        evaluation={"backend": args.backend, "workers": workers, "scheduler": args.scheduler},
        store={"save_every": 20},
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--evaluations", type=int, default=100_000)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--encodings", nargs="+", default=list(ENCODING_NAMES), choices=ENCODING_NAMES)
    parser.add_argument("--backend", default="process", choices=("serial", "process", "dask"))
    parser.add_argument("--workers", type=int, default=0, help="0 = one per core")
    parser.add_argument("--scheduler", default="", help="Dask scheduler address")
    parser.add_argument("--dry-run", action="store_true", help="print the estimate and stop")
    args = parser.parse_args(argv)

    workers = args.workers or os.cpu_count() or 1
    per_eval = measured_seconds_per_evaluation()
    total_evals = len(args.encodings) * args.seeds * args.evaluations
    core_hours = [total_evals * per_eval * g / 3600 for g in (GROWTH_LOW, GROWTH_HIGH)]
    print(json.dumps({
        "runs": len(args.encodings) * args.seeds,
        "evaluations": total_evals,
        "measured_ms_per_random_evaluation": round(per_eval * 1e3, 2),
        "estimated_core_hours": [round(h, 1) for h in core_hours],
        "estimated_wall_hours_with_workers": [round(h / workers, 1) for h in core_hours],
        "workers": workers,
    }, indent=1), flush=True)
    if args.dry_run:
        return 0
    # every run's [evaluation] is the same: the first run's backend serves them all
    with evaluation_backend(_config(args, workers, args.encodings[0], 0), None) as backend:
        for name in args.encodings:
            for k in range(args.seeds):
                run_dir = args.output / name / f"seed{k}"
                done, summary = evolve_or_resume(_config(args, workers, name, k), run_dir, backend=backend)
                best = None if summary is None else summary.best_fitness
                print(json.dumps({"run": str(run_dir), "done": str(done), "best": best}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
