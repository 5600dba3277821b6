"""Run directories: durable, resumable, open-format results of one evolution run.

Layout (every file is JSON, JSON Lines or CSV, which pandas reads directly)::

    RUN_DIR/
      run.json                  format, version, encoding, seed, resolved config, package and
                                MuJoCo versions, creation time
      config.toml               the resolved configuration (``rem2d-mj evolve --config`` reads it)
      log.csv                   one row per generation: evaluations and fitness statistics,
                                best so far, mean tree edit distance, failures (deterministic:
                                the same seed gives the same file)
      timing.csv                one row per generation: simulations, cache hits, seconds
      elites.jsonl              one line per generation: that generation's best individual
      population/gen_000123.jsonl.gz
                                every individual of generation 123 (every ``save_every``-th):
                                fitness, steps, modules, TED, morphological coordinates,
                                genome and blueprint
      best.json                 the best individual so far: genome file, blueprint, result
      best_blueprint.json       its blueprint (``rem2d-mj evaluate`` reads it)
      best.xml                  its creature file (rem2d_mj.creature_file)
      checkpoint.json           everything needed to continue: the population with fitness,
                                both random states, counters; written last each generation

Every whole-file write is atomic (temporary file + rename). CSV and JSON Lines files are appended;
``checkpoint.json`` is the commit point: on resume, rows and lines for generations after the
checkpoint are dropped (a torn last line included), so a run killed at any moment (``kill -9``)
continues exactly where its last checkpoint left it. Readers skip a torn last line, so runs still
in progress can be read.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import platform
import time
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rem2d_mj.atomic import atomic_path, write_json_atomic, write_text_atomic
from rem2d_mj.errors import StoreError

__all__ = [
    "LOG_FIELDS",
    "RUN_FORMAT",
    "TIMING_FIELDS",
    "RunStore",
    "is_run_dir",
    "population_path",
    "read_csv",
    "read_elites",
    "read_jsonl",
    "read_population",
    "read_run_info",
    "read_text",
    "saved_generations",
]

RUN_FORMAT = "rem2d-mj/run"
RUN_VERSION = 1
LOG_FIELDS = (
    "generation",
    "evaluations",
    "fitness_min",
    "fitness_q25",
    "fitness_median",
    "fitness_q75",
    "fitness_max",
    "fitness_mean",
    "best_so_far",
    "ted_mean",
    "failed",
    "steps_mean",
    "modules_mean",
)
TIMING_FIELDS = ("generation", "simulated", "cache_hits", "retried", "eval_seconds", "wall_seconds")


def population_path(run_dir: str | os.PathLike[str], generation: int) -> Path:
    """Where generation ``generation``'s population is stored."""
    return Path(run_dir) / "population" / f"gen_{generation:06d}.jsonl.gz"


def is_run_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds a run (its ``run.json``)."""
    return (Path(path) / "run.json").is_file()


def read_run_info(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of ``run.json``; :class:`StoreError` if missing or not a run."""
    path = Path(run_dir) / "run.json"
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StoreError(f"{run_dir}: not a run directory (no run.json)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: unreadable ({exc})") from None
    if not isinstance(info, dict) or info.get("format") != RUN_FORMAT:
        raise StoreError(f"{path}: not a rem2d-mj run file (format {info.get('format') if isinstance(info, dict) else None!r})")
    return info


def _parse_number(value: str) -> Any:
    try:
        number = float(value)
    except ValueError:
        return value
    return int(number) if number.is_integer() and "." not in value and "e" not in value.lower() else number


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows of a run's CSV file as dicts of numbers; a torn last line is skipped."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    reader = csv.DictReader(io.StringIO("".join(lines)))
    rows = []
    for row in reader:
        if None in row or any(v is None for v in row.values()):
            continue
        rows.append({k: _parse_number(v) for k, v in row.items()})
    return rows


def _json_lines(text: str) -> Iterator[dict[str, Any]]:
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            yield json.loads(line)
        except json.JSONDecodeError:
            return  # a torn last line of a run in progress


