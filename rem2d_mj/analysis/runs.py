"""Finding and loading run directories for analysis, tolerant of runs in progress.

A path given to the analysis is one of

* a run directory (it holds ``run.json``; see :mod:`rem2d_mj.store`);
* a sweep directory (it holds ``sweep.json``; see :mod:`rem2d_mj.evolution.sweep`): it stands for
  its cells, each a run directory tagged with its controller and morphological rates;
* any other folder: searched recursively for run and sweep directories.

Nothing here raises on a damaged or half-written run: a run that cannot be used is returned as a
:class:`Skip` with the reason (no ``run.json``, no completed generation in ``log.csv`` ...), and a
torn last line of a file that is still being written is ignored, as the store's readers do.

Two runs with the same configuration and seed (a copy, or a run repeated) are one sample, not
two: runs are deterministic, so counting both would inflate every statistic. Only the longer one
is used; the other is a :class:`Skip` that names it. Where evaluations ran (the ``[evaluation]``
table) and what was stored (``[store]``) do not change results, so they do not count.

This module reads ``run.json``, ``log.csv``, ``elites.jsonl``, ``best.json``, ``sweep.json`` and
the population files, nothing else. The store's readers parse every line whole; the population
and elite readers here can parse only a record's head (its scalar fields) or a sample of the
elites, because at the paper's scale the genomes make the files hundreds of megabytes.

A run's settings are the resolved configuration in its ``run.json`` (the store resolves an old
file that left defaults out as it was resolved then): nothing here knows today's defaults, and
nothing here imports the physics or the evolution.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from rem2d_mj.errors import Rem2dError, StoreError, check_header, render_location
from rem2d_mj.inputs import load_json
from rem2d_mj.store import (
    LOG_FIELDS,
    is_run_dir,
    population_path,
    read_csv,
    read_run_info,
    read_text,
    saved_generations,
)

__all__ = [
    "NotEnoughData",
    "Run",
    "RunSet",
    "Skip",
    "SweepCell",
    "collect_runs",
    "evenly_spaced",
    "load_run",
    "read_best",
    "read_run_elites",
    "read_run_population",
]

SWEEP_FORMAT = "rem2d-mj/sweep"
MISSING = "missing from the resolved configuration"
SWEEP_VERSION = 1  # the version this reads (rem2d_mj.evolution.sweep writes it)
NEUTRAL_TABLES = ("evaluation", "store")  # config tables that do not change a run's results
T = TypeVar("T")
GENOME_KEY = ', "genome": '  # where a stored record's scalar head ends (json.dumps separators)


class NotEnoughData(Rem2dError):
    """The given runs do not hold what a figure or table needs (the message says what is missing)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Skip:
    """Something left out of the analysis, and why (one line)."""

    what: str
    reason: str

    def __str__(self) -> str:
        return f"{self.what}: {self.reason}"


