"""The command line's log: -v and -q set the level of the rem2d_mj loggers on stderr."""

from __future__ import annotations

import argparse
import logging

import pytest

from rem2d_mj import cli


def _logging_command(args: argparse.Namespace) -> int:
    log = logging.getLogger("rem2d_mj.example")
    log.debug("a debug line")
    log.info("an info line")
    log.warning("a warning line")
    log.error("an error line")
    return 0


@pytest.mark.parametrize(
    ("flags", "shown"),
    [([], ["warning", "error"]), (["-v"], ["info", "warning", "error"]),
     (["-vv"], ["debug", "info", "warning", "error"]), (["-q"], ["error"])],
)
def test_verbosity_flags_set_the_log_level(
    flags: list[str], shown: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli, "_cmd_random", _logging_command)
    assert cli.main(["random", "--encoding", "direct", "-o", "unused.json", *flags]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(" ")[3] for line in lines] == shown
    assert all(line.startswith("rem2d-mj: ") for line in lines)
    assert logging.getLogger("rem2d_mj").handlers == []  # removed after the command


def test_every_command_is_built_by_its_group_alone() -> None:
    def commands(parser: argparse.ArgumentParser) -> set[str]:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return set(sub.choices)

    assert commands(cli._parser()) == set(cli.COMMAND_GROUPS)  # the table names every command
    for command in cli.COMMAND_GROUPS:
        assert command in commands(cli._parser(command))
