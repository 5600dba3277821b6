"""The paper's claims, three columns each: the paper, the original at equal budget, rem2d-mj.

The method and the results: docs/replication.md.

Three subcommands:

``original`` runs the protocol's main experiment in the original gym_rem2D (through
``scripts/original_driver.py``, under the original's own Python; see
shared/reference/running_the_original.md): every encoding x ``--seeds`` seeds, population 100,
Table 1 rates, ``--generations`` generations after the initial one, each population of every tenth
generation written as blueprints. One run directory per encoding and seed, ``done`` when finished,
so the command can be stopped and started again; finished runs are skipped.

``original-sweep`` runs the reduced rate sweep of C1 and C2 in the original, the same cells as
``reproduce_paper.py --scale replication`` (per encoding the 4 x 4 rates 0.02, 0.08, 0.32, 1.0,
population 50, generations 0-19, one seed): ``sweeps/<encoding>/c<ctrl>_m<morph>`` under
``--out``, ``done`` when finished. ``--worker K/N`` runs every N-th cell starting at the K-th, so
N processes share the sweep.

``summarize`` reads the original's runs and one or more rem2d-mj protocol folders (made by
``scripts/reproduce_paper.py --scale replication``; the first is rem2d-mj's default, any further
ones are named profiles, e.g. ``--rem2d compat-original=DIR``; the original's own column is
``gym_rem2D``) and writes ``summary.json``, ``claims.csv``
and the figures into ``--out``. Every measure is computed the same way for both engines, from the
runs' blueprints with rem2d-mj's simplified TED.

``summarize --original-summary FILE`` (instead of ``--original DIR``) takes the original's column from
a previous ``summary.json`` rather than from its runs: the original's runs (about 2 core-hours) do
not depend on rem2d-mj's simulated world, so when that world changes only rem2d-mj's columns have to
be recomputed, and the original's run directories need not be kept. What the claims, the pairwise
p-values and the faithfulness use is all in the stored column (``columns["gym_rem2D"]``: per-run
``best``, ``ted_runs``, ...), and C1/C2 come from its stored sweep effects (``sweep["gym_rem2D"]``),
so these are recomputed exactly as from the runs. The figures get what the summary allows: the
original's per-run best in ``best_boxplot.png``, its mean TED per generation in ``ted.png``, and its
best-so-far curves in ``fitness.png`` where the summary holds each run's best per generation
(``best_per_generation``, written by every summarize since it was added; an older summary has none,
and a note in the figure's legends says so); its sweep figure
(``sweep_gym_rem2D.png``) cannot be redrawn without the sweep's cells, so one already in ``--out`` is
kept and listed.

Usage::

    python scripts/replication.py original --original-dir ORIG --original-python ORIG_VENV/bin/python \
        --out results/original --seeds 10 --generations 20
    python scripts/replication.py original-sweep --original-dir ORIG --original-python ORIG_VENV/bin/python \
        --out results/original --worker 1/2    # and --worker 2/2 in a second process
    python scripts/replication.py summarize --original results/original \
        --rem2d rem2d-mj=results/default --rem2d compat-original=results/original-profile \
        --out docs/replication
    python scripts/replication.py summarize --original-summary docs/replication/summary.json \
        --rem2d rem2d-mj=results/default --rem2d compat-original=results/original-profile \
        --out docs/replication
"""

from __future__ import annotations

import argparse
import csv
import gzip
import itertools
import json
import math
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

from rem2d_mj.atomic import atomic_path, write_json_atomic, write_text_atomic
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.diversity import morphological_coordinates, population_ted, sign_paths, tree_edit_distance
from rem2d_mj.encodings import ENCODING_NAMES

HERE = Path(__file__).resolve().parent
TED_EVERY = 10  # generations between stored populations (the original's dumps)
TED_TOLERANCE = 0.20  # a faithful profile's population TED is within 20 % of the original's
ALPHA = 0.05
ENGINE = "gym_rem2D"  # the column of the original code's runs
SWEEP_RATES = (0.02, 0.08, 0.32, 1.0)  # reproduce_paper.py --scale replication's sweep
SWEEP_POPULATION = 50
SWEEP_GENERATIONS = 19  # after the initial one: 20 generations, 1,000 evaluations
SWEEP_SEED = 1
LABELS = {"direct": "Direct", "lsystem": "L-System", "cppn": "CPPN", "ce": "CE"}


@dataclass
class RunData:
    """What the claims need from one run, whichever engine ran it."""

    best: list[float]  # the generation's best fitness, per generation
    ted: dict[int, float]  # mean population TED at the stored generations
    elites: list[Blueprint]  # each generation's best individual
    unique_population: int = 0  # distinct tree shapes over the stored populations

    @property
    def accumulated_best(self) -> float:
        return max(self.best)


@dataclass
class Column:
    """One engine's (or profile's) runs, per encoding."""

    name: str
    runs: dict[str, list[RunData]] = field(default_factory=dict)
    # instead of runs: the column's ``column_summary`` read from a previous summary.json
    stored: dict[str, Any] | None = None


# ---------------------------------------------------------------- reading runs


def _mean_ted(blueprints: list[Blueprint]) -> float:
    return float(np.mean(population_ted(blueprints))) if blueprints else math.nan


def _shapes(blueprints: list[Blueprint]) -> set[frozenset[int]]:
    return {sign_paths(b) for b in blueprints}