@dataclass(frozen=True, slots=True, kw_only=True)
class SweepCell:
    """Where a run sits in a mutation-rate sweep."""

    sweep_dir: Path
    controller_rate: float
    morphology_rate: float
    seed_index: int


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Run:
    """One run directory as the analysis sees it: settings and the per-generation log.

    ``log`` maps every column of ``log.csv`` (:data:`rem2d_mj.store.LOG_FIELDS`) to an array of
    shape (generations,), one entry per completed generation, in order. Runs compare by identity
    (their logs are arrays).
    """

    path: Path
    encoding: str
    seed: int
    controller_rate: float
    morphology_rate: float
    sigma: float
    population: int
    planned_generations: int
    log: dict[str, NDArray[np.float64]] = field(repr=False)
    sweep: SweepCell | None = None
    algorithm: str = "ea"  # or "map-elites"
    switch_to_direct: int | None = None  # hybrid runs: the generation the run switched encodings
    fingerprint: str = field(default="", repr=False)  # the settings that determine its results

    @property
    def is_variant(self) -> bool:
        """A MAP-Elites or hybrid run: shown in its own figures, not with the paper's EA runs."""
        return self.algorithm != "ea" or self.switch_to_direct is not None

    @property
    def generations(self) -> int:
        """Completed generations (rows of ``log.csv``)."""
        return len(self.log["generation"])

    @property
    def is_finished(self) -> bool:
        """Whether the run completed every planned generation."""
        return self.generations >= self.planned_generations

    @property
    def evaluations(self) -> int:
        """Evaluations done so far."""
        return int(self.log["evaluations"][-1])

    @property
    def final_best(self) -> float:
        """The accumulated best fitness: the last ``best_so_far`` (m)."""
        return float(self.log["best_so_far"][-1])

    @property
    def final_ted(self) -> float:
        """The last generation's mean tree edit distance."""
        return float(self.log["ted_mean"][-1])

    @property
    def name(self) -> str:
        """A short label: ``encoding seed N`` (plus the sweep cell)."""
        if self.sweep is not None:
            return (
                f"{self.encoding} c{self.sweep.controller_rate:g} m{self.sweep.morphology_rate:g} "
                f"seed {self.sweep.seed_index}"
            )
        return f"{self.encoding} seed {self.seed}"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class RunSet:
    """The runs found under some paths, and what was left out."""

    runs: tuple[Run, ...]
    skipped: tuple[Skip, ...]
    found: int  # run directories found, usable or not

    @property
    def main_runs(self) -> tuple[Run, ...]:
        """The paper's EA runs that are not sweep cells."""
        return tuple(r for r in self.runs if r.sweep is None and not r.is_variant)

    @property
    def map_elites_runs(self) -> tuple[Run, ...]:
        """MAP-Elites runs."""
        return tuple(r for r in self.runs if r.algorithm == "map-elites")

    @property
    def hybrid_runs(self) -> tuple[Run, ...]:
        """Runs that switched from an indirect encoding to the direct one."""
        return tuple(r for r in self.runs if r.switch_to_direct is not None and r.algorithm == "ea")

    @property
    def sweep_runs(self) -> tuple[Run, ...]:
        """Runs that are sweep cells."""
        return tuple(r for r in self.runs if r.sweep is not None)

    def by_encoding(self, *, sweep: bool = False) -> dict[str, list[Run]]:
        """Main runs (or, with ``sweep``, sweep cells) grouped by encoding, each group by seed."""
        groups: dict[str, list[Run]] = {}
        for run in self.sweep_runs if sweep else self.main_runs:
            groups.setdefault(run.encoding, []).append(run)
        for runs in groups.values():
            runs.sort(key=lambda r: (r.seed, str(r.path)))
        return groups


def _setting(where: Path, config: dict[str, Any], table: str, key: str) -> Any:
    """``config[table][key]`` of a resolved configuration; a missing one is a :class:`StoreError`."""
    values = config.get(table)
    if not isinstance(values, dict) or key not in values:
        raise StoreError(MISSING, at=(f"{where}/run.json", "config", table, key))
    return values[key]


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _fingerprint(config: dict[str, Any]) -> str:
    """The settings that determine a run's results (its resolved configuration less where it ran)."""
    return json.dumps({k: v for k, v in config.items() if k not in NEUTRAL_TABLES}, sort_keys=True)


def _log_table(rows: list[dict[str, Any]], where: Path) -> dict[str, NDArray[np.float64]]:
    by_generation: dict[int, dict[str, Any]] = {}
    for row in rows:
        try:
            values = {k: float(row[k]) for k in LOG_FIELDS}
            generation = int(values["generation"])
        except (KeyError, TypeError, ValueError):
            continue  # a row from another format version or a damaged line
        by_generation[generation] = values
    if not by_generation:
        raise StoreError("no completed generation in log.csv", at=(str(where),))
    ordered = [by_generation[g] for g in sorted(by_generation)]
    return {k: np.array([row[k] for row in ordered]) for k in LOG_FIELDS}


def load_run(path: str | os.PathLike[str], sweep: SweepCell | None = None) -> Run:
    """Read one run directory.

    Args:
        path: the run directory.
        sweep: its place in a sweep, if it is a sweep cell.

    Raises:
        StoreError: no usable ``run.json`` or no completed generation in ``log.csv``.
    """
    path = Path(path)
    info = read_run_info(path)
    config: dict[str, Any] = info["config"]
    log = _log_table(read_csv(path / "log.csv"), path)
    try:
        switch = _setting(path, config, "ea", "switch_to_direct")
        run = Run(
            path=path,
            encoding=str(config["encoding"]),
            seed=int(config["seed"]),
            controller_rate=_number(_setting(path, config, "ea", "controller_rate")),
            morphology_rate=_number(_setting(path, config, "ea", "morphology_rate")),
            sigma=float(_setting(path, config, "ea", "sigma")),
            population=int(_setting(path, config, "ea", "population")),
            planned_generations=int(_setting(path, config, "ea", "generations")),
            log=log,
            sweep=sweep,
            algorithm=str(_setting(path, config, "qd", "algorithm")),
            switch_to_direct=None if switch is None else int(switch),
            fingerprint=_fingerprint(config),
        )
    except StoreError:
        raise
    except KeyError as exc:
        raise StoreError(MISSING, at=(f"{path}/run.json", "config", exc.args[0])) from None
    except (TypeError, ValueError) as exc:  # a value of the wrong type (StoreError is raised above)
        raise StoreError(f"malformed ({exc})", at=(f"{path}/run.json", "config")) from None
    return run


