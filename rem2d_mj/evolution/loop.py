"""The evolution loop: the paper's EA over any encoding, with durable, resumable results.

Each generation: tournament selection (size 4) of a full offspring population, every offspring
mutated (no crossover), all offspring evaluated, and the offspring replace the parents
(generational replacement; optional elitism or (mu + lambda) selection). Generation 0 is the
random initial population. Per generation the log records fitness statistics, the population's
mean simplified tree edit distance, evaluation counts and failures.

Hybrid runs (``switch_to_direct = G``): from generation ``G`` on, the population is turned into
direct-encoding genomes of their own blueprints and evolves with the direct encoding's Table 1
rates (the paper's proposal for fine-tuning individuals that jumped across the search space).

Randomness: one root seed spawns (numpy ``SeedSequence``) the initial-population generator, the
variation generator and the seed of a private stdlib ``random`` state used by DEAP's selection
(swapped in around each call and saved in every checkpoint), so a resumed run is bit-identical
to an uninterrupted one and any backend or worker count gives the same results.

``[qd] algorithm = "map-elites"`` runs :class:`~rem2d_mj.evolution.map_elites.MapElitesRun`
instead: the same evaluation, cache and run directory, plus its archive.

Failures: an evaluation that crashed its worker, timed out or met numerical trouble (flagged by
the simulation) scores the failure fitness, as the paper's runs did. An evaluation that *raised*
(a ``TypeError``, a ``KeyError``: a bug) stops the run with :class:`EvaluationError`, which
carries the traceback from where it ran; the run directory stays at its last checkpoint and can
be resumed once the bug is fixed. ``[evaluation] tolerate_errors = N`` lets up to ``N`` of them
in the whole run score the failure fitness instead (counted in the checkpoint).

A run holds its directory's lock from start to end (:class:`~rem2d_mj.store.RunStore`), and
:func:`evolve` checks the directory and starts the evaluation backend before it writes a byte.
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.config import RunConfig, from_dict, load_config
from rem2d_mj.creature_file import creature_xml
from rem2d_mj.diversity import morphological_coordinates, population_ted
from rem2d_mj.encodings import Encoding, MutationRates, get_encoding
from rem2d_mj.encodings.direct import from_blueprint
from rem2d_mj.errors import Rem2dError, StoreError
from rem2d_mj.evaluation import EvaluationResult
from rem2d_mj.evolution._worker import evaluate_task
from rem2d_mj.evolution.presets import TABLE1, preset
from rem2d_mj.evolution.toolbox import Individual, make_toolbox
from rem2d_mj.fitness import FAILURE_FITNESS
from rem2d_mj.genome_file import genome_document
from rem2d_mj.parallel import Backend, Outcome, make_backend
from rem2d_mj.store import RunStore, is_run_dir, read_run_info

__all__ = [
    "EvaluationError", "RunSummary", "evaluation_backend", "evolve", "resolve_rates", "resume",
    "stored_config",
]

log = logging.getLogger("rem2d_mj.evolution")

CHECKPOINT_FORMAT = "rem2d-mj/checkpoint"
CACHE_SIZE = 200_000  # blueprints whose results the exact fitness cache keeps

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
    """The run's mutation rates: the config's, or the encoding's Table 1 preset."""
    p = preset(config.encoding)
    return MutationRates(
        controller=p.controller_rate if config.ea.controller_rate is None else config.ea.controller_rate,
        morphology=p.morphology_rate if config.ea.morphology_rate is None else config.ea.morphology_rate,
        sigma=config.ea.sigma,
    )


