"""scripts/transfer_check.py: the table from stored elites, and a clear refusal without the original."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests._scripts import load_script

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"
REVERSE = Path(__file__).with_name("data") / "rem2d_elites.jsonl"


def _script():
    return load_script("transfer_check")


def _run_stored(
    path: Path, every: int, source: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str
) -> tuple[list[str], list[str], list[dict]]:
    """Every ``every``-th stored creature of ``path`` through ``transfer_check --from source``
    (its summary counting them all): the lines taken, the printed table's lines and the creatures
    it saved."""
    rows = path.read_text().splitlines()[::every]
    sample = tmp_path / "sample.jsonl"
    sample.write_text("\n".join(rows) + "\n")
    saved = tmp_path / "scored.jsonl"
    assert _script().main(
        ["--from", source, "--elites", str(sample), "--out", str(tmp_path), "--save-elites", str(saved),
         *extra]
    ) == 0
    table = capsys.readouterr().out.splitlines()
    summary = json.loads((tmp_path / f"summary_from_{source}.json").read_text())["summary"]
    assert summary["all"]["n"] == len(rows)
    return rows, table, [json.loads(line) for line in saved.read_text().splitlines()]


def test_stored_elites_need_no_original(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    rows, table, scored = _run_stored(ELITES, 15, "original", tmp_path, capsys)
    assert table[0].startswith("encoding") and table[-1].startswith("all")
    assert [s["rem2d_mj"] for s in scored] == [json.loads(r)["rem2d_mj"] for r in rows]  # as recorded
    assert "step-robust" in table[0]  # the stored finer-step fitness is used
    assert "robust in both" in table[0]  # rem2d-mj's too
    # the elites' finer-step fitness (not the one they were selected by) against rem2d-mj's
    assert "from its 1/K step" in table[0]
    summary = json.loads((tmp_path / "summary_from_original.json").read_text())["summary"]
    for name in ("direct", "all"):
        group = [s for s in scored if name in ("all", s["encoding"])]
        finer = np.array([s["original_finer"] for s in group])
        there = np.array([s["rem2d_mj"] for s in group])
        rho, keep = _script()._transfer(finer, there)
        assert summary[name]["unselected_rank_correlation"] == pytest.approx(rho)
        assert summary[name]["unselected_keep"] == keep


def test_a_nudged_start_moves_the_fitness_by_its_size_and_the_chaos(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    rows, _, scored = _run_stored(ELITES, 15, "original", tmp_path, capsys, "--nudge", "1e-6")
    recorded = [json.loads(r)["rem2d_mj"] for r in rows]
    nudged = [s["rem2d_mj"] for s in scored]
    assert nudged != recorded  # the root moved: every fitness is a root x
    assert all(abs(a - b) < 0.5 * b for a, b in zip(nudged, recorded, strict=True))  # but not by much
    # rem2d-mj's creatures are scored in the original: a nudge there needs it installed
    monkeypatch.delenv("REM2D_ORIGINAL_PYTHON", raising=False)
    assert _script().main(["--from", "rem2d", "--elites", str(REVERSE), "--nudge", "1e-6",
                           "--out", str(tmp_path)]) == 2
    assert "not installed" in capsys.readouterr().err


def test_stored_reverse_elites_need_no_original(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    rows, table, scored = _run_stored(REVERSE, 10, "rem2d", tmp_path, capsys)
    head = table[0]
    assert "rem2d-mj at 1/K step" in head and "step-robust" in head  # the stored finer-step fitness
    assert "robust in both" in head  # the original's finer-step fitness, stored too
    assert [s["original"] for s in scored] == [json.loads(r)["original"] for r in rows]  # as stored
    assert [s["rem2d_mj_finer"] for s in scored] == [json.loads(r)["rem2d_mj_finer"] for r in rows]
    assert [s["original_finer"] for s in scored] == [json.loads(r)["original_finer"] for r in rows]


def test_reverse_elites_without_the_original_fitness_need_the_original(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    monkeypatch.delenv("REM2D_ORIGINAL_PYTHON", raising=False)
    row = json.loads(REVERSE.read_text().splitlines()[0])
    del row["original"]
    sample = tmp_path / "sample.jsonl"
    sample.write_text(json.dumps(row) + "\n")
    assert _script().main(["--from", "rem2d", "--elites", str(sample), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("transfer_check: the original is not installed here")


def test_without_the_original_it_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    monkeypatch.delenv("REM2D_ORIGINAL_PYTHON", raising=False)
    assert _script().main(["--from", "rem2d", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("transfer_check: the original is not installed here") and "\n" not in err


def test_home_scores_the_creatures_again_where_they_come_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    monkeypatch.delenv("REM2D_ORIGINAL_PYTHON", raising=False)
    sample = tmp_path / "sample.jsonl"
    sample.write_text("\n".join(REVERSE.read_text().splitlines()[::20]) + "\n")
    for nudge, keep in (("0", 1.0), ("1e-3", None)):
        assert _script().main(["--from", "rem2d", "--elites", str(sample), "--home", "--nudge", nudge,
                               "--out", str(tmp_path)]) == 0  # rem2d-mj's creatures, in rem2d-mj: no original
        table = capsys.readouterr().out.splitlines()
        assert "rem2d-mj (" in table[0]
        creatures = json.loads((tmp_path / "summary_from_rem2d.json").read_text())["creatures"]
        if keep is not None:  # unmoved: exactly the recorded fitness
            assert all(c["target"] == c["source"] for c in creatures)
        else:
            assert any(c["target"] != c["source"] for c in creatures)
    # the original's creatures at home need the original
    home = ["--from", "original", "--elites", str(ELITES), "--home", "--out", str(tmp_path)]
    assert _script().main(home) == 2
    assert "not installed" in capsys.readouterr().err


def test_the_intervals_draw_whole_runs_and_are_reproducible() -> None:
    tc = _script()
    rng = np.random.default_rng(0)
    creatures = []
    for seed in range(1, 6):
        fitness = rng.uniform(5.0, 20.0, size=21)
        # direct creatures keep their fitness exactly; CE creatures lose half of it in odd seeds
        creatures += [tc.Creature("direct", seed, g, {}, f, f) for g, f in enumerate(fitness)]
        kept = 0.5 if seed % 2 else 1.0
        creatures += [tc.Creature("ce", seed, g, {}, f, f * kept) for g, f in enumerate(fitness)]
    creatures.append(tc.Creature("cppn", 1, 0, {}, 7.0, 7.0))  # a single run: no interval
    text, intervals = tc.confidence(creatures, 300)
    assert intervals["direct"]["runs"] == 5 and intervals["direct"]["keep_95"] == [1.0, 1.0]
    assert intervals["direct"]["rank_correlation_95"] == pytest.approx([1.0, 1.0])
    low, high = intervals["ce"]["keep_95"]
    assert 0.0 <= low < 0.6 < high <= 1.0  # 2 or 3 of 5 runs keep all, the others none
    assert "cppn" not in intervals and "(one run)" in text
    assert intervals["all"]["runs"] == 11
    assert tc.confidence(creatures, 300) == (text, intervals)  # the draws come from a fixed seed


def test_the_intervals_of_the_unselected_figures_come_from_the_finer_step() -> None:
    tc = _script()
    rng = np.random.default_rng(1)
    creatures = []
    for seed in range(1, 5):
        gait = rng.uniform(5.0, 20.0, size=21)
        # lucky elites: evolution saw twice what the gait gives; the finer step and the other engine
        # both measure the gait itself
        creatures += [tc.Creature("ce", seed, g, {}, 2 * f, f, f) for g, f in enumerate(gait)]
    text, intervals = tc.confidence(creatures, 200)
    assert intervals["ce"]["keep_95"] == [0.0, 0.0]  # none keeps 80 % of its lucky fitness
    assert intervals["ce"]["unselected_keep_95"] == [1.0, 1.0]  # every one keeps its gait's
    assert intervals["ce"]["unselected_rank_correlation_95"] == pytest.approx([1.0, 1.0])
    # the source's own step ranks them as the finer step does too: no difference
    assert intervals["ce"]["unselected_less_own_step_95"] == pytest.approx([0.0, 0.0])
    assert "from its 1/K step" in text
    # without the finer step for every creature there is no such interval
    creatures[0] = tc.Creature("ce", 1, 0, {}, 10.0, 5.0)
    assert "unselected_keep_95" not in tc.confidence(creatures, 50)[1]["ce"]


def test_the_stored_elites_get_intervals(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.delenv("REM2D_ORIGINAL", raising=False)
    _, table, _ = _run_stored(ELITES, 15, "original", tmp_path, capsys, "--confidence", "100")
    assert any("bootstrap draws of the runs" in line for line in table)
    stored = json.loads((tmp_path / "summary_from_original.json").read_text())["confidence"]
    for name in ("direct", "lsystem", "cppn", "ce", "all"):
        low, high = stored[name]["rank_correlation_95"]
        assert -1.0 <= low <= high <= 1.0
