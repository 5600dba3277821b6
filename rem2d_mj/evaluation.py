"""Blueprint -> fitness: the single call the evolutionary algorithm makes.

``evaluate`` places the blueprint's modules (culling the ones built below the terrain), builds
and compiles the MuJoCo model, steps it under the nodes' sine controllers (closed loop when any
of them has feedback gains) until the wall of death catches the root, and scores the trajectory.
An :class:`Evaluator` does the same with less fixed cost per creature: it reuses MuJoCo data,
model wrappers and, for creatures of a structure it has compiled before, the compiled model
itself (:mod:`rem2d_mj._model_cache`), with identical results.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field, replace
from functools import cached_property

import mujoco
import numpy as np

from rem2d_mj import _c_loop, _libmujoco
from rem2d_mj._libmujoco import compile_into
from rem2d_mj._model_cache import ModelCache, Structure, structure
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.controller import SineController, sine_parameters, sine_targets_of
from rem2d_mj.fitness import FAILURE_FITNESS, fitness
from rem2d_mj.mjcf import build_spec, scene_timestep
from rem2d_mj.morphology import Morphology, place
from rem2d_mj.simulation import LoopPlan, SimConfig, StepHook, loop_plan, simulate
from rem2d_mj.terrain import TerrainConfig

__all__ = ["EvalConfig", "EvaluationResult", "Evaluator", "Prepared", "evaluate", "prepare", "run"]

DATA_POOL_SIZE = 80  # MjData kept per Evaluator, one per model size (~0.6 MB each)
PLAN_CACHE_SIZE = 1024  # the C loop's plans kept per Evaluator, one per structure (~1 KB each)


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """Everything that determines an evaluation besides the blueprint."""

    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    simulation: SimConfig = field(default_factory=SimConfig)

    def resolved(self) -> EvalConfig:
        """This config with ``simulation.timestep`` written out (``None``: the scene template's step)."""
        if self.simulation.timestep is not None:
            return self
        return replace(self, simulation=replace(self.simulation, timestep=scene_timestep()))


@dataclass(frozen=True, slots=True, kw_only=True)
class EvaluationResult:
    """The outcome of one evaluation.

    Attributes:
        fitness: how far right the root got (m), or the failure fitness when flagged.
        steps: control steps simulated.
        final_x: the root's x after the last recorded step (nan if none).
        caught: whether the wall of death ended the evaluation.
        flags: numerical trouble, if any (``bad_state``, ``exploded``, ``fatal_error``).
        expressed: blueprint indices of the modules that were built.
        culled: blueprint indices of the modules removed as below the terrain.
    """

    fitness: float
    steps: int
    final_x: float
    caught: bool
    flags: tuple[str, ...]
    expressed: tuple[int, ...]
    culled: tuple[int, ...]

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {
            "fitness": self.fitness,
            "steps": self.steps,
            "final_x": self.final_x,
            "caught": self.caught,
            "flags": list(self.flags),
            "expressed": list(self.expressed),
            "culled": list(self.culled),
        }


@dataclass(frozen=True)  # not slotted: cached_property needs an instance __dict__
class Prepared:
    """A blueprint ready to simulate: its morphology, spec, compiled model and controllers.

    ``spec`` is ``None`` where the model came from an :class:`Evaluator`'s model cache.
    """

    morphology: Morphology
    spec: mujoco.MjSpec | None
    model: mujoco.MjModel

    @cached_property
    def controllers(self) -> tuple[SineController, ...]:
        """The joints' controllers in motor order (the expressed modules but the root)."""
        return tuple(m.node.controller for m in self.morphology.modules[1:])

    @cached_property
    def gains(self) -> np.ndarray | None:
        """The joints' feedback gains, shape (n_joints, 3), or ``None`` when all are open loop."""
        if not any(c.has_feedback for c in self.controllers):
            return None
        return np.array([c.gains for c in self.controllers], dtype=np.float64)

    def targets(self, start: int, n: int) -> np.ndarray:
        """Joint targets of control steps ``start … start + n - 1`` (motor order).

        For a closed-loop creature (``gains`` is not ``None``) this is the sine part, to which the
        simulation adds the feedback.
        """
        params = self._sine_parameters
        if params is None:
            return np.zeros((n, 0))
        fast = _c_loop.loop()  # the same bytes in C (checked when the library is loaded)
        if fast is None:
            return sine_targets_of(params, n, start=start)
        return fast.sine_targets(params, n, start=start)

    @cached_property
    def _sine_parameters(self) -> np.ndarray | None:
        return sine_parameters(self.controllers) if self.controllers else None


def prepare(blueprint: Blueprint, config: EvalConfig = EvalConfig()) -> Prepared:
    """Place, build and compile ``blueprint``."""
    morphology = place(blueprint)
    spec = build_spec(morphology, config.terrain, timestep=config.simulation.timestep)
    return Prepared(morphology, spec, spec.compile())


class Evaluator:
    """Evaluates blueprints under one configuration, reusing MuJoCo models and data.

    Building and compiling a creature's model costs more than simulating most creatures. With
    ``reuse_models`` (the default) each *structure* (expressed blueprint indices, parents and
    module shapes) is compiled once, and a later creature of that structure gets a copy of the
    compiled model with its own values written in and MuJoCo's derived constants recomputed: the
    same model as a fresh compile, byte for byte (:mod:`rem2d_mj._model_cache`). Without it, or
    for a new structure, the model is built and compiled.

    Making an ``mujoco.MjData`` through the Python bindings costs about a millisecond, and the
    ``MjModel`` wrapper another half. Models with the same sizes (the same numbers of expressed
    modules of each shape and the same tree sizes) can share one ``MjData`` (as ``mujoco.rollout``
    does); it is reset with ``mj_resetData`` before each evaluation, so it is identical to a fresh
    one (its signature included). Models are held in kept wrappers, one per size
    (``_libmujoco.compile_into``), so the model an evaluation uses is only valid until the next
    one, and its by-name lookups through the bindings are stale (they cache names per wrapper;
    the evaluation finds elements with ``mj_name2id``). Use :func:`prepare` for a model to keep.
    All of this rides on MuJoCo's C fast paths (:mod:`rem2d_mj._libmujoco`); where they are not
    available, every creature is compiled into a new model with a new ``MjData``, with the same
    results.

    Args:
        config: terrain and simulation settings.
        reuse_models: reuse compiled models across creatures of one structure (results are
            identical either way; off, every creature is compiled, as for timing comparisons).

    Attributes:
        model_cache: the compiled structures (with ``hits`` and ``misses`` counters), or ``None``
            when models are not reused (or MuJoCo's C library was not found).
    """

    def __init__(self, config: EvalConfig = EvalConfig(), *, reuse_models: bool = True) -> None:
        _libmujoco.fix_mmap_threshold()
        self.config = config
        self._pool: OrderedDict[bytes, mujoco.MjData] = OrderedDict()
        self._models: OrderedDict[bytes, mujoco.MjModel] = OrderedDict()
        self._plans: OrderedDict[Structure, LoopPlan] = OrderedDict()
        use_cache = reuse_models and _libmujoco.available()
        timestep = config.simulation.timestep
        self.model_cache = ModelCache(config.terrain, timestep, native=_c_loop.library) if use_cache else None

    def data_for(self, model: mujoco.MjModel) -> mujoco.MjData:
        """A reset ``MjData`` for ``model`` (reused when one for a model of the same sizes exists).

        ``mj_resetData`` sets everything, the signature included, from the model it is given.
        """
        key = _libmujoco.sizes(model)
        if key is None:  # without MuJoCo's C fast paths no MjData is shared
            return mujoco.MjData(model)
        data = self._pool.pop(key, None)
        if data is None:
            data = mujoco.MjData(model)
        else:
            mujoco.mj_resetData(model, data)
        self._pool[key] = data
        while len(self._pool) > DATA_POOL_SIZE:
            self._pool.popitem(last=False)
        return data

    def _plan(self, key: Structure, model: mujoco.MjModel) -> LoopPlan:
        """The C loop's plan for the models of structure ``key`` (made from ``model`` the first time)."""
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = loop_plan(model, self.config.simulation)
            while len(self._plans) > PLAN_CACHE_SIZE:
                self._plans.popitem(last=False)
        else:
            self._plans.move_to_end(key)
        return plan

    def __call__(self, blueprint: Blueprint, *, on_step: StepHook | None = None) -> EvaluationResult:
        """Simulate ``blueprint`` on the course and score it.

        With ``on_step``, the model and data are made fresh (a hook may look elements up by name,
        and the bindings cache names per wrapper); without, they are reused.
        """
        if on_step is not None:
            return evaluate(blueprint, self.config, on_step=on_step)
        morphology = place(blueprint)
        key = structure(morphology)
        try:
            if self.model_cache is not None:
                model, data = self.model_cache.model(morphology, self.data_for, key=key)
                prepared = Prepared(morphology, None, model)
            else:
                spec = build_spec(morphology, self.config.terrain, timestep=self.config.simulation.timestep)
                prepared = Prepared(morphology, spec, compile_into(spec, self._models, DATA_POOL_SIZE))
                data = self.data_for(prepared.model)
            return run(prepared, data, self.config, plan=self._plan(key, prepared.model))
        except mujoco.FatalError:  # numerical trouble outside the steps, which simulate() flags itself
            return EvaluationResult(
                fitness=FAILURE_FITNESS, steps=0, final_x=float("nan"), caught=False, flags=("fatal_error",),
                expressed=morphology.expressed, culled=morphology.culled,
            )


def run(
    prepared: Prepared,
    data: mujoco.MjData,
    config: EvalConfig,
    *,
    on_step: StepHook | None = None,
    plan: LoopPlan | None = None,
) -> EvaluationResult:
    """Simulate a prepared creature from ``data`` (a reset state of its model) and score it
    (``plan``: its structure's :class:`~rem2d_mj.simulation.LoopPlan`, to spare the look-ups)."""
    trajectory = simulate(
        prepared.model, data, prepared.targets, config.simulation, on_step=on_step, gains=prepared.gains,
        plan=plan,
    )
    final_x = float(trajectory.root_x[-1]) if trajectory.steps else float("nan")
    return EvaluationResult(
        fitness=fitness(trajectory, config.simulation),
        steps=trajectory.steps,
        final_x=final_x,
        caught=trajectory.caught,
        flags=trajectory.flags,
        expressed=prepared.morphology.expressed,
        culled=prepared.morphology.culled,
    )


def evaluate(
    blueprint: Blueprint, config: EvalConfig = EvalConfig(), *, on_step: StepHook | None = None
) -> EvaluationResult:
    """Simulate ``blueprint`` on the course and score it (with a fresh ``MjData``)."""
    prepared = prepare(blueprint, config)
    return run(prepared, mujoco.MjData(prepared.model), config, on_step=on_step)
