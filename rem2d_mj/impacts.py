"""Impacts as Box2D resolves them: a step that drives a module deep into the ground is taken again.

Box2D (the original's engine) solves contacts that exist at a step's start, like MuJoCo; a module
that would sink deep into the ground *within* a step is then handled by its continuous collision:
the body is moved back to its time of impact (where the shapes' cores are ``max(linear slop,
skins - 3 linear slops)`` = 0.005 m apart, 1 cm below where a resting module sits, for boxes and
discs alike) and the impact is solved there, inside the step. MuJoCo has no time of impact, so a
fast module lands a whole step late, up to a step's travel deep, and is pushed out over the next
steps. Here the step is taken again: :class:`Stepper` takes each physics step as ``mj_step``
does, and when after it a module-ground contact is more than ``depth`` below its resting distance
(the contact's margin), it restores the step's start and takes the step as ``substeps`` equal
sub-steps, which catch the impact within a fraction of the step. The original's own creatures
lean on Box2D's version of this: switched off in the original, its L-System elites lose a
quarter of their fitness (``docs/fidelity.md``).

The rule is part of the world, so the model carries it: the scene template's ``<custom>``
numeric ``rem2d_impacts`` is ``[substeps, depth]`` (4, 0.01 m); a model without it (or with
``substeps`` 1) steps exactly as ``mj_step``. A creature file therefore replays with its rule
(``docs/examples/replay_mjcf.py`` implements it with plain MuJoCo).

The module also holds the contacts' skin (:func:`contact_skin`, :func:`apply_skin`): Box2D makes
a contact as soon as two shapes are within their skins and lets it sink 0.005 m before pushing
back, so in that top 0.005 m a contact only stops the approach. The scene makes contacts at the
skins (the module geoms' margins) and carries ``rem2d_skin = [0.005]``; the :class:`Stepper`
lowers each contact row's margin to its resting distance (or to the row's own distance within
the skin) after every position stage, and the impact rule measures its depth from that resting
distance. With a skin a physics step is ``mj_step``'s parts in its order, the skin applied
between the position and the velocity stage.

The module holds a third rule, for steps in flight against a joint limit (:func:`momentum_rule`).
A chain of modules whose joints press on their limits turns fast as one body while it flies.
Box2D integrates each body on its own and joins them with equal and opposite impulses, so its
0.02 s step keeps a flying creature's linear momentum (less gravity's impulse) and its angular
momentum about its centre of mass; MuJoCo integrates in joint coordinates, with the
velocity-dependent forces taken at the step's start, and at 0.02 s such a chain gains momentum
it should not have (metres over an evaluation). So a step that starts with no contact and some
joint against its limit is taken whole, checked by the impact rule, and unless that takes it
again the root's velocities are changed to give the creature back the momentum Box2D's step
keeps (:func:`restore_momentum`; the scene's ``rem2d_momentum = [1]``). Models written before
it carry the flight rule instead (:func:`flight_rule`, ``rem2d_flight = [substeps]``: such a step
taken as sub-steps), and step with that; a model without either steps as before.

The check costs no extra collision detection: after a step the :class:`Stepper` computes the
position stage at the new state (collisions and constraint rows, which it reads), and the next
step reuses it (``mj_forwardSkip`` past the position stage), which gives the same numbers as
``mj_step`` bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

__all__ = [
    "FLIGHT_NUMERIC", "IMPACTS_NUMERIC", "MOMENTUM_NUMERIC", "SKIN_NUMERIC", "MomentumRoot", "Stepper",
    "apply_skin", "contact_skin", "creature_momentum", "flight_rule", "impact_rule", "momentum_rule",
    "restore_momentum", "step_plan", "stepped_skin",
]

IMPACTS_NUMERIC = "rem2d_impacts"
SKIN_NUMERIC = "rem2d_skin"
FLIGHT_NUMERIC = "rem2d_flight"
MOMENTUM_NUMERIC = "rem2d_momentum"
# rem2d_mj.episode.ROOT_JOINTS: this module and the episode are the same layer, which imports
# nothing of the package (tests/test_architecture.py), so each names the root's joints
ROOT_JOINTS = ("root_x", "root_z", "root_rot")

# what a step changes, to take it again from its start: the state less the user's inputs (controls,
# applied forces, mocap poses, equality switches, user data), which no step changes
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART
_POSITION_STAGE = int(mujoco.mjtStage.mjSTAGE_POS)
_SKIPPABLE = {int(mujoco.mjtIntegrator.mjINT_EULER), int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
              int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)}


def _numeric(model: mujoco.MjModel, name: str) -> np.ndarray | None:
    """The values of the model's custom numeric ``name``; ``None`` when it has none."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if index < 0:
        return None
    adr, size = int(model.numeric_adr[index]), int(model.numeric_size[index])
    return model.numeric_data[adr : adr + size]


