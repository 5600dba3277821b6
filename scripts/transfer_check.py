"""Do creatures keep their fitness when moved between the original (Box2D) and rem2d-mj?

Evolves creatures in one engine (or loads them), scores the same blueprints in the other, and
prints, per encoding: the number of creatures, the mean and median fitness in each engine, the
rank (Spearman) correlation between the two, and the share of creatures that keep at least 80 %
of their fitness. With ``--finer K`` it also scores the creatures at 1/K of the step in both
engines (the original with each Box2D step split into K, rem2d-mj at a 0.02/K s physics step):
each engine's agreement with itself, the yardstick for how much a chaotic gait's fitness may
change between two faithful simulations. Creatures whose fitness survives the finer step of the
engine they were evolved in (within 0.8-1.25x) are *step-robust*: their gait is a property of the
physics rather than of that engine's 0.02 s discretisation. Those that survive it in both engines
are *robust in both*: on them the two engines are compared on gaits each computes robustly, so
what differs there is the world, not a discretisation's luck. The column *from its 1/K step*
compares the source engine's finer-step fitness with the other engine's: an elite's fitness where
it was evolved is the best of many draws (evolution picks the lucky ones, and so overrates them),
while its finer-step fitness is a fresh measurement of the same gait that nothing selected.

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
  original fitness (and, as ``original_finer``, its fitness at a 4x finer Box2D step) is stored,
  as is rem2d-mj's at a 4x finer step (``rem2d_mj_finer``).
  ``tests/data/rem2d_elites.jsonl`` is its reverse (``--from rem2d``): rem2d-mj's elites with
  their fitness in the original (``original``) and both engines' at a 4x finer step stored, so
  it needs no original either.

``--save-elites FILE`` writes the creatures with every fitness found, in the ``--elites`` format.

``--confidence B`` adds 95 % intervals of each encoding's rank correlation and keep, from B
bootstrap draws of its runs (whole runs, since a run's generation bests are one lineage).

``--home`` scores the creatures again in the engine they come from instead of the other; with
``--nudge DX`` that is the engine's agreement with itself when the creature's start is moved DX m
(the chance that the transfer figures carry, measured at home).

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

import mujoco
import numpy as np
from scipy.stats import spearmanr

from rem2d_mj import Blueprint
from rem2d_mj.atomic import write_text_atomic
from rem2d_mj.controller import CONTROL_DT
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.episode import root_joints
from rem2d_mj.evaluation import EvalConfig, Evaluator, prepare, run
from rem2d_mj.simulation import SimConfig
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
    finer: float = float("nan")  # the source engine at a finer step (``--finer``)
    target_finer: float = float("nan")  # the other engine at a finer step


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
        and the seconds the original's own evaluations took (without the driver's JSON and tree
        conversion)."""
        with tempfile.TemporaryDirectory() as tmp:
            src, dst = Path(tmp, "in.jsonl"), Path(tmp, "out.jsonl")
            src.write_text("".join(json.dumps(b) + "\n" for b in blueprints))
            self._run("evaluate", "--in", str(src), "--out", str(dst), *options)
            results = read_jsonl(dst)
        return results, sum(r["seconds"] for r in results)

    def develop_ms(self, n: int, mutations: int = 3) -> dict[str, float]:
        """The original's own genome-to-tree step (``genome.create``), ms per genome per encoding,
        on ``n`` random genomes of its EA per encoding mutated ``mutations`` times at Table 1's
        rates (``original_driver.py develop``)."""
        cmd = [self.python, "-W", "ignore", str(DRIVER), "--original-dir", self.folder, "develop",
               "--n", str(n), "--mutations", str(mutations)]
        out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        return dict(json.loads(out.stdout.strip().splitlines()[-1])["ms_per_develop"])

    def score(self, blueprints: list[dict], substeps: int = 1, nudge: float = 0.0) -> list[float]:
        options = ("--substeps", str(substeps), f"--nudge={nudge!r}")
        return [r["fitness"] for r in self.evaluate(blueprints, *options)[0]]


