"""Model-cache hit rates in evolution runs (not a test): how often a creature's structure was compiled before.

Runs the EA per encoding (Table 1 rates, serial backend, in this process) and reads the
counters of the evaluator the runs used. A hit skips building and compiling the creature's
model (``rem2d_mj._model_cache``); the exact fitness cache of the run (identical blueprints)
is counted apart, since its hits never reach the evaluator.

Usage: python scripts/model_cache_hits.py [--generations 10] [--population 100] [--seed 0]
       [--encodings direct lsystem cppn ce] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from rem2d_mj import ENCODING_NAMES, RunConfig
from rem2d_mj.evolution import _worker, evolve


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--encodings", nargs="+", default=list(ENCODING_NAMES), choices=ENCODING_NAMES)
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.encodings:
            _worker._evaluator.cache_clear()
            cfg = RunConfig(encoding=name, seed=args.seed).replace(
                ea={"population": args.population, "generations": args.generations},
                evaluation={"backend": "serial"},
            )
            started = time.perf_counter()
            summary = evolve(cfg, Path(tmp) / name)
            seconds = time.perf_counter() - started
            cache = _worker._evaluator(cfg.eval_config).model_cache
            out[name] = {
                "evaluations": summary.evaluations,
                "simulated": summary.simulated,
                "model_hits": cache.hits,
                "model_misses": cache.misses,
                "model_hit_rate": cache.hit_rate,
                "seconds": round(seconds, 1),
            }
            print(json.dumps({name: out[name]}), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
