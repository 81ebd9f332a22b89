"""The moving-goal carry (``DualArmCarryMovingGoal-v0``): the goal moves once during the episode.

What this task changes from the carry task (:class:`~dualarm_env.envs.carry.task.CarryTask`):

* **Goal motion.** The episode's first goal ``A`` is drawn as in the carry task (a holdable pose
  of the preset's table, at least ``min_goal_distance`` from the start). At reset the task also
  draws a second holdable pose ``B`` of the same table, at least ``min_goal_distance`` from ``A``
  (at most 16 draws), a start time ``t_move ~ U(MOVE_START)`` [s] and moves the goal from ``A``
  to ``B`` over :data:`MOVE_DURATION` [s]: straight line in position, slerp in orientation,
  timed by the quintic scaling (rest to rest, :func:`~dualarm_env.planning.trajectory.quintic_time_scaling`).
  The goal is set after each step's physics, so the observation, goal errors and reward of a
  step all see the goal of that step's end time. Only ``B`` need be holdable; the poses between
  are on the way.
* **Success.** At rest at ``B``, after the goal has stopped: no dwell counts while it moves.
* **Observation** (appended last, :attr:`MovingGoalTask.obs_fields`): the goal's linear velocity
  [m/s] and angular velocity [rad/s] (world frame) and the time until it stops [s] (0 once it has).

A plan made at the start for the first goal ends at ``A``: it fails unless it replans.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dualarm_env.envs.carry.layout import ObsField
from dualarm_env.envs.carry.task import MAX_GOAL_DRAWS, CarryTask
from dualarm_env.planning.trajectory import PoseInterpolator, quintic_time_scaling

__all__ = ["MovingGoalTask", "MOVE_START", "MOVE_DURATION"]

MOVE_START = (0.4, 1.2)  # [s] the goal starts to move at a time uniform in this range
MOVE_DURATION = 1.5  # [s] from A to B


class MovingGoalTask(CarryTask):
    """Carry the bar to a goal that moves once, from ``A`` to ``B`` (see the module docstring)."""

    obs_fields = (
        ObsField("goal_lin_vel", 3, "m/s", -1.0, 1.0, "the goal's linear velocity (world frame)"),
        ObsField("goal_ang_vel", 3, "rad/s", -5.0, 5.0, "the goal's angular velocity (world frame)"),
        ObsField("goal_time_left", 1, "s", 0.0, MOVE_START[1] + MOVE_DURATION, "time until the goal stops"),
    )

    def __init__(self, env: Any):
        super().__init__(env)
        self.path: PoseInterpolator | None = None
        self.t_move = 0.0
        self._vel = np.zeros(6)  # the goal's twist now
        self._left = 0.0

    def reset(self) -> None:
        super().reset()
        env = self.env
        rng = env.np_random
        poses = self.table[0]
        a_pos, a_quat = env.goal_pose()
        for _ in range(MAX_GOAL_DRAWS):
            j = int(rng.integers(len(poses)))
            if np.linalg.norm(poses[j, :3] - a_pos) >= self.min_goal_distance:
                break
        self.path = PoseInterpolator(a_pos, a_quat, poses[j, :3], poses[j, 3:])
        self.t_move = float(rng.uniform(*MOVE_START))
        self.goal_final = False
        self._vel[:] = 0.0
        self._left = self.t_move + MOVE_DURATION

    def before_observe(self) -> None:
        if self.goal_final:
            return
        assert self.path is not None
        t = self.env.elapsed_steps * self.env.dt - self.t_move
        s, sd, _ = quintic_time_scaling(MOVE_DURATION, min(max(t, 0.0), MOVE_DURATION))
        if t > 0.0:
            g = self.path(s, sd)
            self.env.set_goal(g.pos, g.quat)
            self._vel[:3], self._vel[3:] = g.lin_vel, g.ang_vel
        self._left = max(MOVE_DURATION - t, 0.0)
        if t >= MOVE_DURATION:
            self.goal_final = True
            self._vel[:] = 0.0

    def observe(self, out: np.ndarray) -> None:
        out[:6] = self._vel
        out[6] = self._left

    @property
    def final_goal(self) -> tuple[np.ndarray, np.ndarray]:
        """``B``: the goal's position [m] (3,) and quaternion (4,) once it has stopped."""
        assert self.path is not None
        return self.path.p1.copy(), self.path.quat1.copy()
