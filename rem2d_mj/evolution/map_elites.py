"""MAP-Elites over the morphological map: the fittest creature found in each cell of a 2-D grid.

MAP-Elites (Mouret & Clune 2015) keeps an archive, a grid over two descriptors of a creature,
holding the best individual found per cell. The paper rasterised its Figure 9 coordinates into
such a map only after the runs; here the map is the optimiser. Descriptors (``[qd] descriptors``)
are computed from the developed blueprint, so they need no simulation:

* ``morphology``: the Figure 9 coordinate, the sum of the x and the sum of the y coordinates of
  the blueprint's nodes in the tree edit distance layout
  (:func:`rem2d_mj.diversity.morphological_coordinates`; one unit is one tree edge). Default grid
  20 x 20 over x in [-105, 105] and y in [-100, 110]: every tree within the paper's limits (at
  most 20 modules, depth 8) lies inside (the exact extremes, by exhaustive search over the
  layout, are x +-101.0 and y -98.8 ... 106.9; random and mutated genomes of the four encodings
  reached |x| <= 82 and y -74 ... 97, see docs/map-elites.md).
* ``size``: the number of modules and the number of leaves of the blueprint; one cell per integer
  from 1 to ``max_modules`` on both axes (bounds ``[0.5, max_modules + 0.5]``).

A descriptor outside the bounds counts in the nearest edge cell (pyribs' rule).

Generation 0 evaluates ``[ea] population`` random genomes. Each later generation draws
``population`` parents uniformly, with replacement, from the filled cells, mutates each with the
encoding at the run's rates (Table 1 unless given) and evaluates the offspring through the same
backend and exact fitness cache as the EA. An offspring enters an empty cell or replaces the
cell's elite when strictly fitter; of several offspring entering one cell in the same generation
the first of the fittest wins. A failed evaluation (an error or numerical trouble) never enters
the archive. Insertion and storage are pyribs' ``GridArchive``.

:class:`MapElites` is a strategy of the run skeleton (:mod:`rem2d_mj.evolution.run`), which
evaluates, caches, checkpoints and writes the run directory. Per generation ``qd_log.csv``
(:data:`rem2d_mj.store.QD_LOG_FIELDS`) records the coverage (filled cells / cells), the QD-score
(the sum of the elites' fitness minus :data:`QD_SCORE_OFFSET`; fitness is never below the failure
fitness 0, so the offset is 0 and the QD-score is the plain sum), the best and mean elite fitness,
the evaluations and how many cells were filled or improved; ``archive.json`` holds every elite
(cell index, descriptor, fitness, genome, blueprint). Both are written through the
:class:`~rem2d_mj.store.RunStore`. The EA's files are written as well, with the generation's
evaluated offspring as its "population", so fitness curves, elites, population files and the best
creature read as for any run.

Randomness: parents, mutations and the random genomes drawn after generation 0 come from the
run's variation generator (numpy, saved in each checkpoint); the initial population from the
skeleton's initial-population generator. Parents are drawn from the elites in cell-index order, never
through pyribs' own sampling, and the archive is rebuilt from the checkpoint's elites on resume,
so a resumed run is bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from rem2d_mj.blueprint import Blueprint, Limits
from rem2d_mj.config import QDConfig, RunConfig
from rem2d_mj.diversity import morphological_coordinates
from rem2d_mj.errors import ConfigError
from rem2d_mj.evolution.strategy import RunContext, seed_child, variation_rng
from rem2d_mj.evolution.toolbox import Individual, dump_individual, load_individual
from rem2d_mj.fitness import FAILURE_FITNESS

__all__ = [
    "Archive",
    "DescriptorSpace",
    "Elite",
    "MapElites",
    "archive_stats",
    "describe",
    "descriptor_space",
    "require_pyribs",
]

DESCRIPTOR_NAMES = {"morphology": ("x_sum", "y_sum"), "size": ("modules", "leaves")}
QD_SCORE_OFFSET = FAILURE_FITNESS  # the lowest fitness there is (0 m): the QD-score is the plain sum
_ARCHIVE_CHILD = 3  # the archive's SeedSequence child; the skeleton and the EA use 0, 1 and 2
_PYRIBS_MISSING = (
    "config [qd] algorithm: 'map-elites' needs pyribs, which is not installed; pip install 'rem2d-mj[qd]'"
)


def require_pyribs() -> None:
    """Raise a one-line :class:`~rem2d_mj.ConfigError` naming the pip extra if pyribs is missing."""
    _pyribs()


def _pyribs() -> ModuleType:
    try:
        import ribs.archives
    except ImportError:
        raise ConfigError(_PYRIBS_MISSING) from None
    return ribs.archives


@dataclass(frozen=True, slots=True, kw_only=True)
class DescriptorSpace:
    """The archive's grid: what each axis measures, its cells and its bounds.

    ``names`` are the axes' keys (``x_sum``, ``y_sum`` or ``modules``, ``leaves``); ``bounds``
    are (low, high) per axis, inclusive.
    """

    descriptors: str
    names: tuple[str, str]
    resolution: tuple[int, int]
    bounds: tuple[tuple[float, float], tuple[float, float]]

    @property
    def n_cells(self) -> int:
        """The number of cells of the grid."""
        return self.resolution[0] * self.resolution[1]

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the keys of ``archive.json`` that describe the grid)."""
        return {
            "descriptors": self.descriptors,
            "names": list(self.names),
            "resolution": list(self.resolution),
            "bounds": [list(b) for b in self.bounds],
            "n_cells": self.n_cells,
        }


