"""The carry task's goal reward terms and success tests, written once.

The env (:class:`~dualarm_env.envs.carry.task.CarryTask`, one step, Python floats) and the HER
view (:mod:`dualarm_env.views.goal_env`, batches of relabelled goals, numpy arrays) both call
these; each works on either.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["goal_terms", "in_tolerance", "at_rest"]


def in_tolerance(pos_error, rot_error, grasps_intact, pos_tol: float, rot_tol: float) -> Any:
    """Within ``pos_tol`` [m] and ``rot_tol`` [rad] of the goal with both grasps intact."""
    return (pos_error < pos_tol) & (rot_error < rot_tol) & grasps_intact


def at_rest(speed, angular_speed, rest_linear_speed: float, rest_angular_speed: float) -> Any:
    """The bar below both rest speeds ([m/s], [rad/s])."""
    return (speed < rest_linear_speed) & (angular_speed < rest_angular_speed)


def goal_terms(pos_error, rot_error, success, params) -> tuple[Any, Any, Any]:
    """``(reward_pos, reward_rot, reward_success)``: ``-pos_weight |p_goal - p_obj|``,
    ``-rot_weight angle`` and ``success_weight`` on success, from ``params`` (an ``EnvParams``)."""
    r_success: Any
    if isinstance(success, np.ndarray):
        r_success = np.where(success, params.success_weight, 0.0)
    else:
        r_success = params.success_weight if success else 0.0
    return -params.pos_weight * pos_error, -params.rot_weight * rot_error, r_success
