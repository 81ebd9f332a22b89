"""``DualArmCarryWaypoints-v0``: the carry through three goal poses in order, at rest at each
(:mod:`dualarm_env.envs.waypoints.task`). The env is the carry env with this task."""

from __future__ import annotations

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.waypoints.task import HORIZON, N_WAYPOINTS, WaypointsTask

__all__ = ["DualArmCarryWaypointsEnv", "WaypointsTask", "N_WAYPOINTS", "HORIZON"]


class DualArmCarryWaypointsEnv(DualArmCarryEnv):
    """:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` with :class:`WaypointsTask`: three
    waypoints, at rest at each in order; the goal in the observation is the current one, the next
    and the count left are appended last (eight entries). Registered with 500 steps (10 s)."""

    task_class = WaypointsTask
