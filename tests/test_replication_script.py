"""scripts/replication.py: three columns per claim from the original's runs and rem2d-mj's, on tiny runs."""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rem2d_mj.config import RunConfig
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.evolution import evolve
from tests._scripts import load_script

VERDICTS = {"reproduced", "not reproduced", "partly", "not testable"}


def _script():
    return load_script("replication")


def _as_original(run: Path, out: Path) -> None:
    """A rem2d-mj run rewritten in the layout of ``original_driver.py evolve`` (what the reader needs)."""
    out.mkdir(parents=True)
    with open(run / "log.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    with open(out / "log.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["generation", "best", "mean", "median", "mean_steps", "seconds"])
        writer.writerows(
            [r["generation"], r["fitness_max"], r["fitness_mean"], r["fitness_median"], 0, 0] for r in rows
        )
    (out / "elites.jsonl").write_text((run / "elites.jsonl").read_text())
    (out / "population").mkdir()
    for generation in (0, len(rows) - 1):
        with gzip.open(run / "population" / f"gen_{generation:06d}.jsonl.gz", "rt") as fh:
            records = [json.loads(line) for line in fh]
        lines = [json.dumps({"fitness": r["fitness"], "blueprint": r["blueprint"]}) for r in records]
        (out / "population" / f"gen_{generation:04d}.jsonl").write_text("\n".join(lines) + "\n")
    (out / "done").touch()