def impact_rule(model: mujoco.MjModel) -> tuple[int, float]:
    """The model's impact rule ``(substeps, depth)``: ``(1, inf)`` (none) without ``rem2d_impacts``.

    Raises:
        ValueError: the numeric is not ``[substeps >= 1 (an integer), depth >= 0 (m)]``.
    """
    values = _numeric(model, IMPACTS_NUMERIC)
    if values is None:
        return 1, math.inf
    if len(values) != 2 or not (values[0] >= 1 and float(values[0]).is_integer()) or not (
        math.isfinite(values[1]) and values[1] >= 0
    ):
        raise ValueError(
            f"model numeric {IMPACTS_NUMERIC}: expected [substeps >= 1, depth >= 0], got {values.tolist()}"
        )
    return int(values[0]), float(values[1])


def contact_skin(model: mujoco.MjModel) -> float:
    """The model's contact skin in m: 0 (none) without ``rem2d_skin``.

    Box2D makes a contact as soon as two shapes are within their skins (0.02 m for a box on the
    ground, 0.01 m for a disc) and lets it sink 0.005 m (its linear slop) before its position step
    pushes back: within that top 0.005 m a contact stops the approach and nothing else. Here the
    modules' geom margins are the skins (contacts are made there), and after every position stage
    each contact row's margin is lowered by ``skin`` to its resting distance, or to the contact's
    own distance where that is higher, so a contact in its skin has no position feedback: the
    solver only takes away its approach speed (:func:`apply_skin`).

    Raises:
        ValueError: the numeric is not ``[skin >= 0 (m)]``.
    """
    values = _numeric(model, SKIN_NUMERIC)
    if values is None:
        return 0.0
    value = float(values[0]) if len(values) == 1 else math.nan
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"model numeric {SKIN_NUMERIC}: expected [skin >= 0 (m)], got {values.tolist()}")
    return value


def flight_rule(model: mujoco.MjModel) -> int:
    """The sub-steps of a step taken in flight against a joint limit: 1 (none) without ``rem2d_flight``.

    A step whose position stage at its start has no contact and at least one joint-limit row (a
    joint at or past its limit) is taken as this many equal sub-steps, each with the skin: the
    chain then turns as Box2D's 0.02 s step and MuJoCo's finer steps turn it
    (``docs/fidelity.md``, *Saturated chains in flight*). The scene's rule for such steps is now
    the momentum rule (:func:`momentum_rule`); models written before it carry this one.

    Raises:
        ValueError: the numeric is not ``[substeps >= 1 (an integer)]``.
    """
    values = _numeric(model, FLIGHT_NUMERIC)
    if values is None:
        return 1
    value = float(values[0]) if len(values) == 1 else math.nan
    if not (value >= 1 and value.is_integer()):
        raise ValueError(f"model numeric {FLIGHT_NUMERIC}: expected [substeps >= 1], got {values.tolist()}")
    return int(value)


