"""Creatures keep their gaits when moved between the original and rem2d-mj (the shipped elites).

``tests/data/original_elites.jsonl`` holds every generation's best of the original's own EA
(Table 1 settings, population 100, several seeds per encoding), converted to blueprints by
``scripts/original_driver.py``, each with its fitness in the original (``fitness``), in the
original with every Box2D step split in four (``original_finer``), and in rem2d-mj when the file
was made (``rem2d_mj``) and at a 4x finer physics step (``rem2d_mj_finer``).

``tests/data/rem2d_elites.jsonl`` is the reverse: rem2d-mj's elites (generations 0, 5, 10, 15
and 20 of its EA's runs of seeds 0-9 per encoding, the replication's default settings) with
their fitness here (``fitness``), here at a 4x finer physics step (``rem2d_mj_finer``), in the
original (``original``) and in the original at a 4x finer step (``original_finer``).

``scripts/transfer_check.py`` made both; ``docs/fidelity.md`` explains them.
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
from rem2d_mj.controller import CONTROL_DT
from rem2d_mj.encodings import ENCODING_NAMES
from rem2d_mj.evaluation import EvalConfig, Evaluator
from rem2d_mj.simulation import SimConfig

ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"
REVERSE = Path(__file__).with_name("data") / "rem2d_elites.jsonl"
RECORDED_WITH = "4.1.0"  # the MuJoCo that scored the ``rem2d_mj`` column
KEEP = 0.8  # a creature keeps its gait when it keeps 80 % of its fitness
# what this world reaches on the shipped elites (docs/fidelity.md), less a small margin: a change to
# the world that makes transfer worse fails here
MIN_RANK_CORRELATION = 0.70  # reached: 0.74
MIN_KEEP = 0.72  # reached: 75 %
# elites whose fitness in the original survives its own 4x finer step; reached: 87 %
MIN_KEEP_STEP_ROBUST = 0.84
# reached: 94, 53, 93, 96 % (the L-System 74 % with the flight rule: its 84 elites carry +-12 points
# of chance, docs/fidelity.md)
MIN_KEEP_STEP_ROBUST_PER_ENCODING = {"direct": 0.92, "lsystem": 0.50, "cppn": 0.90, "ce": 0.93}
# the reverse set, scored in the original: reached 0.62 and 75 % over all; of the elites whose
# fitness here survives a 4x finer step here, 84 % (94, 88, 87, 63 % per encoding)
MIN_REVERSE_RANK_CORRELATION = 0.58
MIN_REVERSE_KEEP = 0.72
MIN_REVERSE_KEEP_STEP_ROBUST = 0.81
MIN_REVERSE_KEEP_STEP_ROBUST_PER_ENCODING = {"direct": 0.91, "lsystem": 0.85, "cppn": 0.84, "ce": 0.60}
# elites whose fitness survives a 4x finer step in *both* engines (gaits each computes robustly):
# reached 98, 82, 98, 100 % forward and 98, 97, 90, 75 % on the reverse set
MIN_KEEP_ROBUST_IN_BOTH = {"direct": 0.95, "lsystem": 0.78, "cppn": 0.95, "ce": 0.97}
MIN_REVERSE_KEEP_ROBUST_IN_BOTH = {"direct": 0.95, "lsystem": 0.94, "cppn": 0.87, "ce": 0.72}
# every elite, its fitness at its own engine's 4x finer step (a measurement that did not select it)
# against the other engine's: reached 94, 74, 95, 96 % forward and 94, 90, 86, 70 % in reverse
MIN_UNSELECTED_KEEP = {"direct": 0.91, "lsystem": 0.71, "cppn": 0.92, "ce": 0.93}
MIN_REVERSE_UNSELECTED_KEEP = {"direct": 0.91, "lsystem": 0.87, "cppn": 0.83, "ce": 0.67}


@lru_cache(maxsize=2)
def _load(path: Path) -> tuple[list[dict], np.ndarray]:
    """A shipped set's rows and rem2d-mj's fitness of each, now."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    evaluator = Evaluator()
    return rows, np.array([evaluator(Blueprint.from_dict(r["blueprint"])).fitness for r in rows])


def _scored() -> tuple[list[dict], np.ndarray]:
    return _load(ELITES)


def _reverse() -> tuple[list[dict], np.ndarray]:
    return _load(REVERSE)


def _assert_finer_column(rows: list[dict], every: int) -> None:
    """Every ``every``-th row's ``rem2d_mj_finer`` is rem2d-mj at a 4x finer step, bit for bit
    (a few of them: a 4x finer step costs 4x)."""
    finer = Evaluator(EvalConfig(simulation=SimConfig(timestep=CONTROL_DT / 4)))
    for r in rows[::every]:
        assert finer(Blueprint.from_dict(r["blueprint"])).fitness == r["rem2d_mj_finer"]


def _survives(fitness: np.ndarray, finer: np.ndarray) -> np.ndarray:
    """Whether each fitness survives its engine's 4x finer step (within 0.8-1.25x)."""
    return (finer >= KEEP * fitness) & (finer <= fitness / KEEP)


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