def score_in_rem2d(blueprints: list[dict], substeps: int = 1, nudge: float = 0.0) -> list[float]:
    """rem2d-mj's fitness of each blueprint, at a ``CONTROL_DT / substeps`` physics step, with the
    root's start moved ``nudge`` m to the right (0: where the blueprint puts it)."""
    config = EvalConfig()
    if substeps > 1:
        config = EvalConfig(simulation=SimConfig(timestep=CONTROL_DT / substeps))
    if not nudge:
        evaluator = Evaluator(config)
        return [evaluator(Blueprint.from_dict(b)).fitness for b in blueprints]
    out = []
    for b in blueprints:
        prepared = prepare(Blueprint.from_dict(b), config)
        model = prepared.model
        model.body_pos[root_joints(model)[2], 0] += nudge
        out.append(run(prepared, mujoco.MjData(model), config).fitness)
    return out


def evolve_in_rem2d(encoding: str, seed: int, generations: int, population: int, out: Path) -> list[dict]:
    from rem2d_mj import RunConfig
    from rem2d_mj.evolution import evolve

    if not (out / "elites.jsonl").is_file():
        cfg = RunConfig(encoding=encoding, seed=seed).replace(
            ea={"population": population, "generations": generations + 1}, evaluation={"backend": "serial"}
        )
        evolve(cfg, out, overwrite=True)
    return read_jsonl(out / "elites.jsonl")  # a torn last line (a killed run) is skipped


def _robust(fitness: np.ndarray, finer: np.ndarray) -> np.ndarray:
    """Whether each fitness survives its engine's finer step (within 0.8-1.25x; unknown: no)."""
    return (finer >= KEEP * fitness) & (finer <= fitness / KEEP)


def table(creatures: list[Creature], source: str, target: str) -> tuple[str, dict]:
    """The per-encoding table and its numbers."""
    rows, summary = [], {}
    head = (
        f"{'encoding':9} {'n':>4}  {source + ' mean/median':>22}  {target + ' mean/median':>22}  "
        f"{'rank corr':>9}  {'keep >= 80 %':>12}"
    )
    finer = not all(np.isnan(c.finer) for c in creatures)
    both = finer and not all(np.isnan(c.target_finer) for c in creatures)
    if finer:
        head += (f"  {source + ' at 1/K step: corr, keep':>33}  {'step-robust: n, keep':>20}"
                 f"  {'from its 1/K step: corr, keep':>29}")
    if both:
        head += f"  {'robust in both: n, corr, keep':>29}"
    for name in [*ENCODING_NAMES, "all"]:
        group = [c for c in creatures if name in ("all", c.encoding)]
        if not group:
            continue
        a = np.array([c.source for c in group])
        b = np.array([c.target for c in group])
        rho, keep = _transfer(a, b)
        entry = {"n": len(group), "source_mean": float(a.mean()), "source_median": float(np.median(a)),
                 "target_mean": float(b.mean()), "target_median": float(np.median(b)),
                 "rank_correlation": rho, "keep": keep}
        line = (f"{name:9} {len(group):>4}  {a.mean():>11.2f} / {np.median(a):<8.2f}  {b.mean():>11.2f} / "
                f"{np.median(b):<8.2f}  {rho:>9.2f}  {keep:>11.0%}")
        if finer:
            f = np.array([c.finer for c in group])
            frho = float(spearmanr(a, f).statistic) if len(group) > 2 else float("nan")
            fkeep = float(np.mean(f >= KEEP * a))
            # creatures whose fitness survives their own engine's finer step
            robust = _robust(a, f)
            rkeep = float(np.mean(b[robust] >= KEEP * a[robust])) if robust.any() else float("nan")
            # the same gaits measured without the selection: an elite's fitness where it was evolved
            # is the best of a population's draws, its finer-step fitness a fresh measurement
            urho, ukeep = _transfer(f, b)
            entry.update(
                finer_rank_correlation=frho, finer_keep=fkeep, robust_n=int(robust.sum()), robust_keep=rkeep,
                unselected_rank_correlation=urho, unselected_keep=ukeep,
            )
            line += (f"  {frho:>23.2f}, {fkeep:>6.0%}  {int(robust.sum()):>13}, {rkeep:>4.0%}"
                     f"  {urho:>22.2f}, {ukeep:>4.0%}")
            if both:
                # ... and in the other engine too: gaits both engines compute robustly
                tf = np.array([c.target_finer for c in group])
                sure = robust & _robust(b, tf)
                n = int(sure.sum())
                brho = float(spearmanr(a[sure], b[sure]).statistic) if n > 2 else float("nan")
                bkeep = float(np.mean(b[sure] >= KEEP * a[sure])) if n else float("nan")
                entry.update(
                    target_finer_rank_correlation=float(spearmanr(b, tf).statistic) if len(group) > 2
                    else float("nan"),
                    both_robust_n=n, both_robust_rank_correlation=brho, both_robust_keep=bkeep,
                )
                line += f"  {n:>16}, {brho:>5.2f}, {bkeep:>4.0%}"
        summary[name] = entry
        rows.append(line)
    return "\n".join([head, *rows]), summary


