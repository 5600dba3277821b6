"""Whole evaluations with Box2D's position step emulated after every MuJoCo step (a study).

docs/fidelity.md names Box2D's position step as the one systematic difference left between
rem2d-mj and the original: Box2D integrates every body on its own along a straight chord and then
projects the joints, the joint limits and the contacts back with a nonlinear Gauss-Seidel (NGS)
position solver, leaving the velocities alone. ``scripts/box2d_position_step_study.py`` emulates the
joint part in flight; this script emulates all of it over whole evaluations:

1. MuJoCo takes its step (collision at the step's start, one solve of motors, limits and contacts,
   semi-implicit integration); only its new velocities are used.
2. From the step's *start* pose, each module's centre and angle are integrated on their own with
   the new velocities (Box2D's ``c += h v``, ``a += h w``).
3. Box2D 2.3's position solver, up to ``POSITION_ITERATIONS`` passes, each pass first every contact
   point, then every joint (limit, then anchor); it stops after a pass in which every contact
   separation was at least ``-3 LINEAR_SLOP`` and every joint's anchor gap at most ``LINEAR_SLOP``
   and limit violation at most ``ANGULAR_SLOP``:

   * contact: ``C = clamp(BAUMGARTE (s + LINEAR_SLOP), -MAX_LINEAR_CORRECTION, 0)`` with ``s`` the
     separation of the point re-evaluated with the current pose, less Box2D's skin radii (0.01 m for
     a polygon, 0.01 m for an edge, a circle's own radius), and the mass-weighted impulse
     ``-C / K`` along the normal (the ground is static);
   * joint limit (when the joint was at or past a limit at the step's start, as Box2D's limit
     state): the angle error less ``ANGULAR_SLOP``, clamped to ``MAX_ANGULAR_CORRECTION``, through
     the joint's angular mass;
   * joint anchor: the 2x2 point-to-point solve of Box2D's revolute joint.
4. The result is written back as the root's pose and the hinges' angles (the reduced coordinates
   cannot hold the anchor gaps Box2D leaves, at most 5 mm); the velocities stay as MuJoCo gave them.

Contacts: the (module, ground run) pairs are those of MuJoCo's contact list of that step (found at
its start, with the scene's margins); their points and normals are Box2D's manifold for that pair,
computed here at the step's start from the module's shape and the ground run's segment (the
original's polyline between two corners; the ground boxes of ``rem2d_mj.mjcf`` have their top face
on it): a box against a run gives the reference face (the run's, or the box's where the run's end
pokes into a box face) and up to two clipped points of the incident face within the skin distance;
a disc its centre against the run's face or the nearest end vertex. ``--pairs skin`` instead finds
the pairs itself, every module against every run within the Box2D skin (0.02 m for a box, 0.01 m
beyond a disc's radius), as Box2D's manifolds would hold them.

A slow Python prototype: only the study's numbers go anywhere (docs/fidelity.md). Open-loop
creatures only (the original's elites are).

Subcommands: ``drop`` (the lone-module drop test with the emulation on), ``transfer`` (the shipped
elites' transfer table without and with it; ``--parts`` and ``--pairs``/``--readback`` for the
ablations), ``trajectories`` (control steps until the root is 5 cm or 0.1 rad from the original's,
given ``original_driver.py evaluate --trajectory``'s output for the same blueprints). The results
are in docs/fidelity.md.

Usage::

    python scripts/box2d_position_episode.py drop
    python scripts/box2d_position_episode.py transfer --elites tests/data/original_elites.jsonl \
        --encodings lsystem direct [--every 2] [--jobs 2] [--parts joints limits] [--out runs/b2d/t.json]
    python scripts/box2d_position_episode.py trajectories --original-trajectories runs/b2d/original_traj.jsonl
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import multiprocessing
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from rem2d_mj import Blueprint, Disc, Node, Rectangle
from rem2d_mj import episode as rules
from rem2d_mj.evaluation import EvalConfig, Prepared, prepare
from rem2d_mj.fitness import fitness
from rem2d_mj.impacts import Stepper
from rem2d_mj.mjcf import names
from rem2d_mj.servo import Servo
from rem2d_mj.simulation import SimConfig, StepHook, Trajectory
from rem2d_mj.terrain import generate_terrain

# Box2D 2.3's position-solver constants (b2Settings), from its documented defaults
LINEAR_SLOP = 0.005  # m
ANGULAR_SLOP = 2.0 / 180.0 * math.pi  # rad
MAX_LINEAR_CORRECTION = 0.2  # m
MAX_ANGULAR_CORRECTION = 8.0 / 180.0 * math.pi  # rad
BAUMGARTE = 0.2  # contact position correction factor
POLYGON_RADIUS = 2.0 * LINEAR_SLOP  # m: the skin of every Box2D polygon and edge
POSITION_ITERATIONS = 60  # the original's world.Step(..., 180, 60)
JOINT_LIMIT = math.pi / 2  # rad, about the build pose

PARTS = ("joints", "limits", "contacts")  # what the position solver projects (all: Box2D's)

FACE_A, FACE_B, CIRCLES = 0, 1, 2  # manifold types: the ground's face, the module's face, vertex-circle


@dataclass(slots=True)
class ContactPoint:
    """One point of a module-ground manifold, re-evaluated with the module's current pose.

    ``kind`` FACE_A: ``normal``/``plane`` fixed in the world (the ground run's face), ``local`` the
    module's point in its own frame. FACE_B: ``normal``/``plane`` in the module's frame (its face),
    ``local`` the ground's vertex in the world. CIRCLES: ``plane`` the ground's vertex (world),
    ``local`` the disc's centre (its frame, the origin). ``radius``: the two shapes' skins summed.
    """

    body: int  # module index (Morphology order)
    kind: int
    normal: tuple[float, float]
    plane: tuple[float, float]
    local: tuple[float, float]
    radius: float


@dataclass(slots=True)
class StepStats:
    """What the position solver did over an episode."""

    steps: int = 0
    passes: int = 0
    max_passes: int = 0
    unconverged: int = 0  # steps that used every pass
    points: int = 0
    max_penetration: float = 0.0  # m: deepest contact separation below -LINEAR_SLOP in a step's last pass
    seconds: float = 0.0


def _cross(ax: float, az: float, bx: float, bz: float) -> float:
    return ax * bz - az * bx


class Box2DPositionSolver:
    """Box2D's position update (chord integration, NGS projection of contacts, limits and joints).

    Args:
        prepared: the compiled creature (open loop).
        pairs: ``"mujoco"`` to take the touching (module, run) pairs from the step's MuJoCo contact
            list, ``"skin"`` to find every pair within Box2D's skin distance here.
        parts: what is projected (``PARTS``; limits are projected in the joint loop, so only with joints).
        readback: ``"root"`` keeps the root's solved pose and the joint angles (children snap onto
            their anchors); ``"com"`` keeps the angles and moves the jointed creature so that its
            centre of mass is the solved bodies'.
    """

    def __init__(self, prepared: Prepared, pairs: str = "mujoco", parts: frozenset[str] = frozenset(PARTS),
                 readback: str = "root", config: EvalConfig | None = None) -> None:
        self.model = model = prepared.model
        self.parts = parts
        self.readback = readback
        self.mass = [pm.node.module.mass for pm in prepared.morphology.modules]
        self.total_mass = sum(self.mass)
        self.modules = modules = prepared.morphology.modules
        self.pairs = pairs
        order = {pm.index: k for k, pm in enumerate(modules)}
        n = len(modules)
        self.n = n
        self.body = np.array([model.body(names(pm.index)["body"]).id for pm in modules])
        self.parent = [-1] + [order[pm.parent] for pm in modules[1:]]
        self.inv_mass = [1.0 / pm.node.module.mass for pm in modules]
        self.inv_inertia = [1.0 / pm.node.module.inertia for pm in modules]
        self.anchor_a: list[tuple[float, float]] = [(0.0, 0.0)]  # joint anchor in the parent's frame
        self.anchor_b: list[tuple[float, float]] = [(0.0, 0.0)]  # in the child's frame
        for k, pm in enumerate(modules[1:], start=1):
            parent = modules[self.parent[k]]
            dx, dz = pm.joint_x - parent.x, pm.joint_z - parent.z
            c, s = math.cos(-parent.angle), math.sin(-parent.angle)
            self.anchor_a.append((c * dx - s * dz, s * dx + c * dz))
            self.anchor_b.append((0.0, -pm.node.module.half_height))
        self.reference = [0.0] + [modules[k].angle - modules[self.parent[k]].angle for k in range(1, n)]
        self.hinge_qpos = Servo.of(model).hinge_qpos
        self.root_qpos = list(rules.Root(model, mujoco.MjData(model)).qpos)  # x slide, z slide, hinge
        self.is_disc = [isinstance(pm.node.module, Disc) for pm in modules]
        self.radius = [
            pm.node.module.radius if d else POLYGON_RADIUS for pm,
            d in zip(modules, self.is_disc, strict=False)
        ]
        self.corners: list[list[tuple[float, float]]] = []  # a box's core corners, counter-clockwise
        self.bound = []  # bounding radius of the core shape
        for pm, disc in zip(modules, self.is_disc, strict=False):
            m = pm.node.module
            if disc:
                self.corners.append([])
                self.bound.append(m.radius)
            else:
                hw, hh = m.width / 2.0, m.height / 2.0
                self.corners.append([(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)])
                self.bound.append(math.hypot(hw, hh))
        geom_module = {model.geom(names(pm.index)["geom"]).id: k for k, pm in enumerate(modules)}
        self.geom_module = np.full(model.ngeom, -1)
        for g, k in geom_module.items():
            self.geom_module[g] = k
        terrain = generate_terrain((config or EvalConfig()).terrain)
        corners = terrain.corners()
        self.runs = [(float(terrain.x[a]), float(terrain.z[a]), float(terrain.x[b]), float(terrain.z[b]))
                     for a, b in itertools.pairwise(corners)]
        self.geom_run = np.full(model.ngeom, -1)
        for k in range(len(self.runs)):
            self.geom_run[model.geom(f"terrain_{k}").id] = k
        runs = np.array(self.runs)
        self.run_a, self.run_b = runs[:, 0:2], runs[:, 2:4]
        self.scratch = mujoco.MjData(model)
        self.stats = StepStats()

    # -- manifolds ---------------------------------------------------------------------------

    def _touching_pairs(self, data: mujoco.MjData, centre: np.ndarray) -> set[tuple[int, int]]:
        if self.pairs == "mujoco":
            found = set()
            for i in range(data.ncon):
                g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
                k, r = self.geom_module[g1], self.geom_run[g2]
                if k < 0:
                    k, r = self.geom_module[g2], self.geom_run[g1]
                if k >= 0 and r >= 0:
                    found.add((int(k), int(r)))
            return found
        # every module against every run segment: core distance within the skins
        a, b = self.run_a[None, :, :], self.run_b[None, :, :]
        p = centre[:, None, :]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
        d = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
        reach = np.array([bd + rd + POLYGON_RADIUS for bd, rd in zip(self.bound, self.radius, strict=False)])
        ks, rs = np.nonzero(d <= reach[:, None])
        return {(int(k), int(r)) for k, r in zip(ks, rs, strict=False)}

    def _manifold(self, k: int, run: int, cx: float, cz: float, angle: float) -> list[ContactPoint]:
        """Box2D's manifold of module ``k`` (pose ``cx, cz, angle``) against ground run ``run``."""
        x1, z1, x2, z2 = self.runs[run]
        length = math.hypot(x2 - x1, z2 - z1)
        tx, tz = (x2 - x1) / length, (z2 - z1) / length
        nx, nz = -tz, tx  # the run's upward normal
        total = POLYGON_RADIUS + self.radius[k]
        c, s = math.cos(angle), math.sin(angle)
        if self.is_disc[k]:
            u = (cx - x1) * tx + (cz - z1) * tz
            if u <= 0.0 or u >= length:  # an end vertex
                vx, vz = (x1, z1) if u <= 0.0 else (x2, z2)
                if math.hypot(cx - vx, cz - vz) > total:
                    return []
                return [ContactPoint(k, CIRCLES, (0.0, 0.0), (vx, vz), (0.0, 0.0), total)]
            if (cx - x1) * nx + (cz - z1) * nz > total:
                return []
            return [ContactPoint(k, FACE_A, (nx, nz), (x1, z1), (0.0, 0.0), total)]
        local = self.corners[k]
        world = [(cx + c * px - s * pz, cz + s * px + c * pz) for px, pz in local]
        # the separating axis: the run's normal (two-sided: towards the box's centre) or a box face
        side = 1.0 if (cx - x1) * nx + (cz - z1) * nz >= 0.0 else -1.0
        enx, enz = side * nx, side * nz
        edge_sep = min((wx - x1) * enx + (wz - z1) * enz for wx, wz in world)
        if edge_sep > total:
            return []
        poly_sep, face = -math.inf, -1
        for i in range(4):
            (ax, az), (bx, bz) = world[i], world[(i + 1) % 4]
            fx, fz = (bz - az), -(bx - ax)  # outward normal of a counter-clockwise face
            norm = math.hypot(fx, fz)
            fx, fz = fx / norm, fz / norm
            sep = min((x1 - ax) * fx + (z1 - az) * fz, (x2 - ax) * fx + (z2 - az) * fz)
            if sep > poly_sep:
                poly_sep, face = sep, i
        if poly_sep > total:
            return []
        points: list[ContactPoint] = []
        # the box's face is the reference: the run's ends are the points
        if poly_sep > 0.98 * edge_sep + 0.001:
            (ax, az), (bx, bz) = world[face], world[(face + 1) % 4]
            fl = math.hypot(bx - ax, bz - az)
            ftx, ftz = (bx - ax) / fl, (bz - az) / fl
            fnx, fnz = ftz, -ftx
            for vx, vz in _clip((x1, z1), (x2, z2), (ax, az), (ftx, ftz), fl):
                if (vx - ax) * fnx + (vz - az) * fnz <= total:
                    lnx, lnz = c * fnx + s * fnz, -s * fnx + c * fnz  # the face in the module's frame
                    lax, laz = local[face]
                    points.append(ContactPoint(k, FACE_B, (lnx, lnz), (lax, laz), (vx, vz), total))
            return points
        # the run is the reference: the box face most against its normal, clipped to the run
        best, incident = math.inf, 0
        for i in range(4):
            (ax, az), (bx, bz) = world[i], world[(i + 1) % 4]
            fx, fz = (bz - az), -(bx - ax)
            d = (fx * enx + fz * enz) / math.hypot(fx, fz)
            if d < best:
                best, incident = d, i
        p1, p2 = world[incident], world[(incident + 1) % 4]
        for px, pz in _clip(p1, p2, (x1, z1), (tx, tz), length):
            if (px - x1) * enx + (pz - z1) * enz <= total:
                dx, dz = px - cx, pz - cz
                points.append(
                    ContactPoint(k, FACE_A, (enx, enz), (x1, z1), (c * dx + s * dz, -s * dx + c * dz), total)
                )
        return points

    # -- the step -----------------------------------------------------------------------------

    def apply(self, data: mujoco.MjData, qpos_before: np.ndarray) -> None:
        """Replace the pose MuJoCo's step gave by Box2D's, from the step's start and new velocities."""
        started = time.perf_counter()
        model, scratch, h = self.model, self.scratch, self.model.opt.timestep
        scratch.qpos[:], scratch.qvel[:] = qpos_before, data.qvel
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        mujoco.mj_comVel(model, scratch)
        b = self.body
        xpos = scratch.xpos[b]
        centre = xpos[:, [0, 2]].copy()
        # unwrapped body angles (atan2 of the frames would wrap at +-pi): the root's (built at
        # angle 0) plus each joint's build offset and hinge angle down the tree
        hinge = qpos_before[self.hinge_qpos]
        angle = np.empty(self.n)
        angle[0] = qpos_before[self.root_qpos[2]]
        for k in range(1, self.n):
            angle[k] = angle[self.parent[k]] + self.reference[k] + hinge[k - 1]
        cvel = scratch.cvel[b]
        com = scratch.subtree_com[model.body_rootid[b]]
        linear = cvel[:, 3:6] + np.cross(cvel[:, 0:3], xpos - com)
        points: list[ContactPoint] = []
        for k, run in sorted(self._touching_pairs(data, centre)) if "contacts" in self.parts else ():
            points += self._manifold(k, run, float(centre[k, 0]), float(centre[k, 1]), float(angle[k]))
        # limit states from the step's start, as Box2D sets them before its velocity solve
        limit = [0] + [(-1 if q <= -JOINT_LIMIT else (1 if q >= JOINT_LIMIT else 0)) for q in hinge]
        if "limits" not in self.parts:
            limit = [0] * self.n
        cx = (centre[:, 0] + h * linear[:, 0]).tolist()  # each body on its own chord
        cz = (centre[:, 1] + h * linear[:, 2]).tolist()
        an = (angle - h * cvel[:, 1]).tolist()  # planar angles turn about -y
        passes = self._solve(points, limit, cx, cz, an)
        root = self.modules[0]
        rx, rz = cx[0], cz[0]
        if self.readback == "com":  # place the jointed creature on the solved poses' centre of mass
            kx, kz = [rx] + [0.0] * (self.n - 1), [rz] + [0.0] * (self.n - 1)
            for k in range(1, self.n):
                a = self.parent[k]
                (ax, az), (bx, bz) = self.anchor_a[k], self.anchor_b[k]
                ca, sa, cb, sb = math.cos(an[a]), math.sin(an[a]), math.cos(an[k]), math.sin(an[k])
                kx[k] = kx[a] + ca * ax - sa * az - (cb * bx - sb * bz)
                kz[k] = kz[a] + sa * ax + ca * az - (sb * bx + cb * bz)
            mass = self.mass
            rx += sum(m * (x - y) for m, x, y in zip(mass, cx, kx, strict=False)) / self.total_mass
            rz += sum(m * (x - y) for m, x, y in zip(mass, cz, kz, strict=False)) / self.total_mass
        data.qpos[self.root_qpos] = rx - root.x, rz - root.z, an[0]
        for k in range(1, self.n):
            data.qpos[self.hinge_qpos[k - 1]] = an[k] - an[self.parent[k]] - self.reference[k]
        st = self.stats
        st.steps += 1
        st.passes += passes
        st.max_passes = max(st.max_passes, passes)
        st.unconverged += passes >= POSITION_ITERATIONS
        st.points += len(points)
        st.seconds += time.perf_counter() - started

    def _solve(self, points: list[ContactPoint], limit: list[int], cx: list[float], cz: list[float],
               an: list[float]) -> int:
        """Box2D's NGS position iterations in place on the poses; the number of passes run."""
        inv_mass, inv_inertia, parent = self.inv_mass, self.inv_inertia, self.parent
        min_sep = 0.0
        for iteration in range(1, POSITION_ITERATIONS + 1):  # noqa: B007 (returned after the loop)
            min_sep = 0.0
            for p in points:
                k = p.body
                c, s = math.cos(an[k]), math.sin(an[k])
                if p.kind == FACE_A:
                    nx, nz = p.normal
                    lx, lz = p.local
                    px, pz = cx[k] + c * lx - s * lz, cz[k] + s * lx + c * lz
                    sep = (px - p.plane[0]) * nx + (pz - p.plane[1]) * nz - p.radius
                elif p.kind == FACE_B:
                    fnx, fnz = c * p.normal[0] - s * p.normal[1], s * p.normal[0] + c * p.normal[1]
                    qx, qz = cx[k] + c * p.plane[0] - s * p.plane[1], cz[k] + s * p.plane[0] + c * p.plane[1]
                    px, pz = p.local
                    sep = (px - qx) * fnx + (pz - qz) * fnz - p.radius
                    nx, nz = -fnx, -fnz  # from the ground to the module
                else:
                    dx, dz = cx[k] - p.plane[0], cz[k] - p.plane[1]
                    dist = math.hypot(dx, dz)
                    if dist < 1e-12:
                        continue
                    nx, nz = dx / dist, dz / dist
                    sep = dist - p.radius
                    px, pz = p.plane
                min_sep = min(min_sep, sep)
                correction = min(max(BAUMGARTE * (sep + LINEAR_SLOP), -MAX_LINEAR_CORRECTION), 0.0)
                rx, rz = px - cx[k], pz - cz[k]
                rn = _cross(rx, rz, nx, nz)
                mass = inv_mass[k] + inv_inertia[k] * rn * rn
                if mass <= 0.0:
                    continue
                impulse = -correction / mass
                ix, iz = impulse * nx, impulse * nz
                cx[k] += inv_mass[k] * ix
                cz[k] += inv_mass[k] * iz
                an[k] += inv_inertia[k] * _cross(rx, rz, ix, iz)
            contacts_ok = min_sep >= -3.0 * LINEAR_SLOP
            joints_ok = True
            for k in range(1, self.n) if "joints" in self.parts else ():
                a = parent[k]
                ma, mb, ia, ib = inv_mass[a], inv_mass[k], inv_inertia[a], inv_inertia[k]
                angular_error = 0.0
                if limit[k]:
                    angle = an[k] - an[a] - self.reference[k]
                    if limit[k] < 0:
                        error = angle + JOINT_LIMIT
                        angular_error = -error
                        error = min(max(error + ANGULAR_SLOP, -MAX_ANGULAR_CORRECTION), 0.0)
                    else:
                        error = angle - JOINT_LIMIT
                        angular_error = error
                        error = min(max(error - ANGULAR_SLOP, 0.0), MAX_ANGULAR_CORRECTION)
                    limit_impulse = -error / (ia + ib)
                    an[a] -= ia * limit_impulse
                    an[k] += ib * limit_impulse
                ca, sa = math.cos(an[a]), math.sin(an[a])
                cb, sb = math.cos(an[k]), math.sin(an[k])
                (ax, az), (bx, bz) = self.anchor_a[k], self.anchor_b[k]
                rax, raz = ca * ax - sa * az, sa * ax + ca * az
                rbx, rbz = cb * bx - sb * bz, sb * bx + cb * bz
                gx = cx[k] + rbx - cx[a] - rax
                gz = cz[k] + rbz - cz[a] - raz
                if math.hypot(gx, gz) > LINEAR_SLOP or angular_error > ANGULAR_SLOP:
                    joints_ok = False
                k11 = ma + mb + ia * raz * raz + ib * rbz * rbz
                k12 = -ia * rax * raz - ib * rbx * rbz
                k22 = ma + mb + ia * rax * rax + ib * rbx * rbx
                det = k11 * k22 - k12 * k12
                if det != 0.0:
                    det = 1.0 / det
                px = -det * (k22 * gx - k12 * gz)
                pz = -det * (k11 * gz - k12 * gx)
                cx[a] -= ma * px
                cz[a] -= ma * pz
                an[a] -= ia * _cross(rax, raz, px, pz)
                cx[k] += mb * px
                cz[k] += mb * pz
                an[k] += ib * _cross(rbx, rbz, px, pz)
            if contacts_ok and joints_ok:
                break
        self.stats.max_penetration = max(self.stats.max_penetration, -(min_sep + LINEAR_SLOP))
        return iteration


