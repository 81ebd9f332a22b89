"""``DualArmCarryDisturbance-v0``: the carry with seeded pushes on the bar
(:mod:`dualarm_env.envs.disturbance.task`). The env is the carry env with this task."""

from __future__ import annotations

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.disturbance.task import DisturbanceTask

__all__ = ["DualArmCarryDisturbanceEnv", "DisturbanceTask"]


class DualArmCarryDisturbanceEnv(DualArmCarryEnv):
    """:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` with :class:`DisturbanceTask`: two
    seeded wrench pushes on the bar (5-15 N, 0.1-0.5 N m, 0.1-0.5 s each) and one load that stays
    (5-10 N, 0.1-0.3 N m), each starting at U(0.1, 1.5) s into the episode, unobserved; success is
    at rest at the goal, as in the carry."""

    task_class = DisturbanceTask
