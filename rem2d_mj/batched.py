"""A batched evaluator for accelerators: a population simulated on MuJoCo Warp, grouped by structure.

Optional: it needs the ``warp`` extra (``pip install 'rem2d-mj[warp]'``, i.e. ``mujoco-warp``),
which nothing else in rem2d-mj imports; this module itself imports without it and only
:class:`BatchedEvaluator` asks for it.

Batched MuJoCo (Warp, MJX) steps many *worlds* of one model in lockstep; the worlds may differ in
the model's numeric fields that the engine lets vary per world, not in its structure. A
population differs in morphology, so it is split by structure
(:func:`rem2d_mj._model_cache.structure`: the expressed blueprint indices, parents and module
shapes, culling included): creatures of one structure compile to models that differ only in
numbers (body poses, masses, inertias, hinge anchors, geom sizes and what the compiler derives
from them). Each group becomes one Warp model whose differing fields are batched, one world per
creature; every field's values are taken from that creature's own compiled model (from an
:class:`~rem2d_mj.evaluation.Evaluator`'s model cache, which gives the model a fresh compile
gives, byte for byte, or compiled where the cache is unavailable), so nothing about a creature
is re-derived here; a difference in a field Warp cannot batch (and uses) is refused. All groups
advance together, one control step at a time, and a group is dropped once all its worlds are
done.

The episode is the default path's (:mod:`rem2d_mj.episode`, :mod:`rem2d_mj.simulation`), run per
world in Warp kernels:
each control step the clocks' speeds are set by the servo law ``SERVO_GAIN * (target - angle)``
from the open-loop sine targets, the model takes its substeps (each with the model's rules,
:mod:`rem2d_mj.impacts`: the impact rule, a world whose step left a module too deep in the ground
takes it again in sub-steps; the momentum rule, a world whose step starts with no contact and a
joint against its limit takes it whole and, unless the impact rule takes it again, has its
creature's momentum restored; or instead of the momentum rule, in a model that carries it, the
older flight rule, such a world takes its step as sub-steps; see :meth:`_Group._physics_step`) and
the model's contact skin (below), then the root's x is recorded, the wall of death (a float64
running sum of ``wall_speed``) moves, and the world ends when the wall has passed the root (or the
root is behind the start), past ``bonus_x``, or after ``max_steps``; fitness is
:func:`rem2d_mj.fitness.fitness` of that trajectory. Numerical trouble, as far as it applies:
``exploded`` for a root jump above ``MAX_ROOT_JUMP`` (every step) or a speed above ``MAX_SPEED``
(every ``CHECK_EVERY`` steps), as there; ``bad_state`` for a non-finite or huge (> 1e10, MuJoCo's
``mjMAXVAL``) position or speed, a Warp buffer overflow or a bad acceleration (Warp's counterparts
of MuJoCo's reset warnings, which it does not have), checked every step; MuJoCo's ``FatalError``
has no counterpart. Closed-loop creatures (feedback gains) are not supported.

The contact skin (:func:`rem2d_mj.impacts.contact_skin`: within the top ``skin`` of its geom
margin a contact only stops the approach, below it it pushes towards ``margin - skin``) acts, as
on the CPU path, on the constraint rows alone: after Warp's ``make_constraint`` every contact row's
margin is lowered to ``max(margin - skin, dist)`` and its reference acceleration's position term is
made again with it, its impedance left as the unadjusted distance gave it
(:func:`rem2d_mj.impacts.apply_skin`'s effect; a kernel run as the model's ``control`` callback,
so a step is still ``mjw.step``: :meth:`_Group._setup_skin` says why not otherwise). The impact
rule measures depth from the same resting distance (``dist < margin - skin - depth``). A model
without ``rem2d_skin`` steps exactly as before.

Warp's model of a group collides the disc modules as spheres of their radius (the same circle in
this planar world; Warp's cylinder-box contact is off-centre, see :func:`_warp_model`).
The engine differs (Warp computes in float32 and solves its own way), so fitness agrees with the
default path statistically, not bit for bit: ``docs/performance.md`` ("A batched path") gives the
measured agreement and speed.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import mujoco
import numpy as np

from rem2d_mj._model_cache import Structure, structure
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.episode import CHECK_EVERY, MAX_ROOT_JUMP, MAX_SPEED, root_joints
from rem2d_mj.evaluation import EvalConfig, EvaluationResult, Evaluator, Prepared
from rem2d_mj.fitness import fitness
from rem2d_mj.impacts import MomentumRoot, flight_rule, impact_rule, momentum_rule, stepped_skin
from rem2d_mj.mjcf import build_model
from rem2d_mj.morphology import Morphology, place
from rem2d_mj.servo import SERVO_GAIN, Servo
from rem2d_mj.simulation import TARGET_CHUNK, Trajectory, substeps_for

__all__ = ["BatchTiming", "BatchedEvaluator", "group_by_structure", "is_available"]

MAX_VALUE = 1e10  # MuJoCo's mjMAXVAL: a position or speed beyond it is a bad state
_FLAG_NAMES = {1: "bad_state", 2: "exploded"}
# Fields that differ between creatures of one structure and that Warp keeps one copy of: it reads
# dof_length only to put bodies to sleep, which no creature's tree may (checked: the scene's sleep
# flag is on only to skip the static ground, and every tree's policy is "never").
_SHARED_UNUSED = frozenset({"dof_length"})
# Warp's overflow bits that mean lost contacts or constraints or a bad number (its counterparts of
# MuJoCo's reset warnings); its solver and line-search iteration limits are not trouble.
_BAD_OVERFLOWS = (
    "NEFC",
    "NJMAX_NNZ",
    "BROADPHASE",
    "NARROWPHASE",
    "CCD",
    "HFIELD",
    "NVMAX",
    "EPA_HORIZON",
    "BADQACC",
)


def _may_sleep(model: mujoco.MjModel) -> bool:
    """Whether any tree of ``model`` may fall asleep (the sleep flag on, a policy not "never")."""
    if not model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP:
        return False
    return bool(np.any(model.tree_sleep_policy != int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)))


def is_available() -> bool:
    """Whether ``mujoco_warp`` (the ``warp`` extra) is installed (found without importing it)."""
    return importlib.util.find_spec("mujoco_warp") is not None


def group_by_structure(morphologies: Sequence[Morphology]) -> dict[Structure, list[int]]:
    """Indices of ``morphologies`` grouped by structure, in order of first appearance."""
    groups: dict[Structure, list[int]] = {}
    for i, morphology in enumerate(morphologies):
        groups.setdefault(structure(morphology), []).append(i)
    return groups


@dataclass(frozen=True, slots=True)
class BatchTiming:
    """Where one :meth:`BatchedEvaluator.evaluate` call spent its time (s), and its shape.

    Attributes:
        prepare: placing, compiling (or re-parametrising) the creatures and moving the groups'
            models and data to the device.
        simulate: the control steps of all groups, until every world was done.
        groups: number of structures in the population.
        control_steps: control steps of the longest group (the ones launched).
    """

    prepare: float
    simulate: float
    groups: int
    control_steps: int


@lru_cache(maxsize=1)
def _warp() -> tuple[Any, Any, Any]:
    """``warp``, ``mujoco_warp`` and the episode kernels (made once, on first use)."""
    try:
        import mujoco_warp as mjw
        import warp as wp
    except ImportError as error:  # pragma: no cover - exercised only without the extra
        raise ImportError("rem2d_mj.batched needs MuJoCo Warp: pip install 'rem2d-mj[warp]'") from error

    from rem2d_mj._warp_kernels import make_kernels

    return wp, mjw, make_kernels()


def _array_fields(mjw: Any) -> dict[str, bool]:
    """The Warp model's array fields, each with whether it may differ per world (leading ``*``)."""
    out = {}
    for f in dataclasses.fields(mjw.Model):
        shape = getattr(f.type, "shape", None)
        if shape:
            out[f.name] = shape[0] == "*"
    return out


