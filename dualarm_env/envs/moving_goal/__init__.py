"""``DualArmCarryMovingGoal-v0``: the carry with a goal that moves once during the episode
(:mod:`dualarm_env.envs.moving_goal.task`). The env is the carry env with this task."""

from __future__ import annotations

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.moving_goal.task import MOVE_DURATION, MOVE_START, MovingGoalTask

__all__ = ["DualArmCarryMovingGoalEnv", "MovingGoalTask", "MOVE_START", "MOVE_DURATION"]


class DualArmCarryMovingGoalEnv(DualArmCarryEnv):
    """:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` with :class:`MovingGoalTask`: the goal
    moves once, from a first pose to a second over 1.5 s, starting 0.4-1.2 s into the episode;
    success is at rest at the second pose after the goal stops. Three observation entries more
    (the goal's linear and angular velocity and the time until it stops, appended last)."""

    task_class = MovingGoalTask
