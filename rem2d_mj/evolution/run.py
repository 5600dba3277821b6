"""The run skeleton: one run's store, checkpoints, fitness cache, backend and progress, any optimiser.

:class:`Run` drives a :class:`~rem2d_mj.evolution.strategy.Strategy` (the paper's EA,
:mod:`rem2d_mj.evolution.loop`, or MAP-Elites, :mod:`rem2d_mj.evolution.map_elites`) generation
by generation: it draws generation 0, evaluates what the strategy asks for through the backend and
the exact fitness cache, keeps the best creature so far, writes the generation's files through the
:class:`~rem2d_mj.store.RunStore` and, last, the checkpoint, the commit point. Per generation the
log records fitness statistics, the population's mean simplified tree edit distance, evaluation
counts and failures.

Failures: an evaluation that crashed its worker, timed out or met numerical trouble (flagged by
the simulation) scores the failure fitness, as the paper's runs did. An evaluation that *raised*
(a ``TypeError``, a ``KeyError``: a bug) stops the run with :class:`EvaluationError`, which
carries the traceback from where it ran; the run directory stays at its last checkpoint and can
be resumed once the bug is fixed. ``[evaluation] tolerate_errors = N`` lets up to ``N`` of them
in the whole run score the failure fitness instead (counted in the checkpoint).
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.config import RunConfig, resolve_config
from rem2d_mj.creature_file import creature_xml
from rem2d_mj.diversity import morphological_coordinates, population_ted
from rem2d_mj.encodings import Encoding, MutationRates, get_encoding
from rem2d_mj.errors import StoreError, check_header
from rem2d_mj.evaluation import EvaluationResult
from rem2d_mj.evolution._worker import evaluate_task
from rem2d_mj.evolution.strategy import INITIAL_CHILD, Strategy, seed_child
from rem2d_mj.evolution.toolbox import Individual, make_toolbox
from rem2d_mj.fitness import FAILURE_FITNESS
from rem2d_mj.genome_file import genome_document
from rem2d_mj.parallel import Backend, Outcome
from rem2d_mj.store import RunStore

__all__ = [
    "CHECKPOINT_FORMAT",
    "EvaluationError",
    "FitnessCache",
    "ProgressFn",
    "Run",
    "RunSummary",
    "resolve_rates",
]

log = logging.getLogger("rem2d_mj.evolution")

CHECKPOINT_FORMAT = "rem2d-mj/checkpoint"
CHECKPOINT_VERSION = 1
CACHE_SIZE = 200_000  # blueprints whose results the exact fitness cache keeps
EA_ALGORITHM = "ea"  # its checkpoints carry no "algorithm" key (they predate MAP-Elites)

ProgressFn = Callable[[dict[str, Any]], None]


class EvaluationError(RuntimeError):
    """An evaluation raised an exception: a bug, so the run stops (at its last checkpoint).

    The message gives the one-line error, the count against ``[evaluation] tolerate_errors`` and
    the formatted traceback from the process where the evaluation ran.
    """


@dataclass(frozen=True, slots=True, kw_only=True)
class RunSummary:
    """What a finished (or stopped) run reached."""

    run_dir: Path
    generations: int
    evaluations: int
    best_fitness: float
    simulated: int
    cache_hits: int


def resolve_rates(config: RunConfig) -> MutationRates:
    """The run's mutation rates: the config's, or the encoding's Table 1 preset (:func:`resolve_config`)."""
    ea = resolve_config(config).ea
    assert ea.controller_rate is not None and ea.morphology_rate is not None  # resolve_config sets them
    return MutationRates(controller=ea.controller_rate, morphology=ea.morphology_rate, sigma=ea.sigma)


