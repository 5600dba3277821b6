"""The optimiser's side of a run: what a strategy (the EA, MAP-Elites) plugs into the run skeleton.

The skeleton (:mod:`rem2d_mj.evolution.run`) owns everything every optimiser shares: the run
directory, checkpoints, the exact fitness cache, the evaluation backend, the best creature, the
EA-style log files and progress. A strategy owns how a generation's individuals come about and
what survives them, its random streams and its own files, much as pyribs' scheduler composes an
archive and an emitter. Each generation the skeleton

1. draws generation 0 itself (``population`` random genomes from the initial-population
   generator), or asks the strategy for the generation's new individuals (:meth:`Strategy.ask`);
2. evaluates them and hands them back (:meth:`Strategy.tell`);
3. lets the strategy write its own files (:meth:`Strategy.write`), then writes the log, elites and
   population files of :attr:`Strategy.population` and last the checkpoint, whose tail is
   :meth:`Strategy.state`.

On resume the skeleton reads its counters back and the strategy its state
(:meth:`Strategy.restore`), and both drop what the directory holds past the checkpoint
(:meth:`Strategy.truncate`).

Randomness: one root seed, ``SeedSequence`` children by index. The skeleton's initial-population
generator is child :data:`INITIAL_CHILD`; the variation generator every strategy draws its
parents and mutations from is child :data:`VARIATION_CHILD` (:func:`variation_rng`); a strategy
takes further children of its own (the EA child 2, MAP-Elites child 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from deap import base

from rem2d_mj.config import RunConfig
from rem2d_mj.encodings import Encoding, MutationRates
from rem2d_mj.evolution.toolbox import Individual
from rem2d_mj.store import RunStore

__all__ = ["INITIAL_CHILD", "VARIATION_CHILD", "RunContext", "Strategy", "seed_child", "variation_rng"]

INITIAL_CHILD = 0  # SeedSequence child of the initial population (generation 0)
VARIATION_CHILD = 1  # SeedSequence child of the variation generator


def seed_child(seed: int, index: int) -> np.random.SeedSequence:
    """Child ``index`` of the root seed's ``SeedSequence`` (the same as ``spawn(index + 1)[index]``)."""
    return np.random.SeedSequence(seed).spawn(index + 1)[index]


def variation_rng(config: RunConfig) -> np.random.Generator:
    """A fresh variation generator of ``config``'s run (its state is saved in each checkpoint)."""
    return np.random.default_rng(seed_child(config.seed, VARIATION_CHILD))


class RunContext(Protocol):
    """What a strategy sees of the run: the generation, the counters, the variation operators, the store."""

    config: RunConfig
    store: RunStore
    generation: int
    evaluations: int
    encoding: Encoding
    toolbox: base.Toolbox

    def use_encoding(self, name: str, rates: MutationRates) -> None:
        """Vary with encoding ``name`` at ``rates`` from now on (a hybrid run's switch)."""
        ...


class Strategy(Protocol):
    """An optimiser: it makes each generation's individuals and decides what survives them.

    ``algorithm`` is the ``[qd] algorithm`` the strategy runs; the skeleton records it in the
    checkpoint (except ``"ea"``, whose checkpoints predate the key) and refuses to resume another's.
    """

    algorithm: str

    @property
    def population(self) -> Sequence[Individual]:
        """The individuals this generation's log row, elite and population file describe."""
        ...

    def ask(self, run: RunContext) -> list[Individual]:
        """Generation ``run.generation``'s (>= 1) new individuals, not yet evaluated."""
        ...

    def tell(self, run: RunContext, evaluated: Sequence[Individual]) -> None:
        """Take generation ``run.generation``'s evaluated individuals (generation 0's too)."""
        ...

    def write(self, run: RunContext) -> dict[str, Any]:
        """Write the strategy's own files for this generation; returns fields for the progress row."""
        ...

    def state(self, run: RunContext) -> dict[str, Any]:
        """The checkpoint's strategy fields: random states and whatever survives the generation."""
        ...

    def restore(self, run: RunContext, state: dict[str, Any]) -> None:
        """Continue from a checkpoint ``state`` (the skeleton has restored its counters)."""
        ...

    def truncate(self, run: RunContext) -> None:
        """Make the strategy's own files match the checkpoint (generation ``run.generation``)."""
        ...
