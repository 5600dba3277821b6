"""Replay rem2d-mj creature files with plain MuJoCo and print their fitness, one line per file.

Needs only ``mujoco`` and ``numpy``: a creature file holds the model as it was simulated and, as
custom numeric data, the episode's rules, the impact rule and each joint's sine controller
(``rem2d_mj/creature_file.py`` describes them). Open-loop controllers only (the paper's).

    python replay_mjcf.py best.xml [more.xml ...]
"""

import sys

import mujoco
import numpy as np

STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def physics_step(model, data, substeps, depth, state):
    """One physics step with the impact rule (rem2d_mj/impacts.py): a step after which a contact is
    more than ``depth`` below its margin is taken again from its start as ``substeps`` sub-steps.
    Returns whether it was."""
    mujoco.mj_getState(model, data, state, STATE)
    mujoco.mj_step(model, data)
    if substeps <= 1:
        return False
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)  # the contacts at the new positions
    n = data.ncon
    if n and np.any(data.contact.dist[:n] < data.contact.includemargin[:n] - depth):
        mujoco.mj_setState(model, data, state, STATE)
        h = model.opt.timestep
        model.opt.timestep = h / substeps
        mujoco.mj_step(model, data, substeps)
        model.opt.timestep = h
        return True
    return False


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
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    root_x = model.jnt_qposadr[model.joint("root_x").id]  # the root's x slide, found by its name

    wall, fitness = 0.0, 0.0
    for k in range(1, max_steps + 1):
        target = amplitude * np.sin(k * control_dt * frequency + phase) + offset
        # the motor: turn each joint at gain * (target - angle) rad/s, with at most 50 N m
        data.qvel[clock_dof] = gain * (target - data.qpos[hinge_qpos])
        for _ in range(steps):
            physics_step(model, data, int(impact_substeps), impact_depth, state)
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