class _Cache:
    """Exact fitness cache: the simulation is deterministic, so equal blueprints score equally."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._data: OrderedDict[Blueprint, EvaluationResult] = OrderedDict()

    def get(self, blueprint: Blueprint) -> EvaluationResult | None:
        if not self.enabled:
            return None
        result = self._data.get(blueprint)
        if result is not None:
            self._data.move_to_end(blueprint)
        return result

    def put(self, blueprint: Blueprint, result: EvaluationResult) -> None:
        if self.enabled and not result.flags:
            self._data[blueprint] = result
            while len(self._data) > CACHE_SIZE:
                self._data.popitem(last=False)


class _Run:
    """One run's state between generations."""

    def __init__(
        self, config: RunConfig, store: RunStore, backend: Backend, progress: ProgressFn | None
    ) -> None:
        self.config = config
        self.store = store
        self.backend = backend
        self.progress = progress
        self._use_encoding(config.encoding, resolve_rates(config))
        self.eval_config = config.eval_config
        self.cache = _Cache(config.ea.cache)
        init_seq, var_seq, py_seq = np.random.SeedSequence(config.seed).spawn(3)
        self.init_rng = np.random.default_rng(init_seq)
        self.var_rng = np.random.default_rng(var_seq)
        self.py_random = random.Random(int(py_seq.generate_state(1, dtype=np.uint64)[0]))
        self.population: list[Individual] = []
        self.generation = -1
        self.evaluations = 0
        self.best_so_far = float("-inf")
        self.best_record: dict[str, Any] | None = None
        self.simulated = 0
        self.cache_hits = 0
        self.evaluation_errors = 0  # evaluations that raised, tolerated so far

    def _use_encoding(self, name: str, rates: MutationRates) -> None:
        self.encoding: Encoding = get_encoding(
            name,
            self.config.limits,
            closed_loop=self.config.ea.closed_loop,
            split_rate=self.config.ea.lsystem_split_rate,
            compat=self.config.ea.compat_switches,
        )
        self.rates = rates
        self.toolbox = make_toolbox(self.encoding, rates, self.config.ea.tournament_size)

    def _direct_rates(self) -> MutationRates:
        direct = TABLE1["direct"]
        return MutationRates(direct.controller_rate, direct.morphology_rate, self.config.ea.sigma)

    def _switch_to_direct(self) -> None:
        """Hybrid runs: from now on every individual is its own blueprint as a direct genome."""
        self._use_encoding("direct", self._direct_rates())
        for ind in self.population:
            ind.genome = from_blueprint(ind.blueprint, ind.genome.templates)

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self, individuals: Sequence[Individual]) -> dict[str, Any]:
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
    def initial(self) -> dict[str, Any]:
        self.population = [self.toolbox.individual(self.init_rng) for _ in range(self.config.ea.population)]
        return self.evaluate(self.population)

    def _select(self, individuals: Sequence[Individual], k: int) -> list[Individual]:
        saved = random.getstate()
        random.setstate(self.py_random.getstate())
        try:
            chosen = self.toolbox.select(list(individuals), k)
        finally:
            self.py_random.setstate(random.getstate())
            random.setstate(saved)
        return chosen

    def step(self) -> dict[str, Any]:
        ea = self.config.ea
        if self.generation == ea.switch_to_direct and self.encoding.name != "direct":
            self._switch_to_direct()
        parents = self.population
        ranked = sorted(range(len(parents)), key=lambda i: -parents[i].value)  # stable: ties keep order
        elites = [parents[i] for i in ranked[: ea.elitism]]
        n_offspring = ea.population if ea.plus_selection else ea.population - ea.elitism
        selected = self._select(parents, n_offspring)
        offspring = [self.toolbox.mutate(p, rng=self.var_rng) for p in selected]
        timing = self.evaluate(offspring)
        if ea.plus_selection:
            pool = parents + offspring
            order = sorted(range(len(pool)), key=lambda i: -pool[i].value)
            self.population = [pool[i] for i in order[: ea.population]]
        else:
            self.population = elites + offspring
        for ind in offspring:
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
        pop = self.population
        if self.generation == 0:
            for ind in pop:
                if ind.value > self.best_so_far:
                    self._new_best(ind)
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
        last = self.generation == self.config.ea.n_generations - 1
        if self.generation % self.config.store.save_every == 0 or last:
            records = [self._record(ind, i, t) for i, (ind, t) in enumerate(zip(pop, teds, strict=True))]
            self.store.write_population(self.generation, records)
        elite = records[best_index] if records else self._record(
            pop[best_index], best_index, teds[best_index]
        )
        self.store.append_elite(elite)
        self.store.append_log(row, timing)
        self.store.write_checkpoint(self.checkpoint())
        return {**row, **timing}

    # -- checkpoints ------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        version, internal, gauss = self.py_random.getstate()
        return {
            "format": CHECKPOINT_FORMAT,
            "version": 1,
            "generation": self.generation,
            "evaluations": self.evaluations,
            "evaluation_errors": self.evaluation_errors,
            "finished": self.generation >= self.config.ea.n_generations - 1,
            "encoding": self.encoding.name,
            "best_so_far": self.best_so_far,
            "python_random": [version, list(internal), gauss],
            "numpy_rng": self.var_rng.bit_generator.state,
            "population": [dump_individual(self.encoding, ind) for ind in self.population],
        }

    def restore(self, state: dict[str, Any]) -> None:
        if state.get("format") != CHECKPOINT_FORMAT:
            raise StoreError(f"{self.store.path}/checkpoint.json: not a rem2d-mj checkpoint")
        self.generation = int(state["generation"])
        if state.get("encoding") == "direct" and self.encoding.name != "direct":
            self._use_encoding("direct", self._direct_rates())  # a hybrid run past its switch
        self.evaluations = int(state["evaluations"])
        self.evaluation_errors = int(state.get("evaluation_errors", 0))
        self.best_so_far = float(state["best_so_far"])
        version, internal, gauss = state["python_random"]
        self.py_random.setstate((version, tuple(internal), gauss))
        self.var_rng.bit_generator.state = state["numpy_rng"]
        self.population = [load_individual(self.encoding, item) for item in state["population"]]

    def truncate(self) -> None:
        """Drop what the run directory holds for generations after the last committed one."""
        self.store.truncate_after(self.generation)

    # -- driver -----------------------------------------------------------------------------
    def run(self) -> RunSummary:
        total = self.config.ea.n_generations
        while self.generation < total - 1:
            started = time.perf_counter()
            self.generation += 1
            timing = self.initial() if self.generation == 0 else self.step()
            row = self.commit(timing, time.perf_counter() - started)
            if self.progress is not None:
                self.progress({**row, "total": total})
        return RunSummary(
            run_dir=self.store.path, generations=self.generation + 1, evaluations=self.evaluations,
            best_fitness=self.best_so_far, simulated=self.simulated, cache_hits=self.cache_hits,
        )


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


