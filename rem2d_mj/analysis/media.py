"""Stills and videos of each encoding's best creature on the course.

For every encoding the run with the highest accumulated best fitness is picked, and its best
individual (``best.json``, else its fittest elite) is rendered with :mod:`rem2d_mj.render` on that
run's own terrain and simulation settings: a PNG of the build pose and, optionally, an MP4 of the
evaluation (cut after ``max_frames`` frames).

Besides :mod:`rem2d_mj.analysis.patterns`, this is the one part of the analysis that reaches
past the stored files: it re-simulates the creature to film it (``rem2d_mj.render`` and
``rem2d_mj.config`` are imported only when something is rendered). Rendering needs MuJoCo and an
OpenGL context (EGL); when MuJoCo cannot be imported, no context can be made, or a blueprint
cannot be read, the item is reported as skipped, never raised.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rem2d_mj.analysis._plotting import sort_encodings
from rem2d_mj.analysis.runs import Run, Skip, read_best
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.errors import Rem2dError
from rem2d_mj.store import read_run_info

__all__ = ["MAX_FRAMES", "Rendering", "best_runs", "render_best"]

MAX_FRAMES = 500  # frames per video: 10 s at 50 frames/s
STILL_SIZE = (640, 480)  # pixels
VIDEO_SIZE = (480, 360)  # pixels


@dataclass(frozen=True, slots=True, kw_only=True)
class Rendering:
    """What was rendered for one encoding's best creature."""

    encoding: str
    run: Run
    fitness: float
    generation: int | None
    still: Path | None
    video: Path | None


def best_runs(groups: Mapping[str, Sequence[Run]]) -> dict[str, Run]:
    """Encoding -> its run with the highest accumulated best fitness."""
    return {
        name: max(groups[name], key=lambda r: r.final_best) for name in sort_encodings(groups) if groups[name]
    }


def _eval_config(run: Run) -> Any:
    from rem2d_mj.config import from_dict

    return from_dict(read_run_info(run.path)["config"], f"{run.path}/run.json").eval_config


def render_best(
    groups: Mapping[str, Sequence[Run]],
    out_dir: str | os.PathLike[str],
    *,
    video: bool = True,
    max_frames: int = MAX_FRAMES,
) -> tuple[list[Rendering], list[Skip]]:
    """Render each encoding's best creature as ``best_<encoding>.png`` (and ``.mp4``).

    Args:
        groups: encoding -> its runs.
        out_dir: where to write the files.
        video: also write the videos.
        max_frames: the longest video, in frames (50 per simulated second).

    Returns:
        What was rendered per encoding, and what was skipped with the reason.
    """
    try:  # the one import of the physics in the analysis: the figures need none
        from rem2d_mj.render import VideoConfig, render_still, render_video
    except ImportError as exc:
        what = "stills and videos" if video else "stills"
        reason = f"rendering needs MuJoCo, which is not importable ({exc})"
        return [], [Skip(what=f"best creatures' {what}", reason=reason)]

    out_dir = Path(out_dir)
    renderings: list[Rendering] = []
    skipped: list[Skip] = []
    for name, run in best_runs(groups).items():
        best = read_best(run)
        if best is None:
            skipped.append(
                Skip(what=f"{name} best creature", reason=f"{run.path}: no best.json and no elites")
            )
            continue
        try:
            blueprint = Blueprint.from_dict(best["blueprint"])
            config = _eval_config(run)
        except Rem2dError as exc:
            skipped.append(Skip(what=f"{name} best creature", reason=str(exc)))
            continue
        still: Path | None = out_dir / f"best_{name}.png"
        try:
            render_still(
                blueprint, out_dir / f"best_{name}.png", config, width=STILL_SIZE[0], height=STILL_SIZE[1]
            )
        except Rem2dError as exc:
            skipped.append(Skip(what=f"{name} still", reason=str(exc)))
            still = None
        movie: Path | None = None
        if video:
            movie = out_dir / f"best_{name}.mp4"
            try:
                render_video(
                    blueprint,
                    movie,
                    config,
                    VideoConfig(width=VIDEO_SIZE[0], height=VIDEO_SIZE[1], max_frames=max_frames),
                )
            except Rem2dError as exc:
                skipped.append(Skip(what=f"{name} video", reason=str(exc)))
                movie = None
        generation = best.get("generation")
        renderings.append(
            Rendering(
                encoding=name,
                run=run,
                fitness=float(best.get("fitness", run.final_best)),
                generation=int(generation) if isinstance(generation, int) else None,
                still=still,
                video=movie,
            )
        )
    return renderings, skipped
