"""Analysis: the paper's figures and statistics from the files runs wrote (paper, "Results").

The analysis reads run and sweep directories (:mod:`rem2d_mj.store`), never a running process, so
it works on runs still in progress and on damaged ones (what cannot be read is skipped with a
reason). One module per concept:

* :mod:`~rem2d_mj.analysis.runs`: find and load runs, group them by encoding and sweep cell;
* :mod:`~rem2d_mj.analysis.stats`: pairwise Mann-Whitney U tests, bands over runs;
* :mod:`~rem2d_mj.analysis.patterns`: Figure 3, patterns of random generator networks;
* :mod:`~rem2d_mj.analysis.curves`: Figures 4 (rate sweep), 5 (fitness) and 7 (TED);
* :mod:`~rem2d_mj.analysis.comparison`: Figure 6, accumulated best fitness and the tests;
* :mod:`~rem2d_mj.analysis.trees`: Figure 8, elite blueprints across generations;
* :mod:`~rem2d_mj.analysis.heatmaps`: Figure 9, exploration of the morphological space;
* :mod:`~rem2d_mj.analysis.media`: stills and videos of the best creatures;
* :mod:`~rem2d_mj.analysis.qd`: MAP-Elites runs, their archive and QD curves;
* :mod:`~rem2d_mj.analysis.report`: all of it in one folder with an ``index.html``;
* :mod:`~rem2d_mj.analysis.cli`: the ``rem2d-mj report`` subcommand.

Imports: besides :mod:`rem2d_mj.store` and :mod:`rem2d_mj.diversity` (and the ``blueprint``,
``errors``, ``inputs`` and ``atomic`` modules below them), the analysis reads a run's settings as
its ``run.json`` records them (resolved; nothing here knows a default); only ``patterns`` imports
the encodings (Figure 3 draws generator networks, not stored results), and only ``media``
imports ``render`` and ``config`` (to film a stored blueprint), lazily. No physics and no DEAP:
the figures of finished runs are made where MuJoCo and DEAP cannot be imported (the stills and
videos are then skipped with the reason; ``tests/analysis/test_no_physics.py``).

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas (no pyplot,
no global figure state), sized for print (3.4 in for a column, 7 in for a page, text >= 8 pt),
in colour-blind-safe palettes, and saved as PNG and SVG.
"""

from __future__ import annotations

from rem2d_mj.analysis.comparison import accumulated_best, compare_encodings, plot_accumulated_best
from rem2d_mj.analysis.curves import plot_diversity, plot_fitness_progression, plot_rate_sweep
from rem2d_mj.analysis.heatmaps import plot_exploration
from rem2d_mj.analysis.media import render_best
from rem2d_mj.analysis.patterns import plot_patterns
from rem2d_mj.analysis.report import Report, make_report
from rem2d_mj.analysis.runs import NotEnoughData, Run, RunSet, Skip, SweepCell, collect_runs, load_run
from rem2d_mj.analysis.stats import PairwiseTest, confidence_band, pairwise_mann_whitney, percentile_band
from rem2d_mj.analysis.trees import plot_elite_blueprints

__all__ = [
    "NotEnoughData",
    "PairwiseTest",
    "Report",
    "Run",
    "RunSet",
    "Skip",
    "SweepCell",
    "accumulated_best",
    "collect_runs",
    "compare_encodings",
    "confidence_band",
    "load_run",
    "make_report",
    "pairwise_mann_whitney",
    "percentile_band",
    "plot_accumulated_best",
    "plot_diversity",
    "plot_elite_blueprints",
    "plot_exploration",
    "plot_fitness_progression",
    "plot_patterns",
    "plot_rate_sweep",
    "render_best",
]
