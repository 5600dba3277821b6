"""The report's figures for runs beyond the paper: MAP-Elites archives and hybrid switches."""

from __future__ import annotations

from pathlib import Path

import pytest

from rem2d_mj.analysis.report import make_report
from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import evolve

pytest.importorskip("ribs")


def test_report_draws_map_elites_and_hybrid_runs(tmp_path: Path) -> None:
    base = RunConfig(seed=1).replace(ea={"population": 6, "generations": 4}, evaluation={"backend": "serial"})
    evolve(base.replace(encoding="lsystem", ea={"switch_to_direct": 2}), tmp_path / "hybrid")
    evolve(base.replace(encoding="direct", qd={"algorithm": "map-elites"}), tmp_path / "qd")
    evolve(base.replace(encoding="direct"), tmp_path / "plain")
    report = make_report([tmp_path], tmp_path / "report", videos=False)
    keys = {a.key for a in report.figures}
    assert {"hybrid", "qd_progress", "qd_archive_qd", "fig5"} <= keys
    for artifact in report.figures:
        for path in artifact.files:
            assert path.stat().st_size > 0
    # the variant runs stay out of the paper's figures: Fig 5 shows the plain EA run only
    assert "Direct 1" in next(a.caption for a in report.figures if a.key == "fig5")
    assert not any(s.what in ("Hybrid", "MAP-Elites") for s in report.skipped)
