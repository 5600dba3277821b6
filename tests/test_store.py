"""Run files: readers skip a torn last line, the pandas recipes keep every digit, every file is listed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import evolve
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