def _clip(p1: tuple[float, float], p2: tuple[float, float], origin: tuple[float, float],
          tangent: tuple[float, float], length: float) -> list[tuple[float, float]]:
    """The segment p1-p2 clipped to the slab 0 <= (p - origin) . tangent <= length."""
    u1 = (p1[0] - origin[0]) * tangent[0] + (p1[1] - origin[1]) * tangent[1]
    u2 = (p2[0] - origin[0]) * tangent[0] + (p2[1] - origin[1]) * tangent[1]
    out = [p1, p2]
    for lo, keep in ((0.0, 1.0), (length, -1.0)):  # keep where keep * (u - lo) >= 0
        d1, d2 = keep * (u1 - lo), keep * (u2 - lo)
        if d1 < 0.0 and d2 < 0.0:
            return []
        if d1 * d2 < 0.0:
            t = d1 / (d1 - d2)
            x = (out[0][0] + t * (out[1][0] - out[0][0]), out[0][1] + t * (out[1][1] - out[0][1]))
            u = u1 + t * (u2 - u1)
            if d1 < 0.0:
                out[0], u1 = x, u
            else:
                out[1], u2 = x, u
    return out


@dataclass
class Episode:
    """One evaluation's outcome with or without the emulation."""

    fitness: float
    steps: int
    flags: tuple[str, ...]
    seconds: float
    stats: StepStats = field(default_factory=StepStats)


