"""Worker memory over many evaluations (not a test): RSS before, during and after N evaluations
in one process with one Evaluator, on random creatures of all four encodings.

Usage: python scripts/memory_check.py [--evaluations 10000]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from rem2d_mj import ENCODING_NAMES, get_encoding
from rem2d_mj.evaluation import Evaluator


def rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--evaluations", type=int, default=10_000)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(7)
    encodings = [get_encoding(n) for n in ENCODING_NAMES]
    ev = Evaluator()
    samples = []
    for i in range(args.evaluations):
        enc = encodings[i % len(encodings)]
        ev(enc.develop(enc.random_genome(rng)))
        if i % max(1, args.evaluations // 20) == 0 or i == args.evaluations - 1:
            samples.append((i + 1, round(rss_mb(), 1)))
    first_half = [r for n, r in samples if n <= args.evaluations // 2]
    out = {"evaluations": args.evaluations, "rss_mb": samples, "rss_max_mb": max(r for _, r in samples),
           "growth_second_half_mb": samples[-1][1] - (first_half[-1] if first_half else samples[0][1])}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
