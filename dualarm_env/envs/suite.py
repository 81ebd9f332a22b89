"""The task suite: every registered dual-arm task, its env class, preset and horizon.

``import dualarm_env`` registers each id of :data:`TASK_SUITE` with Gymnasium; the benchmark's
``--task`` takes any of them. Plain data: importing it loads no simulator.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["SuiteTask", "TASK_SUITE"]


class SuiteTask(NamedTuple):
    """One registered task: its env class, the env preset it is made with
    (``dualarm_env/configs/env/<preset>.yaml``, None: the defaults) and its TimeLimit [steps]."""

    entry_point: str
    config: str | None
    max_episode_steps: int


_CARRY = "dualarm_env.envs.carry.env:DualArmCarryEnv"
#: The task suite: id -> :class:`SuiteTask`. Each task's distribution is in its preset's header
#: comment or its task module's docstring (docs/details.md, "Task suite").
TASK_SUITE = {
    "DualArmCarry-v0": SuiteTask(_CARRY, None, 250),
    "DualArmCarryHard-v0": SuiteTask(_CARRY, "hard", 250),
    "DualArmCarryHeavy-v0": SuiteTask(_CARRY, "heavy", 250),
    "DualArmCarryMovingGoal-v0": SuiteTask("dualarm_env.envs.moving_goal:DualArmCarryMovingGoalEnv", None, 250),
    "DualArmCarryWaypoints-v0": SuiteTask("dualarm_env.envs.waypoints:DualArmCarryWaypointsEnv", None, 500),
    "DualArmCarryObstacle-v0": SuiteTask("dualarm_env.envs.obstacle:DualArmCarryObstacleEnv", None, 500),
    "DualArmCarryDisturbance-v0": SuiteTask("dualarm_env.envs.disturbance:DualArmCarryDisturbanceEnv", None, 250),
}