def run_episode(blueprint: Blueprint, emulate: bool, pairs: str = "mujoco", max_steps: int = 10_000,
                on_step: StepHook | None = None, parts: frozenset[str] = frozenset(PARTS),
                readback: str = "root") -> Episode:
    """Simulate ``blueprint`` as ``rem2d_mj.simulation.simulate`` does (one 0.02 s step per
    control step, the episode's rules of ``rem2d_mj.episode``), optionally with Box2D's position
    step after each MuJoCo step, and score it with ``rem2d_mj.fitness``."""
    started = time.perf_counter()
    prepared = prepare(blueprint)
    if prepared.gains is not None:
        raise ValueError("closed-loop creatures are not supported by this study")
    model = prepared.model
    data = mujoco.MjData(model)
    servo = Servo.of(model)
    solver = Box2DPositionSolver(prepared, pairs, parts, readback) if emulate else None
    # without the emulation: rem2d-mj's own physics step (its impact rule included); with it, plain
    # MuJoCo steps, the world the emulation was studied on (docs/fidelity.md)
    stepper = Stepper(model, data) if solver is None else None
    episode = rules.Episode(model, data, SimConfig(max_steps=max_steps))
    xs: list[float] = []
    targets = prepared.targets(1, 128)
    chunk_start = 1
    for step in range(1, max_steps + 1):
        if step >= chunk_start + len(targets):
            chunk_start = step
            targets = prepared.targets(step, min(128, max_steps - step + 1))
        if servo.n:
            servo.drive(data, targets[step - chunk_start])
        before = data.qpos.copy()
        try:
            if stepper is not None:
                stepper()
            else:
                mujoco.mj_step(model, data)
        except mujoco.FatalError:
            episode.fail()
            break
        if solver is not None:
            solver.apply(data, before)
        if not all(map(math.isfinite, data.qpos)):  # the emulation writes the state after MuJoCo's checks
            episode.fail("bad_state")
            break
        ended = episode.end_step()
        if episode.flags:
            break
        xs.append(episode.x)
        if on_step is not None:
            on_step(step, data, episode.wall_x)
        if ended:
            break
    episode.finish()
    n, flags = episode.steps, episode.flags
    trajectory = Trajectory(np.array(xs[:n]), n, episode.caught, flags)
    return Episode(fitness(trajectory), n, flags, time.perf_counter() - started,
                   solver.stats if solver is not None else StepStats())