def descriptor_space(qd: QDConfig, limits: Limits) -> DescriptorSpace:
    """The grid of ``qd``: its resolution and bounds, or the descriptors' defaults (:meth:`QDConfig.grid`)."""
    resolution, bounds = qd.grid(limits)
    return DescriptorSpace(
        descriptors=qd.descriptors,
        names=DESCRIPTOR_NAMES[qd.descriptors],
        resolution=resolution,
        bounds=bounds,
    )


def describe(descriptors: str, blueprint: Blueprint) -> tuple[float, float]:
    """The descriptor of ``blueprint``: (x sum, y sum) for ``morphology``, (modules, leaves) for ``size``."""
    if descriptors == "size":
        return float(len(blueprint)), float(len(blueprint.leaves()))
    return morphological_coordinates(blueprint)


def _is_valid(ind: Individual) -> bool:
    return ind.error is None and ind.result is not None and not ind.result.flags


@dataclass(frozen=True, slots=True, kw_only=True)
class Elite:
    """The individual that holds a cell.

    ``index`` is the flat cell index (``cell[0] * resolution[1] + cell[1]``), ``cell`` the grid
    cell, ``fitness`` in m, ``generation`` the one in which the individual entered the archive.
    """

    index: int
    cell: tuple[int, int]
    descriptor: tuple[float, float]
    fitness: float
    generation: int
    individual: Individual


class Archive:
    """A grid of elites: the fittest successfully evaluated individual per cell.

    Storage and insertion are pyribs' ``GridArchive`` (an individual enters an empty cell or
    replaces a strictly less fit elite; within one batch the first of the fittest wins). The run
    samples parents itself, from :meth:`elites` in cell-index order.

    Args:
        space: the grid.
        seed: seed of pyribs' internal generator (derived from the run's root seed; the run never
            samples through it).

    Raises:
        ConfigError: pyribs is not installed.
    """

    def __init__(self, space: DescriptorSpace, *, seed: int) -> None:
        self.space = space
        self._grid = _pyribs().GridArchive(
            solution_dim=(),
            dims=list(space.resolution),
            ranges=list(space.bounds),
            solution_dtype=object,
            qd_score_offset=QD_SCORE_OFFSET,
            seed=seed,
            extra_fields={"generation": ((), np.int64)},
        )

    def __len__(self) -> int:
        return len(self._grid)

    def add(self, individuals: Sequence[Individual], generations: Sequence[int]) -> tuple[int, int]:
        """Offer evaluated ``individuals`` (found in ``generations``) to the archive, in order.

        Returns:
            The number of cells newly filled and the number of elites replaced.
        """
        entries = [(ind, gen) for ind, gen in zip(individuals, generations, strict=True) if _is_valid(ind)]
        if not entries:
            return 0, 0
        before = self._fitness_by_cell()
        descriptors = [describe(self.space.descriptors, ind.blueprint) for ind, _ in entries]
        solutions = np.empty(len(entries), dtype=object)
        for i, (ind, _) in enumerate(entries):
            solutions[i] = ind
        self._grid.add(
            solutions,
            np.array([ind.value for ind, _ in entries], dtype=np.float64),
            np.array(descriptors, dtype=np.float64),
            generation=np.array([gen for _, gen in entries], dtype=np.int64),
        )
        after = self._fitness_by_cell()
        # counted per cell: pyribs' add status counts every batch member that beat the old elite
        improved = sum(1 for index, value in before.items() if after[index] > value)
        return len(after) - len(before), improved

    def _fitness_by_cell(self) -> dict[int, float]:
        data = self._grid.data()
        return dict(zip(data["index"].tolist(), data["objective"].tolist(), strict=True))

    def elites(self) -> list[Elite]:
        """Every elite, in cell-index order (independent of the order they were added in)."""
        data = self._grid.data()
        order = np.argsort(data["index"], kind="stable")
        indices = data["index"][order]
        cells = self._grid.int_to_grid_index(indices) if len(indices) else np.zeros((0, 2), dtype=np.int64)
        return [
            Elite(
                index=int(indices[k]),
                cell=(int(cells[k][0]), int(cells[k][1])),
                descriptor=(float(data["measures"][i][0]), float(data["measures"][i][1])),
                fitness=float(data["objective"][i]),
                generation=int(data["generation"][i]),
                individual=data["solution"][i],
            )
            for k, i in enumerate(order)
        ]


