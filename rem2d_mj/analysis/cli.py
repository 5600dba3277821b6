"""The ``report`` subcommand (registered by :mod:`rem2d_mj.cli`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rem2d_mj.analysis.media import MAX_FRAMES
from rem2d_mj.errors import ConfigError

__all__ = ["add_report_command"]


def _cmd_report(args: argparse.Namespace) -> int:
    from rem2d_mj.analysis.report import make_report
    from rem2d_mj.atomic import check_writable

    if args.video_frames < 1:
        raise ConfigError(f"report --video-frames: expected an int >= 1, got {args.video_frames}")
    check_writable(args.output, folder=True)
    report = make_report(args.run_dirs, args.output, videos=not args.no_video, video_frames=args.video_frames)
    print(json.dumps(report.to_dict()))
    return 0


def add_report_command(sub: Any) -> None:
    """Add ``report`` to the ``rem2d-mj`` subcommands."""
    rp = sub.add_parser(
        "report",
        help="write the paper's figures, tables and an index.html for some runs",
        description="Figures 3-9 of the paper, summary and test tables and an HTML page for the given run "
        "directories, sweep directories or folders holding them (runs in progress included).",
    )
    rp.add_argument(
        "run_dirs",
        type=Path,
        nargs="+",
        metavar="RUN_DIR",
        help="a run directory, a sweep directory, or a folder searched for them",
    )
    rp.add_argument("-o", "--output", type=Path, required=True, help="the folder to write the report into")
    rp.add_argument(
        "--no-video", dest="no_video", action="store_true", help="skip the videos of the best creatures"
    )
    rp.add_argument(
        "--video-frames",
        dest="video_frames",
        type=int,
        default=MAX_FRAMES,
        help=f"longest video in frames, 50 per simulated second (default {MAX_FRAMES})",
    )
    rp.set_defaults(func=_cmd_report)
