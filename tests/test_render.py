"""Off-screen video: a tiny MP4 renders through EGL, the evaluation is unchanged, frames keep their size."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import pytest

from rem2d_mj.blueprint import save_blueprint
from rem2d_mj.cli import main
from rem2d_mj.env import Rem2dEnv, default_blueprint
from rem2d_mj.errors import RenderError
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


def test_frames_wider_than_the_template_buffer_render_at_their_size(tmp_path: Path) -> None:
    render_still(default_blueprint(), tmp_path / "hd.png", width=1920, height=1080)
    assert imageio.imread(tmp_path / "hd.png").shape[:2] == (1080, 1920)
    env = Rem2dEnv(render_mode="rgb_array", width=1600, height=900)
    env.reset()
    assert env.render().shape == (900, 1600, 3)
    env.close()


def test_even_video_sizes_are_kept_and_odd_ones_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    render_video(default_blueprint(), tmp_path / "v.mp4", video=VideoConfig(width=90, height=62, every=40))
    assert next(iter(imageio.get_reader(tmp_path / "v.mp4"))).shape == (62, 90, 3)  # not rounded to 8
    with pytest.raises(
        RenderError,
        match=r"^video width: expected an even number of pixels >= 2 \(H.264\), got 481; use 480 or 482$"
    ):
        VideoConfig(width=481)
    save_blueprint(default_blueprint(), tmp_path / "b.json")
    args = ["evaluate", str(tmp_path / "b.json"), "--video", str(tmp_path / "odd.mp4"), "--height", "361"]
    assert main(args) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not (tmp_path / "odd.mp4").exists()
