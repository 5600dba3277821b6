"""The DEAP toolbox of a run: individuals, fitness, and the operator slots the loop calls.

Individuals are plain objects holding an encoding's genome and a DEAP ``Fitness`` with weights
``(1.0,)`` (maximise). No ``deap.creator`` classes are made at import. ``select`` is DEAP's
tournament selection (aspirants drawn with replacement, the fittest wins); ``mutate`` calls the
encoding with the run's rates and the run's numpy generator. :func:`dump_individual` and
:func:`load_individual` are an evaluated individual's checkpoint form.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from deap import base, tools

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.encodings import Encoding, MutationRates
from rem2d_mj.evaluation import EvaluationResult

__all__ = ["FitnessMax", "Individual", "dump_individual", "load_individual", "make_toolbox"]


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


def dump_individual(encoding: Encoding, ind: Individual) -> dict[str, Any]:
    """An evaluated individual as checkpoint JSON (its blueprint is developed again on load)."""
    return {
        "genome": encoding.to_json(ind.genome),
        "fitness": ind.value,
        "result": ind.result.to_dict() if ind.result else None,
        "error": ind.error,
    }


def load_individual(encoding: Encoding, item: dict[str, Any]) -> Individual:
    """The individual :func:`dump_individual` wrote, fitness and evaluation result included."""
    genome = encoding.from_json(item["genome"])
    ind = Individual(genome, encoding.develop(genome))
    result = item["result"]
    ind.result = None if result is None else EvaluationResult(
        fitness=result["fitness"], steps=result["steps"], final_x=result["final_x"],
        caught=result["caught"], flags=tuple(result["flags"]), expressed=tuple(result["expressed"]),
        culled=tuple(result["culled"]),
    )
    ind.error = item["error"]
    ind.fitness.values = (float(item["fitness"]),)
    return ind
