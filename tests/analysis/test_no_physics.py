"""The analysis reads only what the store wrote: a finished run's report needs neither MuJoCo nor DEAP."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from rem2d_mj.config import RunConfig
from rem2d_mj.evolution import evolve

REPO = Path(__file__).resolve().parents[2]
V1_RUN = REPO / "tests" / "data" / "run_v1"  # written by the version 1 store (tests/test_store.py)
# Each script runs in a fresh interpreter where importing mujoco or deap (or anything that needs
# them) fails
BLOCK_PHYSICS = """
import json, sys
for name in ("mujoco", "deap"):
    sys.modules[name] = None  # `import mujoco` raises ImportError from here on
"""
REPORT_WITHOUT_PHYSICS = BLOCK_PHYSICS + """
from rem2d_mj.analysis import make_report
report = make_report(sys.argv[1:-1], sys.argv[-1], videos=False)
assert sys.modules["mujoco"] is None and sys.modules["deap"] is None
print(json.dumps(report.to_dict()))
"""
# The same through the command line, as a user runs it
REPORT_COMMAND_WITHOUT_PHYSICS = BLOCK_PHYSICS + """
from rem2d_mj.cli import main
status = main(["report", *sys.argv[1:-1], "--output", sys.argv[-1], "--no-video"])
assert sys.modules["mujoco"] is None and sys.modules["deap"] is None
sys.exit(status)
"""


def _run_blocked(script: str, runs: Path, out: Path) -> subprocess.CompletedProcess[str]:
    """Run ``script`` on ``runs`` and ``out`` in a fresh interpreter, in ``runs``' parent folder."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-c", script, str(runs), str(out)],
        capture_output=True, text=True, env=env, cwd=runs.parent, timeout=600, check=False,
    )


def test_the_report_of_finished_runs_needs_neither_mujoco_nor_deap(tmp_path: Path) -> None:
    shutil.copytree(V1_RUN, tmp_path / "runs" / "old")
    config = RunConfig(encoding="lsystem", seed=1).replace(
        ea={"population": 4, "generations": 2}, evaluation={"backend": "serial"}
    )
    evolve(config, tmp_path / "runs" / "new")
    out = tmp_path / "report"
    done = _run_blocked(REPORT_WITHOUT_PHYSICS, tmp_path / "runs", out)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.splitlines()[-1])
    assert report["runs"] == 2
    assert not [what for what in report["skipped"] if what.startswith(str(tmp_path))]  # both runs read
    assert "rendering needs MuJoCo" in report["skipped"]["best creatures' stills"]  # the one thing skipped
    figures = [Path(p) for files in report["figures"].values() for p in files]
    assert figures and all(p.is_file() and p.stat().st_size > 0 for p in figures)
    assert {"fig5_fitness", "fig7_ted"} <= {p.stem for p in figures}
    assert (out / "index.html").is_file()


def test_the_report_command_needs_neither_mujoco_nor_deap(tmp_path: Path) -> None:
    shutil.copytree(V1_RUN, tmp_path / "runs" / "old")
    out = tmp_path / "report"
    done = _run_blocked(REPORT_COMMAND_WITHOUT_PHYSICS, tmp_path / "runs", out)
    assert done.returncode == 0, done.stderr
    assert (out / "index.html").is_file()
    assert any(p.suffix == ".png" for p in out.rglob("*"))
