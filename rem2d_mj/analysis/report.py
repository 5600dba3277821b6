"""The analysis report: every figure the given runs support, two tables and one HTML page.

:func:`make_report` collects the runs (run, sweep or parent directories; see
:mod:`rem2d_mj.analysis.runs`), groups them by encoding (sweep cells apart) and writes into one
output folder:

* ``fig3_patterns`` ... ``fig9_exploration`` (PNG and SVG): the paper's Figures 3-9, each only if
  the runs hold what it needs (Figure 4 needs sweep runs, Figure 6 two encodings, ...);
* ``best_<encoding>.png`` / ``.mp4``: each encoding's best creature on the course (the still,
  its build pose, is the video's poster frame);
* ``summary.csv``: one row per run (encoding, seed, rates, generations, evaluations, final best
  fitness and TED); ``mann_whitney.csv``: the pairwise tests of Figure 6;
* ``index.html``: all of it with short captions, plus what was skipped and why.

It works on runs still in progress (it shows what they have) and on damaged run directories
(what cannot be read is listed, never raised). Two runs with the same configuration and seed
count once in every figure and test (:mod:`rem2d_mj.analysis.runs`); the page lists the copy
left out. Every file is written atomically.
"""

from __future__ import annotations

import csv
import functools
import html
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rem2d_mj.analysis._plotting import encoding_label, sort_encodings
from rem2d_mj.analysis.comparison import compare_encodings, format_p, plot_accumulated_best
from rem2d_mj.analysis.curves import plot_diversity, plot_fitness_progression, plot_rate_sweep
from rem2d_mj.analysis.heatmaps import plot_exploration
from rem2d_mj.analysis.hybrid import plot_hybrid
from rem2d_mj.analysis.media import MAX_FRAMES, render_best
from rem2d_mj.analysis.patterns import plot_patterns
from rem2d_mj.analysis.qd import plot_archive, plot_qd_progress
from rem2d_mj.analysis.runs import Run, RunSet, Skip, collect_runs
from rem2d_mj.analysis.stats import PairwiseTest
from rem2d_mj.analysis.trees import plot_elite_blueprints
from rem2d_mj.atomic import atomic_path, write_text_atomic
from rem2d_mj.errors import Rem2dError, StoreError

__all__ = ["SUMMARY_FIELDS", "Artifact", "Report", "make_report", "write_summary_csv"]

