"""A run's progress on stderr: a tqdm bar on a terminal, a plain line every few generations elsewhere.

Nothing is shown before the first generation is done, so a run that stops at an input error
prints only the error. In a log file (stderr is not a terminal) the bar's carriage-return frames
would pile up, so there each ``LINE_EVERY``-th generation and the last get one line.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

__all__ = ["LINE_EVERY", "Progress"]

LINE_EVERY = 10  # generations between two plain progress lines


def _shown(row: dict[str, Any]) -> dict[str, str]:
    """The values a progress report shows for one generation's log row."""
    seconds = max(row["wall_seconds"], 1e-9)
    speed = f"{(row['simulated'] + row['cache_hits']) / seconds:.0f}"
    if "coverage" in row:  # a MAP-Elites run
        return {"best": f"{row['best_so_far']:.2f}", "coverage": f"{row['coverage']:.3f}",
                "qd": f"{row['qd_score']:.1f}", "evals_s": speed}
    return {"best": f"{row['best_so_far']:.2f}", "mean": f"{row['fitness_mean']:.2f}", "evals_s": speed}


class Progress:
    """Called with each generation's log row (``generation``, ``total`` and the log's fields).

    Args:
        total: the run's generations.
        initial: generations already done (a resumed run).
        stream: where to write (default: stderr).
    """

    def __init__(self, total: int, initial: int = 0, stream: TextIO | None = None) -> None:
        self._total, self._initial = total, initial
        self._stream = stream if stream is not None else sys.stderr
        self._is_terminal = bool(getattr(self._stream, "isatty", lambda: False)())
        self._bar: Any = None

    def __call__(self, row: dict[str, Any]) -> None:
        shown = _shown(row)
        if self._is_terminal:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=self._total, initial=self._initial, unit="gen", file=self._stream,
                    dynamic_ncols=True
                )
            self._bar.set_postfix(**shown, refresh=False)
            self._bar.update(1)
            return
        done = int(row["generation"]) + 1
        if done % LINE_EVERY == 0 or done >= self._total:
            values = ", ".join(f"{k} {v}" for k, v in shown.items())
            print(f"generation {done}/{self._total}: {values}", file=self._stream, flush=True)

    def close(self) -> None:
        """Close the bar, if one was shown."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
