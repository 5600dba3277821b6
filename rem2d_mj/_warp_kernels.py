"""The Warp kernels of :mod:`rem2d_mj.batched`: the servo law and the episode rules, per world.

Kept apart because Warp reads a kernel's argument annotations as types, which
``from __future__ import annotations`` (used everywhere else) would turn into strings; this
module imports without Warp, and :func:`make_kernels` imports it.
"""

from types import SimpleNamespace
from typing import Any


def make_kernels() -> SimpleNamespace:
    """Compile-on-first-launch Warp kernels: the servo, the episode's end of step, the impact,
    momentum and flight rules and the contact skin."""
    import warp as wp

    # MuJoCo Warp's own impedance of a contact row (what make_constraint's _efc_contact_update calls),
    # so that the skin changes a row's reference acceleration by exactly its position term
    from mujoco_warp._src.constraint import _contact_kbimp
    from mujoco_warp._src.math import quat_to_mat  # MuJoCo's (w, x, y, z) quaternions, as Warp stores them
    from mujoco_warp._src.types import vec5

    @wp.kernel
    def drive(
        step: wp.array(dtype=int),
        targets: wp.array3d(dtype=float),
        hinge_qpos: wp.array(dtype=int),
        clock_dof: wp.array(dtype=int),
        gain: float,
        qpos: wp.array2d(dtype=float),
        qvel: wp.array2d(dtype=float),
    ):
        # the servo law of rem2d_mj.servo: each clock turns at gain * (target - hinge angle)
        world, motor = wp.tid()
        k = (step[0] - 1) % targets.shape[1]
        qvel[world, clock_dof[motor]] = gain * (targets[world, k, motor] - qpos[world, hinge_qpos[motor]])

    @wp.kernel
    def record(
        step: wp.array(dtype=int),
        root_x0: wp.array(dtype=wp.float64),
        x_adr: int,
        qpos: wp.array2d(dtype=float),
        qvel: wp.array2d(dtype=float),
        overflow: wp.array(dtype=int),
        bad_overflow: int,
        wall_speed: wp.float64,
        bonus_x: wp.float64,
        max_jump: wp.float64,
        max_speed: float,
        max_value: float,
        check_every: int,
        done: wp.array(dtype=int),
        steps: wp.array(dtype=int),
        caught: wp.array(dtype=int),
        flag: wp.array(dtype=int),
        wall: wp.array(dtype=wp.float64),
        previous: wp.array(dtype=wp.float64),
        xs: wp.array2d(dtype=wp.float64),
    ):
        # the end of one control step, as rem2d_mj.episode.Episode.end_step has it, for one world
        world = wp.tid()
        if done[world] != 0:
            return
        k = step[0]
        x = root_x0[world] + wp.float64(qpos[world, x_adr])
        code = wp.int32(0)  # a dynamic variable (a literal would be a constant to Warp)
        if (overflow[world] & bad_overflow) != 0:
            code = 1
        for i in range(qpos.shape[1]):
            value = qpos[world, i]
            if not wp.isfinite(value) or wp.abs(value) > max_value:
                code = 1
        fastest = wp.float32(0.0)
        for i in range(qvel.shape[1]):
            value = qvel[world, i]
            if not wp.isfinite(value) or wp.abs(value) > max_value:
                code = 1
            fastest = wp.max(fastest, wp.abs(value))
        if code == 0 and k % check_every == 0 and fastest > max_speed:
            code = 2
        if code == 0 and wp.abs(x - previous[world]) > max_jump:
            code = 2
        if code != 0:
            flag[world] = code
            steps[world] = k - 1
            done[world] = 1
            return
        previous[world] = x
        xs[world, k - 1] = x
        wall[world] = wall[world] + wall_speed  # a running sum, as in the default path
        if wall[world] > x or x < wp.float64(0.0):
            caught[world] = 1
            steps[world] = k
            done[world] = 1
        elif x > bonus_x or k >= xs.shape[1]:
            steps[world] = k
            done[world] = 1

    @wp.kernel
    def advance(step: wp.array(dtype=int)):
        step[0] = step[0] + 1

    @wp.kernel
    def impacts(
        nacon: wp.array(dtype=int),
        dist: wp.array(dtype=float),
        includemargin: wp.array(dtype=float),
        worldid: wp.array(dtype=int),
        kind: wp.array(dtype=int),
        done: wp.array(dtype=int),
        flying: wp.array(dtype=int),
        exempt_flying: int,
        skin: float,
        depth: float,
        redo: wp.array(dtype=int),
        any_redo: wp.array(dtype=int),
    ):
        # rem2d_mj.impacts.Stepper's test, per contact: more than depth below its resting distance,
        # the contact's margin less the skin (0 without one: the margin itself)
        i = wp.tid()
        if i >= nacon[0]:
            return
        world = worldid[i]
        # an ended world, one whose step the flight rule takes (exempt_flying 1; the momentum
        # rule's steps in flight are checked, 0), or not a constraint contact
        if done[world] != 0 or (exempt_flying != 0 and flying[world] != 0) or (kind[i] & 1) == 0:
            return
        if dist[i] < includemargin[i] - skin - depth:
            redo[world] = 1
            any_redo[0] = 1

    @wp.kernel
    def at_a_limit(done: wp.array(dtype=int), nl: wp.array(dtype=int), flying: wp.array(dtype=int)):
        # rem2d_mj.impacts.Stepper's flight test, its first half, per running world: a joint-limit
        # row (nl counts them, as MuJoCo's C does) in the position stage at the step's start
        world = wp.tid()
        if done[world] == 0 and nl[world] > 0:
            flying[world] = 1
        else:
            flying[world] = 0

    @wp.kernel
    def touching(
        nacon: wp.array(dtype=int),
        worldid: wp.array(dtype=int),
        kind: wp.array(dtype=int),
        flying: wp.array(dtype=int),
    ):
        # its second half, per contact: a world with a constraint contact (MuJoCo's C counts those
        # in ncon) is not in flight
        i = wp.tid()
        if i < nacon[0] and (kind[i] & 1) != 0:
            flying[worldid[i]] = 0

    @wp.kernel
    def mark(flying: wp.array(dtype=int), redo: wp.array(dtype=int), any_redo: wp.array(dtype=int)):
        # the worlds in flight against a limit, marked for their pass of sub-steps (the flight rule)
        world = wp.tid()
        if flying[world] != 0:
            redo[world] = 1
            any_redo[0] = 1

    # -- the momentum rule (rem2d_mj.impacts.creature_momentum and restore_momentum), per world; the
    # creature is the root body's subtree, given as its bodies (MomentumRoot.bodies: every module,
    # no motor clock), and its root is a tree root, so every body's cvel is about its subtree_com

    @wp.func
    def creature_momentum(
        world: int,
        root: int,
        bodies: wp.array(dtype=int),
        body_mass: wp.array2d(dtype=float),
        body_inertia: wp.array2d(dtype=wp.vec3),
        xipos: wp.array2d(dtype=wp.vec3),
        xiquat: wp.array2d(dtype=wp.quat),
        subtree_com: wp.array2d(dtype=wp.vec3),
        cvel: wp.array2d(dtype=wp.spatial_vector),
    ) -> wp.vec3:
        # (vx, vz, L): the creature's centre-of-mass velocity and its angular momentum about its
        # centre of mass (y), as MuJoCo's mj_subtreeVel sums them (each body's velocity at its own
        # centre of mass; its spin through its inertia, rotated; its orbit relative to the creature's)
        mass_id = world % body_mass.shape[0]
        inertia_id = world % body_inertia.shape[0]
        com = subtree_com[world, root]
        mass = wp.float32(0.0)  # dynamic variables (a literal would be a constant to Warp)
        linear = wp.vec3(0.0)
        for k in range(bodies.shape[0]):
            b = bodies[k]
            v = cvel[world, b]
            m = body_mass[mass_id, b]
            mass += m
            linear += m * (wp.spatial_bottom(v) + wp.cross(wp.spatial_top(v), xipos[world, b] - com))
        velocity = linear / wp.max(mass, 1e-15)  # MuJoCo's mjMINVAL
        angular = wp.float32(0.0)
        for k in range(bodies.shape[0]):
            b = bodies[k]
            v = cvel[world, b]
            ang = wp.spatial_top(v)
            offset = xipos[world, b] - com
            frame = quat_to_mat(xiquat[world, b])
            spin = wp.cw_mul(wp.transpose(frame) @ ang, body_inertia[inertia_id, b])
            relative = wp.spatial_bottom(v) + wp.cross(ang, offset) - velocity
            angular += (frame @ spin)[1] + body_mass[mass_id, b] * wp.cross(offset, relative)[1]
        return wp.vec3(velocity[0], velocity[2], angular)

    @wp.kernel
    def capture_momentum(
        flying: wp.array(dtype=int),
        root: int,
        bodies: wp.array(dtype=int),
        body_mass: wp.array2d(dtype=float),
        body_inertia: wp.array2d(dtype=wp.vec3),
        xipos: wp.array2d(dtype=wp.vec3),
        xiquat: wp.array2d(dtype=wp.quat),
        subtree_com: wp.array2d(dtype=wp.vec3),
        cvel: wp.array2d(dtype=wp.spatial_vector),
        start: wp.array(dtype=wp.vec3),
    ):
        # the momentum of each world in flight against a limit, from the stages the data holds
        world = wp.tid()
        if flying[world] != 0:
            start[world] = creature_momentum(
                world, root, bodies, body_mass, body_inertia, xipos, xiquat, subtree_com, cvel
            )

    @wp.kernel
    def restore_momentum(
        flying: wp.array(dtype=int),
        redo: wp.array(dtype=int),
        root: int,
        hinge: int,
        dofs: wp.vec3i,
        bodies: wp.array(dtype=int),
        body_mass: wp.array2d(dtype=float),
        body_inertia: wp.array2d(dtype=wp.vec3),
        timestep: wp.array(dtype=float),
        gravity: wp.array(dtype=wp.vec3),
        xipos: wp.array2d(dtype=wp.vec3),
        xiquat: wp.array2d(dtype=wp.quat),
        subtree_com: wp.array2d(dtype=wp.vec3),
        cvel: wp.array2d(dtype=wp.spatial_vector),
        xanchor: wp.array2d(dtype=wp.vec3),
        start: wp.array(dtype=wp.vec3),
        qvel: wp.array2d(dtype=float),
    ):
        # rem2d_mj.impacts.restore_momentum for each world in flight that the impact rule keeps:
        # its root's slides and hinge changed so that the creature's centre of mass moves at the
        # start's velocity plus gravity's step and its angular momentum is the start's; the data's
        # stages are of the new state (its velocity stage from the step's qvel)
        world = wp.tid()
        if flying[world] == 0 or redo[world] != 0:
            return
        now = creature_momentum(
            world, root, bodies, body_mass, body_inertia, xipos, xiquat, subtree_com, cvel
        )
        mass_id = world % body_mass.shape[0]
        inertia_id = world % body_inertia.shape[0]
        com = subtree_com[world, root]
        inertia = wp.float32(0.0)  # the creature's about its centre of mass, around y
        for k in range(bodies.shape[0]):
            b = bodies[k]
            offset = xipos[world, b] - com
            row = quat_to_mat(xiquat[world, b])[1]  # the frame's row 1, MuJoCo's ximat[3:6]
            principal = body_inertia[inertia_id, b]
            inertia += body_mass[mass_id, b] * (offset[0] * offset[0] + offset[2] * offset[2]) + (
                row[0] * row[0] * principal[0]
                + row[1] * row[1] * principal[1]
                + row[2] * row[2] * principal[2]
            )
        h = timestep[world % timestep.shape[0]]
        g = gravity[world % gravity.shape[0]]
        target = start[world] + wp.vec3(g[0] * h, g[2] * h, 0.0)
        w = -(target[2] - now[2]) / inertia
        anchor = xanchor[world, hinge]
        rx = com[0] - anchor[0]
        rz = com[2] - anchor[2]
        qvel[world, dofs[0]] = qvel[world, dofs[0]] + (target[0] - now[0] + w * rz)
        qvel[world, dofs[1]] = qvel[world, dofs[1]] + (target[1] - now[1] - w * rx)
        qvel[world, dofs[2]] = qvel[world, dofs[2]] + w

    @wp.kernel
    def skin(
        timestep: wp.array(dtype=float),
        disableflags: int,
        elliptic: int,
        njmax: int,
        ne: wp.array(dtype=int),
        nf: wp.array(dtype=int),
        nl: wp.array(dtype=int),
        nefc: wp.array(dtype=int),
        efc_id: wp.array2d(dtype=int),
        efc_address: wp.array2d(dtype=int),
        dist: wp.array(dtype=float),
        includemargin: wp.array(dtype=float),
        solref: wp.array(dtype=wp.vec2),
        solimp: wp.array(dtype=vec5),
        skin: float,
        efc_margin: wp.array2d(dtype=float),
        efc_aref: wp.array2d(dtype=float),
    ):
        # rem2d_mj.impacts.apply_skin, per contact row: its margin lowered by skin, or to the
        # contact's distance where that is higher, and its reference acceleration
        # -k imp (pos - margin) - b vel made again with that margin (the impedance stays the one
        # make_constraint computed from the contact's own distance, as on the CPU path). Contact
        # rows follow the equality, friction and limit rows; an elliptic contact's friction rows
        # have no position term.
        world, row = wp.tid()
        if row < ne[world] + nf[world] + nl[world] or row >= wp.min(nefc[world], njmax):
            return
        conid = efc_id[world, row]
        if conid < 0:  # a contact rejected for want of room
            return
        if elliptic != 0 and row != efc_address[conid, 0]:
            return
        margin = includemargin[conid]
        lowered = wp.max(margin - skin, dist[conid])
        h = timestep[world % timestep.shape[0]]
        kbimp = _contact_kbimp(disableflags, h, solref[conid], solimp[conid], dist[conid] - margin, False)
        efc_aref[world, row] = efc_aref[world, row] + kbimp[0] * kbimp[2] * (lowered - margin)
        efc_margin[world, row] = lowered

    @wp.kernel
    def select_rows(
        mask: wp.array(dtype=int), want: int, source: wp.array2d(dtype=float), target: wp.array2d(dtype=float)
    ):
        # target's rows of the worlds whose mask is want, from source
        world, j = wp.tid()
        if mask[world] == want:
            target[world, j] = source[world, j]

    @wp.kernel
    def select_values(
        mask: wp.array(dtype=int), want: int, source: wp.array(dtype=Any), target: wp.array(dtype=Any)
    ):
        # the same for one value per world (float times, int overflow bits: Warp makes an overload
        # per dtype at launch)
        world = wp.tid()
        if mask[world] == want:
            target[world] = source[world]

    @wp.kernel
    def tally(
        redo: wp.array(dtype=int),
        flying: wp.array(dtype=int),
        checked_flying: int,
        impacts: wp.array(dtype=int),
        flights: wp.array(dtype=int),
    ):
        # Stepper's impacts and flights: a world in flight is a flight; with the momentum rule
        # (checked_flying) it is an impact too where the impact rule takes its step again, with the
        # flight rule it is a flight alone (where both rules share one pass, redo marks it too)
        world = wp.tid()
        if flying[world] != 0:
            flights[world] = flights[world] + 1
        if redo[world] != 0 and (flying[world] == 0 or checked_flying != 0):
            impacts[world] = impacts[world] + 1

    return SimpleNamespace(
        drive=drive,
        record=record,
        advance=advance,
        impacts=impacts,
        at_a_limit=at_a_limit,
        touching=touching,
        mark=mark,
        capture_momentum=capture_momentum,
        restore_momentum=restore_momentum,
        skin=skin,
        select_rows=select_rows,
        select_values=select_values,
        tally=tally,
    )
