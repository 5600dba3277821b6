"""Off-screen video: a tiny MP4 renders through EGL and the evaluation is unchanged."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio

from rem2d_mj.env import default_blueprint
from rem2d_mj.evaluation import evaluate
from rem2d_mj.render import VideoConfig, render_still, render_video


def test_tiny_video_renders(tmp_path: Path) -> None:
    bp = default_blueprint()
    path = tmp_path / "v.mp4"
    result = render_video(bp, path, video=VideoConfig(width=96, height=64, every=5))
    assert result == evaluate(bp)
    reader = imageio.get_reader(path)
    frames = [f for f in reader]
    assert len(frames) == result.steps // 5
    assert frames[0].shape == (64, 96, 3)
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_still(tmp_path: Path) -> None:
    render_still(default_blueprint(), tmp_path / "s.png", width=80, height=60)
    image = imageio.imread(tmp_path / "s.png")
    assert image.shape[:2] == (60, 80) and image.std() > 0
