"""The ``rem2d-mj`` command line: the only module that parses argv.

Every subcommand has ``--help``. Bad input, and an output that cannot be written (a full disk,
a read-only or missing location), print one line to stderr and exit with status 2. Ctrl-C
(``SIGINT``) and ``SIGTERM`` stop a command in the same orderly way (workers shut down, the run
directory at its last checkpoint, its lock released) with status 130 and 143; a second
``SIGTERM`` kills at once. Anything else is a bug and keeps its traceback (status 1).
The log (the ``rem2d_mj`` loggers) goes to stderr: warnings by default, ``-v`` adds information,
``-vv`` debugging (MuJoCo's own warnings among them), ``-q`` leaves errors only (and hides the
progress of a run).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from rem2d_mj.errors import Rem2dError

__all__ = ["main"]

Command = Callable[[argparse.Namespace], int]
LOG_LEVELS = (logging.WARNING, logging.INFO, logging.DEBUG)  # by the number of -v flags
LOG_FORMAT = "rem2d-mj: %(levelname)s: %(message)s"


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse unwritable output paths of ``evaluate`` before anything is simulated."""
    from rem2d_mj.atomic import check_writable

    for path in (args.video, args.mjcf, args.mesh):
        if path is not None:
            check_writable(path)
    if args.mesh is not None:
        from rem2d_mj.export import mesh_format

        mesh_format(args.mesh)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rem2d_mj.evaluation import EvalConfig, evaluate
    from rem2d_mj.genome_file import load_creature
    from rem2d_mj.terrain import TerrainConfig

    _check_outputs(args)
    config = EvalConfig(terrain=TerrainConfig(seed=args.terrain_seed, mode=args.terrain_mode))
    video = None
    if args.video:
        from rem2d_mj.render import VideoConfig

        video = VideoConfig(width=args.width, height=args.height)
    blueprint, _ = load_creature(args.file)
    if video is not None:
        from rem2d_mj.render import render_video

        result = render_video(blueprint, args.video, config, video)
    else:
        result = evaluate(blueprint, config)
    if args.mjcf:
        from rem2d_mj.creature_file import write_creature

        write_creature(args.mjcf, blueprint, config)
    if args.mesh:
        from rem2d_mj.export import export_mesh

        export_mesh(blueprint, args.mesh)
    out = result.to_dict()
    out["modules"] = len(blueprint)
    print(json.dumps(out))
    return 0


def _cmd_random(args: argparse.Namespace) -> int:
    from rem2d_mj.atomic import check_writable
    from rem2d_mj.blueprint import Limits
    from rem2d_mj.encodings import get_encoding
    from rem2d_mj.errors import ConfigError
    from rem2d_mj.genome_file import save_genome
    from rem2d_mj.terrain import MAX_SEED

    if not 0 <= args.seed <= MAX_SEED:
        raise ConfigError(f"--seed: expected an int in [0, 2**64 - 1], got {args.seed}")
    check_writable(args.output)
    encoding = get_encoding(args.encoding, Limits(args.max_depth, args.max_modules))
    genome = encoding.random_genome(np.random.default_rng(args.seed))
    save_genome(args.output, encoding, genome)
    blueprint = encoding.develop(genome)
    print(json.dumps({"output": str(args.output), "encoding": encoding.name, "modules": len(blueprint),
                      "depth": blueprint.depth, "description": encoding.describe(genome)}))
    return 0


