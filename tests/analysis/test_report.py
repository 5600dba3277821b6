"""Tests of the report (rem2d_mj/analysis/report.py), its renderings and the ``report`` command."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from rem2d_mj.analysis.media import render_best
from rem2d_mj.analysis.report import SUMMARY_FIELDS, Report, make_report
from rem2d_mj.analysis.runs import RunSet
from rem2d_mj.cli import main
from rem2d_mj.errors import RenderError, StoreError

from .conftest import ENCODINGS, SEEDS, SWEEP_RATES

FIGURES = ("fig3", "fig4_direct", "fig5", "fig6", "fig7", "fig8", "fig9")


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_full_report(full_report: Report) -> None:
    report, out = full_report, full_report.out_dir
    keys = [a.key for a in report.figures]
    assert keys[: len(FIGURES)] == list(FIGURES)
    assert report.skipped == () and report.notes == ()
    assert report.runs == len(ENCODINGS) * len(SEEDS) + len(SWEEP_RATES) ** 2
    for artifact in report.figures:
        assert artifact.files and all(p.is_file() and p.stat().st_size > 0 for p in artifact.files)
    summary = _rows(out / "summary.csv")
    assert tuple(summary[0]) == SUMMARY_FIELDS and len(summary) == report.runs
    assert sum(bool(r["sweep_cell"]) for r in summary) == len(SWEEP_RATES) ** 2
    assert len(_rows(out / "mann_whitney.csv")) == 6
    page = report.index.read_text(encoding="utf-8")
    for artifact in report.figures:
        assert artifact.caption.split(" (")[0][:30] in page or artifact.title in page
        png = next((p for p in artifact.files if p.suffix == ".png"), None)
        if png is not None:
            assert f'src="{png.name}"' in page
    assert "Pairwise tests" in page and "Skipped" not in page
    assert json.loads(json.dumps(report.to_dict()))["figures"]["fig5"][0].endswith("fig5_fitness.png")


def test_report_on_damaged_and_unfinished_runs(results_copy: Path, tmp_path: Path) -> None:
    runs = results_copy / "runs"
    log = runs / "direct" / "seed0" / "log.csv"
    text = log.read_text()
    log.write_text(text[: len(text) - 15])  # a run in progress, killed mid-line
    (runs / "direct" / "seed1" / "population" / "gen_000003.jsonl.gz").unlink()
    (runs / "lsystem" / "seed0" / "elites.jsonl").unlink()
    (runs / "cppn" / "seed0" / "log.csv").unlink()  # started, no generation completed
    (runs / "cppn" / "seed1" / "population" / "gen_000002.jsonl.gz").write_bytes(b"torn")
    report = make_report([runs], tmp_path / "report", videos=False)

    keys = {a.key for a in report.figures}
    assert {"fig3", "fig5", "fig6", "fig7", "fig8", "fig9"} <= keys
    assert {s.what: s.reason for s in report.skipped} == {"Fig 4": "no sweep runs"}
    notes = [str(n) for n in report.notes]
    assert any("cppn/seed0: no completed generation in log.csv" in n for n in notes)
    assert any("lsystem/seed0: Fig 8: elites.jsonl missing" in n for n in notes)
    assert any("Fig 9:" in n and "gen_000002" in n for n in notes)
    summary = {(r["encoding"], r["seed"]): r for r in _rows(tmp_path / "report" / "summary.csv")}
    assert summary[("direct", "0")]["finished"] == "False"
    assert ("cppn", "0") not in summary
    page = report.index.read_text(encoding="utf-8")
    assert "Fig 4 skipped: no sweep runs" in page and "elites.jsonl missing" in page


def test_report_needs_runs(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no run directory found"):
        make_report([tmp_path], tmp_path / "report")


def test_still_and_video_of_the_best_creature(runset: RunSet, tmp_path: Path) -> None:
    groups = {"direct": runset.by_encoding()["direct"]}
    renderings, skipped = render_best(groups, tmp_path, video=True, max_frames=5)
    if skipped:
        pytest.skip(f"rendering unavailable here: {skipped[0]}")
    (rendering,) = renderings
    assert rendering.still is not None and rendering.still.read_bytes()[:4] == b"\x89PNG"
    assert rendering.video is not None and rendering.video.stat().st_size > 0
    assert rendering.fitness == max(r.final_best for r in groups["direct"])


def test_rendering_failures_are_skips(
    runset: RunSet, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rem2d_mj.render

    def no_gl(*args: object, **kwargs: object) -> None:
        raise RenderError("rendering: no OpenGL context with MUJOCO_GL='egl' (test)")

    monkeypatch.setattr(rem2d_mj.render, "render_still", no_gl)
    monkeypatch.setattr(rem2d_mj.render, "render_video", no_gl)
    groups = {"cppn": runset.by_encoding()["cppn"]}
    renderings, skipped = render_best(groups, tmp_path, video=True)
    assert [(r.still, r.video) for r in renderings] == [(None, None)]
    assert [s.what for s in skipped] == ["cppn still", "cppn video"]
    assert all("no OpenGL context" in s.reason for s in skipped)


def test_cli_report_of_one_encoding(
    results_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    out.mkdir()
    stale = [out / "fig6_accumulated_best.png", out / "mann_whitney.csv"]  # from an earlier report
    for path in stale:
        path.write_text("old")
    status = main(["report", str(results_root / "runs" / "ce"), "-o", str(out), "--no-video"])
    assert status == 0
    summary = json.loads(capsys.readouterr().out)
    assert (out / "index.html").is_file() and summary["index"] == str(out / "index.html")
    assert summary["skipped"] == {"Fig 4": "no sweep runs", "Fig 6": "needs >= 2 encodings with runs, got 1"}
    assert {"fig3", "fig5", "fig7", "fig8", "fig9", "best_ce"} <= set(summary["figures"])
    assert summary["figures"]["best_ce"] == [str(out / "best_ce.png")]  # no video asked for
    assert not any(p.exists() for p in stale)


def test_cli_report_without_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["report", str(tmp_path), "-o", str(tmp_path / "report")])
    assert status == 2
    err = capsys.readouterr().err
    assert (
        err == f"rem2d-mj report: {tmp_path}: no run directory found; give run directories (with run.json), "
        "sweep directories (with sweep.json) or folders holding them\n"
    )
    assert not (tmp_path / "report").exists()


def test_a_video_has_the_still_as_its_poster(tmp_path: Path) -> None:
    from rem2d_mj.analysis.report import Artifact, _figure_html

    report = Report(
        out_dir=tmp_path, index=tmp_path / "index.html", figures=(), tables=(), skipped=(), notes=(), runs=1
    )
    artifact = Artifact(
        key="best_ce", title="Best", caption="c", files=(tmp_path / "best_ce.png", tmp_path / "best_ce.mp4")
    )
    assert '<video controls preload="metadata" poster="best_ce.png" src="best_ce.mp4">' in _figure_html(
        report, artifact
    )
    video_only = Artifact(key="best_ce", title="Best", caption="c", files=(tmp_path / "best_ce.mp4",))
    assert "poster" not in _figure_html(report, video_only)
