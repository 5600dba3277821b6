"""Two source trees side by side (not a test): whole evaluation ÷ bare stepping in each, alternated.

A change that makes an evaluation's fixed cost smaller without changing any result moves
``bench.py``'s ratios by less than the machine's drift between two sittings. This script runs the
measure of ``bench.py``'s ``over_bare_interleaved`` in each given tree (a checkout of rem2d-mj,
for example one made with ``git worktree add DIR COMMIT``), each run in a process of its own that
imports that tree's ``rem2d_mj`` and ``scripts/bench.py``, the trees taken in turn ``--rounds``
times: the benchmark's random creatures (``small_set``), their structures compiled first, then
each creature's evaluation from its blueprint timed next to the bare C stepping of its model, the
order alternated, over ``--passes`` passes. Both trees must give the same fitness for every
creature (asserted), and both need ``bench.holding_all`` and ``bench.interleaved_over_bare``.

Prints one JSON line per run (the tree and its ratio), then the median ratio of each tree.

    python scripts/bench_trees.py /work/before /work/after --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

# what each run does, in the tree's own code (its path is argv[1])
CHILD = r"""
import json, sys
tree, per_encoding, passes = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
sys.path[:0] = [tree, tree + "/scripts"]
import bench
import rem2d_mj
from rem2d_mj import EvalConfig
from rem2d_mj.evaluation import Evaluator, prepare
assert rem2d_mj.__file__.startswith(tree), rem2d_mj.__file__
config = EvalConfig()
blueprints = bench.developed(bench.small_set(per_encoding))
evaluator = Evaluator(config)
evaluator.model_cache = bench.holding_all(config, len(blueprints))
results = [evaluator(bp) for bp in blueprints]
assert [evaluator(bp) for bp in blueprints] == results
steps = [r.steps for r in results]
models = [prepare(bp, config).model for bp in blueprints]
targets = [prepare(bp, config).targets(1, n) for bp, n in zip(blueprints, steps)]
ratio = bench.interleaved_over_bare(evaluator, blueprints, models, targets, steps, passes)
print(json.dumps({"tree": tree, "ratio": ratio, "fitness": [r.fitness for r in results]}))
"""


def run(tree: Path, per_encoding: int, passes: int) -> dict[str, object]:
    """One run in ``tree``'s code: its whole ÷ bare and every creature's fitness."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(tree), str(per_encoding), str(passes)],
        capture_output=True, text=True, env=env, check=False,
    )
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        raise SystemExit(f"bench_trees: the run in {tree} failed: {tail[0]}")
    out: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("trees", nargs="+", type=Path, help="checkouts of rem2d-mj to compare")
    parser.add_argument("--rounds", type=int, default=3, help="runs of each tree, taken in turn")
    parser.add_argument("--passes", type=int, default=2, help="passes over the creatures a run")
    parser.add_argument("--per-encoding", type=int, default=50, help="random creatures per encoding")
    args = parser.parse_args(argv)
    for tree in args.trees:
        if not (tree / "rem2d_mj" / "__init__.py").is_file() or not (tree / "scripts" / "bench.py").is_file():
            parser.error(f"{tree} is not a checkout of rem2d-mj (no rem2d_mj/ and scripts/bench.py)")
    if args.rounds < 1 or args.passes < 1 or args.per_encoding < 1:
        parser.error("--rounds, --passes and --per-encoding must be at least 1")
    trees = [tree.resolve() for tree in args.trees]
    ratios: dict[str, list[float]] = {str(tree): [] for tree in trees}
    fitness: list[object] | None = None
    for _ in range(args.rounds):
        for tree in trees:
            out = run(tree, args.per_encoding, args.passes)
            if fitness is None:
                fitness = out["fitness"]  # type: ignore[assignment]
            elif out["fitness"] != fitness:
                raise SystemExit(f"bench_trees: {tree} gives other results than {trees[0]}")
            ratios[str(tree)].append(float(out["ratio"]))  # type: ignore[arg-type]
            print(json.dumps({k: v for k, v in out.items() if k != "fitness"}), flush=True)
    print(json.dumps({"median_ratio": {tree: statistics.median(r) for tree, r in ratios.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