def momentum_rule(model: mujoco.MjModel) -> bool:
    """Whether the model has the momentum rule (``rem2d_momentum = [1]``; ``[0]`` or none: not).

    A step whose position stage at its start has no contact and at least one joint-limit row is
    taken whole at the model's timestep and then checked by the impact rule; unless the impact rule
    takes it again, the root's velocities are changed so that the creature's centre of mass moves
    at its start's velocity plus gravity's step and its angular momentum about its centre of mass
    is its start's, as Box2D's step keeps them (:func:`restore_momentum`; ``docs/fidelity.md``,
    *The momentum rule*). It replaces the flight rule's sub-steps for those steps.

    Raises:
        ValueError: the numeric is not ``[0]`` or ``[1]``, or the model also has a flight rule
            (``rem2d_flight`` above 1): a step in flight against a limit is taken one way or the other.
    """
    values = _numeric(model, MOMENTUM_NUMERIC)
    if values is None:
        return False
    if len(values) != 1 or float(values[0]) not in (0.0, 1.0):
        raise ValueError(f"model numeric {MOMENTUM_NUMERIC}: expected [0] or [1], got {values.tolist()}")
    on = float(values[0]) == 1.0
    if on and flight_rule(model) > 1:
        raise ValueError(
            f"model numerics {MOMENTUM_NUMERIC} and {FLIGHT_NUMERIC}: a model has one rule for steps in "
            "flight against a limit, not both"
        )
    return on


class MomentumRoot:
    """Where :func:`restore_momentum` reads and changes a creature: its root's slides and hinge
    (their ``qvel`` addresses), the hinge's joint id, the root body and the bodies of its subtree
    (every module; the motors' clocks are bodies of their own on the world).

    Raises:
        ValueError: the model lacks a root joint, or its root's joints are not the slides along x
            and z and the hinge about -y of a creature.
    """

    __slots__ = ("bodies", "dofs", "hinge", "root")

    def __init__(self, model: mujoco.MjModel) -> None:
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in ROOT_JOINTS]
        if min(joints) < 0:
            raise ValueError(f"momentum rule: the model lacks a root joint ({', '.join(ROOT_JOINTS)})")
        axes = [model.jnt_axis[j].tolist() for j in joints]
        if axes != [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]:
            raise ValueError(f"momentum rule: the root's joint axes are {axes}, not x, z and -y")
        self.dofs = tuple(int(model.jnt_dofadr[j]) for j in joints)
        self.hinge = joints[2]
        self.root = int(model.jnt_bodyid[joints[2]])
        self.bodies = tuple(int(b) for b in np.flatnonzero(model.body_rootid == self.root))


def creature_momentum(model: mujoco.MjModel, data: mujoco.MjData, root: int) -> tuple[float, float, float]:
    """``(vx, vz, L)``: the centre-of-mass velocity of body ``root``'s subtree and its angular momentum
    about its centre of mass (about y), from ``data``'s position and velocity stages as they stand
    (``mj_subtreeVel``)."""
    mujoco.mj_subtreeVel(model, data)
    v, angmom = data.subtree_linvel[root], data.subtree_angmom[root]
    return float(v[0]), float(v[2]), float(angmom[1])


