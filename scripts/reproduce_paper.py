"""Reproduce the paper's Results section end to end: runs, sweeps, then the report (Figures 3-9).

Scales:

* ``small`` (default; a few minutes on 2 cores): the 4 encodings x 2 seeds, population 20,
  15 generations, plus a 2 x 2-rate sweep (rates 0.04 and 0.32) x 1 seed of the direct encoding;
* ``replication`` (about an hour of one core; docs/replication.md): the main experiment at the
  original's equal-budget comparison size, 4 encodings x 10 seeds x 21 generations of 100 (2,100
  evaluations), and a reduced sweep, per encoding the 4 x 4 rates 0.02, 0.08, 0.32, 1.0 x 2 seeds,
  population 50 x 20 generations (1,000 evaluations);
* ``paper``: the 4 encodings x 20 seeds x 100,000 evaluations (population 100, Table 1 rates) and,
  per encoding, the 8 x 8-rate sweep x 4 seeds at 50,000 evaluations each.

``--compat original`` (or switch names) runs the same protocol with the original code's search
behaviours restored (rem2d_mj.encodings.compat).

Before it starts, the script prints what it will cost: evaluations, and core-hours from a stated
(``--seconds-per-evaluation``) or measured speed. The measurement simulates a few random creatures;
evolved creatures outrun the wall of death for longer (simulation time grows with the distance
reached), so the estimate gives a range from that speed to ``EVOLVED_SLOWDOWN`` times slower.

Everything goes under ``--out``: ``runs/<encoding>/seed<k>`` (run directories), ``sweeps/<encoding>``
(sweep directories) and ``report/`` (``index.html`` and the figures). Finished runs are skipped
and interrupted ones resumed (``rem2d_mj.evolution.evolve_or_resume``), so the script can be killed
and started again at any time. One evaluation backend (a process pool or a Dask cluster) serves
every run and every sweep cell.

Usage::

    python scripts/reproduce_paper.py --out results/small
    python scripts/reproduce_paper.py --scale paper --out /data/paper --backend dask --scheduler tcp://host:8786
    python scripts/reproduce_paper.py --scale paper --out /data/paper --estimate-only
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rem2d_mj.analysis.report import make_report
from rem2d_mj.config import BACKENDS, RunConfig
from rem2d_mj.encodings import ENCODING_NAMES, get_encoding
from rem2d_mj.errors import Rem2dError
from rem2d_mj.evaluation import evaluate
from rem2d_mj.evolution import evolve_or_resume, run_sweep
from rem2d_mj.evolution.presets import (
    PAPER_EVALUATIONS,
    PAPER_POPULATION,
    PAPER_RUNS,
    SWEEP_EVALUATIONS,
    SWEEP_RATES,
    SWEEP_SEEDS,
)
from rem2d_mj.parallel import make_backend

EVOLVED_SLOWDOWN = 8.0  # random creatures survive ~125 control steps; evolved ones several times more
MEASURE_PER_ENCODING = 6  # random creatures simulated per encoding to measure the speed


@dataclass(frozen=True)
class Scale:
    """How much of the paper to run."""

    seeds: int
    population: int
    generations: int
    sweep_encodings: tuple[str, ...]
    sweep_rates: tuple[float, ...]
    sweep_seeds: int
    sweep_generations: int
    sweep_population: int = PAPER_POPULATION


SCALES = {
    "small": Scale(
        seeds=2,
        population=20,
        generations=15,
        sweep_encodings=("direct",),
        sweep_rates=(0.04, 0.32),
        sweep_seeds=1,
        sweep_generations=15,
        sweep_population=20,
    ),
    "replication": Scale(
        seeds=10,
        population=PAPER_POPULATION,
        generations=21,
        sweep_encodings=ENCODING_NAMES,
        sweep_rates=(0.02, 0.08, 0.32, 1.0),
        sweep_seeds=2,
        sweep_generations=20,
        sweep_population=50,
    ),
    "paper": Scale(
        seeds=PAPER_RUNS,
        population=PAPER_POPULATION,
        generations=PAPER_EVALUATIONS // PAPER_POPULATION,
        sweep_encodings=ENCODING_NAMES,
        sweep_rates=SWEEP_RATES,
        sweep_seeds=SWEEP_SEEDS,
        sweep_generations=SWEEP_EVALUATIONS // PAPER_POPULATION,
    ),
}


def _config(
    encoding: str, seed: int, population: int, generations: int, args: argparse.Namespace
) -> RunConfig:
    evaluation: dict[str, object] = {"backend": args.backend, "workers": args.workers}
    if args.scheduler:
        evaluation["scheduler"] = args.scheduler
    return RunConfig(encoding=encoding, seed=seed).replace(
        ea={"population": population, "generations": generations, "compat": args.compat},
        evaluation=evaluation,
    )


def _evaluations(scale: Scale, encodings: list[str], sweep: bool) -> tuple[int, int]:
    main = len(encodings) * scale.seeds * scale.population * scale.generations
    swept = [e for e in scale.sweep_encodings if e in encodings] if sweep else []
    cells = len(swept) * len(scale.sweep_rates) ** 2 * scale.sweep_seeds
    return main, cells * scale.sweep_population * scale.sweep_generations


def _measure_seconds_per_evaluation() -> float:
    rng = np.random.default_rng(0)
    blueprints = []
    for name in ENCODING_NAMES:
        encoding = get_encoding(name)
        blueprints += [encoding.develop(encoding.random_genome(rng)) for _ in range(MEASURE_PER_ENCODING)]
    started = time.perf_counter()
    for blueprint in blueprints:
        evaluate(blueprint)
    return (time.perf_counter() - started) / len(blueprints)


def _estimate(scale: Scale, args: argparse.Namespace) -> dict[str, object]:
    main, sweep = _evaluations(scale, args.encodings, not args.skip_sweep)
    if args.seconds_per_evaluation:
        per_eval, source = args.seconds_per_evaluation, "stated"
        low, high = per_eval, per_eval
    else:
        per_eval, source = _measure_seconds_per_evaluation(), "measured on random creatures, one core"
        low, high = per_eval, per_eval * EVOLVED_SLOWDOWN
    workers = 1 if args.backend == "serial" else args.workers or os.cpu_count() or 1
    total = main + sweep
    hours = (total * low / 3600, total * high / 3600)
    return {
        "scale": args.scale,
        "runs": len(args.encodings) * scale.seeds,
        "sweep_runs": sweep // (scale.sweep_population * scale.sweep_generations),
        "evaluations": {"runs": main, "sweeps": sweep, "total": total},
        "seconds_per_evaluation": round(per_eval, 5),
        "speed_source": source,
        "core_hours": [float(f"{h:.3g}") for h in hours],
        "workers": workers if args.backend != "dask" or not args.scheduler else "the Dask cluster's",
        "wall_hours": [float(f"{h / workers:.3g}") for h in hours] if isinstance(workers, int) else None,
        "note": "upper bound: identical blueprints hit the fitness cache and are not simulated again",
    }


def main(argv: list[str] | None = None) -> int:
    """Run the reproduction; returns the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scale", choices=sorted(SCALES), default="small", help="how much to run (default small)"
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for runs, sweeps and the report")
    parser.add_argument(
        "--backend", choices=BACKENDS, default="process", help="evaluation backend (default process)"
    )
    parser.add_argument("--workers", type=int, default=0, help="worker processes (default 0: one per core)")
    parser.add_argument("--scheduler", default="", help="Dask scheduler address (implies --backend dask)")
    parser.add_argument(
        "--seconds-per-evaluation", type=float, help="state the speed instead of measuring it"
    )
    parser.add_argument(
        "--compat", default="", help="the original's search behaviours to restore: 'original' or switch names"
    )
    parser.add_argument("--skip-sweep", action="store_true", help="the main experiment only")
    parser.add_argument("--seeds", type=int, help="seeds per encoding instead of the scale's")
    parser.add_argument("--sweep-seeds", type=int, help="seeds per sweep cell instead of the scale's")
    parser.add_argument(
        "--encodings", nargs="+", choices=ENCODING_NAMES, default=list(ENCODING_NAMES),
        help="run only these encodings (default all four)",
    )
    parser.add_argument("--skip-report", action="store_true", help="no report at the end")
    parser.add_argument("--estimate-only", action="store_true", help="print the cost estimate and stop")
    parser.add_argument(
        "--no-video", action="store_true", help="no videos of the best creatures in the report"
    )
    args = parser.parse_args(argv)
    if args.scheduler:
        args.backend = "dask"
    scale = SCALES[args.scale]
    if args.seeds is not None or args.sweep_seeds is not None:
        scale = dataclasses.replace(
            scale, seeds=args.seeds or scale.seeds, sweep_seeds=args.sweep_seeds or scale.sweep_seeds
        )
    try:
        print(json.dumps({"estimate": _estimate(scale, args)}, indent=1), flush=True)
        if args.estimate_only:
            return 0
        started = time.perf_counter()
        with make_backend(
            args.backend, workers=args.workers or None, scheduler=args.scheduler or None
        ) as backend:
            for encoding in args.encodings:
                for seed in range(scale.seeds):
                    run_dir = args.out / "runs" / encoding / f"seed{seed}"
                    config = _config(encoding, seed, scale.population, scale.generations, args)
                    done, _ = evolve_or_resume(config, run_dir, backend=backend)
                    print(f"{run_dir}: {done} ({time.perf_counter() - started:.0f} s)", flush=True)
            # run_sweep writes the manifest first (so a report made meanwhile sees the cells as
            # sweep cells), then runs, resumes or skips each cell on the same backend
            swept = [] if args.skip_sweep else [e for e in scale.sweep_encodings if e in args.encodings]
            for encoding in swept:
                sweep_dir = args.out / "sweeps" / encoding
                config = _config(encoding, 0, scale.sweep_population, scale.sweep_generations, args)
                cells = run_sweep(
                    config, sweep_dir, rates=scale.sweep_rates, seeds=scale.sweep_seeds, backend=backend
                )
                seconds = time.perf_counter() - started
                print(f"{sweep_dir}: {len(cells)} cells done ({seconds:.0f} s)", flush=True)
        if args.skip_report:
            print(json.dumps({"seconds": round(time.perf_counter() - started)}))
            return 0
        report = make_report(
            [args.out / "runs", args.out / "sweeps"], args.out / "report", videos=not args.no_video
        )
    except Rem2dError as exc:
        print(f"reproduce_paper: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"report": report.to_dict(), "seconds": round(time.perf_counter() - started)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