# -- the checks ---------------------------------------------------------------------------------


def drop_test(pairs: str) -> int:
    """Every lone module of docs/fidelity.md's drop test, dropped with the emulation on."""
    shapes = [Rectangle(w, h) for w in (0.5, 0.75, 1.0) for h in (0.5, 0.76, 0.8, 1.0)] + [
        Disc(r) for r in (0.25, 0.375, 0.5)]
    worst_x = worst_tilt = worst_fit = 0.0
    ok = True
    print(
        f"{'module':>18}  {'x drift (m)':>12}  {'tilt (rad)':>11}  {'rest gap (m)':>12}  {'fitness':>18}  "
        "passes"
    )
    for shape in shapes:
        bp = Blueprint((Node(shape),))
        ep = run_episode(bp, True, pairs)  # the evaluation: the wall catches it after 125 steps
        # its pose after 300 steps (6 s) without the wall
        prepared = prepare(bp)
        model = prepared.model
        data = mujoco.MjData(model)
        solver = Box2DPositionSolver(prepared, pairs)
        for _ in range(300):
            before = data.qpos.copy()
            mujoco.mj_step(model, data)
            solver.apply(data, before)
        qx, qz, qrot = solver.root_qpos
        drift, tilt = float(data.qpos[qx]), float(data.qpos[qrot])
        root = prepared.morphology.modules[0]
        half = shape.half_height if isinstance(shape, Rectangle) else shape.radius
        gap = root.z + float(data.qpos[qz]) - half - 5.0
        fit = ep.fitness
        worst_x, worst_tilt = max(worst_x, abs(drift)), max(worst_tilt, abs(tilt))
        worst_fit = max(worst_fit, abs(fit - 5.0))
        ok &= abs(drift) < 1e-3 and abs(tilt) < 0.01 and abs(fit - 5.0) < 1e-3
        name = (
            f"box {shape.width:g} x {shape.height:g}" if isinstance(shape, Rectangle) else f"disc r "
            f"{shape.radius:g}"
        )
        print(f"{name:>18}  {drift:>12.2e}  {tilt:>11.2e}  {gap:>12.4f}  {fit:>18.15f}  "
              f"{solver.stats.passes / solver.stats.steps:.2f} (max {solver.stats.max_passes})")
    print(f"worst: x drift {worst_x:.2e} m, tilt {worst_tilt:.2e} rad, |fitness - 5| {worst_fit:.2e}: "
          f"{'pass' if ok else 'FAIL'}")
    return 0 if ok else 1