def restore_momentum(
    model: mujoco.MjModel, data: mujoco.MjData, where: MomentumRoot, target: tuple[float, float, float]
) -> None:
    """Change the root's velocities so that the creature's momentum is ``target``
    (:func:`creature_momentum`'s) at its current position, whose position stage ``data`` holds (the
    velocity stage is computed here).

    The slides and the hinge move the whole creature as one body, so they change its momentum and
    nothing inside it: the hinge's speed change ``w`` (about -y) changes the angular momentum
    about the centre of mass by ``-I w`` (``I`` the creature's inertia there) and the centre of
    mass's velocity by ``(-w r_z, w r_x)`` (``r`` from the hinge), the slides its velocity by theirs.
    Plain floats in a fixed order, as the C loop computes them (``_episode_loop.c``).
    """
    root = where.root
    mujoco.mj_comVel(model, data)
    vx, vz, angmom = creature_momentum(model, data, root)
    com, xipos, ximat = data.subtree_com, data.xipos, data.ximat
    mass, principal = model.body_mass, model.body_inertia
    cx, cz = float(com[root, 0]), float(com[root, 2])
    inertia = 0.0
    for b in where.bodies:
        dx, dz = float(xipos[b, 0]) - cx, float(xipos[b, 2]) - cz
        r3, r4, r5 = float(ximat[b, 3]), float(ximat[b, 4]), float(ximat[b, 5])
        i0, i1, i2 = float(principal[b, 0]), float(principal[b, 1]), float(principal[b, 2])
        inertia += float(mass[b]) * (dx * dx + dz * dz) + (r3 * r3 * i0 + r4 * r4 * i1 + r5 * r5 * i2)
    w = -(target[2] - angmom) / inertia
    rx, rz = cx - float(data.xanchor[where.hinge, 0]), cz - float(data.xanchor[where.hinge, 2])
    ix, iz, it = where.dofs
    qvel = data.qvel
    qvel[ix] = float(qvel[ix]) + (target[0] - vx + w * rz)
    qvel[iz] = float(qvel[iz]) + (target[1] - vz - w * rx)
    qvel[it] = float(qvel[it]) + w


def stepped_skin(model: mujoco.MjModel) -> float:
    """:func:`contact_skin`, for a model that :class:`Stepper` (or the C loop) is to step.

    Raises:
        ValueError: the model has a skin but an integrator (RK4) or sensors whose stages the skin
            cannot be put between (it needs ``mj_forwardSkip`` past the position stage).
    """
    skin = contact_skin(model)
    if not step_plan(model)[0]:
        for name, what, used in ((SKIN_NUMERIC, "a contact skin", skin > 0),
                                 (FLIGHT_NUMERIC, "the flight rule", flight_rule(model) > 1),
                                 (MOMENTUM_NUMERIC, "the momentum rule", momentum_rule(model))):
            if used:
                raise ValueError(
                    f"model numeric {name}: {what} needs the Euler, implicit or implicitfast integrator "
                    "and no sensors"
                )
    return skin


def apply_skin(data: mujoco.MjData, skin: float) -> None:
    """Set every contact row's margin (the distance its position feedback pushes towards) to its
    contact's margin less ``skin``, or to the row's own distance where that is higher: the
    contact stops its approach speed and has no position feedback while it is within ``skin`` of
    its margin. Call it after ``mj_fwdPosition`` and before the velocity stage
    (``mj_forwardSkip(..., mjSTAGE_POS, ...)``), which computes the rows' reference accelerations
    from these margins. It reads the contacts' own margins, so applying it twice changes nothing
    (code that recomputed the position stage in between, a hook's ``mj_forward``, is undone)."""
    first, n = data.ne + data.nf + data.nl, data.nefc  # MuJoCo puts the contacts' rows last
    if n > first:
        lowered = data.contact.includemargin[data.efc_id[first:n]] - skin
        np.maximum(lowered, data.efc_pos[first:n], out=data.efc_margin[first:n])


def step_plan(model: mujoco.MjModel) -> tuple[bool, bool]:
    """How :class:`Stepper` (and the C loop, :mod:`rem2d_mj._c_loop`) takes a step of ``model``:
    whether it may reuse the position stage computed after the last step (an integrator that
    ``mj_forwardSkip`` serves and no sensors), and whether it integrates with ``mj_Euler``
    (else ``mj_implicit``)."""
    integrator = int(model.opt.integrator)
    return integrator in _SKIPPABLE and not model.nsensor, integrator == int(mujoco.mjtIntegrator.mjINT_EULER)


