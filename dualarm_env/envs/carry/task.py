"""The carry task (``DualArmCarry-v0``): bring the bar to a goal pose and hold it there at rest.

What this task defines on the seam of :mod:`dualarm_env.envs.task` (the env's docstring,
Rewards, Starting State and Episode End, is its specification):

* start and goal: drawn uniformly from the preset's table of holdable poses
  (:mod:`dualarm_env.envs.carry.tasks`), the goal redrawn (at most 16 times) while within the
  preset's ``min_goal_distance`` of the start;
* reward: the goal terms (:mod:`dualarm_env.envs.carry.reward`) and the transition terms
  (action rate, joint jerk, internal force, drop, collision, command jerk);
* success: in tolerance with both grasps, and at rest for ``rest_dwell`` consecutive steps
  (``success_criterion="rest"``) or in tolerance (``"pass_through"``);
* no observation entries of its own (the goal is in the env's shared observation).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dualarm_env.envs.carry.checks import pose_from_7
from dualarm_env.envs.carry.reward import at_rest, goal_terms, in_tolerance
from dualarm_env.envs.carry.tasks import TASK_PRESETS, pose_table
from dualarm_env.envs.task import StepState, Task

__all__ = ["CarryTask", "MAX_GOAL_DRAWS"]

MAX_GOAL_DRAWS = 16  # redraws of a goal closer than min_goal_distance to the start


class CarryTask(Task):
    """Carry the bar to the goal pose; success at rest (see the module docstring)."""

    def __init__(self, env: Any):
        super().__init__(env)
        p = env.params
        self.table = pose_table(p.task)  # (pose (N, 7), q (N, 12))
        self.min_goal_distance = float(TASK_PRESETS[p.task]["min_goal_distance"])
        self.rot_tol = math.radians(p.success_rot_tol_deg)
        self.rest_criterion = p.success_criterion == "rest"
        self.dwell = 0  # consecutive control steps in tolerance and at rest
        #: whether the goal is where the episode ends (a task with a moving goal or several goals
        #: clears it while the goal may still change; no dwell counts then)
        self.goal_final = True

    def sample_poses(self, rng, T_start=None, q_start=None):
        poses, qs = self.table
        if T_start is None:
            i = int(rng.integers(len(poses)))
            T_start, q_start = pose_from_7("start", poses[i]), qs[i].copy()
        for _ in range(MAX_GOAL_DRAWS):
            j = int(rng.integers(len(poses)))
            if np.linalg.norm(poses[j, :3] - T_start[:3, 3]) >= self.min_goal_distance:
                break
        return T_start, q_start, pose_from_7("goal", poses[j])

    def reset(self) -> None:
        self.dwell = 0

    def reward(self, s: StepState) -> tuple[float, dict[str, Any], bool]:
        p, env = self.env.params, self.env
        in_tol = in_tolerance(s.pos_error, s.rot_error, s.both_grasps, p.success_pos_tol, self.rot_tol)
        ready = in_tol and self.goal_final
        if ready and at_rest(s.object_speed, s.object_angular_speed, p.rest_linear_speed, p.rest_angular_speed):
            self.dwell += 1
        else:
            self.dwell = 0
        success = ready and (self.dwell >= env.dwell_steps or not self.rest_criterion)
        # mean squared jerk of the 12 joints (third differences need 3 steps of history)
        jerk_term = -p.joint_jerk_weight * s.joint_jerk_sq / 12.0 if s.elapsed >= 3 else 0.0
        r_pos, r_rot, r_success = goal_terms(s.pos_error, s.rot_error, success, p)
        r_rate = -p.action_rate_weight * s.action_rate_sq
        r_force = -p.internal_force_weight * abs(s.internal_force)
        r_drop = -p.drop_weight if s.broke else 0.0
        r_collision = -p.collision_weight if s.n_collisions else 0.0
        r_cmd_jerk = -p.command_jerk_weight * s.command_jerk
        reward = r_pos + r_rot + r_success + r_rate + jerk_term + r_force + r_drop + r_collision + r_cmd_jerk
        info = {
            "reward_pos": r_pos,
            "reward_rot": r_rot,
            "reward_success": r_success,
            "reward_action_rate": r_rate,
            "reward_joint_jerk": jerk_term,
            "reward_internal_force": r_force,
            "reward_drop": r_drop,
            "reward_collision": r_collision,
            "reward_command_jerk": r_cmd_jerk,
            "is_success": success,
            "in_tolerance": in_tol,
            "dwell": self.dwell * env.dt,
        }
        return reward, info, success
