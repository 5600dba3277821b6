"""Packaging: the wheel ships the PEP 561 marker, so type checkers read rem2d_mj's annotations."""

from __future__ import annotations

import tomllib
from pathlib import Path

import rem2d_mj

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_is_marked_typed_and_ships_the_marker() -> None:
    assert (Path(rem2d_mj.__file__).parent / "py.typed").is_file()
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "py.typed" in config["tool"]["setuptools"]["package-data"]["rem2d_mj"]