def _run_class(config: RunConfig) -> type[_Run]:
    """The run of ``config``'s algorithm: the generational EA or MAP-Elites (``[qd] algorithm``)."""
    if config.qd.algorithm == "map-elites":
        from rem2d_mj.evolution.map_elites import MapElitesRun, require_pyribs

        require_pyribs()
        return MapElitesRun
    return _Run


def _backend_for(config: RunConfig) -> Backend:
    ev = config.evaluation
    return make_backend(
        ev.backend,
        workers=ev.workers or None,
        scheduler=ev.scheduler or None,
        timeout=ev.timeout,
        retries=ev.retries,
    )


@contextlib.contextmanager
def evaluation_backend(config: RunConfig, backend: Backend | None) -> Iterator[Backend]:
    """``backend``, or the configuration's own one, closed at the end (a failure to start raises)."""
    if backend is not None:
        yield backend
        return
    with _backend_for(config) as own:
        yield own


def evolve(
    config: RunConfig,
    run_dir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
    backend: Backend | None = None,
) -> RunSummary:
    """Run an evolution from scratch into ``run_dir``.

    The directory is refused if another writer holds it or it holds files (unless
    ``overwrite`` and it is a run); nothing is written before the evaluation backend works.

    Raises:
        StoreError: the directory is in use or holds files.
        OutputError: the directory cannot be written (also in the middle of the run: it stays
            resumable).
        EvaluationError: an evaluation raised (beyond ``[evaluation] tolerate_errors``).
    """
    resolve_rates(config)  # validate before anything is written
    run_class = _run_class(config)
    RunStore.check_new(run_dir, overwrite=overwrite)
    with (
        evaluation_backend(config, backend) as backend,
        RunStore.create(run_dir, config.to_dict(), config.to_toml(), overwrite=overwrite) as store,
    ):
        return run_class(config, store, backend, progress).run()


def stored_config(run_dir: str | os.PathLike[str]) -> RunConfig:
    """A run's configuration: ``run.json``'s, or ``config.toml``'s if its creation was interrupted."""
    path = Path(run_dir)
    if not is_run_dir(path) and (path / "config.toml").is_file():
        return load_config(path / "config.toml")
    return from_dict(read_run_info(path)["config"], f"{path}/run.json")


def _restore(run: _Run, state: dict[str, Any] | None) -> None:
    if state is None:
        return
    try:
        run.restore(state)
    except Rem2dError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise StoreError(
            f"{run.store.path}/checkpoint.json: malformed ({type(exc).__name__}: {exc})"
        ) from None


def resume(
    run_dir: str | os.PathLike[str],
    *,
    generations: int | None = None,
    progress: ProgressFn | None = None,
    backend: Backend | None = None,
    workers: int | None = None,
    tolerate_errors: int | None = None,
) -> RunSummary:
    """Continue an interrupted run from its last checkpoint (or extend a finished one).

    A directory whose creation was interrupted (only ``config.toml``) is completed and run from
    generation 0. Nothing is written before the directory's lock is taken and the evaluation
    backend works.

    Args:
        run_dir: the run directory.
        generations: a new total number of generations, at least the generations the run has
            done (a run is extended, never cut back).
        progress: called with each generation's log row.
        backend: evaluation backend; default: the run's own configuration.
        workers: override the run's worker count (results do not depend on it).
        tolerate_errors: a new ``[evaluation] tolerate_errors`` for the rest of the run (recorded).

    Raises:
        StoreError: not a run, another writer holds it, or ``generations`` is too small.
    """
    with RunStore.open(run_dir) as store:
        stored = stored_config(store.path)
        state = store.read_checkpoint()
        done = 0 if state is None else int(state.get("generation", -1)) + 1
        if generations is not None and generations < done:
            raise StoreError(
                f"resume --generations: {generations} is fewer than the {done} generations {run_dir} "
                f"has done; a run can only be extended (give {done} or more)"
            )
        config = stored
        if generations is not None:
            config = config.replace(ea={"generations": generations, "evaluations": None})
        if tolerate_errors is not None:
            config = config.replace(evaluation={"tolerate_errors": tolerate_errors})
        run_class = _run_class(config)
        machine = config if workers is None else config.replace(evaluation={"workers": workers})
        with evaluation_backend(machine, backend) as backend:
            if store.is_incomplete:
                store.complete(config.to_dict(), config.to_toml())
            elif config != stored:
                store.update_config(config.to_dict(), config.to_toml())
            run = run_class(machine, store, backend, progress)
            _restore(run, state)
            run.truncate()
            return run.run()
