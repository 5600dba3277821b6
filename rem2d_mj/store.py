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
      archive.json              MAP-Elites runs: the archive as of the last generation
      qd_log.csv                MAP-Elites runs: one row per generation: coverage, QD-score,
                                best and mean elite fitness, cells filled and improved

Every whole-file write is atomic (temporary file + rename). CSV and JSON Lines files are appended;
``checkpoint.json`` is the commit point: on resume, rows and lines for generations after the
checkpoint are dropped (a torn last line included), so a run killed at any moment (``kill -9``)
continues exactly where its last checkpoint left it. Readers skip a torn last line, so runs still
in progress can be read. Population files are gzipped reproducibly (no time or file name in the
header): the same seed gives the same bytes.

One writer at a time: a :class:`RunStore` holds the directory's lock (:mod:`rem2d_mj.lock`,
the file ``.lock``) from :meth:`RunStore.create` or :meth:`RunStore.open` until
:meth:`RunStore.close`, and a second writer is refused with the holder's PID. The writer first
deletes the temporary files that a killed writer left (:func:`rem2d_mj.atomic.remove_temporaries`).
``run.json`` is written last when a run is created and deleted last (before ``config.toml``) when
``--overwrite`` clears one, so a directory holding only ``config.toml`` (and ``.lock``) is a
creation that was interrupted: ``evolve`` replaces it and ``resume`` completes it.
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
from types import TracebackType
from typing import Any

from rem2d_mj.atomic import (
    atomic_path,
    check_writable,
    is_temporary,
    output_error,
    remove_temporaries,
    write_json_atomic,
    write_text_atomic,
)
from rem2d_mj.errors import StoreError, check_header
from rem2d_mj.inputs import MAX_RUN_FILE_BYTES, decode, load_json, read_bytes
from rem2d_mj.lock import LOCK_FILE, DirectoryLock, check_unlocked

__all__ = [
    "ARCHIVE_FILE",
    "ARCHIVE_FORMAT",
    "LOG_FIELDS",
    "QD_LOG_FIELDS",
    "QD_LOG_FILE",
    "RUN_FORMAT",
    "TIMING_FIELDS",
    "RunStore",
    "is_run_dir",
    "population_path",
    "read_archive",
    "read_checkpoint",
    "read_csv",
    "read_elites",
    "read_jsonl",
    "read_population",
    "read_qd_log",
    "read_run_info",
    "read_text",
    "saved_generations",
]

RUN_FORMAT = "rem2d-mj/run"
RUN_VERSION = 2  # 2: ``config`` is the resolved configuration; 1: it left defaults out
RUN_VERSIONS = (1, RUN_VERSION)  # the versions the reader takes
# What a version 1 run.json meant by a key it left out: the defaults of its time, frozen here so that
# old runs read as they ran whatever today's defaults are (never update these to follow the code).
_V1_DEFAULTS: dict[str, dict[str, Any]] = {
    "ea": {
        "population": 100, "generations": None, "evaluations": None, "tournament_size": 4,
        "controller_rate": None, "morphology_rate": None, "sigma": 0.2, "elitism": 0,
        "plus_selection": False, "cache": True, "switch_to_direct": None, "lsystem_split_rate": 0.0,
        "closed_loop": False, "compat": "",
    },
    "limits": {"max_depth": 8, "max_modules": 20},
    "terrain": {"seed": 4, "mode": "legacy", "roughness": 1.0},
    "simulation": {"timestep": None, "max_steps": 10000, "wall_speed": 0.04, "bonus_x": 100.0},
    "evaluation": {
        "backend": "process", "workers": 0, "scheduler": "", "timeout": 120.0, "retries": 1,
        "tolerate_errors": 0,
    },
    "store": {"save_every": 1},
    "qd": {"algorithm": "ea", "descriptors": "morphology", "resolution": None, "bounds": None},
}
_V1_TABLE1 = {"direct": (0.32, 0.16), "lsystem": (0.16, 0.04), "cppn": (0.02, 0.02), "ce": (0.08, 0.08)}
_V1_GENERATIONS = 1000  # a version 1 run without a budget
_V1_TIMESTEP = 0.02  # s: the scene template's physics step in version 1's time
_V1_MORPHOLOGY_GRID = ([20, 20], [[-105.0, 105.0], [-100.0, 110.0]])  # MAP-Elites' default grid (morphology)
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
ARCHIVE_FILE = "archive.json"  # MAP-Elites runs only (rem2d_mj.evolution.map_elites)
ARCHIVE_FORMAT = "rem2d-mj/archive"
ARCHIVE_VERSION = 1
QD_LOG_FILE = "qd_log.csv"  # MAP-Elites runs only
QD_LOG_FIELDS = (
    "generation",
    "evaluations",
    "filled",
    "coverage",
    "qd_score",
    "best_fitness",
    "elite_fitness_mean",
    "new_cells",
    "improved",
)
# Every file a run directory holds, in the order --overwrite deletes them: run.json and then
# config.toml last, so an interrupted clear leaves a run or an interrupted creation
RUN_FILES = (
    "checkpoint.json",
    "log.csv",
    "timing.csv",
    "elites.jsonl",
    "best.json",
    "best_blueprint.json",
    "best.xml",
    ARCHIVE_FILE,
    QD_LOG_FILE,
    "run.json",
    "config.toml",
)
POPULATION_DIR = "population"
GZIP_LEVEL = 6


