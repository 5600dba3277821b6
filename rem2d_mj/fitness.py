"""From a trajectory to a fitness: how far right the root got, as the original scores it.

The fitness is the root's x at the last control step before the wall of death passed it (a
motionless creature scores about 5.0, its start x). A root that runs past ``bonus_x`` (100 m) gets
a time bonus below 1: ``x + (max_steps - i) / max_steps`` with ``i`` the 0-based step index, as in
the original. An evaluation that ended in numerical trouble gets ``FAILURE_FITNESS``.
"""

from __future__ import annotations

from rem2d_mj.simulation import SimConfig, Trajectory

__all__ = ["FAILURE_FITNESS", "fitness"]

FAILURE_FITNESS = 0.0  # below any creature that stays ahead of the wall (the wall starts at 0)


def fitness(trajectory: Trajectory, config: SimConfig = SimConfig()) -> float:
    """The fitness of ``trajectory``."""
    if trajectory.flags:
        return FAILURE_FITNESS
    xs = trajectory.root_x
    if trajectory.caught:
        xs = xs[:-1]  # the step at whose end the wall had passed does not count
    positive = xs[xs > 0.0]
    if len(positive) == 0:
        return FAILURE_FITNESS
    last = float(positive[-1])
    if not trajectory.caught and last > config.bonus_x:
        i = trajectory.steps - 1
        return last + (config.max_steps - i) / config.max_steps
    return last
