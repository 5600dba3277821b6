"""Do creatures keep their fitness when moved between the original (Box2D) and rem2d-mj?

Evolves creatures in one engine (or loads them), scores the same blueprints in the other, and
prints, per encoding: the number of creatures, the mean and median fitness in each engine, the
rank (Spearman) correlation between the two, and the share of creatures that keep at least 80 %
of their fitness. With ``--finer K`` it also scores the creatures in the original with each Box2D
step split into K: the original's own agreement with itself at a finer step, the yardstick for
how much a chaotic gait's fitness may change between two faithful simulations.

Directions:

* ``--from original``: the original's EA (``scripts/original_driver.py evolve``, Table 1 rates,
  population ``--population``, ``--generations`` + 1 generations, one run per encoding and seed);
  every generation's best is re-scored in the original exactly as written (the conversion clamps
  the original's out-of-range 0.2 m box widths) and scored in rem2d-mj.
* ``--from rem2d``: rem2d-mj's EA (Table 1 settings) with the same budget; every generation's best
  is scored in the original.
* ``--elites FILE ...``: no evolution; JSON Lines with ``encoding``, ``fitness`` (in the engine
  named by ``--from``) and ``blueprint`` (an ``elites.jsonl`` of either engine's runs is such a
  file). With the original installed, ``--from original`` re-scores them in it first.
  ``tests/data/original_elites.jsonl`` is such a file; it needs no original installed, since its
  original fitness (and, as ``original_finer``, its fitness at a 4x finer Box2D step) is stored.

``--save-elites FILE`` writes the creatures with every fitness found, in the ``--elites`` format.

The original needs its own Python (``shared/reference/running_the_original.md``): pass its
``ModularER_2D`` folder as ``--original`` and its interpreter as ``--original-python`` (or set
``REM2D_ORIGINAL`` and ``REM2D_ORIGINAL_PYTHON``). Without them only ``--elites`` with
``--from original`` works, and the script says so.

Usage::

    python scripts/transfer_check.py --from original --seeds 1 2 --original ORIG --original-python PY
    python scripts/transfer_check.py --from rem2d --seeds 1 --original ORIG --original-python PY
    python scripts/transfer_check.py --elites tests/data/original_elites.jsonl --from original
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from rem2d_mj import Blueprint
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.evaluation import Evaluator
from rem2d_mj.store import read_jsonl

DRIVER = Path(__file__).with_name("original_driver.py")
KEEP = 0.8  # a creature "keeps its gait" when it keeps at least this share of its fitness


@dataclass(frozen=True)
class Creature:
    """One blueprint with its fitness in the engine it was evolved in (``source``) and elsewhere."""

    encoding: str
    seed: int | None
    generation: int | None
    blueprint: dict
    source: float
    target: float = float("nan")
    finer: float = float("nan")  # the original at a finer step (``--finer``)


class Original:
    """The original, run through ``original_driver.py`` under its own interpreter."""

    def __init__(self, folder: str, python: str) -> None:
        if not Path(folder, "REM2D_main.py").is_file():
            raise SystemExit(f"transfer_check: {folder!r} is not the original's ModularER_2D folder")
        if not Path(python).is_file():
            raise SystemExit(f"transfer_check: no interpreter at {python!r} (the original's Python)")
        self.folder, self.python = folder, python

    def _run(self, *args: str) -> str:
        """Run the driver; its stderr (the driver's one-line summary) is returned."""
        cmd = [self.python, "-W", "ignore", str(DRIVER), "--original-dir", self.folder, *args]
        return subprocess.run(
            cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        ).stderr

    def evolve(self, encoding: str, seed: int, generations: int, population: int, out: Path) -> list[dict]:
        if not (out / "elites.jsonl").is_file():
            self._run("evolve", "--encoding", encoding, "--generations", str(generations),
                      "--population", str(population), "--seed", str(seed), "--out", str(out))
        return read_jsonl(out / "elites.jsonl")  # a torn last line (a killed run) is skipped

    def evaluate(self, blueprints: list[dict], *options: str) -> tuple[list[dict], float]:
        """The driver's result per blueprint (``options`` as for ``original_driver.py evaluate``),
        and the seconds its evaluations took."""
        with tempfile.TemporaryDirectory() as tmp:
            src, dst = Path(tmp, "in.jsonl"), Path(tmp, "out.jsonl")
            src.write_text("".join(json.dumps(b) + "\n" for b in blueprints))
            summary = self._run("evaluate", "--in", str(src), "--out", str(dst), *options)
            results = read_jsonl(dst)
        return results, float(summary.split(" blueprints in ")[1].split()[0])

    def score(self, blueprints: list[dict], substeps: int = 1) -> list[float]:
        return [r["fitness"] for r in self.evaluate(blueprints, "--substeps", str(substeps))[0]]


def score_in_rem2d(blueprints: list[dict]) -> list[float]:
    evaluator = Evaluator()
    return [evaluator(Blueprint.from_dict(b)).fitness for b in blueprints]


def evolve_in_rem2d(encoding: str, seed: int, generations: int, population: int, out: Path) -> list[dict]:
    from rem2d_mj import RunConfig
    from rem2d_mj.evolution import evolve

    if not (out / "elites.jsonl").is_file():
        cfg = RunConfig(encoding=encoding, seed=seed).replace(
            ea={"population": population, "generations": generations + 1}, evaluation={"backend": "serial"}
        )
        evolve(cfg, out, overwrite=True)
    return read_jsonl(out / "elites.jsonl")  # a torn last line (a killed run) is skipped


def table(creatures: list[Creature], source: str, target: str) -> tuple[str, dict]:
    """The per-encoding table and its numbers."""
    rows, summary = [], {}
    head = (
        f"{'encoding':9} {'n':>4}  {source + ' mean/median':>22}  {target + ' mean/median':>22}  "
        f"{'rank corr':>9}  {'keep >= 80 %':>12}"
    )
    finer = not all(np.isnan(c.finer) for c in creatures)
    if finer:
        head += f"  {'original at 1/K step: corr, keep':>33}  {'step-robust: n, keep':>20}"
    for name in [*ENCODING_NAMES, "all"]:
        group = [c for c in creatures if name in ("all", c.encoding)]
        if not group:
            continue
        a = np.array([c.source for c in group])
        b = np.array([c.target for c in group])
        rho = float(spearmanr(a, b).statistic) if len(group) > 2 else float("nan")
        keep = float(np.mean(b >= KEEP * a))
        entry = {"n": len(group), "source_mean": float(a.mean()), "source_median": float(np.median(a)),
                 "target_mean": float(b.mean()), "target_median": float(np.median(b)),
                 "rank_correlation": rho, "keep": keep}
        line = (f"{name:9} {len(group):>4}  {a.mean():>11.2f} / {np.median(a):<8.2f}  {b.mean():>11.2f} / "
                f"{np.median(b):<8.2f}  {rho:>9.2f}  {keep:>11.0%}")
        if finer:
            f = np.array([c.finer for c in group])
            orig = a if source == "original" else b
            frho = float(spearmanr(orig, f).statistic) if len(group) > 2 else float("nan")
            fkeep = float(np.mean(f >= KEEP * orig))
            # creatures whose fitness in the original survives its own finer step (within 0.8-1.25x)
            robust = (f >= KEEP * orig) & (f <= orig / KEEP)
            rkeep = float(np.mean(b[robust] >= KEEP * a[robust])) if robust.any() else float("nan")
            entry.update(
                finer_rank_correlation=frho, finer_keep=fkeep, robust_n=int(robust.sum()), robust_keep=rkeep
            )
            line += f"  {frho:>23.2f}, {fkeep:>6.0%}  {int(robust.sum()):>13}, {rkeep:>4.0%}"
        summary[name] = entry
        rows.append(line)
    return "\n".join([head, *rows]), summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="source", choices=("original", "rem2d"), required=True)
    ap.add_argument("--elites", nargs="+", help="score these creatures instead of evolving")
    ap.add_argument("--encodings", nargs="+", choices=ENCODING_NAMES, default=list(ENCODING_NAMES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[1])
    ap.add_argument("--generations", type=int, default=20, help="generations after the initial one")
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--finer", type=int, default=0, help="also score in the original with K Box2D substeps")
    ap.add_argument("--original", default=os.environ.get("REM2D_ORIGINAL"))
    ap.add_argument("--original-python", default=os.environ.get("REM2D_ORIGINAL_PYTHON"))
    ap.add_argument("--out", default="runs/transfer", help="run directories and summary.json go here")
    ap.add_argument("--save-elites", help="write the creatures and their fitness here (JSON Lines)")
    args = ap.parse_args(argv)

    needs_original = args.source == "rem2d" or not args.elites or args.finer
    has_original = bool(args.original and args.original_python)
    original = None
    if needs_original:
        if not has_original:
            print("transfer_check: the original is not installed here (give --original and --original-python,"
                  " see shared/reference/running_the_original.md); only --elites FILE --from original runs "
                  "without it",
                  file=sys.stderr)
            return 2
    if has_original:
        original = Original(args.original, args.original_python)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. the creatures, with their fitness in the source engine
    creatures: list[Creature] = []
    stored_finer: list[float] = []
    if args.elites:
        for path in args.elites:
            for r in read_jsonl(path):
                creatures.append(
                    Creature(r["encoding"], r.get("seed"), r.get("generation"), r["blueprint"], r["fitness"])
                )
                stored_finer.append(float(r.get("original_finer") or "nan"))
    else:
        for encoding in args.encodings:
            for seed in args.seeds:
                where = out / f"{args.source}_{encoding}_s{seed}"
                if args.source == "original":
                    elites = original.evolve(encoding, seed, args.generations, args.population, where)  # type: ignore[union-attr]
                else:
                    elites = evolve_in_rem2d(encoding, seed, args.generations, args.population, where)
                creatures += [
                    Creature(encoding, seed, e["generation"], e["blueprint"], e["fitness"]) for e in elites
                ]
    if args.source == "original" and original is not None:  # the blueprint as written (clamped widths)
        rescored = original.score([c.blueprint for c in creatures])
        creatures = [
            Creature(c.encoding, c.seed, c.generation, c.blueprint, f) for c,
            f in zip(creatures, rescored, strict=False)
        ]

    # 2. the same blueprints in the other engine
    blueprints = [c.blueprint for c in creatures]
    other = score_in_rem2d(blueprints) if args.source == "original" else original.score(blueprints)  # type: ignore[union-attr]
    if args.finer:
        finer = original.score(blueprints, args.finer)  # type: ignore[union-attr]
    elif stored_finer and args.source == "original":
        finer = stored_finer
    else:
        finer = [float("nan")] * len(creatures)
    creatures = [Creature(c.encoding, c.seed, c.generation, c.blueprint, c.source, t, f)
                 for c, t, f in zip(creatures, other, finer, strict=False)]

    target = "rem2d-mj" if args.source == "original" else "original"
    text, summary = table(creatures, "original" if args.source == "original" else "rem2d-mj", target)
    print(text)
    record = {"from": args.source, "summary": summary, "creatures": [
        {"encoding": c.encoding, "seed": c.seed, "generation": c.generation, "source": c.source,
         "target": c.target, "finer": None if np.isnan(c.finer) else c.finer} for c in creatures]}
    (out / f"summary_from_{args.source}.json").write_text(json.dumps(record, indent=1))
    if args.save_elites:
        with open(args.save_elites, "w") as fh:
            for c in creatures:
                row = {"encoding": c.encoding, "seed": c.seed, "generation": c.generation,
                       "fitness": c.source, target.replace("-", "_"): c.target, "blueprint": c.blueprint}
                if not np.isnan(c.finer):
                    row["original_finer"] = c.finer
                fh.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
