"""Tests of finding and loading runs (rem2d_mj/analysis/runs.py), damaged ones included."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rem2d_mj.analysis.runs import (
    RunSet,
    collect_runs,
    load_run,
    read_best,
    read_run_elites,
    read_run_population,
)
from rem2d_mj.errors import StoreError
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.store import population_path, saved_generations

from .conftest import ENCODINGS, GENERATIONS, POPULATION, SEEDS, SWEEP_RATES


def test_collects_runs_and_sweep_cells(runset: RunSet) -> None:
    assert runset.skipped == ()
    assert len(runset.main_runs) == len(ENCODINGS) * len(SEEDS)
    assert len(runset.sweep_runs) == len(SWEEP_RATES) ** 2
    groups = runset.by_encoding()
    assert set(groups) == set(ENCODINGS)
    assert [r.seed for r in groups["direct"]] == list(SEEDS)
    cells = {(r.sweep.controller_rate, r.sweep.morphology_rate) for r in runset.sweep_runs}  # type: ignore[union-attr]
    assert cells == {(c, m) for c in SWEEP_RATES for m in SWEEP_RATES}
    assert {(r.controller_rate, r.morphology_rate) for r in runset.sweep_runs} == cells


def test_run_fields(runset: RunSet) -> None:
    run = runset.by_encoding()["lsystem"][0]
    assert run.generations == GENERATIONS and run.is_finished
    assert run.evaluations == GENERATIONS * POPULATION
    assert run.final_best == max(run.log["best_so_far"])
    # rates left to the preset come from Table 1
    assert (run.controller_rate, run.morphology_rate) == (
        TABLE1["lsystem"].controller_rate,
        TABLE1["lsystem"].morphology_rate,
    )
    assert list(run.log["generation"]) == list(range(GENERATIONS))


def test_a_parent_folder_is_searched(results_root: Path) -> None:
    found = collect_runs([results_root])
    assert len(found.main_runs) == len(ENCODINGS) * len(SEEDS)
    assert len(found.sweep_runs) == len(SWEEP_RATES) ** 2
    twice = collect_runs([results_root, results_root / "runs"])
    assert len(twice.runs) == len(found.runs)


def test_nothing_found(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    found = collect_runs([tmp_path / "empty", tmp_path / "missing"])
    assert found.found == 0 and found.runs == ()
    assert {s.reason for s in found.skipped} == {
        "no run.json or sweep.json at or below it",
        "no such file or directory",
    }


def test_run_in_progress_with_a_torn_log_line(results_copy: Path) -> None:
    run_dir = results_copy / "runs" / "direct" / "seed0"
    log = run_dir / "log.csv"
    text = log.read_text()
    log.write_text(text[: len(text) - 20])  # cut the last row mid-line
    run = load_run(run_dir)
    assert run.generations == GENERATIONS - 1
    assert not run.is_finished


def test_damaged_runs_are_skipped_with_a_reason(results_copy: Path) -> None:
    runs = results_copy / "runs"
    (runs / "direct" / "seed0" / "log.csv").unlink()
    (runs / "direct" / "seed1" / "run.json").write_text("{not json")
    (runs / "cppn" / "seed0" / "log.csv").write_text("generation,evaluations\n")
    found = collect_runs([runs])
    reasons = {Path(s.what).relative_to(runs).as_posix(): s.reason for s in found.skipped}
    assert reasons["direct/seed0"] == "no completed generation in log.csv"
    assert reasons["direct/seed1"].startswith("not valid JSON")
    assert reasons["cppn/seed0"] == "no completed generation in log.csv"
    assert len(found.runs) == len(ENCODINGS) * len(SEEDS) - 3
    with pytest.raises(StoreError, match="no completed generation"):
        load_run(runs / "direct" / "seed0")


def test_unstarted_sweep_cell(results_copy: Path) -> None:
    sweep = results_copy / "sweep"
    manifest = json.loads((sweep / "sweep.json").read_text())
    manifest["cells"].append(
        {"controller_rate": 1.0, "morphology_rate": 1.0, "seed_index": 0, "seed": 0, "run_dir": "c1_m1/seed0"}
    )
    (sweep / "sweep.json").write_text(json.dumps(manifest))
    found = collect_runs([sweep])
    assert len(found.runs) == len(SWEEP_RATES) ** 2
    assert [s.reason for s in found.skipped] == ["sweep cell not started"]


def test_elites_population_and_best(results_copy: Path) -> None:
    run_dir = results_copy / "runs" / "ce" / "seed0"
    run = load_run(run_dir)
    elites, reason = read_run_elites(run)
    assert reason is None and [e["generation"] for e in elites] == list(range(GENERATIONS))
    records, problems = read_run_population(run)
    assert problems == [] and len(records) == GENERATIONS * POPULATION
    fields = ("fitness", "x_sum", "y_sum")
    heads, _ = read_run_population(run, [0, 3], fields=fields)
    assert "genome" not in heads[0]
    assert [{f: h[f] for f in fields} for h in heads] == [
        {f: r[f] for f in fields} for r in records if r["generation"] in (0, 3)
    ]
    assert read_best(run)["fitness"] == run.final_best  # type: ignore[index]
    sample, _ = read_run_elites(run, max_records=2)
    assert [e["generation"] for e in sample] == [0, GENERATIONS - 1]

    population_path(run_dir, 1).write_bytes(b"\x1f\x8b not really gzip")
    population_path(run_dir, 2).unlink()
    records, problems = read_run_population(run)
    assert saved_generations(run_dir) == [0, 1, 3]
    assert len(records) == 2 * POPULATION and len(problems) == 1 and "gen_000001" in problems[0]

    (run_dir / "best.json").unlink()  # the fittest elite stands in
    assert read_best(run)["fitness"] == run.final_best  # type: ignore[index]
    with open(run_dir / "elites.jsonl", "a", encoding="utf-8") as fh:
        fh.write('{"generation": 4, "fitness": 99.0, "geno')  # a torn last line is ignored
    assert len(read_run_elites(run)[0]) == GENERATIONS
    assert read_best(run)["fitness"] == run.final_best  # type: ignore[index]
    (run_dir / "elites.jsonl").unlink()
    assert read_run_elites(run) == ([], "elites.jsonl missing")
    assert read_best(run) is None


def test_a_run_with_the_same_configuration_and_seed_counts_once(results_copy: Path) -> None:
    import shutil

    from rem2d_mj.analysis.comparison import compare_encodings

    runs = results_copy / "runs"
    shutil.copytree(runs / "direct" / "seed0", runs / "direct" / "seed0_copy")
    log = runs / "direct" / "seed0_copy" / "log.csv"
    log.write_text("".join(log.read_text().splitlines(keepends=True)[:-1]))  # the copy is shorter
    runset = collect_runs([runs])
    direct = runset.by_encoding()["direct"]
    assert [r.path.name for r in direct] == ["seed0", "seed1"]
    (dup,) = [s for s in runset.skipped if "counted once" in s.reason]
    assert dup.what == str(runs / "direct" / "seed0_copy")
    assert dup.reason == f"same configuration and seed as {runs / 'direct' / 'seed0'}; counted once"
    tests = compare_encodings(runset.by_encoding())
    assert {t.n_a for t in tests} | {t.n_b for t in tests} == {len(SEEDS)}
