"""The ``evolve``, ``resume`` and ``sweep`` subcommands (registered by :mod:`rem2d_mj.cli`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rem2d_mj.config import ALGORITHMS, BACKENDS, DESCRIPTORS, RunConfig, load_config
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.encodings.compat import COMPAT_SWITCHES
from rem2d_mj.errors import ConfigError
from rem2d_mj.evolution._progress import Progress

__all__ = ["add_evolution_commands"]


def _progress(total: int, initial: int, quiet: int) -> Progress | None:
    return None if quiet else Progress(total, initial)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    over: dict[str, Any] = {}
    ea: dict[str, Any] = {}
    if getattr(args, "encoding", None):
        over["encoding"] = args.encoding
    if getattr(args, "seed", None) is not None:
        over["seed"] = args.seed
    if args.generations is not None:
        ea.update(generations=args.generations, evaluations=None)
    if args.evaluations is not None:
        ea.update(evaluations=args.evaluations, generations=None)
    for key in ("population", "elitism", "controller_rate", "morphology_rate", "sigma", "compat"):
        value = getattr(args, key, None)
        if value is not None:
            ea[key] = value
    if getattr(args, "plus", False):
        ea["plus_selection"] = True
    if getattr(args, "no_cache", False):
        ea["cache"] = False
    if getattr(args, "split_rate", None) is not None:
        ea["lsystem_split_rate"] = args.split_rate
    if getattr(args, "closed_loop", False):
        ea["closed_loop"] = True
    if ea:
        over["ea"] = ea
    evaluation: dict[str, Any] = {}
    for key in ("backend", "workers", "scheduler", "timeout", "tolerate_errors"):
        value = getattr(args, key, None)
        if value is not None:
            evaluation[key] = value
    if evaluation.get("scheduler") and "backend" not in evaluation:
        evaluation["backend"] = "dask"
    if evaluation:
        over["evaluation"] = evaluation
    if getattr(args, "save_every", None) is not None:
        over["store"] = {"save_every": args.save_every}
    qd: dict[str, Any] = {}
    for key in ("algorithm", "descriptors"):
        if getattr(args, key, None) is not None:
            qd[key] = getattr(args, key)
    resolution = getattr(args, "resolution", None)
    if resolution is not None:
        qd["resolution"] = resolution * 2 if len(resolution) == 1 else resolution
    bounds = getattr(args, "bounds", None)
    if bounds is not None:
        qd["bounds"] = [bounds[:2], bounds[2:]]
    if qd and "algorithm" not in qd:
        qd["algorithm"] = "map-elites"  # archive options imply MAP-Elites
    if qd:
        over["qd"] = qd
    return over


def _config(args: argparse.Namespace) -> RunConfig:
    base = load_config(args.config) if args.config else RunConfig()
    if not args.config and not args.encoding:
        raise ConfigError("evolve: give --encoding (direct, lsystem, cppn, ce) or a --config file")
    return base.replace(**_overrides(args))


def _check_video(video: Path | None) -> None:
    """Refuse an unwritable ``--video`` path before the run, not after it."""
    if video is not None:
        from rem2d_mj.atomic import check_writable

        check_writable(video)


def _finish(summary: Any, video: Path | None, config: RunConfig) -> None:
    out = {
        "run_dir": str(summary.run_dir),
        "generations": summary.generations,
        "evaluations": summary.evaluations,
        "best_fitness": summary.best_fitness,
        "simulated": summary.simulated,
        "cache_hits": summary.cache_hits,
    }
    if video is not None:
        from rem2d_mj.blueprint import load_blueprint
        from rem2d_mj.render import render_video

        render_video(load_blueprint(Path(summary.run_dir) / "best_blueprint.json"), video, config.eval_config)
        out["video"] = str(video)
    print(json.dumps(out))


def _cmd_evolve(args: argparse.Namespace) -> int:
    from rem2d_mj.evolution.driver import evolve

    config = _config(args)
    _check_video(args.video)
    bar = _progress(config.ea.n_generations, 0, args.quiet)
    try:
        summary = evolve(config, args.output, overwrite=args.overwrite, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    _finish(summary, args.video, config)
    return 0


def _cmd_resume(args: argparse.Namespace) -> int:
    from rem2d_mj.evolution.driver import resume, stored_config
    from rem2d_mj.store import read_checkpoint

    _check_video(args.video)
    config = stored_config(args.run_dir)
    state = read_checkpoint(args.run_dir)
    done = 0 if state is None else int(state.get("generation", -1)) + 1
    total = args.generations or config.ea.n_generations
    bar = _progress(total, min(done, total), args.quiet)
    try:
        summary = resume(
            args.run_dir, generations=args.generations, progress=bar, workers=args.workers,
            tolerate_errors=args.tolerate_errors,
        )
    finally:
        if bar is not None:
            bar.close()
    _finish(summary, args.video, config)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from rem2d_mj.evolution.sweep import run_sweep

    config = _config(args)
    rates = tuple(args.rates) if args.rates else None
    cells = run_sweep(config, args.output, rates=rates, seeds=args.seeds)
    print(json.dumps({"sweep_dir": str(args.output), "runs": len(cells)}))
    return 0


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--encoding", choices=ENCODING_NAMES, help="the encoding (required unless --config names one)"
    )
    p.add_argument(
        "--config", type=Path, help="a TOML run file (see docs/configuration.md); flags override it"
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--generations", type=int, help="generations, the initial population included (default 1000)"
    )
    budget.add_argument("--evaluations", type=int, help="budget in evaluations (= generations x population)")
    p.add_argument("--population", type=int, help="population size (default 100)")
    p.add_argument("--seed", type=int, help="root seed of the run (default 0)")
    p.add_argument(
        "--controller-rate", dest="controller_rate", type=float,
        help="controller mutation rate (default: Table 1)"
    )
    p.add_argument(
        "--morphology-rate", dest="morphology_rate", type=float,
        help="morphological mutation rate (default: Table 1)"
    )
    p.add_argument("--sigma", type=float, help="mutation sigma (default 0.2)")
    p.add_argument(
        "--elitism", type=int, help="parents copied unchanged into the next generation (default 0)"
    )
    p.add_argument(
        "--plus", action="store_true", help="(mu + lambda) selection instead of generational replacement"
    )
    p.add_argument(
        "--no-cache", dest="no_cache", action="store_true", help="re-simulate identical blueprints"
    )
    p.add_argument("--split-rate", dest="split_rate", type=float,
                   help="L-System rule splitting probability per mutation (default 0: the paper's L-System)")
    p.add_argument("--closed-loop", dest="closed_loop", action="store_true",
                   help="evolve sensory feedback gains of the controllers (default: open loop)")
    p.add_argument("--compat", metavar="PROFILE|SWITCH,...",
                   help="restore the original code's search behaviours: 'original' (all) or switch names "
                   f"({', '.join(COMPAT_SWITCHES)}); default none (docs/replication.md)")
    p.add_argument("--backend", choices=BACKENDS, help="evaluation backend (default process)")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--scheduler", help="Dask scheduler address (implies --backend dask)")
    p.add_argument(
        "--timeout", type=float, help="seconds per evaluation before a worker counts as hung (default 120)"
    )
    p.add_argument("--tolerate-errors", dest="tolerate_errors", type=int, metavar="N",
                   help="evaluations that may raise (a bug) before the run stops with the traceback "
                   "(default 0)")
    p.add_argument(
        "--save-every", dest="save_every", type=int,
        help="save the whole population every k generations (default 1)"
    )
    p.add_argument(
        "--algorithm", choices=ALGORITHMS, help="the optimiser (default ea; see docs/map-elites.md)"
    )
    p.add_argument("--descriptors", choices=DESCRIPTORS,
                   help="MAP-Elites archive axes: morphology (x, y sums of the TED layout) or size "
                   "(modules, leaves)")
    p.add_argument("--resolution", type=int, nargs="+", metavar="CELLS",
                   help="MAP-Elites cells per axis: one value for both axes or two "
                   "(default: the descriptors')")
    p.add_argument("--bounds", type=float, nargs=4, metavar=("LOW0", "HIGH0", "LOW1", "HIGH1"),
                   help="MAP-Elites archive bounds per axis (default: the descriptors')")
    p.add_argument("-o", "--output", type=Path, required=True, help="the run directory to create")


def add_evolution_commands(sub: Any) -> None:
    """Add ``evolve``, ``resume`` and ``sweep`` to the ``rem2d-mj`` subcommands."""
    ev = sub.add_parser("evolve", help="run an evolution and write a run directory")
    _add_run_options(ev)
    ev.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    ev.add_argument("--video", type=Path, help="render the best creature to this MP4 at the end")
    ev.set_defaults(func=_cmd_evolve)

    rs = sub.add_parser("resume", help="continue an interrupted run (or extend a finished one)")
    rs.add_argument("run_dir", type=Path)
    rs.add_argument("--generations", type=int, help="new total number of generations")
    rs.add_argument("--workers", type=int, help="worker processes (results do not depend on it)")
    rs.add_argument("--tolerate-errors", dest="tolerate_errors", type=int, metavar="N",
                    help="a new [evaluation] tolerate_errors for the rest of the run")
    rs.add_argument("--video", type=Path, help="render the best creature to this MP4 at the end")
    rs.set_defaults(func=_cmd_resume)

    sw = sub.add_parser("sweep", help="the paper's mutation-rate sweep: a grid of runs, each a run directory")
    _add_run_options(sw)
    sw.add_argument(
        "--rates", type=float, nargs="+", help="rate values for both axes (default: 8 values 0.01 ... 1)"
    )
    sw.add_argument("--seeds", type=int, default=4, help="runs per grid cell (default 4, as the paper)")
    sw.set_defaults(func=_cmd_sweep)