def population_path(run_dir: str | os.PathLike[str], generation: int) -> Path:
    """Where generation ``generation``'s population is stored."""
    return Path(run_dir) / POPULATION_DIR / f"gen_{generation:06d}.jsonl.gz"


def is_run_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds a run (its ``run.json``)."""
    return (Path(path) / "run.json").is_file()


def read_run_info(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The contents of ``run.json``; :class:`StoreError` if missing, malformed or not a run."""
    path = Path(run_dir) / "run.json"
    if not os.path.lexists(path):
        raise StoreError("not a run directory (no run.json)", at=(str(run_dir),))
    info = load_json(path, error=StoreError)
    version = check_header(str(path), info, fmt=RUN_FORMAT, version=RUN_VERSIONS, error=StoreError)
    if not isinstance(info.get("config"), dict):
        lost = "missing or not an object; the run's configuration is lost"
        raise StoreError(lost, at=(str(path), "config"))
    if version == 1:
        info = {**info, "version": RUN_VERSION, "config": _resolve_v1(str(path), info["config"])}
    return info


def _resolve_v1(where: str, sparse: dict[str, Any]) -> dict[str, Any]:
    """A version 1 ``config`` (defaults left out) resolved as the run resolved it then.

    Keys a version 1 file has are kept as they are; :func:`rem2d_mj.config.from_dict` validates them.
    """
    config: dict[str, Any] = {"encoding": sparse.get("encoding", "lsystem"), "seed": sparse.get("seed", 0)}
    for table, defaults in _V1_DEFAULTS.items():
        given = sparse.get(table, {})
        if not isinstance(given, dict):
            raise StoreError(f"expected an object, got {given!r}", at=(where, "config", table))
        config[table] = {**defaults, **given}
    config |= {key: value for key, value in sparse.items() if key not in config}  # from_dict reports them
    ea, qd = config["ea"], config["qd"]
    rates = _V1_TABLE1.get(config["encoding"])
    if rates is not None:
        for key, rate in zip(("controller_rate", "morphology_rate"), rates, strict=True):
            if ea[key] is None:
                ea[key] = rate
    if ea["generations"] is None and isinstance(ea["evaluations"], int) and isinstance(ea["population"], int):
        ea["generations"], ea["evaluations"] = max(1, ea["evaluations"] // max(ea["population"], 1)), None
    elif ea["generations"] is None and ea["evaluations"] is None:
        ea["generations"] = _V1_GENERATIONS
    if config["simulation"]["timestep"] is None:
        config["simulation"]["timestep"] = _V1_TIMESTEP
    if qd["algorithm"] == "map-elites":
        if qd["descriptors"] == "size" and isinstance(config["limits"]["max_modules"], int):
            n = config["limits"]["max_modules"]
            grid = ([n, n], [[0.5, n + 0.5], [0.5, n + 0.5]])
        else:
            grid = _V1_MORPHOLOGY_GRID
        qd["resolution"] = qd["resolution"] if qd["resolution"] is not None else grid[0]
        qd["bounds"] = qd["bounds"] if qd["bounds"] is not None else grid[1]
    return config


def read_checkpoint(run_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run's last checkpoint, or ``None`` if it has not completed a generation."""
    path = Path(run_dir) / "checkpoint.json"
    if not os.path.lexists(path):
        return None
    state = load_json(path, error=StoreError, limit=MAX_RUN_FILE_BYTES)
    if not isinstance(state, dict):
        raise StoreError(f"{path}: expected a JSON object; the run cannot be resumed")
    return state


def _parse_number(value: str) -> Any:
    try:
        number = float(value)
    except ValueError:
        return value
    return int(number) if number.is_integer() and "." not in value and "e" not in value.lower() else number


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows of a run's CSV file as dicts of numbers; a torn last line is skipped."""
    try:
        text = read_text(Path(path))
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
    """The text of ``path``, gunzipped if its name ends in ``.gz`` (both at most 256 MiB).

    Raises:
        FileNotFoundError: there is no such file.
        StoreError: the file cannot be read or decompressed, or is too large.
    """
    if not os.path.lexists(path):
        raise FileNotFoundError(path)
    data = read_bytes(path, error=StoreError, limit=MAX_RUN_FILE_BYTES)
    if path.suffix == ".gz":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as fh:
                data = fh.read(MAX_RUN_FILE_BYTES + 1)
        except (OSError, EOFError, zlib.error) as exc:
            raise StoreError(f"unreadable ({exc})", at=(str(path),)) from None
        if len(data) > MAX_RUN_FILE_BYTES:
            raise StoreError(f"decompresses to more than {MAX_RUN_FILE_BYTES:,} bytes", at=(str(path),))
    return decode(data, str(path), error=StoreError)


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
    folder = Path(run_dir) / POPULATION_DIR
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


def read_qd_log(run_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """A MAP-Elites run's ``qd_log.csv`` rows (none for an EA run); a torn last line is skipped."""
    return read_csv(Path(run_dir) / QD_LOG_FILE)


def read_archive(run_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A MAP-Elites run's ``archive.json``, or ``None`` if it has none (an EA run, or no generation yet).

    Raises:
        StoreError: the file is unreadable or not an archive of this version.
    """
    path = Path(run_dir) / ARCHIVE_FILE
    if not os.path.lexists(path):
        return None
    doc = load_json(path, error=StoreError, limit=MAX_RUN_FILE_BYTES)
    check_header(str(path), doc, fmt=ARCHIVE_FORMAT, version=ARCHIVE_VERSION, error=StoreError)
    return doc


class RunStore:
    """Writes one run directory (see the module docstring for the layout), holding its lock.

    Use :meth:`create` for a new run and :meth:`open` to continue one, and :meth:`close` (or a
    ``with`` block) when done, which releases the lock.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._lock = DirectoryLock(self.path)
        self.is_incomplete = False  # opened with only config.toml: its creation was interrupted

    @classmethod
    def check_new(cls, path: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Raise :class:`StoreError` (or ``OutputError``) if :meth:`create` would refuse ``path``.

        Nothing is created: call it before starting anything costly.
        """
        path = Path(path)
        _refuse_non_directory(path)
        check_unlocked(path)
        check_writable(path, folder=True)
        if path.is_dir():
            _check_replaceable(path, _entries(path), overwrite=overwrite)

    @classmethod
    def create(
        cls, path: str | os.PathLike[str], config_dict: dict[str, Any], config_toml: str, *,
        overwrite: bool = False
    ) -> RunStore:
        """Start a new run directory and lock it.

        An empty directory, one whose creation was interrupted (``config.toml`` only) and, with
        ``overwrite``, a run directory are accepted; anything else is refused.

        Raises:
            StoreError: the directory is in use, holds files, or is not a run (with ``overwrite``).
            OutputError: the directory cannot be written.
        """
        store = cls(path)
        _refuse_non_directory(store.path)
        store._lock.acquire()
        try:
            store._remove_temporaries()
            entries = _entries(store.path)
            if _check_replaceable(store.path, entries, overwrite=overwrite):
                _clear_run(store.path)
            write_text_atomic(store.path / "config.toml", config_toml)
            # last: it marks a run directory
            write_json_atomic(store.path / "run.json", _run_info(config_dict))
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RunStore:
        """An existing run directory, locked for writing.

        A directory whose creation was interrupted (only ``config.toml``) opens too, with
        :attr:`is_incomplete` set; :meth:`complete` writes its ``run.json``.

        Raises:
            StoreError: it is not a run directory, or another writer holds it.
        """
        store = cls(path)
        if not store.path.is_dir():
            raise StoreError(f"{path}: not a run directory (no run.json)")
        store._lock.acquire()
        try:
            store._remove_temporaries()
            if not is_run_dir(store.path):
                if _entries(store.path) != {"config.toml"}:
                    raise StoreError(f"{path}: not a run directory (no run.json)")
                store.is_incomplete = True
            else:
                read_run_info(store.path)
        except BaseException:
            store.close()
            raise
        return store

    def complete(self, config_dict: dict[str, Any], config_toml: str) -> None:
        """Write the ``run.json`` of a directory whose creation was interrupted."""
        write_text_atomic(self.path / "config.toml", config_toml)
        write_json_atomic(self.path / "run.json", _run_info(config_dict))
        self.is_incomplete = False

    def close(self) -> None:
        """Release the directory's lock; the store cannot write afterwards."""
        self._lock.release()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _remove_temporaries(self) -> None:
        remove_temporaries(self.path)
        remove_temporaries(self.path / POPULATION_DIR)

    def update_config(self, config_dict: dict[str, Any], config_toml: str) -> None:
        """Record a changed configuration (e.g. a run extended to more generations)."""
        info = self.info  # a version 1 file is rewritten as version 2 (read_run_info resolved it)
        info["config"] = config_dict
        write_text_atomic(self.path / "config.toml", config_toml)
        write_json_atomic(self.path / "run.json", info)

    @property
    def info(self) -> dict[str, Any]:
        """The run's ``run.json``."""
        return read_run_info(self.path)

    def read_checkpoint(self) -> dict[str, Any] | None:
        """The last checkpoint, or ``None`` if the run has not completed a generation."""
        return read_checkpoint(self.path)

    def write_checkpoint(self, state: dict[str, Any]) -> None:
        """Commit a generation: written last, atomically (on one line: the whole population's
        genomes, written every generation, take 4-5x longer to encode indented)."""
        write_json_atomic(self.path / "checkpoint.json", state, indent=None)

    def truncate_after(self, generation: int) -> None:
        """Drop every log row, elite and population file of generations after ``generation``.

        ``qd_log.csv`` is cut too where the run has one (MAP-Elites); ``archive.json`` is whole,
        so the optimiser rewrites it (:meth:`write_archive`) as of ``generation``.
        """
        tables = [("log.csv", LOG_FIELDS), ("timing.csv", TIMING_FIELDS)]
        if os.path.lexists(self.path / QD_LOG_FILE):
            tables.append((QD_LOG_FILE, QD_LOG_FIELDS))
        for name, fields in tables:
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

    def _append(self, name: str, text: str) -> None:
        """Append ``text`` to a file of the run, durably; a failure is an ``OutputError``."""
        path = self.path / name
        try:
            with open(path, "a", encoding="utf-8", newline="") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise output_error(path, exc) from None

    def _append_csv(self, name: str, fields: Sequence[str], row: dict[str, Any]) -> None:
        path = self.path / name
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=fields)
        if not path.exists() or path.stat().st_size == 0:
            writer.writeheader()
        writer.writerow({k: row[k] for k in fields})
        self._append(name, out.getvalue())

    def append_log(self, row: dict[str, Any], timing: dict[str, Any]) -> None:
        """Append one generation's statistics and timing rows."""
        self._append_csv("log.csv", LOG_FIELDS, row)
        self._append_csv("timing.csv", TIMING_FIELDS, timing)

    def append_qd_log(self, row: dict[str, Any]) -> None:
        """Append one generation's MAP-Elites row (:data:`QD_LOG_FIELDS`) to ``qd_log.csv``."""
        self._append_csv(QD_LOG_FILE, QD_LOG_FIELDS, row)

    def write_archive(self, document: dict[str, Any]) -> None:
        """Replace ``archive.json`` (atomically) with ``document`` under the archive header."""
        header = {"format": ARCHIVE_FORMAT, "version": ARCHIVE_VERSION}
        write_json_atomic(self.path / ARCHIVE_FILE, {**header, **document})

    def remove_archive(self) -> None:
        """Delete ``archive.json`` (a MAP-Elites run resumed from before its first generation)."""
        try:
            (self.path / ARCHIVE_FILE).unlink(missing_ok=True)
        except OSError as exc:
            raise output_error(self.path / ARCHIVE_FILE, exc) from None

    def append_elite(self, record: dict[str, Any]) -> None:
        """Append one generation's best individual."""
        self._append("elites.jsonl", json.dumps(record) + "\n")

    def write_population(self, generation: int, records: Sequence[dict[str, Any]]) -> None:
        """Store every individual of ``generation`` (gzipped JSON Lines, atomically, reproducibly)."""
        text = "".join(json.dumps(record) + "\n" for record in records)
        with atomic_path(population_path(self.path, generation)) as tmp:
            # gzip.compress writes neither a file name nor, with mtime=0, a time into the header
            tmp.write_bytes(gzip.compress(text.encode("utf-8"), compresslevel=GZIP_LEVEL, mtime=0))

    def write_best(self, record: dict[str, Any], mjcf: str) -> None:
        """The best individual so far: its record, blueprint file and MJCF model."""
        write_json_atomic(self.path / "best.json", record)
        write_json_atomic(self.path / "best_blueprint.json", record["blueprint"])
        write_text_atomic(self.path / "best.xml", mjcf)


def _run_info(config_dict: dict[str, Any]) -> dict[str, Any]:
    """The contents of ``run.json`` for a run of ``config_dict``."""
    import mujoco

    from rem2d_mj._version import __version__

    return {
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


def _refuse_non_directory(path: Path) -> None:
    if os.path.lexists(path) and not path.is_dir():
        raise StoreError(f"{path}: exists and is not a directory")


def _entries(path: Path) -> set[str]:
    """The names in a directory, its lock file and temporary files left out."""
    try:
        return {name for name in os.listdir(path) if name != LOCK_FILE and not is_temporary(name)}
    except OSError as exc:
        raise StoreError(f"{path}: cannot list ({exc.strerror})") from None


def _check_replaceable(path: Path, entries: set[str], *, overwrite: bool) -> bool:
    """Whether a new run in ``path`` must first clear it; raise if it may not go there at all."""
    if not entries or entries == {"config.toml"}:  # empty, or a creation that was interrupted
        return bool(entries)
    is_run = "run.json" in entries
    is_partial = entries <= {*RUN_FILES, POPULATION_DIR}  # only the files of a run
    if not overwrite:
        if is_run:
            raise StoreError(
                f"{path}: directory exists and is not empty; use `rem2d-mj resume {path}` to continue it "
                "or --overwrite to start afresh"
            )
        if is_partial:
            raise StoreError(f"{path}: holds part of a run but no run.json; use --overwrite to replace it")
        raise StoreError(f"{path}: directory exists and is not empty; choose another or empty it")
    if not (is_run or is_partial):
        raise StoreError(f"{path}: --overwrite refuses to empty a directory that is not a rem2d-mj run")
    return True


def _clear_run(path: Path) -> None:
    """Delete a run's files; run.json and config.toml go last (see ``RUN_FILES``)."""
    try:
        for gen in saved_generations(path):
            population_path(path, gen).unlink(missing_ok=True)
        for name in RUN_FILES:
            (path / name).unlink(missing_ok=True)
    except OSError as exc:
        raise output_error(path, exc) from None