def read_text(path: Path) -> str:
    """The text of ``path``, gunzipped if its name ends in ``.gz``.

    Raises:
        FileNotFoundError: there is no such file.
        StoreError: the file cannot be read or decompressed.
    """
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                return fh.read()
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise
    except (OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        raise StoreError(f"{path}: unreadable ({exc})") from None


def read_jsonl(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Records of a JSON Lines file (optionally gzipped); a torn last line is skipped."""
    try:
        text = read_text(Path(path))
    except FileNotFoundError:
        return []
    return list(_json_lines(text))


def read_elites(run_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """One record per generation: that generation's best individual."""
    return read_jsonl(Path(run_dir) / "elites.jsonl")


def saved_generations(run_dir: str | os.PathLike[str]) -> list[int]:
    """Generations whose population was saved, in order."""
    folder = Path(run_dir) / "population"
    if not folder.is_dir():
        return []
    gens = []
    for p in folder.glob("gen_*.jsonl.gz"):
        try:
            gens.append(int(p.name[4:10]))
        except ValueError:
            continue
    return sorted(gens)


def read_population(run_dir: str | os.PathLike[str], generation: int) -> list[dict[str, Any]]:
    """Every individual of a saved generation."""
    return read_jsonl(population_path(run_dir, generation))


class RunStore:
    """Writes one run directory (see the module docstring for the layout).

    Use :meth:`create` for a new run and :meth:`open` to continue one.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    @classmethod
    def create(
        cls, path: str | os.PathLike[str], config_dict: dict[str, Any], config_toml: str, *, overwrite: bool = False
    ) -> RunStore:
        """Start a new run directory; refuses an existing non-empty one unless ``overwrite``."""
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise StoreError(f"{path}: exists and is not a directory")
        if path.is_dir() and any(path.iterdir()):
            if not overwrite:
                raise StoreError(
                    f"{path}: directory exists and is not empty; use `rem2d-mj resume {path}` to continue it "
                    "or --overwrite to start afresh"
                )
            _clear_run(path)
        path.mkdir(parents=True, exist_ok=True)
        import mujoco

        from rem2d_mj import __version__

        info = {
            "format": RUN_FORMAT,
            "version": RUN_VERSION,
            "encoding": config_dict["encoding"],
            "seed": config_dict["seed"],
            "config": config_dict,
            "rem2d_mj_version": __version__,
            "mujoco_version": mujoco.__version__,
            "python_version": platform.python_version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        write_text_atomic(path / "config.toml", config_toml)
        write_json_atomic(path / "run.json", info)  # last: its presence marks a run directory
        return cls(path)

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RunStore:
        """An existing run directory."""
        read_run_info(path)
        return cls(path)

    def update_config(self, config_dict: dict[str, Any], config_toml: str) -> None:
        """Record a changed configuration (e.g. a run extended to more generations)."""
        info = self.info
        info["config"] = config_dict
        write_text_atomic(self.path / "config.toml", config_toml)
        write_json_atomic(self.path / "run.json", info)

    @property
    def info(self) -> dict[str, Any]:
        """The run's ``run.json``."""
        return read_run_info(self.path)

    def read_checkpoint(self) -> dict[str, Any] | None:
        """The last checkpoint, or ``None`` if the run has not completed a generation."""
        path = self.path / "checkpoint.json"
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError) as exc:
            raise StoreError(f"{path}: unreadable ({exc}); the run cannot be resumed") from None

    def write_checkpoint(self, state: dict[str, Any]) -> None:
        """Commit a generation: written last, atomically."""
        write_json_atomic(self.path / "checkpoint.json", state)

    def truncate_after(self, generation: int) -> None:
        """Drop every log row, elite and population file of generations after ``generation``."""
        for name, fields in (("log.csv", LOG_FIELDS), ("timing.csv", TIMING_FIELDS)):
            rows = [r for r in read_csv(self.path / name) if r["generation"] <= generation]
            with atomic_path(self.path / name) as tmp:
                with open(tmp, "w", newline="", encoding="utf-8") as fh:
                    writer = csv.DictWriter(fh, fieldnames=fields)
                    writer.writeheader()
                    writer.writerows(rows)
        elites = [e for e in read_elites(self.path) if e["generation"] <= generation]
        write_text_atomic(self.path / "elites.jsonl", "".join(json.dumps(e) + "\n" for e in elites))
        for gen in saved_generations(self.path):
            if gen > generation:
                population_path(self.path, gen).unlink(missing_ok=True)

    def _append_csv(self, name: str, fields: Sequence[str], row: dict[str, Any]) -> None:
        path = self.path / name
        new = not path.exists() or path.stat().st_size == 0
        with open(path, "a", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            if new:
                writer.writeheader()
            writer.writerow({k: row[k] for k in fields})
            fh.flush()
            os.fsync(fh.fileno())

    def append_log(self, row: dict[str, Any], timing: dict[str, Any]) -> None:
        """Append one generation's statistics and timing rows."""
        self._append_csv("log.csv", LOG_FIELDS, row)
        self._append_csv("timing.csv", TIMING_FIELDS, timing)

    def append_elite(self, record: dict[str, Any]) -> None:
        """Append one generation's best individual."""
        with open(self.path / "elites.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def write_population(self, generation: int, records: Sequence[dict[str, Any]]) -> None:
        """Store every individual of ``generation`` (gzipped JSON Lines, atomically)."""
        path = population_path(self.path, generation)
        with atomic_path(path) as tmp:
            with gzip.open(tmp, "wt", encoding="utf-8", compresslevel=6) as fh:
                for record in records:
                    fh.write(json.dumps(record) + "\n")

    def write_best(self, record: dict[str, Any], mjcf: str) -> None:
        """The best individual so far: its record, blueprint file and MJCF model."""
        write_json_atomic(self.path / "best.json", record)
        write_json_atomic(self.path / "best_blueprint.json", record["blueprint"])
        write_text_atomic(self.path / "best.xml", mjcf)


def _clear_run(path: Path) -> None:
    if not is_run_dir(path):
        raise StoreError(f"{path}: --overwrite refuses to empty a directory that is not a rem2d-mj run")
    for name in ("run.json", "config.toml", "log.csv", "timing.csv", "elites.jsonl", "best.json",
                 "best_blueprint.json", "best.xml", "checkpoint.json", "archive.json", "qd_log.csv"):
        (path / name).unlink(missing_ok=True)
    for gen in saved_generations(path):
        population_path(path, gen).unlink(missing_ok=True)
