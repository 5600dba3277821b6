"""Figure 3: the patterns that random CPPN and cellular-encoding generator networks produce.

As in the paper, a generator network is queried on a screen: the inputs are the pixel's x and y in
[-1, 1] and a constant third input (0: the "top" site sign), and three of its six outputs are read
as red, green and blue, each scaled to [0, 1] over the image (a channel that is constant over the
image is drawn at 0.5). A row per encoding shows the networks of a few random genomes (seeds
0, 1, ...); the CPPN tends to give smooth gradients, the cellular encoding blocky or flat ones.

This is the one part of the analysis that imports the encodings (it needs the generator networks,
not stored results); it reads no run directory.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rem2d_mj.analysis._plotting import (
    FORMATS,
    PAGE_WIDTH_IN,
    encoding_label,
    new_figure,
    save_figure,
    styled,
)
from rem2d_mj.encodings import cellular, cppn, get_encoding

__all__ = ["PATTERN_ENCODINGS", "pattern_image", "plot_patterns"]

PATTERN_ENCODINGS = ("cppn", "ce")
RESOLUTION = 128  # pixels per side
RGB_OUTPUTS = (0, 1, 2)  # which network outputs become red, green and blue
CONSTANT_INPUT = 0.0


def _outputs(encoding: str, genome: object, inputs: NDArray[np.float64]) -> NDArray[np.float64]:
    if encoding == "cppn":
        return cppn.network_outputs(genome, inputs)  # type: ignore[arg-type]
    return cellular.network_outputs(genome, inputs)  # type: ignore[arg-type]


def pattern_image(
    encoding: str,
    seed: int,
    *,
    resolution: int = RESOLUTION,
    outputs: Sequence[int] = RGB_OUTPUTS,
    constant: float = CONSTANT_INPUT,
) -> NDArray[np.float64]:
    """The RGB image of a random genome's generator network.

    Args:
        encoding: ``"cppn"`` or ``"ce"``.
        seed: seed of the random genome (``numpy.random.default_rng(seed)``).
        resolution: pixels per side.
        outputs: the three outputs (0-5) shown as red, green and blue.
        constant: the third input.

    Returns:
        Array of shape (resolution, resolution, 3) in [0, 1]; row 0 is y = -1.

    Raises:
        ValueError: ``encoding`` has no generator network, or ``outputs`` is not three indices.
    """
    if encoding not in PATTERN_ENCODINGS:
        raise ValueError(f"pattern_image: encoding {encoding!r} has no generator network; use cppn or ce")
    if len(outputs) != 3:
        raise ValueError(
            f"pattern_image: outputs needs three indices (red, green, blue), got {list(outputs)}"
        )
    genome = get_encoding(encoding).random_genome(np.random.default_rng(seed))
    axis = np.linspace(-1.0, 1.0, resolution)
    x, y = np.meshgrid(axis, axis)
    inputs = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, constant)])
    raw = np.nan_to_num(_outputs(encoding, genome, inputs)[:, list(outputs)], nan=0.0, posinf=0.0, neginf=0.0)
    low, high = raw.min(axis=0), raw.max(axis=0)
    span = high - low
    flat = span <= 1e-12
    rgb = np.where(flat, 0.5, (raw - low) / np.where(flat, 1.0, span))
    return rgb.reshape(resolution, resolution, 3)


@styled
def plot_patterns(
    stem: str | os.PathLike[str],
    *,
    seeds: Sequence[int] = (0, 1, 2, 3),
    resolution: int = RESOLUTION,
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """Figure 3: the RGB patterns of random CPPN and CE generator networks.

    Args:
        stem: output path without extension.
        seeds: one random genome per seed and encoding.
        resolution: pixels per side.
        formats: image formats to write.

    Returns:
        The written files.
    """
    n = len(seeds)
    panel = min(1.5, (PAGE_WIDTH_IN - 0.6) / n)
    fig = new_figure(panel * n + 0.6, panel * len(PATTERN_ENCODINGS) + 0.5)
    axes = fig.subplots(len(PATTERN_ENCODINGS), n, squeeze=False)
    for r, encoding in enumerate(PATTERN_ENCODINGS):
        for c, seed in enumerate(seeds):
            ax = axes[r, c]
            ax.imshow(
                pattern_image(encoding, seed, resolution=resolution),
                origin="lower",
                extent=(-1, 1, -1, 1),
                interpolation="nearest",
            )
            ax.grid(False)
            ax.set_xticks([-1, 0, 1])
            ax.set_yticks([-1, 0, 1])
            ax.tick_params(labelbottom=r == len(PATTERN_ENCODINGS) - 1, labelleft=c == 0)
            if r == 0:
                ax.set_title(f"seed {seed}")
            if c == 0:
                ax.set_ylabel(f"{encoding_label(encoding)}\ny input")
            if r == len(PATTERN_ENCODINGS) - 1:
                ax.set_xlabel("x input")
    return save_figure(fig, stem, formats)