def _score(args: tuple[dict, bool, str, frozenset[str], str]) -> dict:
    blueprint, emulate, pairs, parts, readback = args
    ep = run_episode(Blueprint.from_dict(blueprint), emulate, pairs, parts=parts, readback=readback)
    st = ep.stats
    return {"fitness": ep.fitness, "steps": ep.steps, "flags": list(ep.flags), "seconds": ep.seconds,
            "solver_seconds": st.seconds, "passes": st.passes / max(st.steps, 1), "max_passes": st.max_passes,
            "unconverged": st.unconverged, "points": st.points / max(st.steps, 1),
            "max_penetration": st.max_penetration}


def transfer(args: argparse.Namespace) -> int:
    """The shipped elites with and without the emulation: transfer_check's table for each."""
    sys.path.insert(0, str(Path(__file__).parent))
    from transfer_check import Creature, table

    rows = [json.loads(line) for line in Path(args.elites).read_text().splitlines()]
    rows = [r for r in rows if r["encoding"] in args.encodings]
    rows = rows[:: args.every]
    parts = frozenset(args.parts)
    print(f"{len(rows)} elites ({', '.join(args.encodings)}, every {args.every}), pairs: {args.pairs}, "
          f"projected: {', '.join(p for p in PARTS if p in parts)}, readback: {args.readback}", flush=True)
    results: dict[str, list[dict]] = {}
    modes = [("rem2d-mj", False)] * (not args.no_baseline) + [("rem2d-mj + Box2D position step", True)]
    for label, emulate in modes:
        jobs = [(r["blueprint"], emulate, args.pairs, parts, args.readback) for r in rows]
        started = time.perf_counter()
        if args.jobs > 1:
            with multiprocessing.Pool(args.jobs) as pool:
                out = pool.map(_score, jobs, chunksize=1)
        else:
            out = [_score(j) for j in jobs]
        wall = time.perf_counter() - started
        results[label] = out
        creatures = [Creature(r["encoding"], r.get("seed"), r.get("generation"), {}, r["fitness"],
                              o["fitness"], float(r.get("original_finer") or "nan"))
                     for r, o in zip(rows, out, strict=False)]
        text, _ = table(creatures, "original", label)
        steps = sum(o["steps"] for o in out)
        secs = sum(o["seconds"] for o in out)
        print(f"\n== {label} ({wall:.0f} s wall, {1000 * secs / len(out):.0f} ms per evaluation, "
              f"{1e6 * secs / steps:.0f} us per control step)")
        print(text)
        if emulate:
            solver = sum(o["solver_seconds"] for o in out)
            print(f"position solver: {1e6 * solver / steps:.0f} us per step, mean passes "
                  f"{np.mean([o['passes'] for o in out]):.2f}, max {max(o['max_passes'] for o in out)}, "
                  f"unconverged steps {sum(o['unconverged'] for o in out)}, mean points "
                  f"{np.mean([o['points'] for o in out]):.2f}, flagged {sum(bool(o['flags']) for o in out)}, "
                  f"past x = 100: {sum(o['fitness'] > 100 for o in out)}, deepest penetration "
                  f"{max(o['max_penetration'] for o in out):.3f} m", flush=True)
        else:
            same = sum(abs(o["fitness"] - r["rem2d_mj"]) < 1e-9 for r, o in zip(rows, out, strict=False))
            print(f"without the emulation {same}/{len(rows)} equal rem2d-mj's recorded fitness", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"pairs": args.pairs, "parts": sorted(parts), "elites": [
            {"encoding": r["encoding"], "seed": r.get("seed"), "generation": r.get("generation"),
             "original": r["fitness"], "original_finer": r.get("original_finer"),
             **{label: results[label][i] for label in results}} for i, r in enumerate(rows)]}, indent=1))
    return 0