def read_original_run(path: Path) -> RunData:
    """A run of ``original_driver.py evolve`` (log.csv, elites.jsonl, population/gen_*.jsonl)."""
    with open(path / "log.csv", newline="") as fh:
        best = [float(row["best"]) for row in csv.DictReader(fh)]
    elites = [Blueprint.from_dict(json.loads(line)["blueprint"]) for line in open(path / "elites.jsonl")]
    ted: dict[int, float] = {}
    shapes: set[frozenset[int]] = set()
    for file in sorted((path / "population").glob("gen_*.jsonl")):
        blueprints = [Blueprint.from_dict(json.loads(line)["blueprint"]) for line in open(file)]
        ted[int(file.stem.split("_")[1])] = _mean_ted(blueprints)
        shapes |= _shapes(blueprints)
    return RunData(best, ted, elites, len(shapes))


def read_rem2d_run(path: Path, every: int = TED_EVERY) -> RunData:
    """A rem2d-mj run directory; TED at every ``every``-th generation (and the last) from its populations."""
    with open(path / "log.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    best = [float(row["fitness_max"]) for row in rows]
    last = len(rows) - 1
    elites = [Blueprint.from_dict(json.loads(line)["blueprint"]) for line in open(path / "elites.jsonl")]
    ted: dict[int, float] = {}
    shapes: set[frozenset[int]] = set()
    for generation in sorted({*range(0, last + 1, every), last}):
        with gzip.open(path / "population" / f"gen_{generation:06d}.jsonl.gz", "rt") as fh:
            blueprints = [Blueprint.from_dict(json.loads(line)["blueprint"]) for line in fh]
        ted[generation] = _mean_ted(blueprints)
        shapes |= _shapes(blueprints)
    return RunData(best, ted, elites, len(shapes))


def read_original(root: Path) -> Column:
    column = Column(ENGINE)
    for encoding in ENCODING_NAMES:
        dirs = sorted(root.glob(f"{encoding}_s*/done"), key=lambda p: int(p.parent.name.split("_s")[1]))
        column.runs[encoding] = [read_original_run(d.parent) for d in dirs]
    return column


# what claims_for, pairwise, faithfulness and tables_markdown read of a column's encoding
STORED_KEYS = ("runs", "best", "best_median", "best_iqr", "best_outliers", "ted", "ted_runs",
               "elite_turnover", "map_jump", "unique_shapes")
# what sweep_claims_from_effects reads of an encoding's sweep effects
EFFECT_KEYS = ("fitness_range_over_morphology_rate", "fitness_p_morphology_rate", "ted_p_controller_rate",
               "ted_p_morphology_rate")


def _generation_keys(values: dict[str, Any]) -> dict[int, Any]:
    """JSON's string keys of a per-generation dict back to the ints ``column_summary`` writes."""
    return {int(g): v for g, v in values.items()}


def read_original_summary(file: Path) -> tuple[Column, dict[str, Any] | None]:
    """The original's column summary and sweep effects (None: none stored) from a previous summary.json.

    A ``ValueError`` with a one-line reason if the file cannot be read or lacks the original's column.
    """
    try:
        data = json.loads(file.read_text())
    except (OSError, ValueError) as error:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ValueError(f"cannot read it ({error})") from None
    columns = data.get("columns") if isinstance(data, dict) else None
    stored = columns.get(ENGINE) if isinstance(columns, dict) else None
    if not isinstance(stored, dict) or not stored:
        raise ValueError(f"it has no column of the original (columns[{ENGINE!r}])")
    summary: dict[str, Any] = {}
    for encoding, values in stored.items():
        if encoding not in ENCODING_NAMES or not isinstance(values, dict):
            raise ValueError(f"columns[{ENGINE!r}][{encoding!r}] is not an encoding's summary")
        missing = [k for k in STORED_KEYS if k not in values]
        if missing:
            raise ValueError(f"columns[{ENGINE!r}][{encoding!r}] lacks {', '.join(missing)}")
        try:
            ted, ted_runs = _generation_keys(values["ted"]), _generation_keys(values["ted_runs"])
        except (AttributeError, TypeError, ValueError):
            raise ValueError(
                f"columns[{ENGINE!r}][{encoding!r}]: ted/ted_runs are not per generation"
            ) from None
        curves = values.get("best_per_generation")  # optional: summaries before it was stored lack it
        if curves is not None and not (
            isinstance(curves, list) and len(curves) == values["runs"]
            and all(isinstance(c, list) and c and all(isinstance(v, (int, float)) for v in c) for c in curves)
        ):
            raise ValueError(
                f"columns[{ENGINE!r}][{encoding!r}]: best_per_generation is not one list per run"
            )
        summary[encoding] = {**values, "ted": ted, "ted_runs": ted_runs}
    sweeps = data.get("sweep")
    effects = sweeps.get(ENGINE) if isinstance(sweeps, dict) else None
    if effects is not None:
        if not isinstance(effects, dict) or not all(
            isinstance(e, dict) and all(k in e for k in EFFECT_KEYS) for e in effects.values()
        ):
            raise ValueError(f"sweep[{ENGINE!r}] is not the sweep's effects per encoding")
    return Column(ENGINE, stored=summary), effects


def read_rem2d(name: str, root: Path) -> Column:
    column = Column(name)
    for encoding in ENCODING_NAMES:
        dirs = sorted((root / "runs" / encoding).glob("seed*"), key=lambda p: int(p.name[4:]))
        finished = [d for d in dirs if json.loads((d / "checkpoint.json").read_text()).get("finished")]
        column.runs[encoding] = [read_rem2d_run(d) for d in finished]
    return column


# ---------------------------------------------------------------- measures


def elite_turnover(run: RunData) -> float:
    """Mean simplified TED between consecutive generations' elites (Fig. 8: how much elites change)."""
    pairs = zip(run.elites[:-1], run.elites[1:], strict=True)
    return float(np.mean([tree_edit_distance(a, b) for a, b in pairs]))


def map_jump(run: RunData) -> float:
    """Mean distance in the morphological map (Fig. 9) between consecutive generations' elites."""
    points = np.array([morphological_coordinates(b) for b in run.elites])
    return float(np.mean(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _mwu(a: list[float], b: list[float]) -> float:
    if len(a) < 2 or len(b) < 2:
        return math.nan
    return float(scipy_stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _outliers(values: list[float]) -> int:
    q1, q3 = np.percentile(values, [25, 75])
    spread = q3 - q1
    return int(sum(v < q1 - 1.5 * spread or v > q3 + 1.5 * spread for v in values))


def column_summary(column: Column) -> dict[str, Any]:
    """Per encoding: accumulated best (per seed, median, IQR, outliers), TED, turnover, map jumps."""
    out: dict[str, Any] = {}
    for encoding, runs in column.runs.items():
        if not runs:
            continue
        best = [r.accumulated_best for r in runs]
        generations = sorted(set.intersection(*(set(r.ted) for r in runs)))
        out[encoding] = {
            "runs": len(runs),
            "generations": len(runs[0].best),
            "best": best,
            "best_median": _median(best),
            "best_iqr": float(np.subtract(*np.percentile(best, [75, 25]))),
            "best_outliers": _outliers(best),
            "best_per_generation": [list(map(float, r.best)) for r in runs],
            "ted": {g: float(np.mean([r.ted[g] for r in runs])) for g in generations},
            "ted_runs": {g: [r.ted[g] for r in runs] for g in generations},
            "elite_turnover": float(np.mean([elite_turnover(r) for r in runs])),
            "map_jump": float(np.mean([map_jump(r) for r in runs])),
            "unique_shapes": float(np.mean([r.unique_population for r in runs])),
            "unique_elite_shapes": float(np.mean([len(_shapes(r.elites)) for r in runs])),
        }
    return out


def pairwise(summary: dict[str, Any]) -> dict[str, float]:
    """The six two-sided Mann-Whitney U p-values of the paper (raw, as the paper reports them)."""
    return {
        f"{a}-{b}": _mwu(summary[a]["best"], summary[b]["best"])
        for a, b in itertools.combinations(ENCODING_NAMES, 2)
        if a in summary and b in summary
    }


def band_noise(values: list[float]) -> float:
    """The share of the splits of one column's runs into two halves whose mean TEDs differ by more
    than ``TED_TOLERANCE``: how often the 20 % band fails between two samples of the same engine."""
    n = len(values)
    if n < 4:
        return math.nan
    splits = list(itertools.combinations(range(n), n // 2))
    misses = 0
    for half in splits:
        a = np.mean([values[i] for i in half])
        b = np.mean([values[i] for i in range(n) if i not in half])
        misses += abs(a / b - 1.0) > TED_TOLERANCE
    return misses / len(splits)


def faithfulness(profile: dict[str, Any], original: dict[str, Any]) -> dict[str, Any]:
    """Per encoding: is the profile indistinguishable from the original?

    Indistinguishable (the issue's criterion): the best's Mann-Whitney p > 0.05 and every stored
    generation's mean population TED within 20 %. Beside it, the same question asked by tests over
    the runs (the best's and every stored generation's TED Mann-Whitney p > 0.05), and how often
    the 20 % band fails between two halves of the original's own runs (``ted_band_noise``).
    """
    out = {}
    for encoding in ENCODING_NAMES:
        if encoding not in profile or encoding not in original:
            continue
        mine, theirs = profile[encoding], original[encoding]
        p = _mwu(mine["best"], theirs["best"])
        generations = [g for g in theirs["ted"] if g in mine["ted"]]
        ted = {g: mine["ted"][g] / theirs["ted"][g] - 1.0 for g in generations}
        ted_p = {g: _mwu(mine["ted_runs"][g], theirs["ted_runs"][g]) for g in generations}
        out[encoding] = {
            "best_p": p,
            "ted_relative_difference": ted,
            "ted_p": ted_p,
            "ted_band_noise": {g: band_noise(theirs["ted_runs"][g]) for g in generations},
            "indistinguishable": bool(p > ALPHA and all(abs(d) <= TED_TOLERANCE for d in ted.values())),
            "indistinguishable_by_test": bool(p > ALPHA and all(q > ALPHA for q in ted_p.values())),
        }
    return out


# ---------------------------------------------------------------- the claims

PAPER = {
    "C1": "the morphological rate affects L-System fitness more than direct (Fig. 4a-b)",
    "C2": "controller rate changes only the CPPN's TED; morphological rate only direct, L-System, CE's "
          "(Fig. 4c-d)",
    "C3": "direct vs L-System: no significant difference (p > 0.2)",
    "C4": "direct vs CPPN: p < 0.001",
    "C5": "direct vs CE: p < 0.001",
    "C6": "L-System vs CPPN: p < 0.001",
    "C7": "L-System vs CE: p < 0.001",
    "C8": "CPPN vs CE: p < 0.002",
    "C9": "direct and L-System reach higher fitness than CPPN and CE",
    "C10": "direct and CPPN spread less across runs; L-System and CE have more outliers",
    "C11": "population TED: L-System > CE > CPPN > direct",
    "C12": "elites change most over time in direct and L-System; the networks' converge sooner (Fig. 8)",
    "C13": "direct moves locally in the morphological map, L-System and the networks jump; the networks "
           "find few unique morphologies (Fig. 9)",
}
PAIRS = {"C3": ("direct", "lsystem", None), "C4": ("direct", "cppn", 0.001), "C5": ("direct", "ce", 0.001),
         "C6": ("lsystem", "cppn", 0.001), "C7": ("lsystem", "ce", 0.001), "C8": ("cppn", "ce", 0.002)}


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else (f"{x:.2g}" if abs(x) < 0.01 else f"{x:.3g}")


def _share(parts: Any) -> float:
    """The share of a claim's parts that hold (1: all, 0: none)."""
    values = [bool(p) for p in parts]
    return sum(values) / len(values)


def _listing(values: dict[str, Any], fmt: str = ".1f") -> str:
    """One value per encoding, labelled, in the encodings' order."""
    return ", ".join(f"{LABELS[e]} {values[e]:{fmt}}" for e in ENCODING_NAMES)


def _trees_over_networks(values: dict[str, float]) -> float:
    """The share of (tree encoding, generator network) pairs where the tree's value is the higher."""
    return _share(values[a] > values[b] for a in ("direct", "lsystem") for b in ("cppn", "ce"))


Agreement = float | None  # share of the claim's parts that hold; None: not testable


def claims_for(
    summary: dict[str, Any], sweep: dict[str, Any] | None, effects: dict[str, Any] | None = None
) -> dict[str, tuple[str, Agreement]]:
    """Per claim: the measured numbers as text, and the share of its parts that hold (None: not testable).

    C1 and C2 come from the sweep's cells (``sweep``) or, where the cells are not at hand (the
    original read from a stored summary), from their stored ``sweep_effects`` (``effects``): the
    claims need only the effects, so both give the same.
    """
    out: dict[str, tuple[str, Agreement]] = {}
    if len(summary) < len(ENCODING_NAMES):
        return {c: ("not run", None) for c in PAPER}
    p = pairwise(summary)
    for claim, (a, b, threshold) in PAIRS.items():
        value = p[f"{a}-{b}"]
        medians = f"medians {summary[a]['best_median']:.1f} / {summary[b]['best_median']:.1f}"
        if threshold is None:
            out[claim] = (f"p = {_fmt(value)}, {medians}", float(value > 0.2))
        else:
            out[claim] = (f"p = {_fmt(value)}, {medians}", float(value < threshold))
    med = {e: summary[e]["best_median"] for e in ENCODING_NAMES}
    out["C9"] = (_listing(med) + " (median accumulated best)", _trees_over_networks(med))
    iqr = {e: summary[e]["best_iqr"] for e in ENCODING_NAMES}
    outl = {e: summary[e]["best_outliers"] for e in ENCODING_NAMES}
    out["C10"] = (
        "IQR " + _listing(iqr, ".2f") + "; outliers " + _listing(outl, ""),
        _share(
            [max(iqr["direct"], iqr["cppn"]) < min(iqr["lsystem"], iqr["ce"]),
             max(outl["direct"], outl["cppn"]) < min(outl["lsystem"], outl["ce"])]
        ),
    )
    last = {e: summary[e]["ted"][max(summary[e]["ted"])] for e in ENCODING_NAMES}
    order = sorted(ENCODING_NAMES, key=lambda e: -last[e])
    paper_order = ["lsystem", "ce", "cppn", "direct"]
    out["C11"] = (
        " > ".join(f"{LABELS[e]} {last[e]:.0f}" for e in order) + " (final mean population TED)",
        _share(last[a] > last[b] for a, b in itertools.combinations(paper_order, 2)),
    )
    turn = {e: summary[e]["elite_turnover"] for e in ENCODING_NAMES}
    out["C12"] = ("mean TED between consecutive elites " + _listing(turn), _trees_over_networks(turn))
    jump = {e: summary[e]["map_jump"] for e in ENCODING_NAMES}
    uniq = {e: summary[e]["unique_shapes"] for e in ENCODING_NAMES}
    out["C13"] = (
        "elite map step " + _listing(jump) + "; distinct shapes per run " + _listing(uniq, ".0f"),
        _share(
            [jump["direct"] < min(jump["lsystem"], jump["cppn"], jump["ce"]),
             max(uniq["cppn"], uniq["ce"]) < min(uniq["direct"], uniq["lsystem"])]
        ),
    )
    if effects is None and sweep:
        effects = sweep_effects(sweep)
    not_run: dict[str, tuple[str, Agreement]] = {c: ("not run", None) for c in ("C1", "C2")}
    out.update(sweep_claims_from_effects(effects) if effects else not_run)
    return out


# ---------------------------------------------------------------- the sweep


def read_sweep(root: Path) -> dict[str, Any]:
    """Per encoding and cell (controller, morphology): accumulated best and final mean TED of each seed."""
    out: dict[str, Any] = {}
    for encoding in ENCODING_NAMES:
        manifest = root / "sweeps" / encoding / "sweep.json"
        if not manifest.exists():
            continue
        cells: dict[str, list[tuple[float, float]]] = {}
        for cell in json.loads(manifest.read_text())["cells"]:
            run = root / "sweeps" / encoding / cell["run_dir"]
            state = run / "checkpoint.json"
            if not state.exists() or not json.loads(state.read_text()).get("finished"):
                continue
            with open(run / "log.csv", newline="") as fh:
                rows = list(csv.DictReader(fh))
            key = f"{cell['controller_rate']:g},{cell['morphology_rate']:g}"
            cells.setdefault(key, []).append((float(rows[-1]["best_so_far"]), float(rows[-1]["ted_mean"])))
        out[encoding] = cells
    return out


def read_original_sweep(root: Path) -> dict[str, Any]:
    """``read_sweep`` for the cells of ``replication.py original-sweep`` under ``root/sweeps``."""
    out: dict[str, Any] = {}
    for encoding in ENCODING_NAMES:
        cells: dict[str, list[tuple[float, float]]] = {}
        for done in sorted((root / "sweeps" / encoding).glob("c*_m*/done")):
            run = read_original_run(done.parent)
            controller, morphology = (float(x[1:]) for x in done.parent.name.split("_"))
            key = f"{controller:g},{morphology:g}"
            cells.setdefault(key, []).append((run.accumulated_best, run.ted[max(run.ted)]))
        if cells:
            out[encoding] = cells
    return out


def _by_rate(cells: dict[str, list[tuple[float, float]]], axis: int, what: int) -> list[list[float]]:
    groups: dict[str, list[float]] = {}
    for key, values in cells.items():
        groups.setdefault(key.split(",")[axis], []).extend(v[what] for v in values)
    return [groups[k] for k in sorted(groups, key=float)]


def _kruskal(groups: list[list[float]]) -> float:
    if len(groups) < 2 or any(len(g) < 2 for g in groups):
        return math.nan
    if len({v for g in groups for v in g}) == 1:
        return 1.0
    return float(scipy_stats.kruskal(*groups).pvalue)


def sweep_effects(sweep: dict[str, Any]) -> dict[str, Any]:
    """Per encoding: the fitness range over morphological rates, and Kruskal-Wallis p of TED by each rate."""
    out = {}
    for encoding, cells in sweep.items():
        if not cells:
            continue
        fitness_by_m = [float(np.mean(g)) for g in _by_rate(cells, 1, 0)]
        out[encoding] = {
            "cells": len(cells),
            "fitness_range_over_morphology_rate": max(fitness_by_m) - min(fitness_by_m),
            "fitness_p_morphology_rate": _kruskal(_by_rate(cells, 1, 0)),
            "ted_p_controller_rate": _kruskal(_by_rate(cells, 0, 1)),
            "ted_p_morphology_rate": _kruskal(_by_rate(cells, 1, 1)),
        }
    return out


def sweep_claims(sweep: dict[str, Any]) -> dict[str, tuple[str, Agreement]]:
    return sweep_claims_from_effects(sweep_effects(sweep))


def sweep_claims_from_effects(effects: dict[str, Any]) -> dict[str, tuple[str, Agreement]]:
    """C1 and C2 from ``sweep_effects``' output (all they need of the sweep)."""
    if not {"direct", "lsystem"} <= set(effects):
        return {"C1": ("not run", None), "C2": ("not run", None)}
    d, ls = effects["direct"], effects["lsystem"]
    c1 = (
        f"fitness range over morphological rates: L-System {ls['fitness_range_over_morphology_rate']:.2f} "
        f"(Kruskal-Wallis p {_fmt(ls['fitness_p_morphology_rate'])}), direct "
        f"{d['fitness_range_over_morphology_rate']:.2f} (p {_fmt(d['fitness_p_morphology_rate'])})",
        float(ls["fitness_range_over_morphology_rate"] > d["fitness_range_over_morphology_rate"]),
    )
    if set(effects) != set(ENCODING_NAMES):
        return {"C1": c1, "C2": ("not run", None)}
    text = "; ".join(
        f"{LABELS[e]} TED p(controller) {_fmt(effects[e]['ted_p_controller_rate'])}, "
        f"p(morphology) {_fmt(effects[e]['ted_p_morphology_rate'])}"
        for e in ENCODING_NAMES
    )
    holds = _share(
        [(effects[e]["ted_p_controller_rate"] < ALPHA) == (e == "cppn") for e in ENCODING_NAMES]
        + [(effects[e]["ted_p_morphology_rate"] < ALPHA) == (e != "cppn") for e in ENCODING_NAMES]
    )
    return {"C1": c1, "C2": (text, holds)}


# ---------------------------------------------------------------- figures


def _column_curves(columns: list[Column], encoding: str) -> Iterator[tuple[Column, np.ndarray]]:
    """Each column's best-so-far curve per run of ``encoding`` (rows: runs, cut to the shortest run),
    from its runs or from a stored summary that holds each generation's best (``best_per_generation``;
    summaries written before it was stored have none)."""
    for c in columns:
        runs = c.runs.get(encoding) or []
        if runs:
            bests = [r.best for r in runs]
        elif c.stored and isinstance(c.stored.get(encoding, {}).get("best_per_generation"), list):
            bests = c.stored[encoding]["best_per_generation"]
        else:
            continue
        shortest = min(len(b) for b in bests)
        yield c, np.array([np.maximum.accumulate(np.asarray(b[:shortest], dtype=float)) for b in bests])


def _column_best(columns: list[Column], encoding: str) -> Iterator[tuple[Column, list[float]]]:
    """Each column's accumulated best per run of ``encoding``, from its runs or its stored summary."""
    for c in columns:
        runs = c.runs.get(encoding) or []
        if runs:
            yield c, [r.accumulated_best for r in runs]
        elif c.stored and encoding in c.stored:
            yield c, c.stored[encoding]["best"]


def _column_ted(columns: list[Column], encoding: str) -> Iterator[tuple[Column, list[int], list[float]]]:
    """Each column's mean population TED per stored generation of ``encoding`` (runs or stored summary)."""
    for c in columns:
        runs = c.runs.get(encoding) or []
        if runs:
            gens = sorted(set.intersection(*(set(r.ted) for r in runs)))
            yield c, gens, [np.mean([r.ted[g] for r in runs]) for g in gens]
        elif c.stored and encoding in c.stored:
            ted = c.stored[encoding]["ted"]
            gens = sorted(ted)
            yield c, gens, [ted[g] for g in gens]


def _save(fig: Any, out: Path, file: str) -> str:
    """Lay out, write and close a figure; its file name."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_path(out / file, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)
    return file


def plot(columns: list[Column], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {ENGINE: "black", "rem2d-mj": "tab:blue"}
    # tab20 without its two blues (rem2d-mj's): 18 distinct colours for further columns
    extra = itertools.cycle(matplotlib.colormaps["tab20"].colors[2:])
    for c in columns:
        colours.setdefault(c.name, next(extra))
    written = []
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.2), sharey=True)
    for ax, encoding in zip(axes, ENCODING_NAMES, strict=True):
        drawn = set()
        for c, curves in _column_curves(columns, encoding):
            q25, q50, q75 = np.percentile(curves, [25, 50, 75], axis=0)
            gens = np.arange(len(q50))
            ax.plot(gens, q50, color=colours[c.name], label=f"{c.name} (n={len(curves)})")
            ax.fill_between(gens, q25, q75, color=colours[c.name], alpha=0.15)
            drawn.add(c.name)
        if any(c.stored and encoding in c.stored and c.name not in drawn for c in columns):
            ax.plot([], [], linestyle="none", label="the original: from the stored summary, no curves")
        ax.set_title(LABELS[encoding])
        ax.set_xlabel("generation")
    axes[0].set_ylabel("best so far (m), median and IQR")
    for ax in axes:  # each panel names its own columns (ablations run on some encodings only)
        ax.legend(fontsize=6)
    written.append(_save(fig, out, "fitness.png"))

    fig, axes = plt.subplots(1, 4, figsize=(13, 3.2))
    for ax, encoding in zip(axes, ENCODING_NAMES, strict=True):
        data, names = [], []
        for c, best in _column_best(columns, encoding):
            data.append(best)
            names.append(c.name)
        ax.boxplot(data)
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=7)
        ax.set_title(LABELS[encoding])
    axes[0].set_ylabel("accumulated best (m)")
    written.append(_save(fig, out, "best_boxplot.png"))

    fig, axes = plt.subplots(1, 4, figsize=(13, 3.2))
    for ax, encoding in zip(axes, ENCODING_NAMES, strict=True):
        for c, gens, mean in _column_ted(columns, encoding):
            ax.plot(gens, mean, "o-", color=colours[c.name], label=c.name)
        ax.set_title(LABELS[encoding])
        ax.set_xlabel("generation")
    axes[0].set_ylabel("mean population TED")
    for ax in axes:
        ax.legend(fontsize=6)
    written.append(_save(fig, out, "ted.png"))
    return written


def plot_sweep(sweep: dict[str, Any], out: Path, name: str) -> str | None:
    if not sweep:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    encodings = [e for e in ENCODING_NAMES if sweep.get(e)]
    fig, axes = plt.subplots(2, len(encodings), figsize=(3.2 * len(encodings), 5.6), squeeze=False)
    for j, encoding in enumerate(encodings):
        cells = sweep[encoding]
        rates = sorted({float(r) for k in cells for r in k.split(",")})
        for i, (what, label) in enumerate(((0, "best (m)"), (1, "final TED"))):
            grid = np.full((len(rates), len(rates)), np.nan)
            for key, values in cells.items():
                c, m = (float(x) for x in key.split(","))
                grid[rates.index(m), rates.index(c)] = np.mean([v[what] for v in values])
            image = axes[i][j].imshow(grid, origin="lower", cmap="viridis")
            axes[i][j].set_xticks(range(len(rates)), [f"{r:g}" for r in rates], fontsize=7)
            axes[i][j].set_yticks(range(len(rates)), [f"{r:g}" for r in rates], fontsize=7)
            axes[i][j].set_title(f"{LABELS[encoding]}: {label}", fontsize=9)
            axes[i][j].set_xlabel("controller rate", fontsize=8)
            axes[i][j].set_ylabel("morphological rate", fontsize=8)
            fig.colorbar(image, ax=axes[i][j], shrink=0.8)
    return _save(fig, out, f"sweep_{name}.png")


# ---------------------------------------------------------------- commands


def cmd_original(args: argparse.Namespace) -> int:
    driver = HERE / "original_driver.py"
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in range(1, args.seeds + 1):
        for encoding in ENCODING_NAMES:
            run = args.out / f"{encoding}_s{seed}"
            if (run / "done").exists():
                continue
            command = [
                str(args.original_python), "-W", "ignore", str(driver), "--original-dir",
                str(args.original_dir),
                "evolve", "--encoding", encoding, "--generations", str(args.generations), "--population",
                "100",
                "--seed", str(seed), "--population-every", str(TED_EVERY), "--out", str(run),
            ]
            with open(args.out / f"{encoding}_s{seed}.log", "w") as log:
                status = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, check=False).returncode
            if status != 0:
                print(
                    f"replication: the original's run {run.name} failed (exit {status}); see its .log",
                    file=sys.stderr
                )
                return 1
            (run / "done").touch()
            print(f"{run.name}: done", flush=True)
    return 0


def _parse_worker(text: str) -> tuple[int, int]:
    k, _, n = text.partition("/")
    if not (k.isdigit() and n.isdigit() and 1 <= int(k) <= int(n)):
        raise argparse.ArgumentTypeError(f"expected K/N with 1 <= K <= N, got {text!r}")
    return int(k), int(n)


def sweep_cells() -> list[tuple[str, float, float]]:
    """Every (encoding, controller rate, morphological rate) of the sweep, in the order they are run."""
    return [(e, c, m) for e in ENCODING_NAMES for c in SWEEP_RATES for m in SWEEP_RATES]


def cmd_original_sweep(args: argparse.Namespace) -> int:
    driver = HERE / "original_driver.py"
    k, n = args.worker
    for index, (encoding, controller, morphology) in enumerate(sweep_cells()):
        if index % n != k - 1:
            continue
        run = args.out / "sweeps" / encoding / f"c{controller:g}_m{morphology:g}"
        if (run / "done").exists():
            continue
        run.parent.mkdir(parents=True, exist_ok=True)
        command = [
            str(args.original_python), "-W", "ignore", str(driver), "--original-dir", str(args.original_dir),
            "evolve", "--encoding", encoding, "--generations", str(SWEEP_GENERATIONS),
            "--population", str(SWEEP_POPULATION), "--seed", str(SWEEP_SEED),
            "--rates", f"{controller:g},{morphology:g}",
            "--population-every", str(SWEEP_GENERATIONS), "--out", str(run),
        ]
        with open(run.parent / f"{run.name}.log", "w") as log:
            status = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, check=False).returncode
        if status != 0:
            print(f"replication: the original's sweep cell {encoding}/{run.name} failed (exit {status}); "
                  "see its .log", file=sys.stderr)
            return 1
        (run / "done").touch()
        print(f"{encoding}/{run.name}: done", flush=True)
    return 0


def cmd_summarize(args: argparse.Namespace) -> int:
    original: Column | None = None
    stored_effects: dict[str, Any] | None = None  # the original's sweep effects, from --original-summary
    if args.original_summary is not None:
        try:
            original, stored_effects = read_original_summary(args.original_summary)
        except ValueError as error:
            print(f"replication: --original-summary {args.original_summary}: {error}", file=sys.stderr)
            return 2
    args.out.mkdir(parents=True, exist_ok=True)
    if original is None:
        original = read_original(args.original)
    columns = [original]
    sweeps: dict[str, Any] = {}
    for item in args.rem2d:
        name, _, folder = item.partition("=")
        if not folder or name == ENGINE or name in {c.name for c in columns}:
            print(
                f"replication: --rem2d {item!r}: expected NAME=DIR with a new NAME (not {ENGINE})",
                file=sys.stderr
            )
            return 2
        columns.append(read_rem2d(name, Path(folder)))
        sweeps[name] = read_sweep(Path(folder))
    # the original's sweep: its cells from its runs, or (--original-summary) only its stored effects,
    # which are all that C1, C2 and summary.json's "sweep" need; its figure needs the cells
    effects: dict[str, Any] = {}
    if args.original_summary is None:
        original_sweep = read_original_sweep(args.original)
        if original_sweep:
            sweeps[ENGINE] = original_sweep
    elif stored_effects is not None:
        effects[ENGINE] = stored_effects
    summaries = {c.name: c.stored if c.stored is not None else column_summary(c) for c in columns}
    claims = {c.name: claims_for(summaries[c.name], sweeps.get(c.name), effects.get(c.name)) for c in columns}
    result = {
        "protocol": {"population": 100, "rates": "Table 1", "ted_every": TED_EVERY},
        "columns": summaries,
        "pairwise_p": {name: pairwise(s) for name, s in summaries.items() if len(s) == len(ENCODING_NAMES)},
        "faithfulness": {c.name: faithfulness(summaries[c.name], summaries[ENGINE]) for c in columns[1:]},
        "sweep": {**{name: sweep_effects(s) for name, s in sweeps.items() if s}, **effects},
        "claims": {
            name: {k: {"value": v, "agrees": a} for k, (v, a) in c.items()} for name, c in claims.items()
        },
        "figures": plot(columns, args.out),
    }
    for name, sweep in sweeps.items():
        file = plot_sweep(sweep, args.out, name)
        if file:
            result["figures"].append(file)
    kept = f"sweep_{ENGINE}.png"  # drawn from the original's sweep cells, which a summary does not hold
    if ENGINE in effects and (args.out / kept).exists():
        result["figures"].append(kept)
    # every file is replaced whole (the summary read by --original-summary may be the one rewritten)
    write_json_atomic(args.out / "summary.json", result)
    write_text_atomic(args.out / "tables.md", tables_markdown(result))
    default = columns[1].name if len(columns) > 1 else None
    with atomic_path(args.out / "claims.csv") as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.writer(fh)
        extra = [c.name for c in columns[2:]]  # further profiles get a column each, after the verdict
        writer.writerow(
            ["claim", "paper", "original", "rem2d_mj", "verdict", *(f"rem2d_mj_{n}" for n in extra)]
        )
        for claim in sorted(PAPER, key=lambda c: int(c[1:])):
            orig_text, orig_ok = claims[ENGINE][claim]
            mj_text, mj_ok = claims[default][claim] if default else ("not run", None)
            writer.writerow([claim, PAPER[claim], _column_text(orig_text, orig_ok),
                             _column_text(mj_text, mj_ok), verdict(mj_ok),
                             *(_column_text(*claims[n][claim]) for n in extra)])
    print(json.dumps({"out": str(args.out), "faithfulness": result["faithfulness"]}, indent=1, default=str))
    return 0


def tables_markdown(result: dict[str, Any]) -> str:
    """The summary's numbers as Markdown tables (``tables.md``), for the replication page."""
    lines = ["| encoding | column | runs | accumulated best: median (IQR) "
             "| population TED at generation 0 / 10 / 20 "
             "| elite turnover | map step | distinct shapes |", "|---|---|---|---|---|---|---|---|"]
    for encoding in ENCODING_NAMES:
        for name, column in result["columns"].items():
            d = column.get(encoding)
            if not d:
                continue
            ted = " / ".join(f"{d['ted'][g]:.0f}" for g in sorted(d["ted"], key=int))
            lines.append(
                f"| {LABELS[encoding]} | {name} | {d['runs']} | {d['best_median']:.1f} "
                f"({d['best_iqr']:.1f}) | {ted} "
                f"| {d['elite_turnover']:.1f} | {d['map_jump']:.1f} | {d['unique_shapes']:.0f} |"
            )
    lines += ["", f"Against {ENGINE} (Mann-Whitney p of the accumulated best; relative difference of the "
              "mean population TED at generations 0 / 10 / 20; indistinguishable: p > 0.05 and every TED "
              "within 20 %):",
              "",
              "| profile | encoding | p | TED difference | indistinguishable | TED p (Mann-Whitney over "
              "the runs) | the original's own halves outside 20 % | indistinguishable by the tests |",
              "|---|---|---|---|---|---|---|---|"]
    for name, per_encoding in result["faithfulness"].items():
        for encoding, f in per_encoding.items():
            order = sorted(f["ted_relative_difference"], key=int)
            ted = " / ".join(f"{f['ted_relative_difference'][g]:+.0%}" for g in order)
            ted_p = " / ".join(_fmt(f["ted_p"][g]) for g in order)
            noise = " / ".join(f"{f['ted_band_noise'][g]:.0%}" for g in order)
            same = "yes" if f["indistinguishable"] else "no"
            by_test = "yes" if f["indistinguishable_by_test"] else "no"
            lines.append(f"| {name} | {LABELS[encoding]} | {_fmt(f['best_p'])} | {ted} | {same} | {ted_p} "
                         f"| {noise} | {by_test} |")
    return "\n".join(lines) + "\n"


def _column_text(text: str, agrees: Agreement) -> str:
    if agrees is None:
        return text
    if agrees in (0, 1):
        word = "as the paper" if agrees == 1 else "unlike the paper"
    else:
        word = f"{agrees:.0%} of it as the paper"
    return f"{text} ({word})"


def verdict(agrees: Agreement) -> str:
    """The verdict on a claim from the share of its parts that hold."""
    if agrees is None:
        return "not testable"
    return "reproduced" if agrees == 1 else "not reproduced" if agrees == 0 else "partly"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    o = sub.add_parser("original", help="run the protocol's main experiment in the original")
    o.add_argument("--original-dir", type=Path, required=True, help="the original's ModularER_2D folder")
    o.add_argument("--original-python", type=Path, required=True, help="the Python of the original's venv")
    o.add_argument("--out", type=Path, required=True)
    o.add_argument("--seeds", type=int, default=10)
    o.add_argument(
        "--generations", type=int, default=20, help="generations after the initial one (default 20)"
    )
    w = sub.add_parser("original-sweep", help="run the reduced rate sweep (C1, C2) in the original")
    w.add_argument("--original-dir", type=Path, required=True, help="the original's ModularER_2D folder")
    w.add_argument("--original-python", type=Path, required=True, help="the Python of the original's venv")
    w.add_argument("--out", type=Path, required=True)
    w.add_argument("--worker", type=_parse_worker, default=(1, 1), metavar="K/N",
                   help="run every N-th cell from the K-th (default 1/1: all)")
    s = sub.add_parser("summarize", help="three columns per claim, figures, claims.csv")
    source = s.add_mutually_exclusive_group(required=True)
    source.add_argument("--original", type=Path, help="the folder of `replication.py original`")
    source.add_argument(
        "--original-summary", type=Path, metavar="FILE",
        help=f"instead of --original: the original's column ({ENGINE}) and sweep effects from a previous "
             "summary.json (the original's runs do not depend on rem2d-mj's world)",
    )
    s.add_argument("--rem2d", action="append", default=[], metavar="NAME=DIR",
                   help="a reproduce_paper.py --scale replication folder (first: the default profile)")
    s.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    commands = {"original": cmd_original, "original-sweep": cmd_original_sweep, "summarize": cmd_summarize}
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
