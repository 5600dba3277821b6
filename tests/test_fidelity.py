"""Creatures evolved in the original keep their gaits in rem2d-mj (the shipped elites).

``tests/data/original_elites.jsonl`` holds every generation's best of the original's own EA
(Table 1 settings, population 100, several seeds per encoding), converted to blueprints by
``scripts/original_driver.py``, each with its fitness in the original (``fitness``), in the
original with every Box2D step split in four (``original_finer``) and in rem2d-mj when the file
was made (``rem2d_mj``). ``scripts/transfer_check.py`` made it; ``docs/fidelity.md`` explains it.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.stats import spearmanr

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.evaluation import Evaluator

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"
RECORDED_WITH = "4.1.0"  # the MuJoCo that scored the ``rem2d_mj`` column
KEEP = 0.8  # a creature keeps its gait when it keeps 80 % of its fitness
# what this world reaches on the shipped elites (docs/fidelity.md), less a small margin: a change to
# the world that makes transfer worse fails here
MIN_RANK_CORRELATION = 0.72  # reached: 0.77
MIN_KEEP = 0.75  # reached: 78 %
# elites whose fitness in the original survives its own 4x finer step; reached: 88 %
MIN_KEEP_STEP_ROBUST = 0.85
# reached: 99, 73, 93, 85 %
MIN_KEEP_STEP_ROBUST_PER_ENCODING = {"direct": 0.95, "lsystem": 0.67, "cppn": 0.88, "ce": 0.80}


@lru_cache(maxsize=1)
def _scored() -> tuple[list[dict], np.ndarray]:
    rows = [json.loads(line) for line in ELITES.read_text().splitlines() if line.strip()]
    evaluator = Evaluator()
    return rows, np.array([evaluator(Blueprint.from_dict(r["blueprint"])).fitness for r in rows])


def test_the_shipped_elites_cover_every_encoding() -> None:
    rows, _ = _scored()
    assert {r["encoding"] for r in rows} == set(ENCODING_NAMES)
    assert all(r["fitness"] > 0 and r["original_finer"] > 0 for r in rows)


@pytest.mark.skipif(
    mujoco.__version__ != RECORDED_WITH, reason=f"scores recorded with MuJoCo {RECORDED_WITH}"
)
def test_the_world_scores_them_as_recorded_bit_for_bit() -> None:
    # any change to the simulated world shows here first (and then needs the transfer re-measured)
    rows, fits = _scored()
    assert fits.tolist() == [r["rem2d_mj"] for r in rows]


def test_they_keep_their_gaits() -> None:
    rows, fits = _scored()
    original = np.array([r["fitness"] for r in rows])
    finer = np.array([r["original_finer"] for r in rows])
    assert spearmanr(original, fits).statistic >= MIN_RANK_CORRELATION
    assert np.mean(fits >= KEEP * original) >= MIN_KEEP
    robust = (finer >= KEEP * original) & (finer <= original / KEEP)
    assert robust.sum() >= len(rows) // 2
    assert np.mean(fits[robust] >= KEEP * original[robust]) >= MIN_KEEP_STEP_ROBUST


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_each_encoding_keeps_its_step_robust_gaits(encoding: str) -> None:
    rows, fits = _scored()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original = np.array([r["fitness"] for r in rows])[mine]
    finer = np.array([r["original_finer"] for r in rows])[mine]
    robust = (finer >= KEEP * original) & (finer <= original / KEEP)
    assert np.mean(
        fits[mine][robust] >= KEEP * original[robust]
    ) >= MIN_KEEP_STEP_ROBUST_PER_ENCODING[encoding]