def _add_creature_commands(sub: Any) -> None:
    """``evaluate`` and ``random``."""
    from rem2d_mj.encodings import ENCODING_NAMES

    ev = sub.add_parser("evaluate", help="simulate a blueprint or genome file and print its fitness as JSON")
    ev.add_argument(
        "file", type=Path, help="a blueprint (rem2d-mj/blueprint) or genome (rem2d-mj/genome) JSON file"
    )
    ev.add_argument("--video", type=Path, help="also write an MP4 of the evaluation here")
    ev.add_argument(
        "--mjcf", type=Path,
        help="also write the creature file here (OUT.xml, or OUT.mjb for MuJoCo's binary model)"
    )
    ev.add_argument(
        "--mesh", type=Path, help="also write the creature's mesh in the build pose here (.glb or .stl)"
    )
    ev.add_argument("--width", type=int, default=480, help="video width in pixels (default 480)")
    ev.add_argument("--height", type=int, default=360, help="video height in pixels (default 360)")
    ev.add_argument(
        "--terrain-seed", type=int, default=4, help="terrain seed (default 4, the paper's course)"
    )
    ev.add_argument(
        "--terrain-mode", choices=("legacy", "modern"), default="legacy", help="terrain seeding mode"
    )
    ev.set_defaults(func=_cmd_evaluate)

    rnd = sub.add_parser("random", help="write a random genome file of an encoding")
    rnd.add_argument("--encoding", required=True, choices=ENCODING_NAMES)
    rnd.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rnd.add_argument("--max-depth", type=int, default=8, help="tree depth limit in levels (default 8)")
    rnd.add_argument("--max-modules", type=int, default=20, help="module limit (default 20)")
    rnd.add_argument("-o", "--output", type=Path, required=True, help="genome JSON file to write")
    rnd.set_defaults(func=_cmd_random)


def _add_evolution_commands(sub: Any) -> None:
    from rem2d_mj.evolution.cli import add_evolution_commands

    add_evolution_commands(sub)


def _add_report_command(sub: Any) -> None:
    from rem2d_mj.analysis.cli import add_report_command

    add_report_command(sub)


# command -> what adds its parser (with its siblings), in the order of --help; each imports only
# what its own commands need, so `report` (stored runs only) imports neither MuJoCo nor DEAP
COMMAND_GROUPS: dict[str, Callable[[Any], None]] = {
    "evaluate": _add_creature_commands,
    "random": _add_creature_commands,
    "evolve": _add_evolution_commands,
    "resume": _add_evolution_commands,
    "sweep": _add_evolution_commands,
    "report": _add_report_command,
}


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: with the subcommand ``command``'s group alone when it is one
    (a command's parser imports its modules), every subcommand otherwise (``--help``, a typo)."""
    from rem2d_mj._version import __version__

    parser = argparse.ArgumentParser(
        prog="rem2d-mj",
        description="Evolve the body and controller of 2D modular creatures in MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=f"rem2d-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if command in COMMAND_GROUPS:
        COMMAND_GROUPS[command](sub)
    else:
        for add in dict.fromkeys(COMMAND_GROUPS.values()):  # each group once, in order
            add(sub)
    _add_log_options(sub)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word), or ``None`` (``--help``, ``--version``, nothing)."""
    return argv[0] if argv and not argv[0].startswith("-") else None


def _add_log_options(sub: Any) -> None:
    """``-v`` and ``-q`` on every subcommand."""
    for command in sub.choices.values():
        command.add_argument(
            "-v", "--verbose", action="count", default=0, help="more log: -v information, -vv debugging"
        )
        command.add_argument("-q", "--quiet", action="count", default=0, help="errors only, no progress")


def _log_handler(args: argparse.Namespace) -> logging.Handler:
    """Send the ``rem2d_mj`` log to stderr at the level ``-v`` / ``-q`` ask for (removed afterwards)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    level = logging.ERROR if args.quiet else LOG_LEVELS[min(args.verbose, len(LOG_LEVELS) - 1)]
    logger = logging.getLogger("rem2d_mj")
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False
    return handler
class _Terminated(KeyboardInterrupt):
    """Raised by ``SIGTERM`` in the main thread, so that a command stops as after Ctrl-C."""


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """While the block runs, ``SIGTERM`` raises :class:`_Terminated` (once; a second one kills)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum: int, frame: FrameType | None) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    words = sys.argv[1:] if argv is None else list(argv)
    args = _parser(_command(words)).parse_args(words)
    handler = _log_handler(args)
    try:
        with _sigterm_interrupts():
            return int(args.func(args))
    except Rem2dError as exc:
        print(f"rem2d-mj {args.command}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output the library did not name (a figure of a report, say)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"rem2d-mj {args.command}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except _Terminated:
        print(f"rem2d-mj {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"rem2d-mj {args.command}: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    finally:
        logger = logging.getLogger("rem2d_mj")
        logger.removeHandler(handler)
        logger.setLevel(logging.NOTSET)
        logger.propagate = True


if __name__ == "__main__":
    sys.exit(main())