def archive_stats(elites: Sequence[Elite], space: DescriptorSpace) -> dict[str, float | int]:
    """Filled cells, coverage, QD-score, best and mean elite fitness (NaN while the archive is empty).

    Summed in cell-index order, so a rebuilt archive gives bit-identical numbers.
    """
    fitness = np.array([e.fitness for e in elites], dtype=np.float64)
    return {
        "filled": len(elites),
        "coverage": len(elites) / space.n_cells,
        "qd_score": float(np.sum(fitness - QD_SCORE_OFFSET)),
        "best_fitness": float(fitness.max()) if len(fitness) else math.nan,
        "elite_fitness_mean": float(fitness.mean()) if len(fitness) else math.nan,
    }


class MapElites:
    """MAP-Elites as a strategy of the run skeleton: parents come from the archive, not a tournament.

    Args:
        config: the run's configuration (``[qd] algorithm = "map-elites"``).

    Raises:
        ConfigError: pyribs is not installed.
    """

    algorithm = "map-elites"

    def __init__(self, config: RunConfig) -> None:
        self.config = config
        self.space = descriptor_space(config.qd, config.limits)
        self.var_rng = variation_rng(config)
        self.archive = self._new_archive()
        self._population: list[Individual] = []
        self.new_cells = 0
        self.improved = 0

    @property
    def population(self) -> Sequence[Individual]:
        """The generation's evaluated individuals: what the EA's files record for this run."""
        return self._population

    def _new_archive(self) -> Archive:
        seed = seed_child(self.config.seed, _ARCHIVE_CHILD).generate_state(1)[0]
        return Archive(self.space, seed=int(seed))

    def ask(self, run: RunContext) -> list[Individual]:
        """Mutants of parents drawn uniformly from the archive (random genomes while it is empty)."""
        elites = self.archive.elites()
        n = self.config.ea.population
        if elites:
            picks = self.var_rng.integers(len(elites), size=n)
            return [run.toolbox.mutate(elites[i].individual, rng=self.var_rng) for i in picks]
        # every evaluation so far failed: draw random genomes again
        return [run.toolbox.individual(self.var_rng) for _ in range(n)]

    def tell(self, run: RunContext, evaluated: Sequence[Individual]) -> None:
        """Offer the evaluated individuals to the archive."""
        self._population = list(evaluated)
        self.new_cells, self.improved = self.archive.add(evaluated, [run.generation] * len(evaluated))

    def _archive_document(
        self, run: RunContext, elites: Sequence[Elite], stats: dict[str, float | int]
    ) -> dict[str, Any]:
        return {
            "generation": run.generation,
            "evaluations": run.evaluations,
            "encoding": run.encoding.name,
            **self.space.to_dict(),
            **stats,
            "cells": [
                {
                    "index": e.index,
                    "cell": list(e.cell),
                    "descriptor": list(e.descriptor),
                    "fitness": e.fitness,
                    "generation": e.generation,
                    "genome": run.encoding.to_json(e.individual.genome),
                    "blueprint": e.individual.blueprint.to_dict(),
                }
                for e in elites
            ],
        }

    def _write_archive(self, run: RunContext) -> dict[str, float | int]:
        elites = self.archive.elites()
        stats = archive_stats(elites, self.space)
        run.store.write_archive(self._archive_document(run, elites, stats))
        return stats

    def write(self, run: RunContext) -> dict[str, Any]:
        """Write ``archive.json`` and append the ``qd_log.csv`` row, which it returns."""
        stats = self._write_archive(run)
        qd_row = {"generation": run.generation, "evaluations": run.evaluations, **stats,
                  "new_cells": self.new_cells, "improved": self.improved}
        run.store.append_qd_log(qd_row)
        return qd_row

    def state(self, run: RunContext) -> dict[str, Any]:
        """The variation generator's state and every elite (with the generation it entered)."""
        return {
            "numpy_rng": self.var_rng.bit_generator.state,
            "archive": [
                {"generation": e.generation, **dump_individual(run.encoding, e.individual)}
                for e in self.archive.elites()
            ],
        }

    def restore(self, run: RunContext, state: dict[str, Any]) -> None:
        """Continue from :meth:`state`'s ``state`` (the archive is rebuilt from its elites)."""
        self.var_rng.bit_generator.state = state["numpy_rng"]
        items = state["archive"]
        self.archive = self._new_archive()
        self.archive.add([load_individual(run.encoding, item) for item in items],
                         [int(item["generation"]) for item in items])

    def truncate(self, run: RunContext) -> None:
        """Write ``archive.json`` as of the checkpoint (the store cuts ``qd_log.csv``)."""
        if run.generation < 0:
            run.store.remove_archive()
        else:
            self._write_archive(run)
