"""The DEAP toolbox of a run: individuals, fitness, and the operator slots the loop calls.

Individuals are plain objects holding an encoding's genome and a DEAP ``Fitness`` with weights
``(1.0,)`` (maximise). No ``deap.creator`` classes are made at import. ``select`` is DEAP's
tournament selection (aspirants drawn with replacement, the fittest wins); ``mutate`` calls the
encoding with the run's rates and the run's numpy generator.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from deap import base, tools

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.encodings import Encoding, MutationRates
from rem2d_mj.evaluation import EvaluationResult

__all__ = ["FitnessMax", "Individual", "make_toolbox"]


class FitnessMax(base.Fitness):
    """A single maximised objective: how far right the creature got."""

    weights = (1.0,)


class Individual:
    """A genome, its developed blueprint, fitness and evaluation result."""

    __slots__ = ("genome", "blueprint", "fitness", "result", "error")

    def __init__(self, genome: Any, blueprint: Blueprint) -> None:
        self.genome = genome
        self.blueprint = blueprint
        self.fitness = FitnessMax()
        self.result: EvaluationResult | None = None
        self.error: str | None = None

    @property
    def value(self) -> float:
        """The fitness value (``-inf`` before evaluation)."""
        return self.fitness.values[0] if self.fitness.valid else float("-inf")


def _random_individual(encoding: Encoding, rng: np.random.Generator) -> Individual:
    genome = encoding.random_genome(rng)
    return Individual(genome, encoding.develop(genome))


def _mutant(
    encoding: Encoding, parent: Individual, rates: MutationRates, rng: np.random.Generator
) -> Individual:
    genome = encoding.mutate(parent.genome, rates, rng)
    return Individual(genome, encoding.develop(genome))


def make_toolbox(encoding: Encoding, rates: MutationRates, tournament_size: int) -> base.Toolbox:
    """The run's operator table: ``individual``, ``mutate`` and ``select``."""
    toolbox = base.Toolbox()
    toolbox.register("individual", _random_individual, encoding)
    toolbox.register("mutate", _mutant, encoding, rates=rates)
    toolbox.register("select", tools.selTournament, tournsize=tournament_size, fit_attr="fitness")
    return toolbox
