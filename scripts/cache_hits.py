"""Exact-fitness-cache hit rates per encoding in evolution runs with the Table 1 rates (not a test).

Usage: python scripts/cache_hits.py [--generations 30] [--population 100] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from rem2d_mj import ENCODING_NAMES, RunConfig
from rem2d_mj.evolution import evolve


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ENCODING_NAMES:
            cfg = RunConfig(encoding=name, seed=args.seed).replace(
                ea={"population": args.population, "generations": args.generations}
            )
            s = evolve(cfg, Path(tmp) / name)
            out[name] = {"evaluations": s.evaluations, "simulated": s.simulated, "cache_hits": s.cache_hits,
                         "hit_rate": s.cache_hits / s.evaluations, "best": s.best_fitness}
            print(json.dumps({name: out[name]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
