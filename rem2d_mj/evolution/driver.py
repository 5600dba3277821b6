"""Starting, continuing and finishing runs: the strategy a configuration names, plugged into the skeleton.

:func:`evolve` starts a run, :func:`resume` continues one, and :func:`evolve_or_resume` does
whichever a directory needs (or nothing, if its run is finished): what a sweep and the experiment
scripts do for each of their runs. ``[qd] algorithm`` picks the strategy: the paper's EA
(:class:`~rem2d_mj.evolution.loop.GenerationalEA`) or MAP-Elites
(:class:`~rem2d_mj.evolution.map_elites.MapElites`); :class:`~rem2d_mj.evolution.run.Run` drives it.

A run holds its directory's lock from start to end (:class:`~rem2d_mj.store.RunStore`), and
:func:`evolve` checks the directory and starts the evaluation backend before it writes a byte.
Every function takes an open ``backend`` to share (a sweep's cells, an experiment's runs); without
one, the run starts the configuration's own and closes it at the end.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from enum import StrEnum
from pathlib import Path
from typing import Any

from rem2d_mj.config import RunConfig, from_dict, load_config
from rem2d_mj.errors import Rem2dError, StoreError
from rem2d_mj.evolution.loop import GenerationalEA
from rem2d_mj.evolution.map_elites import MapElites, require_pyribs
from rem2d_mj.evolution.run import ProgressFn, Run, RunSummary, resolve_rates
from rem2d_mj.evolution.strategy import Strategy
from rem2d_mj.parallel import Backend, make_backend
from rem2d_mj.store import RunStore, is_run_dir, read_checkpoint, read_run_info

__all__ = [
    "Done",
    "evaluation_backend",
    "evolve",
    "evolve_or_resume",
    "make_strategy",
    "resume",
    "stored_config",
]


class Done(StrEnum):
    """What :func:`evolve_or_resume` did with a directory."""

    EVOLVED = "evolved"  # a new run, from generation 0
    RESUMED = "resumed"  # an interrupted run, continued from its last checkpoint
    FINISHED = "finished already"  # nothing: the run had finished


def make_strategy(config: RunConfig) -> Strategy:
    """The optimiser ``[qd] algorithm`` names, fresh (MAP-Elites needs pyribs: a ConfigError if missing)."""
    if config.qd.algorithm == "map-elites":
        require_pyribs()
        return MapElites(config)
    return GenerationalEA(config)


def _backend_for(config: RunConfig) -> Backend:
    ev = config.evaluation
    return make_backend(
        ev.backend,
        workers=ev.workers or None,
        scheduler=ev.scheduler or None,
        timeout=ev.timeout,
        retries=ev.retries,
    )


@contextlib.contextmanager
def evaluation_backend(config: RunConfig, backend: Backend | None) -> Iterator[Backend]:
    """``backend``, or the configuration's own one, closed at the end (a failure to start raises)."""
    if backend is not None:
        yield backend
        return
    with _backend_for(config) as own:
        yield own


def evolve(
    config: RunConfig,
    run_dir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
    backend: Backend | None = None,
) -> RunSummary:
    """Run an evolution from scratch into ``run_dir``.

    The directory is refused if another writer holds it or it holds files (unless
    ``overwrite`` and it is a run); nothing is written before the evaluation backend works.

    Raises:
        StoreError: the directory is in use or holds files.
        OutputError: the directory cannot be written (also in the middle of the run: it stays
            resumable).
        EvaluationError: an evaluation raised (beyond ``[evaluation] tolerate_errors``).
    """
    resolve_rates(config)  # validate before anything is written
    strategy = make_strategy(config)
    RunStore.check_new(run_dir, overwrite=overwrite)
    with (
        evaluation_backend(config, backend) as evaluator,
        RunStore.create(run_dir, config.to_dict(), config.to_toml(), overwrite=overwrite) as store,
    ):
        return Run(config, store, evaluator, strategy, progress).run()


def stored_config(run_dir: str | os.PathLike[str]) -> RunConfig:
    """A run's configuration: ``run.json``'s, or ``config.toml``'s if its creation was interrupted."""
    path = Path(run_dir)
    if not is_run_dir(path) and (path / "config.toml").is_file():
        return load_config(path / "config.toml")
    return from_dict(read_run_info(path)["config"], f"{path}/run.json")


def _restore(run: Run, state: dict[str, Any] | None) -> None:
    if state is None:
        return
    try:
        run.restore(state)
    except Rem2dError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        where = f"{run.store.path}/checkpoint.json"
        raise StoreError(f"{where}: malformed ({type(exc).__name__}: {exc})") from None


def resume(
    run_dir: str | os.PathLike[str],
    *,
    generations: int | None = None,
    progress: ProgressFn | None = None,
    backend: Backend | None = None,
    workers: int | None = None,
    tolerate_errors: int | None = None,
) -> RunSummary:
    """Continue an interrupted run from its last checkpoint (or extend a finished one).

    A directory whose creation was interrupted (only ``config.toml``) is completed and run from
    generation 0. Nothing is written before the directory's lock is taken and the evaluation
    backend works.

    Args:
        run_dir: the run directory.
        generations: a new total number of generations, at least the generations the run has
            done (a run is extended, never cut back).
        progress: called with each generation's log row.
        backend: evaluation backend; default: the run's own configuration.
        workers: override the run's worker count (results do not depend on it).
        tolerate_errors: a new ``[evaluation] tolerate_errors`` for the rest of the run (recorded).

    Raises:
        StoreError: not a run, another writer holds it, or ``generations`` is too small.
    """
    with RunStore.open(run_dir) as store:
        stored = stored_config(store.path)
        state = store.read_checkpoint()
        done = 0 if state is None else int(state.get("generation", -1)) + 1
        if generations is not None and generations < done:
            raise StoreError(
                f"resume --generations: {generations} is fewer than the {done} generations {run_dir} "
                f"has done; a run can only be extended (give {done} or more)"
            )
        config = stored
        if generations is not None:
            config = config.replace(ea={"generations": generations, "evaluations": None})
        if tolerate_errors is not None:
            config = config.replace(evaluation={"tolerate_errors": tolerate_errors})
        strategy = make_strategy(config)
        machine = config if workers is None else config.replace(evaluation={"workers": workers})
        with evaluation_backend(machine, backend) as evaluator:
            if store.is_incomplete:
                store.complete(config.to_dict(), config.to_toml())
            elif config != stored:
                store.update_config(config.to_dict(), config.to_toml())
            run = Run(machine, store, evaluator, strategy, progress)
            _restore(run, state)
            run.truncate()
            return run.run()


def evolve_or_resume(
    config: RunConfig,
    run_dir: str | os.PathLike[str],
    *,
    backend: Backend | None = None,
    progress: ProgressFn | None = None,
) -> tuple[Done, RunSummary | None]:
    """Bring the run in ``run_dir`` to its end: evolve ``config`` there, resume it, or leave it be.

    A directory without a run (absent, empty, or a creation that was interrupted) gets a new run
    of ``config``; a run that has not finished is resumed with its own stored configuration (not
    ``config``); a finished run is left as it is.

    Returns:
        What was done, and the run's summary (``None`` if it had finished already).
    """
    if is_run_dir(run_dir):
        state = read_checkpoint(run_dir)
        if state is not None and state.get("finished"):
            return Done.FINISHED, None
        return Done.RESUMED, resume(run_dir, backend=backend, progress=progress)
    return Done.EVOLVED, evolve(config, run_dir, backend=backend, progress=progress)
