"""The physics timestep study (not a test): which timestep/substep settings are cheapest and stable.

For each candidate physics timestep (control stays at 50 Hz, so substeps = 0.02 s / timestep):
* 1,000 random creatures (250 per encoding, each a random genome mutated 3 times at its Table 1
  rates) and 100 evolved ones (the 25 best distinct blueprints of a short run per encoding,
  evolved at that timestep, so evolution had the chance to exploit its artefacts) are evaluated;
* stability: no flagged evaluation (NaN, MuJoCo reset warning, explosion), no tunnelling (no module
  centre ever more than 0.05 m below the terrain surface under it), no energy blow-up (speeds stay
  below 50 m/s);
* accuracy: the evolved creatures' fitness is compared with a 4x finer timestep, and, as the floor
  any timestep must be judged against, with the same timestep and the root started 1 um further
  right (the creatures' dynamics are chaotic: contacts make or break on tiny differences).

Usage: python scripts/timestep_study.py [--quick] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from rem2d_mj import Blueprint, EvalConfig, SimConfig, generate_terrain, get_encoding
from rem2d_mj.config import RunConfig
from rem2d_mj.encodings import ENCODING_NAMES, MutationRates
from rem2d_mj.episode import Root
from rem2d_mj.evaluation import prepare, run
from rem2d_mj.evolution import evolve
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.store import read_population, saved_generations

CANDIDATES = (0.02, 0.01, 0.005)  # s (0.02: the original's own Box2D step, rem2d-mj's default)
TUNNEL_TOLERANCE = 0.05  # m below the surface
MAX_BODY_SPEED = 50.0  # m/s
NUDGE = 1e-6  # m: start offset that measures how chaotic the evolved creatures are


def random_creatures(n_per_encoding: int, seed: int = 11) -> list[Blueprint]:
    rng = np.random.default_rng(seed)
    out = []
    for name in ENCODING_NAMES:
        enc, p = get_encoding(name), TABLE1[name]
        rates = MutationRates(p.controller_rate, p.morphology_rate, p.sigma)
        for _ in range(n_per_encoding):
            g = enc.random_genome(rng)
            for _ in range(3):
                g = enc.mutate(g, rates, rng)
            out.append(enc.develop(g))
    return out


def evolved_creatures(
    per_encoding: int, generations: int, population: int, timestep: float
) -> list[Blueprint]:
    """The best distinct blueprints of a short run per encoding, evolved at ``timestep``."""
    out: list[Blueprint] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ENCODING_NAMES:
            cfg = RunConfig(encoding=name, seed=1).replace(
                ea={"population": population, "generations": generations}, simulation={"timestep": timestep}
            )
            evolve(cfg, Path(tmp) / name)
            last = saved_generations(Path(tmp) / name)[-1]
            pop = sorted(read_population(Path(tmp) / name, last), key=lambda r: -r["fitness"])
            seen: list[Blueprint] = []
            for record in pop:
                bp = Blueprint.from_dict(record["blueprint"])
                if bp not in seen:
                    seen.append(bp)
                if len(seen) == per_encoding:
                    break
            out.extend(seen)
    return out


def evaluate_checked(bp: Blueprint, timestep: float, nudge: float = 0.0) -> dict[str, float]:
    """Evaluate ``bp`` at ``timestep`` with stability checks; ``nudge`` shifts the root's start x (m)."""
    config = EvalConfig(simulation=SimConfig(timestep=timestep))
    prepared = prepare(bp, config)  # the model carries the timestep
    model = prepared.model
    data = mujoco.MjData(model)
    root = Root(model, data)
    data.qpos[root.qpos[0]] = nudge
    terrain = generate_terrain(config.terrain)
    bodies = np.array([model.body(f"m{i}").id for i in prepared.morphology.expressed])
    worst = {"penetration": 0.0, "speed": 0.0}

    def check(step: int, d: mujoco.MjData, wall: float) -> None:
        xyz = d.xpos[bodies]
        inside = (xyz[:, 0] >= terrain.x[0]) & (xyz[:, 0] <= terrain.x[-1])
        if inside.any():
            ground = np.interp(xyz[inside, 0], terrain.x, terrain.z)
            worst["penetration"] = max(worst["penetration"], float((ground - xyz[inside, 2]).max()))
        worst["speed"] = max(worst["speed"], float(np.abs(root.velocity()[:2]).max()))

    t0 = time.perf_counter()
    result = run(prepared, data, config, on_step=check)
    return {"fitness": result.fitness, "flagged": bool(result.flags), "steps": result.steps,
            "seconds": time.perf_counter() - t0, **worst}


def study(creatures: list[Blueprint], timestep: float, nudge: float = 0.0) -> list[dict[str, float]]:
    return [evaluate_checked(bp, timestep, nudge) for bp in creatures]


def relative_changes(rows: list[dict[str, float]], reference: list[dict[str, float]]) -> dict[str, float]:
    rel = [abs(a["fitness"] - b["fitness"]) / b["fitness"] for a, b in zip(rows, reference, strict=True)]
    mean_a = float(np.mean([r["fitness"] for r in rows]))
    mean_b = float(np.mean([r["fitness"] for r in reference]))
    return {"mean": float(np.mean(rel)), "median": float(np.median(rel)), "p90": float(np.quantile(rel, 0.9)),
            "mean_fitness": abs(mean_a - mean_b) / mean_b}


def summarise(rows: list[dict[str, float]]) -> dict[str, float]:
    return {
        "flagged": int(sum(r["flagged"] for r in rows)),
        "tunnelled": int(sum(r["penetration"] > TUNNEL_TOLERANCE for r in rows)),
        "blown_up": int(sum(r["speed"] > MAX_BODY_SPEED for r in rows)),
        "max_penetration_m": float(max(r["penetration"] for r in rows)),
        "mean_fitness": float(np.mean([r["fitness"] for r in rows])),
        "ms_per_control_step": float(1e3 * sum(r["seconds"] for r in rows) / sum(r["steps"] for r in rows)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json")
    parser.add_argument("--candidates", type=float, nargs="+", default=list(CANDIDATES), help="timesteps (s)")
    args = parser.parse_args(argv)
    rand = random_creatures(10 if args.quick else 250)
    out: dict[str, object] = {"random": len(rand), "candidates": {}}
    for dt in args.candidates:
        evolved = evolved_creatures(
            5 if args.quick else 25, 8 if args.quick else 25, 20 if args.quick else 40, dt
        )
        r_rows, e_rows, fine_rows = study(rand, dt), study(evolved, dt), study(evolved, dt / 4)
        nudged = study(evolved, dt, NUDGE)
        out["candidates"][str(dt)] = {  # type: ignore[index]
            "substeps": round(0.02 / dt),
            "evolved_creatures": len(evolved),
            "random": summarise(r_rows),
            "evolved": summarise(e_rows),
            "evolved_4x_finer": summarise(fine_rows),
            "change_vs_4x_finer": relative_changes(e_rows, fine_rows),
            # the chaos floor: the same timestep, the root started 1 um further right
            "change_vs_nudged_start": relative_changes(nudged, e_rows),
        }
        print(json.dumps({str(dt): out["candidates"][str(dt)]}), flush=True)  # type: ignore[index]
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