DIVERGED_M, DIVERGED_RAD = 0.05, 0.1  # the root's pose error at which a trajectory has left the original's


def _track(args: tuple[dict, bool, str, frozenset[str], str]) -> list[tuple[float, float, float]]:
    blueprint, emulate, pairs, parts, readback = args
    bp = Blueprint.from_dict(blueprint)
    prepared = prepare(bp)
    root = prepared.morphology.modules[0]
    qx, qz, qrot = rules.Root(prepared.model, mujoco.MjData(prepared.model)).qpos
    poses: list[tuple[float, float, float]] = []
    run_episode(bp, emulate, pairs, parts=parts, readback=readback, on_step=lambda k, d, w: poses.append(
        (root.x + float(d.qpos[qx]), root.z + float(d.qpos[qz]), float(d.qpos[qrot]))))
    return poses


def diverged_at(ours: list[tuple[float, float, float]], original: dict) -> int:
    """The first control step (1-based) at which the root's pose is 5 cm or 0.1 rad from the
    original's; the shorter episode's length + 1 if it never is."""
    n = min(len(ours), len(original["root_x"]))
    for k in range(n):
        x, z, a = ours[k]
        if (math.hypot(x - original["root_x"][k], z - original["root_y"][k]) > DIVERGED_M
                or abs(a - original["root_angle"][k]) > DIVERGED_RAD):
            return k + 1
    return n + 1