def _sweep_cells(sweep_dir: Path) -> Iterator[tuple[Path, SweepCell | None, str | None]]:
    """(run dir, cell, reason) per cell of a sweep; a reason means the entry is unusable."""
    try:
        manifest = load_json(sweep_dir / "sweep.json", error=StoreError)
    except StoreError as exc:
        yield sweep_dir, None, f"sweep.json unreadable ({exc})"
        return
    try:
        check_header("sweep.json", manifest, fmt=SWEEP_FORMAT, version=SWEEP_VERSION, error=StoreError)
    except StoreError as exc:
        yield sweep_dir, None, f"not a rem2d-mj sweep manifest ({exc})"
        return
    if not isinstance(manifest.get("cells"), list):
        yield sweep_dir, None, "sweep.json.cells: missing or not a list"
        return
    for i, entry in enumerate(manifest["cells"]):
        try:
            cell = SweepCell(
                sweep_dir=sweep_dir,
                controller_rate=float(entry["controller_rate"]),
                morphology_rate=float(entry["morphology_rate"]),
                seed_index=int(entry["seed_index"]),
            )
            run_dir = sweep_dir / str(entry["run_dir"])
        except (KeyError, TypeError, ValueError):
            yield sweep_dir, None, f"sweep.json cells[{i}] is malformed"
            continue
        yield run_dir, cell, None


def _candidates(path: Path) -> Iterator[tuple[Path, SweepCell | None, str | None]]:
    """(run dir, sweep cell, reason) for every run directory at or below ``path``."""
    if (path / "sweep.json").is_file():
        yield from _sweep_cells(path)
    elif is_run_dir(path):
        yield path, None, None
    elif path.is_dir():
        for child in sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")):
            yield from _candidates(child)


def collect_runs(paths: Iterable[str | os.PathLike[str]]) -> RunSet:
    """Every run under ``paths`` (run, sweep or other directories), each loaded once.

    Runs that cannot be used are listed in :attr:`RunSet.skipped` with the reason; a sweep cell
    that has not started yet counts as skipped ("not started").
    """
    runs: list[Run] = []
    skipped: list[Skip] = []
    seen: set[Path] = set()
    found = 0
    for given in paths:
        given = Path(given)
        if not given.exists():
            skipped.append(Skip(what=str(given), reason="no such file or directory"))
            continue
        before = found
        for run_dir, cell, reason in _candidates(given):
            key = run_dir.resolve()
            if key in seen:
                continue
            seen.add(key)
            found += 1
            if reason is not None:
                skipped.append(Skip(what=str(run_dir), reason=reason))
                continue
            if cell is not None and not is_run_dir(run_dir):
                skipped.append(Skip(what=str(run_dir), reason="sweep cell not started"))
                continue
            try:
                runs.append(load_run(run_dir, cell))
            except Rem2dError as exc:
                skipped.append(Skip(what=str(run_dir), reason=_reason(exc, run_dir)))
        if found == before:
            skipped.append(Skip(what=str(given), reason="no run.json or sweep.json at or below it"))
    unique, duplicates = _drop_duplicates(runs)
    return RunSet(runs=unique, skipped=(*skipped, *duplicates), found=found)


def _drop_duplicates(runs: Sequence[Run]) -> tuple[tuple[Run, ...], list[Skip]]:
    """The runs with duplicates (same configuration and seed) left out, and a skip for each."""
    kept: dict[str, Run] = {}
    for run in runs:
        if not run.fingerprint:  # settings unknown: nothing to compare
            kept[f"#{id(run)}"] = run
            continue
        other = kept.get(run.fingerprint)
        if other is None or run.generations > other.generations:
            kept[run.fingerprint] = run
    chosen = set(map(id, kept.values()))
    skips = [
        Skip(
            what=str(r.path),
            reason=f"same configuration and seed as {kept[r.fingerprint].path}; counted once"
        )
        for r in runs
        if id(r) not in chosen
    ]
    return tuple(r for r in runs if id(r) in chosen), skips


