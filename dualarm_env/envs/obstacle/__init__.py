"""``DualArmCarryObstacle-v0``: the carry past a post that stands on the straight path
(:mod:`dualarm_env.envs.obstacle.task`). The env is the carry env with this task."""

from __future__ import annotations

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.obstacle.task import HORIZON, POST_HALF, ObstacleTask

__all__ = ["DualArmCarryObstacleEnv", "ObstacleTask", "POST_HALF", "HORIZON"]


class DualArmCarryObstacleEnv(DualArmCarryEnv):
    """:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` with :class:`ObstacleTask`: a post of
    half sizes (1, 4, 15) cm under the middle of the straight path from start to goal, its top
    0.8 cm above the bar's bottom there; touching it ends the episode as a collision. One
    observation entry more (the post's top centre, 3 values, appended last). 500 steps (10 s)."""

    task_class = ObstacleTask