def trajectories(args: argparse.Namespace) -> int:
    """How long each elite's root follows the original's, with and without the emulation."""
    rows = [json.loads(line) for line in Path(args.elites).read_text().splitlines()]
    original = [json.loads(line) for line in Path(args.original_trajectories).read_text().splitlines()]
    assert len(original) == len(rows), "one original trajectory per elite, in order"
    keep = [i for i, r in enumerate(rows) if r["encoding"] in args.encodings][:: args.every]
    parts = frozenset(args.parts)
    steps: dict[str, list[int]] = {}
    for label, emulate in (("rem2d-mj", False), ("+ Box2D position step", True)):
        jobs = [(rows[i]["blueprint"], emulate, args.pairs, parts, args.readback) for i in keep]
        with multiprocessing.Pool(args.jobs) as pool:
            poses = pool.map(_track, jobs, chunksize=1)
        steps[label] = [diverged_at(p, original[i]) for p, i in zip(poses, keep, strict=False)]
    print(f"control steps until the root is {DIVERGED_M} m or {DIVERGED_RAD} rad from the original's "
          f"(median / mean; pairs {args.pairs}, projected: {', '.join(p for p in PARTS if p in parts)})")
    print(
        f"{'encoding':9} {'n':>4}  " + "  ".join(f"{label:>24}" for label in steps) + "  emulation later / "
        "earlier"
    )
    for name in [*args.encodings, "all"]:
        sel = [j for j, i in enumerate(keep) if name in ("all", rows[i]["encoding"])]
        if not sel:
            continue
        cells = []
        for label in steps:
            v = np.array([steps[label][j] for j in sel])
            cells.append(f"{np.median(v):>14.0f} / {v.mean():>7.1f}")
        a = np.array([steps["rem2d-mj"][j] for j in sel])
        b = np.array([steps["+ Box2D position step"][j] for j in sel])
        print(
            f"{name:9} {len(sel):>4}  " + "  ".join(
                cells
            ) + f"  {int((b > a).sum()):>10} / {int((b < a).sum())}"
        )
    if args.out:
        Path(args.out).write_text(json.dumps({"pairs": args.pairs, "parts": sorted(parts), "elites": [
            {"encoding": rows[i]["encoding"], "seed": rows[i].get("seed"),
             "generation": rows[i].get("generation"), **{label: steps[label][j] for label in steps}}
            for j, i in enumerate(keep)]}, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    drop = sub.add_parser("drop", help="the lone-module drop test with the emulation on")
    drop.add_argument("--pairs", choices=("mujoco", "skin"), default="mujoco")
    tr = sub.add_parser("transfer", help="the shipped elites with and without the emulation")
    tr.add_argument("--elites", default="tests/data/original_elites.jsonl")
    tr.add_argument("--encodings", nargs="+", default=["direct", "lsystem", "cppn", "ce"])
    tr.add_argument("--every", type=int, default=1, help="take every K-th elite")
    tr.add_argument("--jobs", type=int, default=1)
    tr.add_argument("--pairs", choices=("mujoco", "skin"), default="mujoco")
    tr.add_argument(
        "--parts", nargs="+", choices=PARTS, default=list(PARTS), help="what the position solver projects"
    )
    tr.add_argument("--readback", choices=("root", "com"), default="root")
    tr.add_argument("--no-baseline", action="store_true", help="skip the run without the emulation")
    tr.add_argument("--out")
    tj = sub.add_parser("trajectories", help="how long the root follows the original's, with and without")
    tj.add_argument("--elites", default="tests/data/original_elites.jsonl")
    tj.add_argument("--original-trajectories", required=True,
                    help="original_driver.py evaluate --trajectory's output for the elites' blueprints, "
                    "in order")
    tj.add_argument("--encodings", nargs="+", default=["direct", "lsystem", "cppn", "ce"])
    tj.add_argument("--every", type=int, default=1)
    tj.add_argument("--jobs", type=int, default=1)
    tj.add_argument("--pairs", choices=("mujoco", "skin"), default="mujoco")
    tj.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    tj.add_argument("--readback", choices=("root", "com"), default="root")
    tj.add_argument("--out")
    args = parser.parse_args(argv)
    if args.command == "trajectories":
        return trajectories(args)
    if args.command == "drop":
        return drop_test(args.pairs)
    return transfer(args)


if __name__ == "__main__":
    sys.exit(main())
