"""Replay rem2d-mj creature files with plain MuJoCo and print their fitness, one line per file.

Needs only ``mujoco`` and ``numpy``: a creature file holds the model as it was simulated and, as
custom numeric data, the episode's rules, the impact rule, the contacts' skin, the momentum rule
(or, in files written before it, the flight rule) and each joint's sine controller
(``rem2d_mj/creature_file.py`` describes them). Open-loop controllers only (the paper's).

    python replay_mjcf.py best.xml [more.xml ...]
"""

import sys

import mujoco
import numpy as np

STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def position_stage(model, data, skin):
    """MuJoCo's position stage, then the contacts' skin (rem2d_mj/impacts.py, ``apply_skin``): each
    contact row's margin is lowered by ``skin`` to its resting distance, or to the row's own
    distance where that is higher, so a contact within its skin only stops the approach."""
    mujoco.mj_fwdPosition(model, data)
    rows = slice(data.ne + data.nf + data.nl, data.nefc)  # the contacts' rows come last
    data.efc_margin[rows] = np.maximum(data.efc_margin[rows] - skin, data.efc_pos[rows])


def step(model, data, skin):
    """``mj_step`` (this scene's implicitfast integrator), the contacts with their skin."""
    if not skin:
        mujoco.mj_step(model, data)
        return
    mujoco.mj_checkPos(model, data)
    mujoco.mj_checkVel(model, data)
    position_stage(model, data, skin)
    mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_POS, 0)
    mujoco.mj_checkAcc(model, data)
    mujoco.mj_implicit(model, data)


def in_substeps(model, data, skin, n):
    """The physics step as ``n`` equal sub-steps."""
    h = model.opt.timestep
    model.opt.timestep = h / n
    for _ in range(n):
        step(model, data, skin)
    model.opt.timestep = h


def too_deep(data, depth):
    """Whether a contact is more than ``depth`` below its resting distance."""
    rows = slice(data.ne + data.nf + data.nl, data.nefc)  # the contacts' rows come last
    return bool(data.ncon) and bool(np.any(data.efc_pos[rows] < data.efc_margin[rows] - depth))


def momentum_of(model, data, root):
    """The creature's centre-of-mass velocity (x, z) and angular momentum about its centre of mass
    (about y), from the position and velocity stages ``data`` holds: the root body's subtree."""
    mujoco.mj_subtreeVel(model, data)
    v, angmom = data.subtree_linvel[root], data.subtree_angmom[root]
    return float(v[0]), float(v[2]), float(angmom[1])


def restore_momentum(model, data, creature, target):
    """Change the root's velocities (slide x, slide z, hinge about -y) so that the creature's
    momentum is ``target`` at its current position (whose position stage ``data`` holds): the
    hinge's change w turns the whole creature, changing its angular momentum about the centre of
    mass by -I w and its centre of mass's velocity by (-w r_z, w r_x), r from the hinge's anchor."""
    root, hinge, (ix, iz, it), bodies = creature
    mujoco.mj_comVel(model, data)
    vx, vz, angmom = momentum_of(model, data, root)
    cx, cz = float(data.subtree_com[root, 0]), float(data.subtree_com[root, 2])
    inertia = 0.0  # the creature's, about y through its centre of mass
    for b in bodies:
        dx, dz = float(data.xipos[b, 0]) - cx, float(data.xipos[b, 2]) - cz
        r3, r4, r5 = (float(v) for v in data.ximat[b, 3:6])
        i0, i1, i2 = (float(v) for v in model.body_inertia[b])
        spin = r3 * r3 * i0 + r4 * r4 * i1 + r5 * r5 * i2
        inertia += float(model.body_mass[b]) * (dx * dx + dz * dz) + spin
    w = -(target[2] - angmom) / inertia
    rx, rz = cx - float(data.xanchor[hinge, 0]), cz - float(data.xanchor[hinge, 2])
    data.qvel[ix] = float(data.qvel[ix]) + (target[0] - vx + w * rz)
    data.qvel[iz] = float(data.qvel[iz]) + (target[1] - vz - w * rx)
    data.qvel[it] = float(data.qvel[it]) + w