def _transfer(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Rank correlation and keep ≥ 80 % of creatures scored ``a`` in their engine and ``b`` in the other
    (no correlation, NaN, for fewer than 3 creatures or a constant side)."""
    defined = len(a) > 2 and np.ptp(a) > 0 and np.ptp(b) > 0
    rho = float(spearmanr(a, b).statistic) if defined else float("nan")
    return rho, float(np.mean(b >= KEEP * a))


def _figures(group: list[Creature], unselected: bool = False) -> tuple[float, ...]:
    """:func:`_transfer` of a group of creatures; ``unselected``: from their finer-step fitness,
    followed by the difference of that rank correlation from the source engine's own 0.02 s step's
    (its fitness against the same finer step)."""
    if not unselected:
        return _transfer(np.array([c.source for c in group]), np.array([c.target for c in group]))
    finer = np.array([c.finer for c in group])
    rho, keep = _transfer(finer, np.array([c.target for c in group]))
    own, _ = _transfer(finer, np.array([c.source for c in group]))
    return rho, keep, rho - own


def confidence(creatures: list[Creature], resamples: int, seed: int = 0) -> tuple[str, dict]:
    """95 % intervals of each encoding's rank correlation and keep, by resampling its runs.

    The creatures of one run (one encoding and seed: the lineage bests of its generations) are not
    independent, so the bootstrap draws whole runs: per encoding, as many runs as it has, with
    replacement (``resamples`` times, from ``seed``), and the figures of the creatures drawn; "all"
    draws each encoding's runs so, side by side. Percentile intervals (2.5 and 97.5 %). With a
    single run an encoding's interval says nothing, and is not given. Where every creature has its
    finer-step fitness, the same draws also give the intervals of the *from its 1/K step* figures
    and of their rank correlation's difference from the source engine's own step (a paired
    comparison: both against the same finer step, in the same draw).
    """
    rng = np.random.default_rng(seed)
    runs: dict[str, dict[object, list[Creature]]] = {}
    for c in creatures:
        runs.setdefault(c.encoding, {}).setdefault(c.seed, []).append(c)
    unselected = not any(np.isnan(c.finer) for c in creatures)
    draws: dict[str, list[tuple[float, ...]]] = {name: [] for name in [*runs, "all"]}
    for _ in range(resamples):
        everything: list[Creature] = []
        for name, by_seed in runs.items():
            groups = list(by_seed.values())
            drawn = [c for i in rng.integers(len(groups), size=len(groups)) for c in groups[i]]
            everything += drawn
            draws[name].append(_figures(drawn) + (_figures(drawn, True) if unselected else ()))
        draws["all"].append(_figures(everything) + (_figures(everything, True) if unselected else ()))
    head = f"{'encoding':9} {'runs':>4}  {'rank corr, 95 %':>16}  {'keep >= 80 %, 95 %':>18}"
    if unselected:
        head += (f"  {'from its 1/K step: rank corr, 95 %':>34}  {'keep, 95 %':>14}"
                 f"  {'less its own step, 95 %':>24}")
    lines, summary = [head], {}
    for name in [*ENCODING_NAMES, "all"]:
        if name not in draws:
            continue
        n_runs = sum(len(v) for v in runs.values()) if name == "all" else len(runs[name])
        if n_runs < 2:
            lines.append(f"{name:9} {n_runs:>4}  {'(one run)':>16}")
            continue
        rho = np.array([d[0] for d in draws[name]])
        keep = np.array([d[1] for d in draws[name]])
        r_lo, r_hi = np.nanpercentile(rho, [2.5, 97.5])
        k_lo, k_hi = np.percentile(keep, [2.5, 97.5])
        summary[name] = {"runs": n_runs, "rank_correlation_95": [float(r_lo), float(r_hi)],
                         "keep_95": [float(k_lo), float(k_hi)]}
        line = (f"{name:9} {n_runs:>4}  {f'[{r_lo:.2f}, {r_hi:.2f}]':>16}  "
                f"{f'[{100 * k_lo:.0f} %, {100 * k_hi:.0f} %]':>18}")
        if unselected:
            u_lo, u_hi = np.nanpercentile([d[2] for d in draws[name]], [2.5, 97.5])
            v_lo, v_hi = np.percentile([d[3] for d in draws[name]], [2.5, 97.5])
            w_lo, w_hi = np.nanpercentile([d[4] for d in draws[name]], [2.5, 97.5])
            summary[name].update(unselected_rank_correlation_95=[float(u_lo), float(u_hi)],
                                 unselected_keep_95=[float(v_lo), float(v_hi)],
                                 unselected_less_own_step_95=[float(w_lo), float(w_hi)])
            line += (f"  {f'[{u_lo:.2f}, {u_hi:.2f}]':>34}  "
                     f"{f'[{100 * v_lo:.0f} %, {100 * v_hi:.0f} %]':>14}  "
                     f"{f'[{w_lo:+.2f}, {w_hi:+.2f}]':>24}")
        lines.append(line)
    return "\n".join(lines), summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="source", choices=("original", "rem2d"), required=True)
    ap.add_argument("--elites", nargs="+", help="score these creatures instead of evolving")
    ap.add_argument("--encodings", nargs="+", choices=ENCODING_NAMES, default=list(ENCODING_NAMES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[1])
    ap.add_argument("--generations", type=int, default=20, help="generations after the initial one")
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--finer", type=int, default=0,
                    help="also score at 1/K step in both engines (each one's agreement with itself)")
    ap.add_argument("--nudge", type=float, default=0.0,
                    help="move the creature's start this many m to the right in the engine that scores it "
                         "(rem2d-mj with --from original, the original with --from rem2d): how much of "
                         "a figure is chance")
    ap.add_argument("--home", action="store_true",
                    help="score the creatures in the engine they come from instead of the other (with "
                         "--nudge: that engine's agreement with itself under a moved start)")
    ap.add_argument("--original", default=os.environ.get("REM2D_ORIGINAL"))
    ap.add_argument("--original-python", default=os.environ.get("REM2D_ORIGINAL_PYTHON"))
    ap.add_argument("--out", default="runs/transfer", help="run directories and summary.json go here")
    ap.add_argument("--save-elites", help="write the creatures and their fitness here (JSON Lines)")
    ap.add_argument("--confidence", type=int, default=0, metavar="B",
                    help="also print 95 %% intervals of each encoding's figures, from B bootstrap draws "
                         "of its runs (the creatures' seeds)")
    args = ap.parse_args(argv)
    if args.confidence < 0:
        print(f"transfer_check: --confidence takes a number of draws >= 0, got {args.confidence}",
              file=sys.stderr)
        return 2

    scores_in = {"original": "rem2d", "rem2d": "original"}[args.source] if not args.home else args.source
    target = "rem2d-mj" if scores_in == "rem2d" else "original"
    if args.home:
        target += f" (start moved {args.nudge:g} m)" if args.nudge else " (again)"
    keys = ("original", "rem2d_mj")
    source_key, target_key = keys if args.source == "original" else keys[::-1]
    stored = [read_jsonl(path) for path in args.elites or []]

    def all_stored(key: str) -> bool:
        return bool(stored) and all(key in r for rows in stored for r in rows)

    # what the original must compute: its fitness and (with --finer) its finer-step fitness, where
    # the files do not hold them
    needs_original = (
        not args.elites
        or (scores_in == "original" and (args.home or not all_stored("original") or bool(args.nudge)))
        or (args.finer > 0 and not all_stored("original_finer"))
    )
    has_original = bool(args.original and args.original_python)
    original = None
    if needs_original and not has_original:
        print("transfer_check: the original is not installed here (give --original and --original-python,"
              " see shared/reference/running_the_original.md); only --elites files with the original's"
              " fitness stored run without it",
              file=sys.stderr)
        return 2
    if has_original:
        original = Original(args.original, args.original_python)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. the creatures, with their fitness in the source engine
    creatures: list[Creature] = []
    stored_other: list[float] = []
    stored_finer: dict[str, list[float]] = {key: [] for key in keys}  # each engine's, by its key
    if args.elites:
        for rows in stored:
            for r in rows:
                creatures.append(
                    Creature(r["encoding"], r.get("seed"), r.get("generation"), r["blueprint"], r["fitness"])
                )
                stored_other.append(float(r.get(target_key, "nan")))
                for key in keys:
                    stored_finer[key].append(float(r.get(f"{key}_finer") or "nan"))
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

    # 2. the same blueprints in the other engine (the original's fitness as stored, without it)
    # (with --home: again in the engine they come from)
    blueprints = [c.blueprint for c in creatures]
    if scores_in == "rem2d":
        other = score_in_rem2d(blueprints, nudge=args.nudge)
    elif original is not None:
        other = original.score(blueprints, nudge=args.nudge)
    else:
        other = stored_other
    # 3. optionally, both engines at a finer step (each one's agreement with itself): rem2d-mj
    # computes its own; the original's is computed where it is installed, else taken as stored
    nan = [float("nan")] * len(creatures)
    finer = {key: stored_finer[key] or nan for key in keys}
    if args.finer:
        finer["rem2d_mj"] = score_in_rem2d(blueprints, args.finer)
        if original is not None:
            finer["original"] = original.score(blueprints, args.finer)
    if args.home:  # the scoring engine is the source's: no other engine's finer step belongs here
        finer[target_key] = nan
    creatures = [Creature(c.encoding, c.seed, c.generation, c.blueprint, c.source, t, f, tf)
                 for c, t, f, tf in zip(creatures, other, finer[source_key], finer[target_key], strict=False)]

    text, summary = table(creatures, "original" if args.source == "original" else "rem2d-mj", target)
    print(text)
    intervals: dict = {}
    if args.confidence:
        text, intervals = confidence(creatures, args.confidence)
        print(f"\n{args.confidence} bootstrap draws of the runs:\n{text}")
    record = {"from": args.source, "summary": summary, "confidence": intervals, "creatures": [
        {"encoding": c.encoding, "seed": c.seed, "generation": c.generation, "source": c.source,
         "target": c.target, "finer": None if np.isnan(c.finer) else c.finer,
         "target_finer": None if np.isnan(c.target_finer) else c.target_finer} for c in creatures]}
    write_text_atomic(out / f"summary_from_{args.source}.json", json.dumps(record, indent=1))
    if args.save_elites and args.home:
        print("transfer_check: --save-elites is not written with --home (the other engine was not run)",
              file=sys.stderr)
    elif args.save_elites:
        lines = []
        for c in creatures:
            row = {"encoding": c.encoding, "seed": c.seed, "generation": c.generation,
                   "fitness": c.source, target_key: c.target, "blueprint": c.blueprint}
            if not np.isnan(c.finer):
                row[f"{source_key}_finer"] = c.finer
            if not np.isnan(c.target_finer):
                row[f"{target_key}_finer"] = c.target_finer
            lines.append(json.dumps(row) + "\n")
        write_text_atomic(args.save_elites, "".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