class _Group:
    """The worlds of one structure on the device, and their episode state.

    Args:
        models: the creatures' compiled models (copies, kept), all of one structure.
        morphologies: the creatures' placed modules, in the same order.
        config: the evaluation settings.
        device: Warp device name (``None``: Warp's default).
        nconmax, njmax: Warp's contact and constraint capacities per world (``None``: its defaults).
    """

    def __init__(
        self,
        models: Sequence[mujoco.MjModel],
        morphologies: Sequence[Morphology],
        config: EvalConfig,
        device: str | None,
        nconmax: int | None,
        njmax: int | None,
    ) -> None:
        wp, mjw, self._kernels = _warp()
        self._wp, self._mjw = wp, mjw
        base = models[0]
        n = len(models)
        self.n = n
        self.prepared = [Prepared(m, None, model) for m, model in zip(morphologies, models, strict=False)]
        sim = config.simulation
        self._config = sim
        self.substeps = substeps_for(base)
        servo = Servo.of(base)
        self.nu = servo.n
        batched = self._batched_values(models, mjw)
        with wp.ScopedDevice(device):
            self.model = mjw.put_model(_warp_model(base), batch_sizes={name: n for name in batched})
            self.model.opt.warn_overflow = 0  # the overflows are read, per world, in record
            for name, values in batched.items():
                _assign(wp, getattr(self.model, name), values, name)
            self.data = mjw.make_data(base, nworld=n, nconmax=nconmax, njmax=njmax)
            self.step = wp.ones(1, dtype=int)
            self.hinge_qpos = wp.array(servo.hinge_qpos.astype(np.int32), dtype=int)
            self.clock_dof = wp.array(servo.clock_dof.astype(np.int32), dtype=int)
            self.targets = wp.zeros((n, TARGET_CHUNK, max(self.nu, 1)), dtype=float)
            roots = [root_joints(model) for model in models]  # the same addresses in every world
            self.x_adr = roots[0][0][0]
            root_x0 = np.array([root[3] for root in roots], dtype=np.float64)
            self.root_x0 = wp.array(root_x0, dtype=wp.float64)
            self.previous = wp.array(root_x0 + self.data.qpos.numpy()[:, self.x_adr], dtype=wp.float64)
            self.done = wp.zeros(n, dtype=int)
            self.steps = wp.zeros(n, dtype=int)
            self.caught = wp.zeros(n, dtype=int)
            self.flag = wp.zeros(n, dtype=int)
            self.wall = wp.zeros(n, dtype=wp.float64)
            self.xs = wp.zeros((n, sim.max_steps), dtype=wp.float64)
            self._setup_rules(base)
            self._setup_skin(base)
        self.device = self.data.qpos.device
        # the same results either way: worlds that keep their step get it back after the sub-steps
        self.unconditional_redo = self.device.is_cuda
        self._bad_overflow = _overflow_mask(mjw)
        self._graph: Any = None

    # what a physics step changes, as rem2d_mj.impacts saves it for these models (its
    # mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART; the clocks' speeds, which the servo sets, are in
    # qvel); overflow is not state, but Warp's bits are sticky, so a world whose step is kept gets
    # its own back after the sub-steps
    _STATE = ("qpos", "qvel", "act", "qacc_warmstart")

    def _setup_rules(self, base: mujoco.MjModel) -> None:
        """Buffers for :mod:`rem2d_mj.impacts`' impact rule and its momentum or flight rule, per
        world (sub-steps 1: no such rule), and the passes of sub-steps that take the marked worlds'
        steps again.

        A pass is ``(mask, any, substeps)``: the worlds whose ``mask`` is 1 (``any[0]`` 1 when there
        is one) take the step again as ``substeps`` sub-steps. The momentum rule has no pass: its
        worlds take the step with everyone, are checked by the impact rule (whose pass may take
        their step again) and have their momentum restored in place. Where the flight rule and the
        impact rule take a step as the same sub-steps (4 and 4), the flight rule marks its worlds in
        the impact rule's ``redo`` too and one pass serves both; else the flight rule's worlds have a
        pass of their own, before the impact rule's (which its worlds are never in).

        Raises:
            ValueError: the model has both the momentum and the flight rule
                (:func:`rem2d_mj.impacts.momentum_rule`).
        """
        wp, d = self._wp, self.data
        self.rule_substeps, self.rule_depth = impact_rule(base)
        self.momentum = momentum_rule(base)
        self.flight_substeps = flight_rule(base)
        self.impacts = wp.zeros(self.n, dtype=int)  # physics steps taken again, per world
        self.flights = wp.zeros(self.n, dtype=int)  # physics steps taken in flight against a limit
        # 1 for a world in flight against a limit at the step's start (all 0 without either rule)
        self.flying = wp.zeros(self.n, dtype=int)
        self.redo = wp.zeros(self.n, dtype=int)  # the impact rule's worlds (and flight's, if shared)
        self._passes: list[tuple[Any, Any, int]] = []
        if self.momentum:
            self._setup_momentum(base)
        if self.rule_substeps <= 1 and self.flight_substeps <= 1:
            return
        names = [name for name in self._STATE if getattr(d, name).shape[1] > 0]
        self._start = {name: wp.empty_like(getattr(d, name)) for name in (*names, "time")}
        self._after = {name: wp.empty_like(getattr(d, name)) for name in (*names, "time", "overflow")}
        self.any_redo = wp.zeros(1, dtype=int)
        self._flight_mark = (self.redo, self.any_redo)  # where the flight rule marks its worlds
        if self.flight_substeps > 1 and self.flight_substeps != self.rule_substeps:
            self._flight_mark = (self.flying, wp.zeros(1, dtype=int))
            self._passes.append((*self._flight_mark, self.flight_substeps))
        if self.rule_substeps > 1:
            self._passes.append((self.redo, self.any_redo, self.rule_substeps))
        timestep = self.model.opt.timestep
        self._timestep = wp.clone(timestep)
        counts = {self.rule_substeps, self.flight_substeps} - {1}
        self._sub_timestep = {k: wp.array(timestep.numpy() / k, dtype=float) for k in counts}

    def _setup_momentum(self, base: mujoco.MjModel) -> None:
        """Where the momentum rule reads and changes each world's creature (the same addresses in
        every world of a structure: :class:`rem2d_mj.impacts.MomentumRoot`), and a buffer for the
        momenta at the step's start."""
        wp = self._wp
        where = MomentumRoot(base)
        self._root_body, self._root_hinge = where.root, where.hinge
        self._root_dofs = wp.vec3i(*where.dofs)
        self._bodies = wp.array(np.array(where.bodies, dtype=np.int32), dtype=int)
        self._start_momentum = wp.zeros(self.n, dtype=wp.vec3)  # (vx, vz, L) of the worlds in flight

    def _setup_skin(self, base: mujoco.MjModel) -> None:
        """Model the contact skin (:func:`rem2d_mj.impacts.contact_skin`; ``skin`` 0: none).

        Warp computes a contact row's reference acceleration in ``make_constraint``, i.e. in the
        position stage (MuJoCo's C code in the velocity stage), from the contact's ``includemargin``;
        the skin replaces that margin by ``max(includemargin - skin, dist)``. Writing the lowered
        margin into the contacts and making the constraints again would not do: Warp makes a row
        only for ``dist < includemargin``, so every contact within its skin would lose its row (no
        force at all, where the CPU path keeps it and stops the approach), and the impedance would
        come from the lowered margin. So the rows are corrected instead, after ``make_constraint``
        and before the solver: :func:`~rem2d_mj._warp_kernels.make_kernels`' ``skin`` lowers each
        contact row's ``efc.margin`` and takes the difference out of its ``efc.aref``
        (``k imp (new margin - margin)``, with Warp's own impedance function: the impedance stays
        the one of the unadjusted distance, as on the CPU path), which is
        :func:`rem2d_mj.impacts.apply_skin`'s effect on MuJoCo's rows. The correction runs as the
        model's ``control`` callback, the hook that Warp's forward (``mjw.step``'s, sub-steps
        included) calls after the position and velocity stages and before actuation, so a step
        stays ``mjw.step`` itself: nothing of forward is re-implemented here, and the launch is
        captured in a CUDA graph with the rest.

        Raises:
            ValueError: a skin (or momentum or flight rule) with an integrator or sensors the CPU
                path refuses it for (:func:`rem2d_mj.impacts.stepped_skin`).
            NotImplementedError: a skin with actuation disabled (Warp then skips the callback) or
                with another control callback.
        """
        self.skin = stepped_skin(base)
        if not self.skin:
            return
        mjw, m = self._mjw, self.model
        if m.opt.disableflags & int(mjw.DisableBit.ACTUATION) or m.callback.control is not None:
            raise NotImplementedError("a contact skin needs actuation on and no control callback of its own")
        self._elliptic = int(m.opt.cone == mjw.ConeType.ELLIPTIC)
        m.callback.control = self._apply_skin

    def _apply_skin(self, m: Any, d: Any) -> None:
        """The contact skin on the rows ``make_constraint`` made (Warp's ``control`` callback)."""
        contact = d.contact
        self._wp.launch(
            self._kernels.skin,
            dim=(d.nworld, d.njmax),
            inputs=[
                m.opt.timestep,
                int(m.opt.disableflags),
                self._elliptic,
                d.njmax,
                d.ne,
                d.nf,
                d.nl,
                d.nefc,
                d.efc.id,
                contact.efc_address,
                contact.dist,
                contact.includemargin,
                contact.solref,
                contact.solimp,
                float(self.skin),
                d.efc.margin,
                d.efc.aref,
            ],
        )

    def _physics_step(self) -> None:
        """One physics step of every world, with the model's rules (``Stepper``'s, per world).

        A running world whose position stage at the step's start had no contact and a joint-limit
        row is in flight against a limit. The impact rule: after the step every running world's
        contacts are found at its new state (a world in flight under the flight rule's excepted); a
        world with one more than ``rule_depth`` below its resting distance (the contact's margin
        less the skin: the check reads the contacts collision made, which the skin leaves alone)
        takes the step again from its start as ``rule_substeps`` sub-steps. The momentum rule: a
        world in flight takes the step with the others, and unless the impact rule takes it again
        its root's velocities are changed so that its creature has the momentum of the step's
        start (plus gravity's step), before the impact rule's pass (whose worlds that keep their
        step get it back with the change). The flight rule, in a model that has it instead: a
        world in flight takes the step as ``flight_substeps`` sub-steps from its start. Batched
        stepping cannot step some worlds only, so all worlds take each pass's sub-steps and those
        that keep their step get its result back.
        """
        wp, mjw, kernels, m, d = self._wp, self._mjw, self._kernels, self.model, self.data
        if not self._passes and not self.momentum:
            mjw.step(m, d)
            return
        if self._passes:
            for name, saved in self._start.items():
                wp.copy(saved, getattr(d, name))
        mjw.step(m, d)
        self.redo.zero_()
        for _, any_marked, _ in self._passes:
            any_marked.zero_()
        if self.flight_substeps > 1 or self.momentum:
            self._mark_flights()
        if self.rule_substeps > 1:
            self._mark_impacts()
        if self.momentum:
            self._restore_momenta()
        inputs = [self.redo, self.flying, int(self.momentum), self.impacts, self.flights]
        wp.launch(kernels.tally, dim=self.n, inputs=inputs)
        for mask, any_marked, substeps in self._passes:
            if self.unconditional_redo:  # inside a captured CUDA graph: no branch on a device's flag
                self._redo(mask, substeps)
            else:
                wp.capture_if(any_marked, on_true=self._redo, mask=mask, substeps=substeps)

    def _mark_flights(self) -> None:
        """Mark the running worlds in flight against a limit at the step's start: right after
        ``mjw.step``, whose position and velocity stages (at the start) the data's contacts, row
        counts, poses and ``cvel`` hold (the integrator changes only the state). The flight rule
        marks them for their pass; the momentum rule takes their creatures' momenta from those
        stages, as ``Stepper`` reads them after its step."""
        wp, kernels, m, d = self._wp, self._kernels, self.model, self.data
        wp.launch(kernels.at_a_limit, dim=self.n, inputs=[self.done, d.nl, self.flying])
        contact = d.contact
        inputs = [d.nacon, contact.worldid, contact.type, self.flying]
        wp.launch(kernels.touching, dim=d.naconmax, inputs=inputs)
        if not self.momentum:
            wp.launch(kernels.mark, dim=self.n, inputs=[self.flying, *self._flight_mark])
            return
        inputs = [
            self.flying,
            self._root_body,
            self._bodies,
            m.body_mass,
            m.body_inertia,
            d.xipos,
            d.xiquat,
            d.subtree_com,
            d.cvel,
            self._start_momentum,
        ]
        wp.launch(kernels.capture_momentum, dim=self.n, inputs=inputs)

    def _restore_momenta(self) -> None:
        """The momentum rule's change for the worlds in flight that the impact rule keeps, from the
        position stage at the new state (``_mark_impacts`` computed it, else it is computed here)
        and the velocity stage of the step's velocities."""
        wp, mjw, kernels, m, d = self._wp, self._mjw, self._kernels, self.model, self.data
        if self.rule_substeps <= 1:
            mjw.fwd_kinematics(m, d)
        mjw.com_vel(m, d)
        inputs = [
            self.flying,
            self.redo,
            self._root_body,
            self._root_hinge,
            self._root_dofs,
            self._bodies,
            m.body_mass,
            m.body_inertia,
            m.opt.timestep,
            m.opt.gravity,
            d.xipos,
            d.xiquat,
            d.subtree_com,
            d.cvel,
            d.xanchor,
            self._start_momentum,
            d.qvel,
        ]
        wp.launch(kernels.restore_momentum, dim=self.n, inputs=inputs)

    def _mark_impacts(self) -> None:
        """Mark in ``redo`` the running worlds (not in flight under the flight rule) that the step
        left too deep, from the kinematics and contacts computed here at the new state (which the
        momentum rule's change then reads)."""
        wp, mjw, kernels, m, d = self._wp, self._mjw, self._kernels, self.model, self.data
        mjw.fwd_kinematics(m, d)
        mjw.collision(m, d)
        contact = d.contact
        wp.launch(
            kernels.impacts,
            dim=d.naconmax,
            inputs=[
                d.nacon,
                contact.dist,
                contact.includemargin,
                contact.worldid,
                contact.type,
                self.done,
                self.flying,
                int(not self.momentum),
                float(self.skin),
                float(self.rule_depth),
                self.redo,
                self.any_redo,
            ],
        )

    def _redo(self, mask: Any, substeps: int) -> None:
        """The worlds marked in ``mask`` take the step again as ``substeps`` sub-steps from its start;
        the others keep what they have."""
        wp, mjw, m, d = self._wp, self._mjw, self.model, self.data
        for name, saved in self._after.items():
            wp.copy(saved, getattr(d, name))
        self._select(mask, 1, self._start)
        wp.copy(m.opt.timestep, self._sub_timestep[substeps])
        for _ in range(substeps):
            mjw.step(m, d)
        wp.copy(m.opt.timestep, self._timestep)
        self._select(mask, 0, self._after)

    def _select(self, mask: Any, want: int, source: dict[str, Any]) -> None:
        """Copy ``source``'s arrays into the data's, for the worlds whose ``mask`` is ``want``."""
        wp, kernels, d = self._wp, self._kernels, self.data
        for name, values in source.items():
            target = getattr(d, name)
            kernel = kernels.select_rows if target.ndim == 2 else kernels.select_values
            wp.launch(kernel, dim=target.shape, inputs=[mask, want, values, target])

    @staticmethod
    def _batched_values(models: Sequence[mujoco.MjModel], mjw: Any) -> dict[str, np.ndarray]:
        """Per-world values of every Warp model field in which the group's models differ.

        Raises:
            NotImplementedError: when they differ in a field Warp cannot batch and uses.
        """
        out: dict[str, np.ndarray] = {}
        for name, batchable in _array_fields(mjw).items():
            if not hasattr(models[0], name):
                continue
            values = [np.asarray(getattr(model, name)) for model in models]
            if all(np.array_equal(values[0], v) for v in values[1:]):
                continue
            sleeping = _may_sleep(models[0])
            if batchable:
                out[name] = np.stack(values)
            elif name not in _SHARED_UNUSED or sleeping:
                raise NotImplementedError(
                    f"creatures of one structure differ in {name}, which MuJoCo Warp does not batch"
                )
        return out

    def load_targets(self, start: int) -> None:
        """Put the targets of control steps ``start … start + TARGET_CHUNK - 1`` on the device."""
        if not self.nu:
            return
        stop = self._config.max_steps - start + 1
        chunk = np.zeros((self.n, TARGET_CHUNK, self.nu), dtype=np.float32)
        for w, prepared in enumerate(self.prepared):
            part = prepared.targets(start, min(TARGET_CHUNK, stop))
            chunk[w, : len(part)] = part
        self.targets.assign(chunk)

    def _launch_step(self) -> None:
        """One control step of every world: drive, substeps, record, advance the step counter."""
        wp, kernels, sim = self._wp, self._kernels, self._config
        d = self.data
        if self.nu:
            wp.launch(
                kernels.drive,
                dim=(self.n, self.nu),
                inputs=[self.step, self.targets, self.hinge_qpos, self.clock_dof, SERVO_GAIN, d.qpos, d.qvel],
            )
        for _ in range(self.substeps):
            self._physics_step()
        wp.launch(
            kernels.record,
            dim=self.n,
            inputs=[
                self.step,
                self.root_x0,
                self.x_adr,
                d.qpos,
                d.qvel,
                d.overflow,
                self._bad_overflow,
                wp.float64(sim.wall_speed),
                wp.float64(sim.bonus_x),
                wp.float64(MAX_ROOT_JUMP),
                MAX_SPEED,
                MAX_VALUE,
                CHECK_EVERY,
                self.done,
                self.steps,
                self.caught,
                self.flag,
                self.wall,
                self.previous,
                self.xs,
            ],
        )
        wp.launch(kernels.advance, dim=1, inputs=[self.step])

    def control_step(self) -> None:
        """Launch one control step (on a CUDA device, as a captured graph after the first)."""
        wp = self._wp
        with wp.ScopedDevice(self.device):
            if not self.device.is_cuda:
                self._launch_step()
            elif self._graph is None:
                self._launch_step()  # the first launch compiles; then capture
                with wp.ScopedCapture() as capture:
                    self._launch_step()
                self._graph = capture.graph
            else:
                wp.capture_launch(self._graph)

    def all_done(self) -> bool:
        """Whether every world has ended (a device-to-host copy)."""
        return bool(self.done.numpy().all())

    def results(self) -> list[EvaluationResult]:
        """The worlds' evaluation results, in the group's order."""
        done, steps = self.done.numpy(), self.steps.numpy()
        caught, flags, xs = self.caught.numpy(), self.flag.numpy(), self.xs.numpy()
        out = []
        for w, prepared in enumerate(self.prepared):
            n = int(steps[w]) if done[w] else self._config.max_steps
            flag = _FLAG_NAMES.get(int(flags[w]))
            trajectory = Trajectory(xs[w, :n].copy(), n, bool(caught[w]), (flag,) if flag else ())
            out.append(
                EvaluationResult(
                    fitness=fitness(trajectory, self._config),
                    steps=n,
                    final_x=float(trajectory.root_x[-1]) if n else float("nan"),
                    caught=trajectory.caught,
                    flags=trajectory.flags,
                    expressed=prepared.morphology.expressed,
                    culled=prepared.morphology.culled,
                )
            )
        return out