class FitnessCache:
    """Exact fitness cache: the simulation is deterministic, so equal blueprints score equally.

    Keeps the :data:`CACHE_SIZE` most recently used blueprints' results; flagged results (numerical
    trouble) are never kept.

    Args:
        enabled: whether to cache at all (``[ea] cache``).
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._data: OrderedDict[Blueprint, EvaluationResult] = OrderedDict()

    def get(self, blueprint: Blueprint) -> EvaluationResult | None:
        """The cached result of ``blueprint``, or ``None``."""
        if not self.enabled:
            return None
        result = self._data.get(blueprint)
        if result is not None:
            self._data.move_to_end(blueprint)
        return result

    def put(self, blueprint: Blueprint, result: EvaluationResult) -> None:
        """Remember ``result`` for ``blueprint`` (unless it is flagged or the cache is off)."""
        if self.enabled and not result.flags:
            self._data[blueprint] = result
            while len(self._data) > CACHE_SIZE:
                self._data.popitem(last=False)


class Run:
    """One run's state between generations, driving one strategy (see the module docstring).

    Args:
        config: the run's configuration.
        store: the run directory, locked.
        backend: where evaluations run.
        strategy: the optimiser.
        progress: called with each generation's log row (the log's and timing's fields, the
            strategy's, and ``total``).
    """

    def __init__(
        self,
        config: RunConfig,
        store: RunStore,
        backend: Backend,
        strategy: Strategy,
        progress: ProgressFn | None,
    ) -> None:
        self.config = config
        self.store = store
        self.backend = backend
        self.strategy = strategy
        self.progress = progress
        self.use_encoding(config.encoding, resolve_rates(config))
        self.eval_config = config.eval_config
        self.cache = FitnessCache(config.ea.cache)
        self.init_rng = np.random.default_rng(seed_child(config.seed, INITIAL_CHILD))
        self.generation = -1
        self.evaluations = 0
        self.best_so_far = float("-inf")
        self.best_record: dict[str, Any] | None = None
        self.simulated = 0
        self.cache_hits = 0
        self.evaluation_errors = 0  # evaluations that raised, tolerated so far

    def use_encoding(self, name: str, rates: MutationRates) -> None:
        """Vary (and record genomes) with encoding ``name`` at ``rates`` from now on."""
        self.encoding: Encoding = get_encoding(
            name,
            self.config.limits,
            closed_loop=self.config.ea.closed_loop,
            split_rate=self.config.ea.lsystem_split_rate,
            compat=self.config.ea.compat_switches,
        )
        self.rates = rates
        self.toolbox = make_toolbox(self.encoding, rates, self.config.ea.tournament_size)

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self, individuals: Sequence[Individual]) -> dict[str, Any]:
        """Score ``individuals`` (cache first, then the backend); returns the timing fields."""
        started = time.perf_counter()
        groups: dict[Any, list[Individual]] = {}  # one simulation per group
        for i, ind in enumerate(individuals):
            cached = self.cache.get(ind.blueprint)
            if cached is not None:
                self._assign(ind, cached, None)
            else:
                # with the cache on, identical blueprints of one generation share a simulation
                groups.setdefault(ind.blueprint if self.cache.enabled else i, []).append(ind)
        members = list(groups.values())
        tasks = [(self.eval_config, group[0].blueprint) for group in members]
        outcomes = self.backend.map(evaluate_task, tasks) if tasks else []
        self._tolerate([outcome for outcome in outcomes if outcome.traceback is not None])
        retried = 0
        for group, outcome in zip(members, outcomes, strict=True):
            retried += int(outcome.retried)
            if outcome.value is not None:
                self.cache.put(group[0].blueprint, outcome.value)
            else:
                log.warning("evaluation failed after %d attempts (%s); failure fitness %s",
                            outcome.attempts, outcome.error, FAILURE_FITNESS)
            for ind in group:
                self._assign(ind, outcome.value, outcome.error)
        self.evaluations += len(individuals)
        self.simulated += len(tasks)
        self.cache_hits += len(individuals) - len(tasks)
        return {
            "simulated": len(tasks),
            "cache_hits": len(individuals) - len(tasks),
            "retried": retried,
            "eval_seconds": round(time.perf_counter() - started, 4),
        }

    def _tolerate(self, raised: Sequence[Outcome[EvaluationResult]]) -> None:
        """Count evaluations that raised; raise :class:`EvaluationError` past the tolerated number."""
        if not raised:
            return
        self.evaluation_errors += len(raised)
        allowed = self.config.evaluation.tolerate_errors
        if self.evaluation_errors > allowed:
            first = raised[0]
            raise EvaluationError(
                f"an evaluation raised {first.error}: a bug, not a failed creature "
                f"({self.evaluation_errors} in this run, [evaluation] tolerate_errors = {allowed}); "
                f"the run stopped at generation {self.generation - 1}, its last checkpoint. "
                f"Traceback from the evaluation:\n{first.traceback}"
            )
        log.warning("%d evaluation(s) raised (%d of %d tolerated); failure fitness %s",
                    len(raised), self.evaluation_errors, allowed, FAILURE_FITNESS)

    @staticmethod
    def _assign(ind: Individual, result: EvaluationResult | None, error: str | None) -> None:
        ind.result = result
        ind.error = error
        ind.fitness.values = (FAILURE_FITNESS if result is None else result.fitness,)

    # -- one generation ---------------------------------------------------------------------
    def _generate(self) -> dict[str, Any]:
        """Make, evaluate and hand over one generation's individuals; returns the timing fields."""
        if self.generation == 0:
            individuals = [self.toolbox.individual(self.init_rng) for _ in range(self.config.ea.population)]
        else:
            individuals = self.strategy.ask(self)
        timing = self.evaluate(individuals)
        self.strategy.tell(self, individuals)
        for ind in individuals:
            if ind.value > self.best_so_far:
                self._new_best(ind)
        return timing

    def _record(self, ind: Individual, index: int, ted: int) -> dict[str, Any]:
        x_sum, y_sum = morphological_coordinates(ind.blueprint)
        r = ind.result
        return {
            "generation": self.generation,
            "encoding": self.encoding.name,
            "index": index,
            "fitness": ind.value,
            "steps": r.steps if r else 0,
            "modules": len(ind.blueprint),
            "expressed": len(r.expressed) if r else 0,
            "flags": list(r.flags) if r else [],
            "error": ind.error,
            "ted": int(ted),
            "x_sum": x_sum,
            "y_sum": y_sum,
            "genome": self.encoding.to_json(ind.genome),
            "blueprint": ind.blueprint.to_dict(),
        }

    def _new_best(self, ind: Individual) -> None:
        self.best_so_far = ind.value
        self.best_record = {
            "generation": self.generation,
            "fitness": ind.value,
            "genome": genome_document(self.encoding, ind.genome),
            "blueprint": ind.blueprint.to_dict(),
            "result": ind.result.to_dict() if ind.result else None,
        }
        mjcf = creature_xml(ind.blueprint, self.eval_config)
        self.store.write_best(self.best_record, mjcf)

    def commit(self, timing: dict[str, Any], wall: float) -> dict[str, Any]:
        """Write the generation: the strategy's files, the log, elite and population, then the checkpoint.

        Returns:
            The generation's progress row.
        """
        extra = self.strategy.write(self)
        pop = self.strategy.population
        values = np.array([ind.value for ind in pop])
        teds = population_ted([ind.blueprint for ind in pop])
        q = np.quantile(values, [0.0, 0.25, 0.5, 0.75, 1.0])
        row = {
            "generation": self.generation,
            "evaluations": self.evaluations,
            "fitness_min": float(q[0]),
            "fitness_q25": float(q[1]),
            "fitness_median": float(q[2]),
            "fitness_q75": float(q[3]),
            "fitness_max": float(q[4]),
            "fitness_mean": float(values.mean()),
            "best_so_far": self.best_so_far,
            "ted_mean": float(teds.mean()),
            "failed": sum(1 for ind in pop if ind.error or (ind.result and ind.result.flags)),
            "steps_mean": float(np.mean([ind.result.steps if ind.result else 0 for ind in pop])),
            "modules_mean": float(np.mean([len(ind.blueprint) for ind in pop])),
        }
        timing = {"generation": self.generation, **timing, "wall_seconds": round(wall, 4)}
        best_index = int(np.argmax(values))
        records = None
        is_last = self.generation == self.config.ea.n_generations - 1
        if self.generation % self.config.store.save_every == 0 or is_last:
            records = [self._record(ind, i, t) for i, (ind, t) in enumerate(zip(pop, teds, strict=True))]
            self.store.write_population(self.generation, records)
        if records:
            elite = records[best_index]
        else:
            elite = self._record(pop[best_index], best_index, teds[best_index])
        self.store.append_elite(elite)
        self.store.append_log(row, timing)
        self.store.write_checkpoint(self.checkpoint())
        return {**row, **timing, **extra}

    # -- checkpoints ------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        """Everything needed to continue: the skeleton's counters, then the strategy's state."""
        head: dict[str, Any] = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION}
        if self.strategy.algorithm != EA_ALGORITHM:
            head["algorithm"] = self.strategy.algorithm
        return {
            **head,
            "generation": self.generation,
            "evaluations": self.evaluations,
            "evaluation_errors": self.evaluation_errors,
            "finished": self.generation >= self.config.ea.n_generations - 1,
            "encoding": self.encoding.name,
            "best_so_far": self.best_so_far,
            **self.strategy.state(self),
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint`'s ``state``.

        Raises:
            StoreError: ``state`` is not a checkpoint of this run's algorithm.
        """
        where = f"{self.store.path}/checkpoint.json"
        check_header(where, state, fmt=CHECKPOINT_FORMAT, version=CHECKPOINT_VERSION, error=StoreError)
        algorithm = state.get("algorithm", EA_ALGORITHM)
        if algorithm != self.strategy.algorithm:
            raise StoreError(
                f"{where}: a checkpoint of [qd] algorithm {algorithm!r}; "
                f"this run's is {self.strategy.algorithm!r}"
            )
        self.generation = int(state["generation"])
        self.evaluations = int(state["evaluations"])
        self.evaluation_errors = int(state.get("evaluation_errors", 0))
        self.best_so_far = float(state["best_so_far"])
        self.strategy.restore(self, state)

    def truncate(self) -> None:
        """Drop what the run directory holds for generations after the last committed one."""
        self.store.truncate_after(self.generation)
        self.strategy.truncate(self)

    # -- driver -----------------------------------------------------------------------------
    def run(self) -> RunSummary:
        """Run the remaining generations; returns what the run reached."""
        total = self.config.ea.n_generations
        while self.generation < total - 1:
            started = time.perf_counter()
            self.generation += 1
            timing = self._generate()
            row = self.commit(timing, time.perf_counter() - started)
            if self.progress is not None:
                self.progress({**row, "total": total})
        return RunSummary(
            run_dir=self.store.path, generations=self.generation + 1, evaluations=self.evaluations,
            best_fitness=self.best_so_far, simulated=self.simulated, cache_hits=self.cache_hits,
        )
