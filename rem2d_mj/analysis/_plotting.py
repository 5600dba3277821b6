"""Shared figure style: print sizes, fonts, colour-blind-safe encoding colours, atomic saving.

Figures are built on :class:`matplotlib.figure.Figure` objects (the Agg canvas, no pyplot and so no
global figure state); rcParams are applied only while a figure is being drawn, through
:func:`styled`.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import matplotlib
from matplotlib.figure import Figure

from rem2d_mj.atomic import atomic_path

__all__ = [
    "COLUMN_WIDTH_IN",
    "FORMATS",
    "PAGE_WIDTH_IN",
    "encoding_colour",
    "encoding_label",
    "new_figure",
    "save_figure",
    "sort_encodings",
    "styled",
]

COLUMN_WIDTH_IN = 3.4  # in: one column of a two-column paper
PAGE_WIDTH_IN = 7.0  # in: the full text width
FONT_SIZE_PT = 8  # pt: the smallest text in any figure
TITLE_SIZE_PT = 9  # pt
RASTER_DPI = 300  # dots per inch of the PNG files
FORMATS = ("png", "svg")

ENCODING_ORDER = ("direct", "lsystem", "cppn", "ce")
ENCODING_LABELS = {"direct": "Direct", "lsystem": "L-System", "cppn": "CPPN", "ce": "CE"}
# Okabe & Ito's colour-blind-safe palette: blue, orange, bluish green, reddish purple first.
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")

STYLE: dict[Any, Any] = {  # matplotlib types its keys as literals
    "font.size": FONT_SIZE_PT,
    "axes.titlesize": TITLE_SIZE_PT,
    "axes.labelsize": FONT_SIZE_PT,
    "xtick.labelsize": FONT_SIZE_PT,
    "ytick.labelsize": FONT_SIZE_PT,
    "legend.fontsize": FONT_SIZE_PT,
    "legend.title_fontsize": FONT_SIZE_PT,
    "figure.titlesize": TITLE_SIZE_PT,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.4,
    "lines.linewidth": 1.2,
    "legend.frameon": False,
    "svg.fonttype": "none",  # keep text as text in SVG files
    "svg.hashsalt": "rem2d-mj",  # stable ids: the same data gives the same SVG
    "image.cmap": "viridis",
}

P = ParamSpec("P")
R = TypeVar("R")


def styled(function: Callable[P, R]) -> Callable[P, R]:
    """Run ``function`` with the package's rcParams (restored afterwards)."""

    @functools.wraps(function)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with matplotlib.rc_context(STYLE):
            return function(*args, **kwargs)

    return wrapper


def sort_encodings(names: Iterable[str]) -> list[str]:
    """Encoding keys in the paper's order (direct, lsystem, cppn, ce), unknown ones after, sorted."""
    names = set(names)
    known = [n for n in ENCODING_ORDER if n in names]
    return known + sorted(names - set(ENCODING_ORDER))


def encoding_label(name: str) -> str:
    """The paper's name of an encoding (``lsystem`` -> ``L-System``)."""
    return ENCODING_LABELS.get(name, name)


def encoding_colour(name: str) -> str:
    """A fixed colour per encoding, the same in every figure."""
    if name in ENCODING_ORDER:
        return OKABE_ITO[ENCODING_ORDER.index(name)]
    return OKABE_ITO[len(ENCODING_ORDER) + sum(map(ord, name)) % (len(OKABE_ITO) - len(ENCODING_ORDER))]


def new_figure(width_in: float, height_in: float) -> Figure:
    """A figure of the given size in inches with constrained layout (no pyplot)."""
    return Figure(figsize=(width_in, height_in), layout="constrained")


def save_figure(fig: Figure, stem: str | os.PathLike[str], formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.<format>`` for each format, atomically; returns the paths."""
    stem = Path(stem)
    paths = []
    for fmt in formats:
        path = stem.with_name(f"{stem.name}.{fmt}")
        with atomic_path(path) as tmp:
            metadata = {"Date": None} if fmt in ("svg", "pdf") else None
            fig.savefig(tmp, format=fmt, dpi=RASTER_DPI, metadata=metadata)
        paths.append(path)
        fig.set_layout_engine("none")  # keep the layout the first save computed: half the drawing time
    return paths