def _warp_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` as Warp takes it: the discs collide as spheres, and the sleep flag is off.

    Warp collides a cylinder with a box by its general convex test, which puts the contact of a
    disc resting on the ground up to 1.7 cm off the disc's lowest point, so a lone disc rolls
    (0.3 m in an episode) where MuJoCo's C collision puts it exactly below the centre.
    In this planar world a sphere of the disc's radius meets the ground boxes in the same circle,
    and Warp's sphere-box test is exact. Only the collision type changes: sizes, masses and
    inertias stay the cylinder's.

    The scene's sleep flag only skips posing the static ground again (no creature's tree may
    sleep); Warp has no "never" policy, and with the flag off it poses the ground every step, which
    changes nothing.
    """
    out = model.__copy__()
    out.geom_type[out.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER] = mujoco.mjtGeom.mjGEOM_SPHERE
    out.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    out.tree_sleep_policy[:] = int(mujoco.mjtSleepPolicy.mjSLEEP_AUTO_NEVER)
    return out


def _overflow_mask(mjw: Any) -> int:
    """The bits of Warp's per-world ``overflow`` that flag a world ``bad_state``."""
    kinds = mjw.OverflowType
    mask = 0
    for name in _BAD_OVERFLOWS:
        mask |= int(getattr(kinds, name, 0))
    return mask


def _assign(wp: Any, array: Any, values: np.ndarray, name: str) -> None:
    """Write per-world ``values`` (shape (nworld, …) as MuJoCo stores them) into a Warp model field."""
    scalar = getattr(array.dtype, "_wp_scalar_type_", array.dtype)
    shape = tuple(array.shape) + tuple(getattr(array.dtype, "_shape_", ()))
    if values.size != int(np.prod(shape)):
        raise NotImplementedError(
            f"batched field {name}: MuJoCo's shape {values.shape} does not map onto {shape}"
        )
    array.assign(values.reshape(shape).astype(wp.dtype_to_numpy(scalar)))


class BatchedEvaluator:
    """Evaluates a population at once on MuJoCo Warp, one world per creature, grouped by structure.

    The results are :class:`~rem2d_mj.evaluation.EvaluationResult`\\ s with the default path's
    meaning; their values come from another engine (see the module docstring).

    Args:
        config: terrain and simulation settings (as for :class:`~rem2d_mj.evaluation.Evaluator`;
            ``None``: the defaults).
        device: Warp device (``"cuda:0"``, ``"cpu"``; ``None``: Warp's default, a GPU when there is one).
        nconmax, njmax: Warp's contact and constraint capacities per world; ``None`` keeps
            MuJoCo Warp's defaults for the model. A world that overflows them is flagged
            ``bad_state``.

    Attributes:
        last_timing: the :class:`BatchTiming` of the last :meth:`evaluate` call.
        last_impacts: per creature of the last call, in its order, how many physics steps the
            impact rule took again as sub-steps (:mod:`rem2d_mj.impacts`).
        last_flights: the same for the steps taken in flight against a joint limit (by the model's
            momentum rule, or its flight rule's sub-steps); a momentum-rule step that the impact
            rule takes again counts in both, as ``Stepper`` counts it.

    Raises:
        ImportError: when ``mujoco_warp`` is not installed.
    """

    def __init__(
        self,
        config: EvalConfig | None = None,
        *,
        device: str | None = None,
        nconmax: int | None = None,
        njmax: int | None = None,
    ) -> None:
        _warp()
        config = EvalConfig() if config is None else config
        self.config = config
        self.device = device
        self.nconmax = nconmax
        self.njmax = njmax
        self._evaluator = Evaluator(config)  # its model cache and pool of MjData make the models
        self.last_timing: BatchTiming | None = None
        self.last_impacts: list[int] = []
        self.last_flights: list[int] = []

    def _model(self, morphology: Morphology) -> mujoco.MjModel:
        """The compiled model of ``morphology``, a copy to keep (the model cache's, or compiled)."""
        cache = self._evaluator.model_cache
        if cache is None:
            return build_model(morphology, self.config.terrain, timestep=self.config.simulation.timestep)
        model, _ = cache.model(morphology, self._evaluator.data_for)
        return model.__copy__()  # the cache's model lives only until its next call

    def evaluate(self, blueprints: Sequence[Blueprint]) -> list[EvaluationResult]:
        """Simulate every blueprint on the course and score it; results in the input's order.

        Raises:
            ValueError: for a closed-loop creature (a controller with feedback gains).
        """
        wp = _warp()[0]
        if not blueprints:
            return []
        started = time.perf_counter()
        morphologies = [place(bp) for bp in blueprints]
        for i, morphology in enumerate(morphologies):
            if any(m.node.controller.has_feedback for m in morphology.modules[1:]):
                raise ValueError(
                    f"blueprint {i}: closed-loop controllers are not supported by the batched evaluator"
                )
        groups = []
        members = list(group_by_structure(morphologies).values())
        for indices in members:
            models = [self._model(morphologies[i]) for i in indices]
            group = _Group(
                models, [morphologies[i] for i in indices], self.config, self.device, self.nconmax, self.njmax
            )
            groups.append(group)
        wp.synchronize()
        prepared = time.perf_counter()
        running = list(groups)
        step = 0
        for step in range(1, self.config.simulation.max_steps + 1):
            if (step - 1) % TARGET_CHUNK == 0:
                for group in running:
                    group.load_targets(step)
            for group in running:
                group.control_step()
            if step % CHECK_EVERY == 0:
                running = [group for group in running if not group.all_done()]
                if not running:
                    break
        wp.synchronize()
        self.last_timing = BatchTiming(prepared - started, time.perf_counter() - prepared, len(groups), step)
        results: list[EvaluationResult | None] = [None] * len(blueprints)
        impacts, flights = [0] * len(blueprints), [0] * len(blueprints)
        for indices, group in zip(members, groups, strict=False):
            counts = zip(group.impacts.numpy(), group.flights.numpy(), strict=False)
            for i, result, (impact, flight) in zip(indices, group.results(), counts, strict=False):
                results[i], impacts[i], flights[i] = result, int(impact), int(flight)
        self.last_impacts, self.last_flights = impacts, flights
        return [r for r in results if r is not None]

    __call__ = evaluate
