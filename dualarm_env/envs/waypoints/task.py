"""The waypoint carry (``DualArmCarryWaypoints-v0``): three goal poses, at rest at each in order.

What this task changes from the carry task (:class:`~dualarm_env.envs.carry.task.CarryTask`):

* **Waypoints.** :data:`N_WAYPOINTS` holdable poses of the preset's table, each at least
  ``min_goal_distance`` from the one before (the first from the start; at most 16 draws each).
  The env's goal is the current waypoint.
* **Reaching one.** The carry task's success rule (in tolerance with both grasps and at rest for
  ``rest_dwell``) at the current waypoint: the step pays the success bonus, and from the next
  step on the goal is the next waypoint (``info["waypoints_reached"]`` counts them). Success of
  the episode is reaching the last one; ``terminate_on_success`` ends the episode only then.
* **Observation** (appended last, :attr:`WaypointsTask.obs_fields`): the waypoint after the current
  one (position [m], quaternion; the current one again when it is the last) and how many
  waypoints follow the current one.
* **Horizon.** 500 control steps (10 s) by registration: three carries and their rests.

A plan made once for the first goal stops there: it fails unless it replans at each new goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dualarm_env.envs.carry.layout import ObsField
from dualarm_env.envs.carry.task import MAX_GOAL_DRAWS, CarryTask
from dualarm_env.envs.task import StepState

__all__ = ["WaypointsTask", "N_WAYPOINTS", "HORIZON"]

N_WAYPOINTS = 3
HORIZON = 500  # control steps, the registered TimeLimit


class WaypointsTask(CarryTask):
    """Carry the bar through three goal poses, at rest at each (see the module docstring)."""

    horizon = HORIZON

    obs_fields = (
        ObsField("next_waypoint_pos", 3, "m", -5.0, 5.0, "the waypoint after the current goal"),
        ObsField("next_waypoint_quat", 4, "", -1.0, 1.0, "its orientation (w, x, y, z)"),
        ObsField("waypoints_left", 1, "", 0.0, N_WAYPOINTS - 1, "waypoints after the current goal"),
    )

    def __init__(self, env: Any):
        super().__init__(env)
        self.waypoints = np.zeros((N_WAYPOINTS, 7))  # (position, quaternion) of each
        self.reached = 0
        self._advance = False

    def sample_poses(self, rng, T_start=None, q_start=None):
        T_start, q_start, T_goal = super().sample_poses(rng, T_start, q_start)
        poses, last = self.table[0], T_goal[:3, 3]
        for k in range(1, N_WAYPOINTS):  # the first is the goal (set at reset, it may be a reset option)
            for _ in range(MAX_GOAL_DRAWS):
                j = int(rng.integers(len(poses)))
                if np.linalg.norm(poses[j, :3] - last) >= self.min_goal_distance:
                    break
            self.waypoints[k], last = poses[j], poses[j, :3]
        return T_start, q_start, T_goal

    def reset(self) -> None:
        super().reset()
        pos, quat = self.env.goal_pose()  # the first waypoint, or a goal_pose reset option
        self.waypoints[0, :3], self.waypoints[0, 3:] = pos, quat
        self.reached = 0
        self._advance = False

    def before_observe(self) -> None:
        if self._advance:
            self._advance = False
            w = self.waypoints[self.reached]
            self.env.set_goal(w[:3], w[3:])

    def reward(self, s: StepState) -> tuple[float, dict[str, Any], bool]:
        reward, info, success = super().reward(s)
        if success and self.reached < N_WAYPOINTS - 1:  # an intermediate waypoint: on to the next
            self.reached += 1
            self.dwell = 0
            self._advance = True
            success = False
            info["is_success"] = False
        elif success:
            info["waypoints_reached"] = N_WAYPOINTS
            return reward, info, success
        info["waypoints_reached"] = self.reached
        return reward, info, success

    def observe(self, out: np.ndarray) -> None:
        k = min(self.reached + 1, N_WAYPOINTS - 1)
        out[:7] = self.waypoints[k]
        out[7] = N_WAYPOINTS - 1 - self.reached
