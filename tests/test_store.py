"""Run files: every reader skips a torn last line, the documented pandas recipes keep every digit, the
format lists every file, and run.json holds the resolved configuration (old sparse files are read as
they were resolved then)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import pytest

from rem2d_mj.config import _TABLES, RunConfig, from_dict, load_config, resolve_config
from rem2d_mj.evolution import evolve, resume
from rem2d_mj.lock import LOCK_FILE
from rem2d_mj.store import (
    ARCHIVE_FILE,
    POPULATION_DIR,
    QD_LOG_FILE,
    RUN_FILES,
    read_csv,
    read_elites,
    read_jsonl,
    read_population,
    read_run_info,
    saved_generations,
)

RUN_FORMAT_DOC = Path(__file__).parents[1] / "docs" / "run-format.md"
TORN = {"log.csv": "3,16,0.1234", "timing.csv": "3,4,", "elites.jsonl": '{"generation": 3, "fitness": 5.12'}


@pytest.fixture(scope="module")
def torn_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A three-generation run whose appended files end in a torn line, as after a kill mid-write."""
    run = tmp_path_factory.mktemp("store") / "run"
    config = RunConfig(encoding="direct", seed=3).replace(
        ea={"population": 4, "generations": 3}, evaluation={"backend": "serial"}
    )
    evolve(config, run)
    for name, torn in TORN.items():
        with open(run / name, "a", encoding="utf-8") as fh:
            fh.write(torn)
    return run


def test_store_readers_skip_the_torn_last_line(torn_run: Path) -> None:
    assert [r["generation"] for r in read_csv(torn_run / "log.csv")] == [0, 1, 2]
    assert [r["generation"] for r in read_csv(torn_run / "timing.csv")] == [0, 1, 2]
    assert [e["generation"] for e in read_elites(torn_run)] == [0, 1, 2]
    assert len(read_population(torn_run, 2)) == 4


def test_the_documented_pandas_recipes_skip_torn_lines_and_keep_every_digit(torn_run: Path) -> None:
    pytest.importorskip("pandas")
    code = re.search(r"```python\n(.*?)```", RUN_FORMAT_DOC.read_text(encoding="utf-8"), re.S)
    assert code is not None
    names: dict[str, object] = {}
    exec(code.group(1).replace("RUN_DIR", str(torn_run)), names)  # noqa: S102 (our own docs)
    log, elites, population = names["log"], names["elites"], names["population"]
    rows = read_csv(torn_run / "log.csv")
    assert list(log.columns) == list(rows[0])
    for column in log.columns:
        assert log[column].tolist() == [r[column] for r in rows], column  # exact, not approximately
    assert elites["fitness"].tolist() == [e["fitness"] for e in read_elites(torn_run)]
    assert elites["blueprint"].tolist() == [e["blueprint"] for e in read_elites(torn_run)]
    assert population["fitness"].tolist() == [
        r["fitness"] for r in read_jsonl(torn_run / "population" / "gen_000002.jsonl.gz")
    ]
    assert len(names["timing"]) == 3 and names["run"]["format"] == "rem2d-mj/run"


@pytest.mark.parametrize("algorithm", ["ea", "map-elites"])
def test_the_run_format_lists_every_file_a_run_writes(tmp_path: Path, algorithm: str) -> None:
    if algorithm == "map-elites":
        pytest.importorskip("ribs")
    config = RunConfig(encoding="direct", seed=3).replace(
        ea={"population": 4, "generations": 2}, evaluation={"backend": "serial"},
        simulation={"max_steps": 200}, qd={"algorithm": algorithm},
    )
    evolve(config, tmp_path / "run")
    written = {p.relative_to(tmp_path / "run").parts[0] for p in (tmp_path / "run").rglob("*")}
    assert {LOCK_FILE, POPULATION_DIR, "checkpoint.json", "run.json"} <= written
    layout = re.search(r"```\n(.*?)```", RUN_FORMAT_DOC.read_text(encoding="utf-8"), re.DOTALL)
    assert layout is not None
    listed = set(re.findall(r"^ {6}(\S+?)(?:/\S*)?\s", layout.group(1), re.MULTILINE))
    assert written <= listed, written - listed
    assert written - {LOCK_FILE, POPULATION_DIR} <= set(RUN_FILES)  # all of them the store's
    if algorithm == "map-elites":
        assert {ARCHIVE_FILE, QD_LOG_FILE} <= written


# A run directory written by the version 1 store (before run.json held the resolved configuration):
# direct, seed 3, population 4, 2 generations, the rates left to Table 1 (best.xml left out: no
# reader needs it)
V1_RUN = Path(__file__).with_name("data") / "run_v1"
SMALL_V1 = RunConfig(encoding="direct", seed=3).replace(
    ea={"population": 4, "generations": 2}, evaluation={"backend": "serial"}
)