SUMMARY_FIELDS = (
    "run_dir",
    "encoding",
    "seed",
    "sweep_cell",
    "controller_rate",
    "morphology_rate",
    "sigma",
    "population",
    "generations",
    "planned_generations",
    "finished",
    "evaluations",
    "final_best",
    "final_ted",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class Artifact:
    """One figure (or rendering) of the report: its files and caption."""

    key: str
    title: str
    caption: str
    files: tuple[Path, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class Report:
    """What :func:`make_report` wrote.

    Attributes:
        out_dir: the output folder.
        index: the HTML page.
        figures: the figures and renderings written, in page order.
        tables: the CSV files written.
        skipped: figures and renderings not made, with the reason.
        notes: runs and files left out of the figures (damaged, missing, not started).
        runs: runs used.
    """

    out_dir: Path
    index: Path
    figures: tuple[Artifact, ...]
    tables: tuple[Path, ...]
    skipped: tuple[Skip, ...]
    notes: tuple[Skip, ...]
    runs: int

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (paths as strings)."""
        return {
            "out_dir": str(self.out_dir),
            "index": str(self.index),
            "runs": self.runs,
            "figures": {a.key: [str(p) for p in a.files] for a in self.figures},
            "tables": [str(p) for p in self.tables],
            "skipped": {s.what: s.reason for s in self.skipped},
            "notes": [str(n) for n in self.notes],
        }


def _summary_row(run: Run) -> dict[str, object]:
    cell = run.sweep
    return {
        "run_dir": str(run.path),
        "encoding": run.encoding,
        "seed": run.seed,
        "sweep_cell": ""
        if cell is None
        else f"c{cell.controller_rate:g}_m{cell.morphology_rate:g}/seed{cell.seed_index}",
        "controller_rate": run.controller_rate,
        "morphology_rate": run.morphology_rate,
        "sigma": run.sigma,
        "population": run.population,
        "generations": run.generations,
        "planned_generations": run.planned_generations,
        "finished": run.is_finished,
        "evaluations": run.evaluations,
        "final_best": run.final_best,
        "final_ted": run.final_ted,
    }


def write_summary_csv(runs: Sequence[Run], path: str | os.PathLike[str]) -> None:
    """One row per run (columns :data:`SUMMARY_FIELDS`), atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_FIELDS)
        writer.writeheader()
        writer.writerows(_summary_row(r) for r in runs)


FigureMaker = Callable[[], list[Path] | tuple[list[Path], list[Skip]]]
# files an earlier report may have left that this one did not write again (removed, so the folder
# never shows a stale figure next to a fresh index.html)
OUTPUT_PATTERNS = (
    "fig[3-9]_*.png",
    "fig[3-9]_*.svg",
    "best_*.png",
    "best_*.mp4",
    "qd_*.png",
    "qd_*.svg",
    "hybrid_*.png",
    "hybrid_*.svg",
    "mann_whitney.csv",
)
MAX_ARCHIVES = 4  # MAP-Elites archive heat maps drawn per report


class _Builder:
    """Collects artifacts and skips while the report is being made."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.figures: list[Artifact] = []
        self.skipped: list[Skip] = []
        self.notes: list[Skip] = []

    def attempt(self, key: str, label: str, title: str, caption: str, make: FigureMaker) -> None:
        """Add the figure ``make`` draws, or a skip with the reason.

        ``make`` returns the files, or the files and the runs it left out (kept as notes).
        """
        try:
            made = make()
        except Rem2dError as exc:
            self.skipped.append(Skip(what=label, reason=str(exc)))
            return
        files, left_out = made if isinstance(made, tuple) else (made, [])
        self.notes.extend(Skip(what=s.what, reason=f"{label}: {s.reason}") for s in left_out)
        self.figures.append(Artifact(key=key, title=title, caption=caption, files=tuple(files)))

    def skip(self, label: str, reason: str) -> None:
        self.skipped.append(Skip(what=label, reason=reason))


def _counts(groups: dict[str, list[Run]]) -> str:
    return ", ".join(f"{encoding_label(n)} {len(groups[n])}" for n in sort_encodings(groups))


def _sweep_figures(b: _Builder, sweeps: dict[str, list[Run]]) -> None:
    """Figure 4, one per swept encoding."""
    if not sweeps:
        b.skip("Fig 4", "no sweep runs")
    for name in sort_encodings(sweeps):
        cells = sweeps[name]
        b.attempt(
            f"fig4_{name}",
            f"Fig 4 ({name})",
            f"Figure 4: {encoding_label(name)} sweep",
            f"Mutation-rate sweep of the {encoding_label(name)} encoding ({len(cells)} runs): accumulated "
            "best fitness (a, b) and mean TED (c, d) grouped by the controller (a, c) and the morphological "
            "(b, d) "
            "mutation rate; median over cells with 25-75 % band.",
            functools.partial(plot_rate_sweep, cells, b.out_dir / f"fig4_sweep_{name}"),
        )


def _main_figures(b: _Builder, groups: dict[str, list[Run]], tests_csv: Path) -> None:
    """Figures 5-9 from the runs outside sweeps."""
    out = b.out_dir
    counts = _counts(groups)
    pairs = len(groups) * (len(groups) - 1) // 2
    b.attempt(
        "fig5",
        "Fig 5",
        "Figure 5: fitness progression",
        f"Fitness progression per encoding (runs: {counts}): median over runs of the best fitness so far, "
        "25-75 % band shaded, the best run dotted.",
        functools.partial(plot_fitness_progression, groups, out / "fig5_fitness"),
    )
    b.attempt(
        "fig6",
        "Fig 6",
        "Figure 6: accumulated best fitness",
        f"Accumulated best fitness of every run per encoding (runs: {counts}) with the {pairs} pairwise "
        f"two-sided Mann-Whitney U tests (table below, {tests_csv.name}).",
        functools.partial(plot_accumulated_best, groups, out / "fig6_accumulated_best", csv_path=tests_csv),
    )
    b.attempt(
        "fig7",
        "Fig 7",
        "Figure 7: diversity (TED)",
        f"Mean tree edit distance within the population per generation (runs: {counts}); shaded: "
        "Student-t 95 % confidence interval of the mean over runs.",
        functools.partial(plot_diversity, groups, out / "fig7_ted"),
    )
    b.attempt(
        "fig8",
        "Fig 8",
        "Figure 8: elite blueprints across generations",
        "Blueprints of each run's elites in the TED layout, from the first generation (light yellow) to the "
        "last (dark blue); up to 4 runs per encoding.",
        functools.partial(plot_elite_blueprints, groups, out / "fig8_elites"),
    )
    b.attempt(
        "fig9",
        "Fig 9",
        "Figure 9: exploration of the morphological space",
        "Morphological space explored: saved individuals rasterised by the sums of their nodes' x and y "
        "layout coordinates, coloured by the best fitness per cell; top all runs of an encoding, bottom its "
        "best run (grey: never visited).",
        functools.partial(plot_exploration, groups, out / "fig9_exploration"),
    )


def _beyond_figures(b: _Builder, runset: RunSet) -> None:
    """MAP-Elites archives and progress, and hybrid switches (only when such runs are given)."""
    qd_runs = runset.map_elites_runs
    if qd_runs:
        b.attempt(
            "qd_progress",
            "MAP-Elites progress",
            "MAP-Elites: coverage, QD-score and best fitness",
            f"Quality-diversity progress of {len(qd_runs)} MAP-Elites run(s): archive coverage, QD-score "
            "(sum of elite fitness) and best fitness per generation.",
            functools.partial(plot_qd_progress, [r.path for r in qd_runs], b.out_dir),
        )
        for run in qd_runs[:MAX_ARCHIVES]:
            b.attempt(
                f"qd_archive_{run.path.name}",
                f"MAP-Elites archive ({run.path.name})",
                f"MAP-Elites archive of {encoding_label(run.encoding)}, seed {run.seed}",
                "Elite fitness per cell of the archive (grey: empty).",
                functools.partial(plot_archive, run.path, b.out_dir, name=f"qd_archive_{run.path.name}"),
            )
    hybrid = runset.hybrid_runs
    if hybrid:
        b.attempt(
            "hybrid",
            "Hybrid",
            "Hybrid encodings: switching to the direct encoding",
            f"{len(hybrid)} run(s) that switched from an indirect encoding to the direct one at the dashed "
            "line: best fitness so far (solid) and mean fitness (dotted), and the population's mean TED.",
            functools.partial(plot_hybrid, hybrid, b.out_dir / "hybrid_switch"),
        )


def _media(b: _Builder, groups: dict[str, list[Run]], videos: bool, max_frames: int) -> None:
    renderings, skipped = render_best(groups, b.out_dir, video=videos, max_frames=max_frames)
    b.skipped.extend(skipped)
    for r in renderings:
        files = tuple(p for p in (r.still, r.video) if p is not None)
        if not files:
            continue
        when = "" if r.generation is None else f", found in generation {r.generation}"
        b.figures.append(
            Artifact(
                key=f"best_{r.encoding}",
                title=f"Best {encoding_label(r.encoding)} creature",
                caption=f"Fitness {r.fitness:.2f} m ({r.run.name}{when}); still of the build pose"
                + (f", video of the first {max_frames / 50:g} s." if r.video else "."),
                files=files,
            )
        )


def make_report(
    run_dirs: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    videos: bool = True,
    video_frames: int = MAX_FRAMES,
) -> Report:
    """Write the analysis report of ``run_dirs`` into ``out_dir`` (see the module docstring).

    Args:
        run_dirs: run directories, sweep directories or folders holding them.
        out_dir: the output folder (created if needed; files of an earlier report are replaced).
        videos: also render a video of each encoding's best creature.
        video_frames: the longest video, in frames (50 per simulated second).

    Returns:
        What was written and what was skipped.

    Raises:
        StoreError: no run directory was found at or below any of ``run_dirs``.
    """
    runset: RunSet = collect_runs(run_dirs)
    if runset.found == 0:
        given = ", ".join(str(p) for p in run_dirs) or "report"
        raise StoreError(
            f"{given}: no run directory found; give run directories (with run.json), sweep directories "
            "(with sweep.json) or folders holding them"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    b = _Builder(out)
    b.notes.extend(runset.skipped)
    summary_csv, tests_csv = out / "summary.csv", out / "mann_whitney.csv"
    write_summary_csv(runset.runs, summary_csv)
    tables = [summary_csv]

    b.attempt(
        "fig3",
        "Fig 3",
        "Figure 3: generator-network patterns",
        "Patterns of random generator networks (one per seed): inputs x and y in [-1, 1] and a constant 0; "
        "outputs 0-2 shown as red, green and blue, each scaled over the image (grey: the output is "
        "constant).",
        functools.partial(plot_patterns, out / "fig3_patterns"),
    )
    _sweep_figures(b, runset.by_encoding(sweep=True))
    groups = runset.by_encoding()
    tests: list[PairwiseTest] = []
    if groups:
        _main_figures(b, groups, tests_csv)
        if any(a.key == "fig6" for a in b.figures):
            tests = compare_encodings(groups)
            tables.append(tests_csv)
        _media(b, groups, videos, video_frames)
    else:
        for label in ("Fig 5", "Fig 6", "Fig 7", "Fig 8", "Fig 9", "best creatures"):
            b.skip(label, "no runs outside sweeps")
    _beyond_figures(b, runset)
    index = out / "index.html"
    written = {p for a in b.figures for p in a.files} | set(tables)
    for pattern in OUTPUT_PATTERNS:
        for stale in out.glob(pattern):
            if stale not in written:
                stale.unlink()
    report = Report(
        out_dir=out,
        index=index,
        figures=tuple(b.figures),
        tables=tuple(tables),
        skipped=tuple(b.skipped),
        notes=tuple(b.notes),
        runs=len(runset.runs),
    )
    write_text_atomic(index, _html(report, runset, tests))
    return report


_CSS = """
body { font-family: sans-serif; max-width: 60em; margin: 2em auto; padding: 0 1em; color: #222; }
figure { margin: 2em 0; } img, video { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.95em; margin-top: 0.4em; } table { border-collapse: collapse; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; } .muted { color: #666; }
"""


def _link(report: Report, path: Path) -> str:
    return html.escape(path.relative_to(report.out_dir).as_posix(), quote=True)


def _figure_html(report: Report, artifact: Artifact) -> str:
    parts = [f'<figure id="{html.escape(artifact.key)}"><h3>{html.escape(artifact.title)}</h3>']
    still = next((p for p in artifact.files if p.suffix == ".png"), None)
    # the build pose: the video's start
    poster = f' poster="{_link(report, still)}"' if still is not None else ""
    for path in artifact.files:
        if path.suffix == ".png":
            parts.append(f'<img src="{_link(report, path)}" alt="{html.escape(artifact.title)}">')
        elif path.suffix == ".mp4":
            parts.append(f'<video controls preload="metadata"{poster} src="{_link(report, path)}"></video>')
    others = [p for p in artifact.files if p.suffix not in (".png", ".mp4")]
    links = " ".join(f'<a href="{_link(report, p)}">{p.suffix[1:].upper()}</a>' for p in others)
    parts.append(f"<figcaption>{html.escape(artifact.caption)} {links}</figcaption></figure>")
    return "\n".join(parts)


def _tests_html(tests: Sequence[PairwiseTest]) -> str:
    if not tests:
        return ""
    rows = "\n".join(
        f"<tr><td>{html.escape(encoding_label(t.a))} vs {html.escape(encoding_label(t.b))}</td><td>{t.n_a} "
        f"/ {t.n_b}</td>"
        f"<td>{t.median_a:.2f} / {t.median_b:.2f}</td><td>{t.u_statistic:g}</td><td>{t.p_value:.4g}</td>"
        f"<td>{t.p_holm:.4g}</td><td>{html.escape(format_p(t.p_value))}</td></tr>"
        for t in tests
    )
    return (
        "<h2>Pairwise tests (accumulated best fitness)</h2><table><tr><th>pair</th><th>runs</th>"
        "<th>medians (m)</th><th>U</th><th>p</th><th>p (Holm)</th><th></th></tr>\n" + rows + "</table>"
    )


def _html(report: Report, runset: RunSet, tests: Sequence[PairwiseTest]) -> str:
    main, sweep = runset.by_encoding(), runset.by_encoding(sweep=True)
    unfinished = sum(not r.is_finished for r in runset.runs)
    overview = (
        f"{len(runset.runs)} runs read ({len(runset.main_runs)} outside sweeps: {_counts(main) or 'none'}; "
        f"{len(runset.sweep_runs)} sweep cells: {_counts(sweep) or 'none'}); {unfinished} still in progress "
        f"or stopped early; {len(runset.skipped)} left out."
    )
    skipped = "".join(
        f"<li>{html.escape(s.what)} skipped: {html.escape(s.reason)}</li>" for s in report.skipped
    )
    notes = "".join(f"<li>{html.escape(str(n))}</li>" for n in report.notes)
    tables = " ".join(f'<a href="{_link(report, p)}">{html.escape(p.name)}</a>' for p in report.tables)
    body = [
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">',
        f"<title>rem2d-mj report</title><style>{_CSS}</style></head><body>",
        "<h1>rem2d-mj analysis report</h1>",
        f"<p>{html.escape(overview)}</p><p>Tables: {tables}</p>",
        f'<p class="muted">Made {html.escape(time.strftime("%Y-%m-%d %H:%M:%S %z"))}.</p>',
    ]
    if skipped:
        body.append(f"<h2>Skipped</h2><ul>{skipped}</ul>")
    body.extend(_figure_html(report, a) for a in report.figures)
    body.append(_tests_html(tests))
    if notes:
        body.append(f"<h2>Left out of the figures</h2><ul>{notes}</ul>")
    body.append("</body></html>\n")
    return "\n".join(body)
