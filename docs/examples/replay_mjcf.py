"""Replay rem2d-mj creature files with plain MuJoCo and print their fitness, one line per file.

Needs only ``mujoco`` and ``numpy``: a creature file holds the model as it was simulated and, as
custom numeric data, the episode's rules, the impact rule, the contacts' skin, the flight rule and
each joint's sine controller (``rem2d_mj/creature_file.py`` describes them). Open-loop controllers
only (the paper's).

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


def physics_step(model, data, substeps, depth, skin, flight, state):
    """One physics step with the flight rule and the impact rule (rem2d_mj/impacts.py). A step that
    starts with no contact and a joint at or past its limit is taken as ``flight`` sub-steps.
    Otherwise a step after which a contact is more than ``depth`` below its resting distance is
    taken again from its start as ``substeps`` sub-steps. Returns the rule that took it in
    sub-steps ("flight" or "impact"), or None."""
    if flight > 1:
        position_stage(model, data, skin)  # the contacts and joint limits at the step's start
        if not data.ncon and data.nl:
            in_substeps(model, data, skin, flight)
            return "flight"
    mujoco.mj_getState(model, data, state, STATE)
    step(model, data, skin)
    if substeps <= 1:
        return None
    position_stage(model, data, skin)  # the contacts at the new positions
    rows = slice(data.ne + data.nf + data.nl, data.nefc)
    if data.ncon and np.any(data.efc_pos[rows] < data.efc_margin[rows] - depth):
        mujoco.mj_setState(model, data, state, STATE)
        in_substeps(model, data, skin, substeps)
        return "impact"
    return None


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
    (flight,) = model.numeric("rem2d_flight").data  # the flight rule's sub-steps
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    root_x = model.jnt_qposadr[model.joint("root_x").id]  # the root's x slide, found by its name

    wall, fitness = 0.0, 0.0
    for k in range(1, max_steps + 1):
        target = amplitude * np.sin(k * control_dt * frequency + phase) + offset
        # the motor: turn each joint at gain * (target - angle) rad/s, with at most 50 N m
        data.qvel[clock_dof] = gain * (target - data.qpos[hinge_qpos])
        for _ in range(steps):
            physics_step(model, data, int(impact_substeps), impact_depth, skin, int(flight), state)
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