def _too_deep(pos: list[float], margin: list[float], first: int, depth: float) -> bool:
    """Whether a row from ``first`` on is more than ``depth`` below its margin (plain floats: a
    creature has a few dozen rows, for which a loop is twice as fast as numpy's array operations)."""
    for i in range(first, len(pos)):
        if pos[i] < margin[i] - depth:
            return True
    return False


class Stepper:
    """``mj_step(model, data, nstep)`` with the model's impact rule, as a callable.

    Args:
        model: a compiled creature (its rule: :func:`impact_rule`).
        data: its data; the stepper may be made at any state. The position stage it computed
            after a step is reused by the next one while ``data.time`` is where it left it;
            code that writes ``qpos`` between calls without stepping must also change the time
            (``mj_resetData`` does) or call ``mj_forward`` (which recomputes the stage).
        nstep: physics steps per call (the control step's substeps); the rule applies to each.

    Attributes:
        impacts: how many physics steps were taken again in sub-steps so far (the impact rule).
        flights: how many physics steps were taken in flight against a limit by the momentum rule
            or the flight rule (whichever the model has).
    """

    __slots__ = ("_data", "_depth", "_flight", "_integrate", "_model", "_momentum", "_nstep", "_skin",
                 "_skip", "_state", "_stepped", "_substeps", "_time", "flights", "impacts")

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, nstep: int = 1) -> None:
        self._model, self._data, self._nstep = model, data, nstep
        self._substeps, self._depth = impact_rule(model)
        self._state = np.empty(mujoco.mj_stateSize(model, _STATE))
        self._time = math.nan  # data.time where this stepper last computed the position stage
        self._skip, euler = step_plan(model)
        self._integrate = mujoco.mj_Euler if euler else mujoco.mj_implicit
        self._skin = stepped_skin(model)
        self._flight = flight_rule(model)
        self._momentum = MomentumRoot(model) if momentum_rule(model) else None
        # mj_step's parts, with the skin between the position and velocity stages (a skin of 0
        # changes no row) and the check for flights against a limit (the momentum rule, or the
        # flight rule of older models) on the position stage at each step's start
        self._stepped = bool(self._skin) or self._flight > 1 or self._momentum is not None
        self.impacts = self.flights = 0

    @property
    def active(self) -> bool:
        """Whether the model has an impact rule (``substeps`` above 1)."""
        return self._substeps > 1

    def __call__(self) -> None:
        """Take the physics steps of one call; raises ``mujoco.FatalError`` as ``mj_step`` does."""
        m, d = self._model, self._data
        if self._stepped:
            self._call_with_skin()
            return
        if self._substeps <= 1:
            mujoco.mj_step(m, d, self._nstep)
            return
        state, depth = self._state, self._depth
        for _ in range(self._nstep):
            mujoco.mj_getState(m, d, state, _STATE)
            if self._skip and d.time == self._time:
                # mj_step with the position stage this stepper computed at this state
                mujoco.mj_checkPos(m, d)
                mujoco.mj_checkVel(m, d)
                if d.time == self._time:  # not reset by the checks: the stage still holds
                    mujoco.mj_forwardSkip(m, d, _POSITION_STAGE, 0)
                else:
                    mujoco.mj_forward(m, d)
                mujoco.mj_checkAcc(m, d)
                self._integrate(m, d)
            else:
                mujoco.mj_step(m, d)
            mujoco.mj_fwdPosition(m, d)
            # a contact row (its distance, less the contact's margin) too deep: again, in sub-steps;
            # MuJoCo orders the rows equality, friction, limit, contact, so the contacts' are last
            if d.ncon and _too_deep(d.efc_pos.tolist(), d.efc_margin.tolist(), d.ne + d.nf + d.nl, depth):
                self.impacts += 1
                self._again_in_substeps(lambda: mujoco.mj_step(m, d), self._substeps)
                mujoco.mj_fwdPosition(m, d)
            self._time = d.time

    def _again_in_substeps(self, substep: Callable[[], None], n: int) -> None:
        """The physics step taken again from its start (the saved state) as ``n`` sub-steps, each
        ``substep()`` at the sub-step's timestep (the position stage recomputed at it: its
        constraints' impedances depend on the timestep)."""
        m, d = self._model, self._data
        mujoco.mj_setState(m, d, self._state, _STATE)
        self._time = math.nan
        h = m.opt.timestep
        m.opt.timestep = h / n
        try:
            for _ in range(n):
                substep()
        finally:
            m.opt.timestep = h

    # -- with a contact skin (contact_skin): every position stage is followed by apply_skin, so a
    # step is mj_step's parts, in its order, with the skin applied between the position stage and
    # the velocity stage

    def _position(self) -> None:
        """The position stage at the current state, with the skin; remembered for its time."""
        mujoco.mj_fwdPosition(self._model, self._data)
        apply_skin(self._data, self._skin)
        self._time = self._data.time

    def _step_with_skin(self) -> None:
        """``mj_step`` at the model's current timestep, its contacts with the skin."""
        m, d = self._model, self._data
        start = d.time
        mujoco.mj_checkPos(m, d)
        mujoco.mj_checkVel(m, d)
        if d.time != start or d.time != self._time:  # reset by the checks, or not computed here
            self._position()
        else:  # computed here after the last step; other code may have recomputed it since
            apply_skin(d, self._skin)
        mujoco.mj_forwardSkip(m, d, _POSITION_STAGE, 0)
        mujoco.mj_checkAcc(m, d)
        self._integrate(m, d)

    def _in_flight_at_a_limit(self) -> bool:
        """Whether the position stage at the current state has no contact and a joint-limit row
        (computed here if the last one computed is not of this state)."""
        d = self._data
        if d.time != self._time:
            self._position()
        return not d.ncon and d.nl > 0

    def _flight_step(self) -> None:
        """A step in flight against a limit. With the momentum rule: the step whole, checked by the
        impact rule, and unless that takes it again the creature's momentum restored. With the
        flight rule: its sub-steps from the step's start (not checked by the impact rule, whose
        sub-steps would take it again from the same start)."""
        m, d = self._model, self._data
        mujoco.mj_getState(m, d, self._state, _STATE)
        where = self._momentum
        if where is None:
            self._again_in_substeps(self._step_with_skin, self._flight)
            return
        h = m.opt.timestep
        self._step_with_skin()
        vx, vz, angmom = creature_momentum(m, d, where.root)  # the stages of the step's start
        if self._taken_again_by_the_impact_rule():  # it landed within the step
            return
        gravity = m.opt.gravity
        restore_momentum(m, d, where, (vx + float(gravity[0]) * h, vz + float(gravity[2]) * h, angmom))

    def _taken_again_by_the_impact_rule(self) -> bool:
        """After a step from the saved state: the position stage at the new state, and whether the
        impact rule took the step again (as its sub-steps, the stage then recomputed)."""
        d = self._data
        self._position()
        # a contact more than depth below its resting distance (the row's margin, as the skin left
        # it: a row within its skin has its own distance as its margin)
        if self._substeps > 1 and d.ncon and _too_deep(
            d.efc_pos.tolist(), d.efc_margin.tolist(), d.ne + d.nf + d.nl, self._depth
        ):
            self.impacts += 1
            self._again_in_substeps(self._step_with_skin, self._substeps)
            self._position()
            return True
        return False

    def _call_with_skin(self) -> None:
        m, d = self._model, self._data
        state, rule, flight = self._state, self._substeps > 1, self._flight
        for _ in range(self._nstep):
            if (flight > 1 or self._momentum is not None) and self._in_flight_at_a_limit():
                self.flights += 1
                self._flight_step()
                continue
            if not rule:
                self._step_with_skin()
                continue
            mujoco.mj_getState(m, d, state, _STATE)
            self._step_with_skin()
            self._taken_again_by_the_impact_rule()
