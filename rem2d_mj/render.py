"""Off-screen rendering: frames of an evaluation with a side camera, written as MP4.

Rendering uses ``mujoco.Renderer`` with the ``MUJOCO_GL`` backend, ``egl`` by default (set in
``rem2d_mj/__init__.py`` before MuJoCo is first imported; the one environment variable the library
touches). On a machine without a GPU
Mesa's EGL renders on the CPU. The camera looks along +y at the creature, follows its root
(smoothed, like the original's scrolling viewport; the root's position as the episode reads it,
:class:`rem2d_mj.episode.Root`) and shows the wall of death as a blue bar where the episode has it.

Frames have exactly the size asked for. The off-screen buffer (the scene template's
``offwidth`` x ``offheight``) is enlarged to it before the renderer is made, so any size up to
the GL driver's limit renders. H.264 needs even sizes: a video with an odd width or height is a
:class:`RenderError` (stills and the environment's frames take any size).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from rem2d_mj.atomic import atomic_path
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.episode import Root, Wall
from rem2d_mj.errors import RenderError
from rem2d_mj.evaluation import EvalConfig, EvaluationResult, prepare, run

__all__ = ["VIDEO_FPS", "VideoConfig", "follow_camera", "make_renderer", "render_still", "render_video"]

VIDEO_FPS = 50  # frames/s: one frame per control step
CAMERA_DISTANCE = 16.0  # m from the creature's plane
CAMERA_LEAD = (4.0, 1.5)  # m: the view centre sits this far ahead of / above the root
CAMERA_SMOOTHING = 0.1  # fraction of the gap to the target the view closes per frame


@dataclass(frozen=True, slots=True)
class VideoConfig:
    """Video settings: frame size in pixels (even numbers) and which control steps become frames.

    Raises:
        RenderError: a size that is not an even int >= 2, or ``every`` / ``max_frames`` below 1.
    """

    width: int = 480
    height: int = 360
    every: int = 1  # render every n-th control step; fps = VIDEO_FPS / every
    max_frames: int | None = None

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2 or value % 2:
                hint = f"; use {value - 1} or {value + 1}" if isinstance(value, int) and value > 2 else ""
                raise RenderError(
                    f"video {name}: expected an even number of pixels >= 2 (H.264), got {value!r}{hint}"
                )
        for name in ("every", "max_frames"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise RenderError(f"video {name}: expected an int >= 1, got {value!r}")


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``width`` x ``height`` pixels, or a :class:`RenderError` that says why not.

    The model's off-screen buffer is enlarged to the frame first (a visual setting only: the
    simulation does not read it).
    """
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise RenderError(f"rendering {name}: expected a number of pixels >= 1, got {value!r}")
    visual = model.vis.global_
    visual.offwidth, visual.offheight = max(visual.offwidth, width), max(visual.offheight, height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # GL failures surface as several exception types
        backend = os.environ.get("MUJOCO_GL", "")
        raise RenderError(
            f"rendering: no OpenGL context with MUJOCO_GL={backend!r} ({type(exc).__name__}: {exc}); "
            "install Mesa's EGL (Debian: libegl1 libgl1-mesa-dri) or set MUJOCO_GL=osmesa"
        ) from None


class _Camera:
    def __init__(self, x: float, z: float) -> None:
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth, self.cam.elevation, self.cam.distance = 90.0, 0.0, CAMERA_DISTANCE
        self.cam.lookat[:] = [x + CAMERA_LEAD[0], 0.0, z + CAMERA_LEAD[1]]

    def follow(self, x: float, z: float) -> mujoco.MjvCamera:
        target = np.array([x + CAMERA_LEAD[0], 0.0, z + CAMERA_LEAD[1]])
        self.cam.lookat[:] = self.cam.lookat + CAMERA_SMOOTHING * (target - self.cam.lookat)
        return self.cam


def follow_camera(x: float, z: float) -> _Camera:
    """A side camera that starts at a root at (x, z); ``.follow(x, z)`` moves it (smoothed)."""
    return _Camera(x, z)


def render_video(
    blueprint: Blueprint,
    path: str | os.PathLike[str],
    config: EvalConfig = EvalConfig(),
    video: VideoConfig = VideoConfig(),
) -> EvaluationResult:
    """Evaluate ``blueprint`` while recording it to the MP4 file ``path`` (written atomically).

    The evaluation is the same as :func:`rem2d_mj.evaluate` (rendering reads the state only), so
    the returned result equals the unrendered one.
    """
    import imageio.v2 as imageio

    path = Path(path)
    prepared = prepare(blueprint, config)
    model = prepared.model
    data = mujoco.MjData(model)
    root, wall = Root(model, data), Wall(model)
    renderer = make_renderer(model, video.width, video.height)
    camera = _Camera(root.x0, root.z0)
    frames = 0
    try:
        with atomic_path(path, keep_suffix=True) as tmp:  # ffmpeg picks the container by the suffix
            writer = imageio.get_writer(
                tmp, format="FFMPEG", fps=VIDEO_FPS / video.every, codec="libx264", quality=7,
                macro_block_size=2, ffmpeg_log_level="error",
            )
            with writer:
                mujoco.mj_forward(model, data)

                def frame(step: int, d: mujoco.MjData, wall_x: float) -> None:
                    nonlocal frames
                    if step % video.every or (video.max_frames is not None and frames >= video.max_frames):
                        return
                    wall.show(d, wall_x)
                    mujoco.mj_kinematics(model, d)  # place the moved wall; the state is unchanged
                    renderer.update_scene(d, camera.follow(*root.position()))
                    writer.append_data(renderer.render())
                    frames += 1

                result = run(prepared, data, config, on_step=frame)
            if frames == 0:
                raise RenderError(f"{path}: no frames were rendered (every={video.every})")
    finally:
        renderer.close()
    return result


def render_still(
    blueprint: Blueprint,
    path: str | os.PathLike[str],
    config: EvalConfig = EvalConfig(),
    *,
    width: int = 640,
    height: int = 480,
) -> None:
    """A PNG of ``blueprint`` in its build pose on the course."""
    import imageio.v2 as imageio

    prepared = prepare(blueprint, config)
    data = mujoco.MjData(prepared.model)
    mujoco.mj_forward(prepared.model, data)
    root = Root(prepared.model, data)
    renderer = make_renderer(prepared.model, width, height)
    try:
        renderer.update_scene(data, _Camera(root.x0, root.z0).cam)
        image = renderer.render()
    finally:
        renderer.close()
    with atomic_path(path) as tmp:
        imageio.imwrite(tmp, image, format="PNG")
