"""scripts/box2d_position_episode.py: the study's episode loop is rem2d-mj's, and the emulation is sound."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rem2d_mj import Blueprint, Disc, Node, Rectangle
from tests._scripts import load_script

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"


def _script():
    return load_script("box2d_position_episode")


def test_without_the_emulation_the_loop_scores_as_rem2d() -> None:
    script = _script()
    rows = [json.loads(line) for line in ELITES.read_text().splitlines()[::40]]
    for row in rows:
        assert script.run_episode(Blueprint.from_dict(row["blueprint"]), False).fitness == row["rem2d_mj"]


def test_lone_modules_rest_flat_with_the_emulation() -> None:
    script = _script()
    for shape in (Rectangle(1.0, 0.8), Disc(0.25)):
        episode = script.run_episode(Blueprint((Node(shape),)), True)
        assert abs(episode.fitness - 5.0) < 1e-3 and not episode.flags, shape


@pytest.mark.slow
def test_emulated_elites_stay_sound() -> None:
    # whole evaluations with every part projected: no flags, nobody thrown past the course
    script = _script()
    rows = [json.loads(line) for line in ELITES.read_text().splitlines()]
    for row in [r for r in rows if r["encoding"] == "lsystem"][::12]:
        episode = script.run_episode(Blueprint.from_dict(row["blueprint"]), True)
        assert not episode.flags and 0.0 < episode.fitness < 60.0 and math.isfinite(episode.fitness)
        assert episode.stats.max_penetration < 0.1
