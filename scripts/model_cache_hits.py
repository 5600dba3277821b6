"""Model-cache hit rates in evolution runs (not a test): how often a creature's structure was compiled before.

Runs the EA per encoding (Table 1 rates, serial backend, in this process) and reads the
counters of the evaluator the runs used. A hit skips building and compiling the creature's
model (``rem2d_mj._model_cache``); the exact fitness cache of the run (identical blueprints)
is counted apart, since its hits never reach the evaluator.

With ``--compare`` each run is repeated with the model cache off (``Evaluator(reuse_models=False)``,
by replacing the worker's evaluator factory), alternating which goes first, and the two runs'
wall-clock times and summaries (which must be identical) are reported side by side.

Usage: python scripts/model_cache_hits.py [--generations 10] [--population 100] [--seed 0]
       [--encodings direct lsystem cppn ce] [--compare [--repeats N]] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

from rem2d_mj import ENCODING_NAMES, EvalConfig, Evaluator, RunConfig
from rem2d_mj.evolution import _worker, evolve

_REUSING = _worker._evaluator


@lru_cache(maxsize=4)
def _compiling(config: EvalConfig) -> Evaluator:
    return Evaluator(config, reuse_models=False)


def _run(cfg: RunConfig, folder: Path, reuse: bool) -> tuple[dict, float, Evaluator]:
    """One run with the model cache on or off: its summary, wall-clock seconds and evaluator."""
    factory = _REUSING if reuse else _compiling
    factory.cache_clear()
    _worker._evaluator = factory
    try:
        started = time.perf_counter()
        summary = evolve(cfg, folder, overwrite=True)
        seconds = time.perf_counter() - started
    finally:
        _worker._evaluator = _REUSING
    fields = {k: v for k, v in dataclasses.asdict(summary).items() if k != "run_dir"}
    return fields, seconds, factory(cfg.eval_config)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--encodings", nargs="+", default=list(ENCODING_NAMES), choices=ENCODING_NAMES)
    parser.add_argument(
        "--compare", action="store_true", help="also run with the model cache off, and time both"
    )
    parser.add_argument("--repeats", type=int, default=1, help="with --compare: pairs of runs per encoding")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.encodings:
            cfg = RunConfig(encoding=name, seed=args.seed).replace(
                ea={"population": args.population, "generations": args.generations},
                evaluation={"backend": "serial"},
            )
            summary, seconds, evaluator = _run(cfg, Path(tmp) / name, reuse=True)
            cache = evaluator.model_cache
            row = {
                "evaluations": summary["evaluations"],
                "simulated": summary["simulated"],
                "model_hits": cache.hits,
                "model_misses": cache.misses,
                "model_hit_rate": cache.hit_rate,
                "seconds": round(seconds, 2),
            }
            if args.compare:
                timed: dict[bool, list[float]] = {True: [], False: []}
                for k in range(args.repeats):
                    for reuse in ((False, True) if k % 2 == 0 else (True, False)):
                        other, seconds, _ = _run(cfg, Path(tmp) / name, reuse=reuse)
                        assert other == summary, (other, summary)
                        timed[reuse].append(seconds)
                row["seconds_reuse"] = [round(t, 2) for t in timed[True]]
                row["seconds_compile"] = [round(t, 2) for t in timed[False]]
                row["speedup"] = round(
                    statistics.median(c / r for c, r in zip(timed[False], timed[True], strict=False)), 3
                )
            out[name] = row
            print(json.dumps({name: row}), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