def physics_step(model, data, substeps, depth, skin, flight, creature, state):
    """One physics step with the rules of rem2d_mj/impacts.py. A step that starts with no contact
    and a joint at or past its limit is, under the momentum rule (``creature`` given), taken whole
    and, unless it landed too deep (then the impact rule's sub-steps take it again: "landed"), the
    root's velocities are changed so that the creature keeps its start's momentum, gravity's step
    added ("flight"); under the flight rule of older files (``flight`` above 1) it is taken as
    ``flight`` sub-steps ("flight"). Any other step after which a contact is more than ``depth``
    below its resting distance is taken again from its start as ``substeps`` sub-steps ("impact").
    Returns the rule that took the step, or None."""
    if creature is not None or flight > 1:
        position_stage(model, data, skin)  # the contacts and joint limits at the step's start
        if not data.ncon and data.nl:
            if creature is None:
                in_substeps(model, data, skin, flight)
                return "flight"
            mujoco.mj_getState(model, data, state, STATE)
            h = model.opt.timestep
            step(model, data, skin)
            vx, vz, angmom = momentum_of(model, data, creature[0])  # of the step's start
            position_stage(model, data, skin)
            if substeps > 1 and too_deep(data, depth):
                mujoco.mj_setState(model, data, state, STATE)
                in_substeps(model, data, skin, substeps)
                return "landed"
            gx, _, gz = model.opt.gravity
            restore_momentum(model, data, creature, (vx + float(gx) * h, vz + float(gz) * h, angmom))
            return "flight"
    mujoco.mj_getState(model, data, state, STATE)
    step(model, data, skin)
    if substeps <= 1:
        return None
    position_stage(model, data, skin)  # the contacts at the new positions
    if too_deep(data, depth):
        mujoco.mj_setState(model, data, state, STATE)
        in_substeps(model, data, skin, substeps)
        return "impact"
    return None


def creature_of(model):
    """What the momentum rule reads and changes (None where the file has no momentum rule): the root
    body, its hinge, the qvel addresses of its slide x, slide z and hinge, and the root's subtree."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "rem2d_momentum")
    if index < 0 or not model.numeric_data[model.numeric_adr[index]]:
        return None
    joints = [model.joint(name).id for name in ("root_x", "root_z", "root_rot")]
    root = int(model.jnt_bodyid[joints[2]])
    bodies = [b for b in range(model.nbody) if model.body_rootid[b] == root]
    return root, joints[2], [int(model.jnt_dofadr[j]) for j in joints], bodies


def numeric_or(model, name, default):
    """A custom numeric's data, or ``default`` where the file has none."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    return model.numeric(name).data if index >= 0 else default


def replay(path: str) -> float:
    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    control_dt, gain, wall_speed, max_steps, bonus_x, root_x0 = model.numeric("rem2d_episode").data
    max_steps = int(max_steps)

    # each motor is a tendon "m{i}_servo" (hinge minus clock); its sine is "m{i}_controller"
    hinge_qpos, clock_dof, sine = [], [], []
    for t in range(model.ntendon):
        name = model.tendon(t).name.removesuffix("_servo")
        adr = model.tendon_adr[t]
        hinge_qpos.append(model.jnt_qposadr[model.wrap_objid[adr]])
        clock_dof.append(model.jnt_dofadr[model.wrap_objid[adr + 1]])
        sine.append(model.numeric(f"{name}_controller").data)
    amplitude, phase, frequency, offset = np.array(sine, dtype=np.float64).reshape(-1, 4).T
    steps = round(control_dt / model.opt.timestep)  # physics steps per control step
    impact_substeps, impact_depth = model.numeric("rem2d_impacts").data  # [substeps, depth (m)]
    (skin,) = model.numeric("rem2d_skin").data  # the contacts' skin (m)
    (flight,) = numeric_or(model, "rem2d_flight", [1])  # the flight rule's sub-steps (older files)
    creature = creature_of(model)  # the momentum rule's creature, or None
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    root_x = model.jnt_qposadr[model.joint("root_x").id]  # the root's x slide, found by its name

    wall, fitness = 0.0, 0.0
    for k in range(1, max_steps + 1):
        target = amplitude * np.sin(k * control_dt * frequency + phase) + offset
        # the motor: turn each joint at gain * (target - angle) rad/s, with at most 50 N m
        data.qvel[clock_dof] = gain * (target - data.qpos[hinge_qpos])
        for _ in range(steps):
            physics_step(model, data, int(impact_substeps), impact_depth, skin, int(flight), creature, state)
        x = root_x0 + data.qpos[root_x]  # the root's x
        wall += wall_speed
        if wall > x or x < 0.0:  # the wall of death passed the root: the previous x counts
            break
        if x > bonus_x:  # past the end of the course: a time bonus below 1
            return x + (max_steps - (k - 1)) / max_steps
        fitness = x
    return fitness


if __name__ == "__main__":
    for path in sys.argv[1:]:
        print(repr(float(replay(path))))