def _reason(exc: Rem2dError, path: Path) -> str:
    """The message of ``exc`` where ``path`` is named already (by the skip): its location below ``path``."""
    if exc.at == (str(path),):
        return exc.problem
    if exc.at and exc.at[0] == str(path / "run.json"):
        return f"{render_location(('run.json', *exc.at[1:]))}: {exc.problem}" if exc.at[1:] else exc.problem
    return str(exc)


def _complete_lines(path: Path) -> list[str]:
    """The complete lines of a JSON Lines file (gzipped if it ends in .gz); a torn last line is dropped.

    Raises:
        StoreError: the file cannot be read or decompressed.
    """
    try:
        text = read_text(path)
    except FileNotFoundError as exc:
        raise StoreError(f"unreadable ({exc})", at=(str(path),)) from None
    lines = text.split("\n")
    return [line for line in lines[:-1] if line.strip()]  # the last piece has no newline: torn or empty


def _parse(line: str) -> dict[str, Any] | None:
    try:
        record = json.loads(line)
    except json.JSONDecodeError:
        return None
    return record if isinstance(record, dict) else None


def _head(line: str, fields: Sequence[str]) -> dict[str, Any] | None:
    """The record's fields before its genome, if they hold ``fields``; else the whole record.

    Population and elite records list their scalar fields (fitness, TED, coordinates ...) before
    the genome and the blueprint, which make up most of each line; parsing only the head is many
    times faster.
    """
    cut = line.find(GENOME_KEY)
    if cut > 0:
        head = _parse(line[:cut] + "}")
        if head is not None and all(f in head for f in fields):
            return head
    return _parse(line)


def evenly_spaced(items: Sequence[T], limit: int | None) -> list[T]:
    """At most ``limit`` of ``items``, evenly spaced, the first and the last included (all if ``None``)."""
    if limit is None or len(items) <= limit:
        return list(items)
    if limit < 2:
        return list(items[-1:]) if limit == 1 else []
    keep = sorted({round(i * (len(items) - 1) / (limit - 1)) for i in range(limit)})
    return [items[i] for i in keep]


def read_run_elites(run: Run, max_records: int | None = None) -> tuple[list[dict[str, Any]], str | None]:
    """The run's elite records (one per generation, in order) and, if there are none, why not.

    Args:
        run: the run.
        max_records: read at most this many elites, evenly spaced over the run (the last included).
    """
    path = run.path / "elites.jsonl"
    if not path.is_file():
        return [], "elites.jsonl missing"
    try:
        lines = _complete_lines(path)
    except StoreError as exc:
        return [], _reason(exc, path)
    records = (_parse(line) for line in evenly_spaced(lines, max_records))
    elites = [e for e in records if e is not None and "blueprint" in e and "generation" in e]
    return elites, None if elites else "elites.jsonl holds no complete record"


def read_run_population(
    run: Run, generations: Sequence[int] | None = None, *, fields: Sequence[str] | None = None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Every individual of the run's saved generations (or of those in ``generations``).

    Args:
        run: the run.
        generations: which saved generations to read (default: all).
        fields: read only the records' scalar fields, if they include these (much faster: the
            genome and blueprint are not parsed); a record without them is read whole.

    Returns:
        The records, and one line per population file that could not be read.
    """
    saved = saved_generations(run.path)
    wanted = saved if generations is None else [g for g in generations if g in set(saved)]
    records: list[dict[str, Any]] = []
    problems: list[str] = []
    for generation in wanted:
        try:
            lines = _complete_lines(population_path(run.path, generation))
        except StoreError as exc:
            problems.append(str(exc))
            continue
        parsed = (_parse(line) if fields is None else _head(line, fields) for line in lines)
        records.extend(r for r in parsed if r is not None)
    return records, problems


def read_best(run: Run) -> dict[str, Any] | None:
    """The run's best individual: ``best.json``, else the fittest elite; ``None`` if neither exists.

    The record has at least ``blueprint`` (a blueprint dict), ``fitness`` and ``generation``.
    """
    try:
        best = load_json(run.path / "best.json", error=StoreError)
    except StoreError:
        best = None
    if isinstance(best, dict) and isinstance(best.get("blueprint"), dict):
        return best
    try:
        lines = _complete_lines(run.path / "elites.jsonl")
    except StoreError:
        return None
    scored = []
    for line in lines:
        head = _head(line, ("fitness",))
        if head is not None and isinstance(head.get("fitness"), (int, float)):
            scored.append((float(head["fitness"]), line))
    if not scored:
        return None
    best = _parse(max(scored, key=lambda item: item[0])[1])
    return best if best is not None and isinstance(best.get("blueprint"), dict) else None
