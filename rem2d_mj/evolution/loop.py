"""The paper's evolutionary algorithm ("Evolutionary Algorithm"), a strategy of the run skeleton.

Each generation: tournament selection (size 4) of a full offspring population, every offspring
mutated (no crossover), all offspring evaluated, and the offspring replace the parents
(generational replacement; optional elitism or (mu + lambda) selection). Generation 0 is the
random initial population, which the skeleton (:mod:`rem2d_mj.evolution.run`) draws.

Hybrid runs (``switch_to_direct = G``): from generation ``G`` on, the population is turned into
direct-encoding genomes of their own blueprints and evolves with the direct encoding's Table 1
rates (the paper's proposal for fine-tuning individuals that jumped across the search space).

Randomness: the variation generator (root ``SeedSequence`` child 1, numpy) draws the mutations;
child 2 seeds a private stdlib ``random`` state used by DEAP's selection (swapped in around each
call). Both are saved in every checkpoint, so a resumed run is bit-identical to an uninterrupted
one and any backend or worker count gives the same results.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

import numpy as np

from rem2d_mj.config import RunConfig
from rem2d_mj.encodings import MutationRates
from rem2d_mj.encodings.direct import from_blueprint
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.evolution.strategy import RunContext, seed_child, variation_rng
from rem2d_mj.evolution.toolbox import Individual, dump_individual, load_individual

__all__ = ["GenerationalEA"]

PYTHON_RANDOM_CHILD = 2  # SeedSequence child that seeds DEAP's stdlib random state


class GenerationalEA:
    """The paper's EA: tournament selection, mutation, generational (or plus) replacement.

    Args:
        config: the run's configuration (``[ea]``: population, tournament size, elitism,
            plus selection, ``switch_to_direct``).
    """

    algorithm = "ea"

    def __init__(self, config: RunConfig) -> None:
        self.ea = config.ea
        self.var_rng = variation_rng(config)
        python_seed = seed_child(config.seed, PYTHON_RANDOM_CHILD).generate_state(1, dtype=np.uint64)[0]
        self.py_random = random.Random(int(python_seed))
        self._population: list[Individual] = []

    @property
    def population(self) -> Sequence[Individual]:
        """The current population (after this generation's replacement)."""
        return self._population

    def _direct_rates(self) -> MutationRates:
        direct = TABLE1["direct"]
        return MutationRates(direct.controller_rate, direct.morphology_rate, self.ea.sigma)

    def _switch_to_direct(self, run: RunContext) -> None:
        """Hybrid runs: from now on every individual is its own blueprint as a direct genome."""
        run.use_encoding("direct", self._direct_rates())
        for ind in self._population:
            ind.genome = from_blueprint(ind.blueprint, ind.genome.templates)

    def _select(self, run: RunContext, individuals: Sequence[Individual], k: int) -> list[Individual]:
        saved = random.getstate()
        random.setstate(self.py_random.getstate())
        try:
            chosen: list[Individual] = run.toolbox.select(list(individuals), k)
        finally:
            self.py_random.setstate(random.getstate())
            random.setstate(saved)
        return chosen

    def ask(self, run: RunContext) -> list[Individual]:
        """Offspring: tournament winners among the population, each mutated."""
        if run.generation == self.ea.switch_to_direct and run.encoding.name != "direct":
            self._switch_to_direct(run)
        n_offspring = self.ea.population if self.ea.plus_selection else self.ea.population - self.ea.elitism
        selected = self._select(run, self._population, n_offspring)
        return [run.toolbox.mutate(p, rng=self.var_rng) for p in selected]

    def tell(self, run: RunContext, evaluated: Sequence[Individual]) -> None:
        """Replace the population: by the offspring (and elites), or the best of both (plus)."""
        parents = self._population
        if run.generation == 0:
            self._population = list(evaluated)
        elif self.ea.plus_selection:
            pool = parents + list(evaluated)
            order = sorted(range(len(pool)), key=lambda i: -pool[i].value)
            self._population = [pool[i] for i in order[: self.ea.population]]
        else:
            ranked = sorted(range(len(parents)), key=lambda i: -parents[i].value)  # stable: ties keep order
            self._population = [parents[i] for i in ranked[: self.ea.elitism]] + list(evaluated)

    def write(self, run: RunContext) -> dict[str, Any]:
        """The EA has no files of its own."""
        return {}

    def state(self, run: RunContext) -> dict[str, Any]:
        """Both random states and the population, fitness and evaluation results included."""
        version, internal, gauss = self.py_random.getstate()
        return {
            "python_random": [version, list(internal), gauss],
            "numpy_rng": self.var_rng.bit_generator.state,
            "population": [dump_individual(run.encoding, ind) for ind in self._population],
        }

    def restore(self, run: RunContext, state: dict[str, Any]) -> None:
        """Continue from :meth:`state`'s ``state`` (a hybrid run past its switch varies directly)."""
        if state.get("encoding") == "direct" and run.encoding.name != "direct":
            run.use_encoding("direct", self._direct_rates())
        version, internal, gauss = state["python_random"]
        self.py_random.setstate((version, tuple(internal), gauss))
        self.var_rng.bit_generator.state = state["numpy_rng"]
        self._population = [load_individual(run.encoding, item) for item in state["population"]]

    def truncate(self, run: RunContext) -> None:
        """The EA has no files of its own to cut back."""
