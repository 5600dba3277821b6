"""Every figure function writes non-empty images from small real runs (Figures 3-9).

The session's report (``full_report``) has called every figure function on the session's runs;
the tests here check its files and call the functions directly for what it does not cover.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from rem2d_mj.analysis.comparison import accumulated_best, plot_accumulated_best
from rem2d_mj.analysis.curves import generation_matrix, plot_fitness_progression, plot_rate_sweep
from rem2d_mj.analysis.heatmaps import (
    MorphologicalSamples,
    morphological_samples,
    plot_exploration,
    rasterise,
)
from rem2d_mj.analysis.patterns import pattern_image, plot_patterns
from rem2d_mj.analysis.report import Report
from rem2d_mj.analysis.runs import NotEnoughData, RunSet, collect_runs
from rem2d_mj.analysis.stats import pairwise_mann_whitney
from rem2d_mj.analysis.trees import elite_layouts, plot_elite_blueprints

from .conftest import GENERATIONS, POPULATION

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = {  # report key -> file stem
    "fig3": "fig3_patterns",
    "fig4_direct": "fig4_sweep_direct",
    "fig5": "fig5_fitness",
    "fig6": "fig6_accumulated_best",
    "fig7": "fig7_ted",
    "fig8": "fig8_elites",
    "fig9": "fig9_exploration",
}


def _check_images(paths: list[Path] | tuple[Path, ...], stem: str) -> None:
    assert [p.name for p in paths] == [f"{stem}.png", f"{stem}.svg"]
    png, svg = paths
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 5_000
    assert "<svg" in svg.read_text(encoding="utf-8")[:2000]
    assert not list(png.parent.glob(".*.tmp*"))  # atomic writes leave no temporary files


@pytest.mark.parametrize("key", FIGURES)
def test_figure_written(full_report: Report, key: str) -> None:
    (artifact,) = [a for a in full_report.figures if a.key == key]
    _check_images(artifact.files, FIGURES[key])
    assert artifact.caption and artifact.title


def test_fig3_patterns(tmp_path: Path) -> None:
    _check_images(plot_patterns(tmp_path / "fig3", seeds=(0, 1), resolution=32), "fig3")
    image = pattern_image("cppn", 0, resolution=16)
    assert image.shape == (16, 16, 3) and image.min() >= 0.0 and image.max() <= 1.0
    assert np.array_equal(image, pattern_image("cppn", 0, resolution=16))  # seeded
    assert image.std() > 0.0  # a CPPN varies smoothly over the screen
    with pytest.raises(ValueError, match="no generator network"):
        pattern_image("direct", 0)


def test_fig4_needs_sweep_runs(runset: RunSet, tmp_path: Path) -> None:
    with pytest.raises(NotEnoughData, match="no sweep runs"):
        plot_rate_sweep(runset.main_runs, tmp_path / "none")
    with pytest.raises(NotEnoughData, match="no runs"):
        plot_fitness_progression({}, tmp_path / "none")


def test_generation_matrix_pads_shorter_runs(runset: RunSet) -> None:
    runs = runset.by_encoding()["direct"]
    gens, values = generation_matrix(runs, "best_so_far")
    assert list(gens) == list(range(GENERATIONS)) and values.shape == (len(runs), GENERATIONS)
    assert np.array_equal(values[0], runs[0].log["best_so_far"])


def test_fig6_tests_csv(full_report: Report, runset: RunSet, tmp_path: Path) -> None:
    with open(full_report.out_dir / "mann_whitney.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    expected = pairwise_mann_whitney(accumulated_best(runset.by_encoding()))
    assert len(rows) == 6 == len(expected)
    assert [float(r["p_value"]) for r in rows] == [t.p_value for t in expected]
    assert [float(r["u_statistic"]) for r in rows] == [t.u_statistic for t in expected]
    with pytest.raises(NotEnoughData, match=">= 2 encodings"):
        plot_accumulated_best({"direct": runset.by_encoding()["direct"]}, tmp_path / "one")


def test_fig8_layouts(runset: RunSet) -> None:
    layouts, reason = elite_layouts(runset.by_encoding()["lsystem"][0], max_generations=2)
    assert reason is None and [g for g, _, _ in layouts] == [0, GENERATIONS - 1]
    _, xy, parents = layouts[0]
    assert xy.shape == (len(parents), 2) and parents[0] == -1 and (xy[0] == 0).all()


def test_fig9_cumulative_fitness(runset: RunSet, tmp_path: Path) -> None:
    groups = runset.by_encoding()
    paths, skipped = plot_exploration(groups, tmp_path / "fig9", statistic="sum", bins=16)
    _check_images(paths, "fig9")
    assert skipped == []
    samples, problems = morphological_samples(groups["direct"][0], max_snapshots=2)
    assert problems == [] and samples.generations == (0, GENERATIONS - 1)
    assert samples.xy.shape == (2 * POPULATION, 2)


def test_rasterise_max_and_sum() -> None:
    samples = MorphologicalSamples(
        xy=np.array([[0.1, 0.1], [0.2, 0.3], [1.5, 1.9], [2.0, 2.0], [9.0, 0.0]]),
        fitness=np.array([1.0, 3.0, 2.0, 4.0, 5.0]),
        generations=(0,),
    )
    edges = np.array([0.0, 1.0, 2.0])
    best = rasterise(samples, edges, edges, "max")
    total = rasterise(samples, edges, edges, "sum")
    assert best[0, 0] == 3.0 and total[0, 0] == 4.0
    assert best[1, 1] == 4.0 and total[1, 1] == 6.0  # (2, 2) lies on the last edge: last cell
    assert np.isnan(best[0, 1]) and np.isnan(total[1, 0])  # never visited; (9, 0) is outside
    with pytest.raises(ValueError, match="statistic"):
        rasterise(samples, edges, edges, "mean")  # type: ignore[arg-type]


def test_figures_need_readable_files(results_copy: Path, tmp_path: Path) -> None:
    found = collect_runs([results_copy / "runs" / "direct"])
    for run in found.runs:
        (run.path / "elites.jsonl").unlink()
        for gz in (run.path / "population").iterdir():
            gz.unlink()
    groups = found.by_encoding()
    with pytest.raises(NotEnoughData, match="elites.jsonl missing"):
        plot_elite_blueprints(groups, tmp_path / "fig8")
    with pytest.raises(NotEnoughData, match="no population file saved"):
        plot_exploration(groups, tmp_path / "fig9")