@pytest.fixture(scope="module")
def protocol(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("replication")
    for encoding in ENCODING_NAMES:
        for seed in range(3):
            config = RunConfig(encoding=encoding, seed=seed).replace(
                ea={"population": 6, "generations": 3}, evaluation={"backend": "serial"}
            )
            run = root / "rem2d" / "runs" / encoding / f"seed{seed}"
            evolve(config, run)
            _as_original(run, root / "original" / f"{encoding}_s{seed + 1}")
    return root


def test_summary_has_every_claim_and_the_same_numbers_for_the_same_runs(
    protocol: Path, tmp_path: Path
) -> None:
    script = _script()
    out = tmp_path / "out"
    status = script.main(
        [
            "summarize", "--original", str(protocol / "original"), "--rem2d",
            f"rem2d-mj={protocol / 'rem2d'}", "--out", str(out)
        ]
    )
    assert status == 0
    with open(out / "claims.csv", newline="") as fh:
        claims = list(csv.DictReader(fh))
    assert [c["claim"] for c in claims] == [f"C{i}" for i in range(1, 14)]
    assert {c["verdict"] for c in claims} <= VERDICTS
    assert claims[0]["verdict"] == "not testable"  # no sweep was run
    summary = json.loads((out / "summary.json").read_text())
    original, mine = summary["columns"]["gym_rem2D"], summary["columns"]["rem2d-mj"]
    for encoding in ENCODING_NAMES:
        # the same runs read through both readers give the same measures
        assert original[encoding]["best"] == pytest.approx(mine[encoding]["best"])
        assert original[encoding]["ted"] == pytest.approx(mine[encoding]["ted"])
        assert original[encoding]["elite_turnover"] == pytest.approx(mine[encoding]["elite_turnover"])
        faithful = summary["faithfulness"]["rem2d-mj"][encoding]
        assert faithful["indistinguishable"] and faithful["best_p"] == pytest.approx(1.0)
    for figure in summary["figures"]:
        assert (out / figure).stat().st_size > 0


def test_verdicts() -> None:
    verdict = _script().verdict
    assert verdict(1.0) == "reproduced"
    assert verdict(0.5) == "partly"
    assert verdict(0.0) == "not reproduced"
    assert verdict(None) == "not testable"


def test_the_original_sweep_is_read_like_rem2d_mjs(protocol: Path, tmp_path: Path) -> None:
    # one original-sweep cell per encoding, made from the same runs, reads back to the same numbers
    script = _script()
    for encoding in ENCODING_NAMES:
        cell = tmp_path / "sweeps" / encoding / "c0.02_m1"
        shutil.copytree(protocol / "original" / f"{encoding}_s1", cell)
    (tmp_path / "sweeps" / "direct" / "c0.08_m0.32").mkdir()  # unfinished (no ``done``): not read
    sweep = script.read_original_sweep(tmp_path)
    assert sorted(sweep) == sorted(ENCODING_NAMES)
    for encoding in ENCODING_NAMES:
        run = script.read_original_run(protocol / "original" / f"{encoding}_s1")
        assert sweep[encoding] == {"0.02,1": [(run.accumulated_best, run.ted[max(run.ted)])]}


def test_sweep_workers_share_every_cell_once() -> None:
    script = _script()
    cells = script.sweep_cells()
    assert len(cells) == len(ENCODING_NAMES) * 16 and len(set(cells)) == len(cells)
    k_of_n = [script._parse_worker(f"{k}/3") for k in (1, 2, 3)]
    shares = [[c for i, c in enumerate(cells) if i % n == k - 1] for k, n in k_of_n]
    assert sorted(c for share in shares for c in share) == sorted(cells)
    with pytest.raises(argparse.ArgumentTypeError):
        script._parse_worker("3/2")


def _as_json(value: object) -> str:
    """A value as canonical JSON text (NaN == NaN, unlike the floats themselves)."""
    return json.dumps(value, sort_keys=True)


def test_the_original_from_its_stored_summary_gives_the_same_claims(protocol: Path, tmp_path: Path) -> None:
    # the original's runs with a small sweep (two rates per axis, so the Kruskal-Wallis tests run)
    script = _script()
    original = tmp_path / "original"
    shutil.copytree(protocol / "original", original)
    for encoding in ENCODING_NAMES:
        for cell, seed in (("c0.02_m0.02", 1), ("c0.02_m1", 2), ("c1_m0.02", 3), ("c1_m1", 1)):
            run = protocol / "original" / f"{encoding}_s{seed}"
            shutil.copytree(run, original / "sweeps" / encoding / cell)
    rem2d = ["--rem2d", f"rem2d-mj={protocol / 'rem2d'}"]
    runs_out = tmp_path / "from_runs"
    assert script.main(["summarize", "--original", str(original), *rem2d, "--out", str(runs_out)]) == 0
    from_runs = json.loads((runs_out / "summary.json").read_text())
    assert from_runs["claims"]["gym_rem2D"]["C2"]["agrees"] is not None  # the sweep's claims were tested

    def from_summary(out: Path) -> dict:
        status = script.main(
            ["summarize", "--original-summary", str(runs_out / "summary.json"), *rem2d, "--out", str(out)]
        )
        assert status == 0
        return json.loads((out / "summary.json").read_text())

    elsewhere = from_summary(tmp_path / "from_summary")
    for key in ("claims", "pairwise_p", "faithfulness", "sweep", "columns", "protocol"):
        assert _as_json(elsewhere[key]) == _as_json(from_runs[key]), key
    for file in ("tables.md", "claims.csv"):
        assert (tmp_path / "from_summary" / file).read_text() == (runs_out / file).read_text()
    # the original's sweep figure needs its cells: not drawn, and not listed where there is none
    assert "sweep_gym_rem2D.png" in from_runs["figures"]
    assert "sweep_gym_rem2D.png" not in elsewhere["figures"]
    for figure in elsewhere["figures"]:
        assert (tmp_path / "from_summary" / figure).stat().st_size > 0

    # the fitness figure's curves: the stored column gives each run's best-so-far as its runs do
    stored, _ = script.read_original_summary(runs_out / "summary.json")
    from_dirs = script.read_original(original)
    for encoding in ENCODING_NAMES:
        (_, a), = script._column_curves([from_dirs], encoding)
        (_, b), = script._column_curves([stored], encoding)
        assert a.shape[0] == len(from_dirs.runs[encoding]) and np.array_equal(a, b)
        assert np.all(np.diff(a, axis=1) >= 0)  # best so far never falls

    # in place (the summary.json read is the one rewritten): the same again, and the sweep figure kept
    sweep_figure = (runs_out / "sweep_gym_rem2D.png").read_bytes()
    in_place = from_summary(runs_out)
    assert _as_json(in_place) == _as_json(from_runs)
    assert (runs_out / "sweep_gym_rem2D.png").read_bytes() == sweep_figure


@pytest.mark.parametrize(
    "content", [None, "{not json", json.dumps({"columns": {"rem2d-mj": {}}}),
                json.dumps({"columns": {"gym_rem2D": {"direct": {"best": [1.0]}}}}), "bad-curves"],
    ids=["missing", "not-json", "no-original-column", "incomplete-column", "bad-curves"],
)
def test_an_unusable_original_summary_is_a_one_line_error(
    content: str | None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "summary.json"
    if content == "bad-curves":  # a complete column whose per-generation bests are not one list per run
        column = {k: [] for k in _script().STORED_KEYS} | {"runs": 2, "ted": {}, "ted_runs": {},
                                                           "best_per_generation": [[1.0, 2.0]]}
        content = json.dumps({"columns": {"gym_rem2D": {"direct": column}}})
    if content is not None:
        file.write_text(content)
    out = tmp_path / "out"
    status = _script().main(["summarize", "--original-summary", str(file), "--out", str(out)])
    error = capsys.readouterr().err
    assert status == 2 and not out.exists()
    assert error.startswith("replication: --original-summary ") and error.count("\n") == 1


@pytest.mark.parametrize(
    "sources", [[], ["--original", "a", "--original-summary", "b"]], ids=["none", "both"]
)
def test_summarize_takes_exactly_one_source_of_the_original(sources: list[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_:
        _script().main(["summarize", *sources, "--out", str(tmp_path)])
    assert exit_.value.code == 2