@pytest.mark.skipif(
    mujoco.__version__ != RECORDED_WITH, reason=f"scores recorded with MuJoCo {RECORDED_WITH}"
)
def test_the_finer_step_column_is_what_it_says() -> None:
    _assert_finer_column(_scored()[0], 60)


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_gaits_both_engines_compute_robustly_transfer(encoding: str) -> None:
    rows, fits = _scored()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original = np.array([r["fitness"] for r in rows])
    sure = (
        mine
        & _survives(original, np.array([r["original_finer"] for r in rows]))
        & _survives(fits, np.array([r["rem2d_mj_finer"] for r in rows]))
    )
    assert sure.sum() >= mine.sum() // 3
    assert np.mean(fits[sure] >= KEEP * original[sure]) >= MIN_KEEP_ROBUST_IN_BOTH[encoding]


def test_they_keep_their_gaits() -> None:
    rows, fits = _scored()
    original = np.array([r["fitness"] for r in rows])
    finer = np.array([r["original_finer"] for r in rows])
    assert spearmanr(original, fits).statistic >= MIN_RANK_CORRELATION
    assert np.mean(fits >= KEEP * original) >= MIN_KEEP
    robust = _survives(original, finer)
    assert robust.sum() >= len(rows) // 2
    assert np.mean(fits[robust] >= KEEP * original[robust]) >= MIN_KEEP_STEP_ROBUST


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_each_encoding_keeps_its_step_robust_gaits(encoding: str) -> None:
    rows, fits = _scored()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original = np.array([r["fitness"] for r in rows])[mine]
    finer = np.array([r["original_finer"] for r in rows])[mine]
    robust = _survives(original, finer)
    assert np.mean(
        fits[mine][robust] >= KEEP * original[robust]
    ) >= MIN_KEEP_STEP_ROBUST_PER_ENCODING[encoding]


def test_the_reverse_set_covers_every_encoding() -> None:
    rows, _ = _reverse()
    assert {r["encoding"] for r in rows} == set(ENCODING_NAMES)
    assert all(
        r["fitness"] > 0 and r["original"] > 0 and r["rem2d_mj_finer"] > 0 and r["original_finer"] > 0
        for r in rows
    )


@pytest.mark.skipif(
    mujoco.__version__ != RECORDED_WITH, reason=f"scores recorded with MuJoCo {RECORDED_WITH}"
)
def test_the_world_scores_the_reverse_set_as_recorded_bit_for_bit() -> None:
    rows, fits = _reverse()
    assert fits.tolist() == [r["fitness"] for r in rows]
    _assert_finer_column(rows, 40)  # and the finer-step column is what the name says


def test_creatures_evolved_here_keep_their_gaits_in_the_original() -> None:
    rows, fits = _reverse()
    original = np.array([r["original"] for r in rows])
    assert spearmanr(fits, original).statistic >= MIN_REVERSE_RANK_CORRELATION
    assert np.mean(original >= KEEP * fits) >= MIN_REVERSE_KEEP
    robust = _survives(fits, np.array([r["rem2d_mj_finer"] for r in rows]))
    assert robust.sum() >= len(rows) // 2
    assert np.mean(original[robust] >= KEEP * fits[robust]) >= MIN_REVERSE_KEEP_STEP_ROBUST


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_each_encoding_keeps_its_step_robust_gaits_in_the_original(encoding: str) -> None:
    rows, fits = _reverse()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original = np.array([r["original"] for r in rows])
    robust = _survives(fits, np.array([r["rem2d_mj_finer"] for r in rows])) & mine
    assert np.mean(
        original[robust] >= KEEP * fits[robust]
    ) >= MIN_REVERSE_KEEP_STEP_ROBUST_PER_ENCODING[encoding]


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_gaits_both_engines_compute_robustly_transfer_back(encoding: str) -> None:
    rows, fits = _reverse()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original = np.array([r["original"] for r in rows])
    here_finer = np.array([r["rem2d_mj_finer"] for r in rows])
    original_finer = np.array([r["original_finer"] for r in rows])
    sure = mine & _survives(fits, here_finer) & _survives(original, original_finer)
    assert sure.sum() >= mine.sum() // 3
    assert np.mean(original[sure] >= KEEP * fits[sure]) >= MIN_REVERSE_KEEP_ROBUST_IN_BOTH[encoding]


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_the_gaits_measured_without_their_selection_transfer_both_ways(encoding: str) -> None:
    # an elite's fitness where it was evolved is the best of many draws; its fitness at that
    # engine's finer step is a fresh measurement of the same gait (transfer_check's "from its 1/K
    # step" column)
    rows, fits = _scored()
    mine = np.array([r["encoding"] == encoding for r in rows])
    original_finer = np.array([r["original_finer"] for r in rows])[mine]
    assert np.mean(fits[mine] >= KEEP * original_finer) >= MIN_UNSELECTED_KEEP[encoding]
    rows, _ = _reverse()
    mine = np.array([r["encoding"] == encoding for r in rows])
    here_finer = np.array([r["rem2d_mj_finer"] for r in rows])[mine]
    original = np.array([r["original"] for r in rows])[mine]
    assert np.mean(original >= KEEP * here_finer) >= MIN_REVERSE_UNSELECTED_KEEP[encoding]
