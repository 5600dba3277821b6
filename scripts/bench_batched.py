"""Batched-evaluator benchmark and agreement check (not a test; needs the ``warp`` extra).

Evaluates one population with :class:`rem2d_mj.batched.BatchedEvaluator` (MuJoCo Warp, one world
per creature, grouped by structure) and with the default path (``rem2d_mj.Evaluator``, the model
cache warmed on the same creatures first, as in evolution), and reports:

* evaluations/s of each path (the batched one on its last of ``--calls`` calls, 2 by default:
  the first compiles Warp's kernels for the model sizes it has not seen, and its time is
  reported apart as ``first_call_s``);
* the batched path's time split into preparing (placing, models, moving them to the device) and
  simulating, its number of structure groups and the control steps it launched;
* the agreement of the two paths' fitness: mean and largest absolute difference, the Spearman
  rank correlation, the share within 0.05 m, and the share with the same number of steps and
  the same flags.

The population is the benchmark's (``scripts/bench.py``: random genomes of the four encodings,
each mutated 3 times at its Table-1 rates, ``--population`` of them); with ``--siblings K`` each
of ``population / K`` creatures comes with ``K - 1`` siblings of its structure (module sizes and
controllers jittered, culling redone), as in an evolved population, where two thirds of the
creatures share a structure with one evaluated before. ``--elites FILE`` takes the population
from a JSON-lines file of creatures instead (each line with a ``blueprint``, as the shipped
``tests/data/original_elites.jsonl`` and ``tests/data/rem2d_elites.jsonl``; ``--every K``: every
K-th line): evolved gaits, whose landings the impact rule decides.

Usage (on a GPU machine; ``--device cpu`` runs Warp on the CPU, slowly):

    pip install -e '.[warp]'
    python scripts/bench_batched.py --population 100 [--siblings 4] [--device cuda:0] [--json OUT.json]
    python scripts/bench_batched.py --elites tests/data/original_elites.jsonl --every 4 --device cpu
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time

import numpy as np
from scipy.stats import spearmanr

sys.path.insert(0, os.path.dirname(__file__))
from bench import developed, small_set

from rem2d_mj import Blueprint, EvaluationResult, Evaluator
from rem2d_mj.blueprint import Node
from rem2d_mj.controller import AMPLITUDE_RANGE, FREQUENCY_RANGE, OFFSET_RANGE, PHASE_RANGE
from rem2d_mj.modules import Disc, Rectangle

JITTER = 0.03  # relative jitter of a sibling's module sizes and controller parameters


def sibling(blueprint: Blueprint, rng: np.random.Generator) -> Blueprint:
    """``blueprint`` with every module size and controller parameter scaled by up to ±``JITTER``.

    The tree, the module types and the side-site angles are kept, so the sibling has the
    original's structure unless the new sizes change which modules are culled.
    """

    def scaled(value: float, bounds: tuple[float, float] = (-math.inf, math.inf)) -> float:
        return float(np.clip(value * rng.uniform(1.0 - JITTER, 1.0 + JITTER), *bounds))

    nodes = []
    for node in blueprint.nodes:
        module = node.module
        if isinstance(module, Rectangle):
            module = dataclasses.replace(
                module, width=scaled(module.width), height=scaled(module.height)
            ).clipped()
        elif isinstance(module, Disc):
            module = dataclasses.replace(module, radius=scaled(module.radius)).clipped()
        c = node.controller
        controller = dataclasses.replace(
            c,
            amplitude=scaled(c.amplitude, AMPLITUDE_RANGE),
            phase=scaled(c.phase, PHASE_RANGE),
            frequency=scaled(c.frequency, FREQUENCY_RANGE),
            offset=scaled(c.offset, OFFSET_RANGE),
        )
        nodes.append(Node(module, controller, parent=node.parent, site=node.site, template=node.template))
    return Blueprint(tuple(nodes), blueprint.limits)


def population(size: int, siblings: int, seed: int = 0) -> list[Blueprint]:
    """``size`` blueprints: random ones, each followed by ``siblings - 1`` siblings of it."""
    founders = -(-size // max(1, siblings))
    base = developed(small_set(-(-founders // 4), seed))[:founders]
    rng = np.random.default_rng(seed + 1)
    out: list[Blueprint] = []
    for bp in base:
        out.append(bp)
        out.extend(sibling(bp, rng) for _ in range(siblings - 1))
    return out[:size]


def elites(path: str, every: int = 1) -> list[Blueprint]:
    """The blueprints of every ``every``-th line of a JSON-lines file of creatures."""
    with open(path, encoding="utf-8") as f:
        rows = [json.loads(line) for line in f if line.strip()]
    return [Blueprint.from_dict(row["blueprint"]) for row in rows[::every]]


def agreement(reference: list[EvaluationResult], batched: list[EvaluationResult]) -> dict[str, float]:
    """How closely the batched results follow the reference (default-path) ones."""
    a = np.array([r.fitness for r in reference])
    b = np.array([r.fitness for r in batched])
    diff = np.abs(a - b)
    rho = float(spearmanr(a, b).statistic) if len(a) > 2 and np.ptp(a) > 0 and np.ptp(b) > 0 else float("nan")
    return {
        "mean_abs_diff": float(diff.mean()),
        "max_abs_diff": float(diff.max()),
        "spearman": rho,
        "within_0.05": float((diff <= 0.05).mean()),
        "keep_80": float((b >= 0.8 * a).mean()),
        "same_steps": float(np.mean([r.steps == s.steps for r, s in zip(reference, batched, strict=False)])),
        "same_flags": float(np.mean([r.flags == s.flags for r, s in zip(reference, batched, strict=False)])),
        "mean_fitness_reference": float(a.mean()),
        "mean_fitness_batched": float(b.mean()),
    }


def _outcome(result: EvaluationResult) -> dict[str, object]:
    """A result's JSON form without the module lists."""
    return {k: v for k, v in result.to_dict().items() if k not in ("expressed", "culled")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--siblings", type=int, default=1, help="creatures per structure (1: all random)")
    parser.add_argument(
        "--device", default=None, help="Warp device (default: Warp's, a GPU when there is one)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--elites", default=None, help="a JSON-lines file of creatures, not random ones")
    parser.add_argument("--every", type=int, default=1, help="with --elites: every K-th line")
    parser.add_argument(
        "--calls", type=int, default=2, help="batched calls; the last is timed (the first compiles)"
    )
    parser.add_argument(
        "--json", default=None, help="also write the figures, and each creature's results, to this file"
    )
    args = parser.parse_args(argv)

    import warp

    from rem2d_mj.batched import BatchedEvaluator

    if args.elites:
        blueprints = elites(args.elites, args.every)
    else:
        blueprints = population(args.population, args.siblings, args.seed)
    evaluator = Evaluator()
    for bp in blueprints:  # warm the model cache: the structures are then re-parametrised, as in evolution
        evaluator(bp)
    started = time.perf_counter()
    reference = [evaluator(bp) for bp in blueprints]
    default_s = time.perf_counter() - started

    batched = BatchedEvaluator(device=args.device)
    started = time.perf_counter()
    first = batched(blueprints)
    first_s = time.perf_counter() - started
    results, batched_s = first, first_s
    for _ in range(args.calls - 1):
        started = time.perf_counter()
        results = batched(blueprints)
        batched_s = time.perf_counter() - started
    timing = batched.last_timing
    assert timing is not None
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "device": str(warp.get_device(args.device)),
        "population": len(blueprints),
        "groups": timing.groups,
        "control_steps_launched": timing.control_steps,
        "steps_taken_again": sum(batched.last_impacts),
        "default_evals_per_s": len(blueprints) / default_s,
        "batched_evals_per_s": len(blueprints) / batched_s,
        "batched_prepare_s": timing.prepare,
        "batched_simulate_s": timing.simulate,
        "first_call_s": first_s,
        "repeatable": (
            all(a.fitness == b.fitness for a, b in zip(first, results, strict=False))
            if args.calls > 1
            else None
        ),
        **agreement(reference, results),
    }
    for key, value in report.items():
        print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")
    if args.json:
        report["creatures"] = [
            {"default": _outcome(r), "batched": _outcome(b)} for r, b in zip(reference, results, strict=False)
        ]
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