def _run_outputs(run: Path) -> dict[str, object]:
    """A run's results: its log, elites, populations, best individual and checkpoint."""
    return {
        "log": (run / "log.csv").read_text(),
        "elites": read_elites(run),
        "populations": [read_population(run, g) for g in saved_generations(run)],
        "best": json.loads((run / "best.json").read_text()),
        "checkpoint": json.loads((run / "checkpoint.json").read_text()),
    }


def test_run_json_holds_the_resolved_configuration(tmp_path: Path) -> None:
    config = RunConfig(encoding="lsystem", seed=2).replace(
        ea={"population": 4, "evaluations": 9}, evaluation={"backend": "serial"}
    )
    evolve(config, tmp_path / "run")
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert (info["format"], info["version"]) == ("rem2d-mj/run", 2)
    resolved = info["config"]
    assert resolved == resolve_config(config).to_dict()
    ea = resolved["ea"]
    # Table 1's L-System rates and sigma, and the budget in generations (9 // 4), are written out
    assert (ea["controller_rate"], ea["morphology_rate"], ea["sigma"]) == (0.16, 0.04, 0.2)
    assert (ea["generations"], ea["evaluations"], ea["population"], ea["tournament_size"]) == (2, None, 4, 4)
    assert resolved["simulation"]["timestep"] == 0.02  # the scene template's step
    assert all(key in resolved[table] for table, cls in _TABLES.items() for key in cls.__dataclass_fields__)
    assert load_config(tmp_path / "run" / "config.toml") == from_dict(resolved)


def test_a_version_1_run_json_is_read_as_it_was_resolved_then() -> None:
    raw = json.loads((V1_RUN / "run.json").read_text())
    assert raw["version"] == 1 and "controller_rate" not in raw["config"]["ea"]  # the sparse form
    info = read_run_info(V1_RUN)
    assert info["version"] == 2
    assert info["config"] == resolve_config(SMALL_V1).to_dict()
    ea = info["config"]["ea"]
    assert (ea["controller_rate"], ea["morphology_rate"], ea["generations"]) == (0.32, 0.16, 2)


@pytest.mark.parametrize(
    ("sparse", "expected"),
    [
        # an early version 1 file: tables and keys added later are missing, the budget is in evaluations
        ({"encoding": "cppn", "seed": 1, "ea": {"population": 30, "evaluations": 1000}},
         {("ea", "generations"): 33, ("ea", "evaluations"): None, ("ea", "controller_rate"): 0.02,
          ("ea", "morphology_rate"): 0.02, ("ea", "compat"): "", ("qd", "algorithm"): "ea",
          ("qd", "resolution"): None, ("simulation", "timestep"): 0.02}),
        ({"encoding": "ce", "seed": 0, "ea": {"controller_rate": 0.5}, "simulation": {"timestep": 0.01}},
         {("ea", "generations"): 1000, ("ea", "controller_rate"): 0.5, ("ea", "morphology_rate"): 0.08,
          ("simulation", "timestep"): 0.01}),
        ({"encoding": "lsystem", "seed": 0, "limits": {"max_depth": 8, "max_modules": 10},
          "qd": {"algorithm": "map-elites", "descriptors": "size"}},
         {("qd", "resolution"): [10, 10], ("qd", "bounds"): [[0.5, 10.5], [0.5, 10.5]]}),
        ({"encoding": "direct", "seed": 0, "qd": {"algorithm": "map-elites"}},
         {("qd", "resolution"): [20, 20], ("qd", "bounds"): [[-105.0, 105.0], [-100.0, 110.0]]}),
    ],
)
def test_sparse_version_1_configs_take_the_defaults_of_their_time(
    tmp_path: Path, sparse: dict[str, Any], expected: dict[tuple[str, str], Any]
) -> None:
    (tmp_path / "run.json").write_text(json.dumps({"format": "rem2d-mj/run", "version": 1, "config": sparse}))
    resolved = read_run_info(tmp_path)["config"]
    assert {where: resolved[where[0]][where[1]] for where in expected} == expected
    assert resolve_config(from_dict(resolved)).to_dict() == resolved  # nothing left to resolve


def test_an_old_run_directory_resumes_to_the_results_of_a_new_run(tmp_path: Path) -> None:
    old = tmp_path / "old"
    shutil.copytree(V1_RUN, old)
    resume(old, generations=4)
    evolve(SMALL_V1.replace(ea={"generations": 4}), tmp_path / "new")
    assert _run_outputs(old) == _run_outputs(tmp_path / "new")
    info = json.loads((old / "run.json").read_text())
    assert info["version"] == 2 and info["config"]["ea"]["generations"] == 4  # extended: rewritten resolved
