"""Residual action parametrisation: the agent's action corrects a scripted quintic carry.

With ``residual_base="cartesian"`` (or ``"joint"``, ``"via"``) the env holds the scripted planner of
:mod:`dualarm_env.envs.carry.scripted` (:class:`~dualarm_env.envs.carry.scripted.QuinticCartesianPolicy`,
:class:`~dualarm_env.envs.carry.scripted.QuinticJointPolicy` or
:class:`~dualarm_env.envs.carry.scripted.ViaPointCartesianPolicy`, with ``duration_scale=residual_duration_scale``).
At reset it plans from the observation the agent gets (``via``: again from the observation
whenever the observed goal changes, the time since that plan its clock, and through the task's
via points, the obstacle's detour); each step the command that reaches the projection is

    u_t = clip(b_t + residual_scale * c_t, -1, 1)

where ``b_t`` is the planner's action at the time since reset for the latest observation and
``c_t`` the agent's (low-passed, when ``action_smoothing`` > 0) action. ``b_t`` and the plan's
phase ``min(t / T_plan, 1)`` are appended to the observation (``layout.RESIDUAL_FIELDS``), so
what the agent acts on determines the whole command: the policy stays Markov. A zero action
gives the scripted carry itself (the test holds the two together), so what a residual policy
adds is what was learned.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.envs.carry.layout import OBS_GOAL_POSE, residual_slices
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy, QuinticJointPolicy, ViaPointCartesianPolicy

__all__ = ["ResidualBase", "BASE_POLICIES"]

BASE_POLICIES = {"cartesian": QuinticCartesianPolicy, "joint": QuinticJointPolicy, "via": ViaPointCartesianPolicy}


class ResidualBase:
    """The scripted carry under a residual action: plans at reset, writes its action into obs."""

    def __init__(self, env, base: str, scale: float, duration_scale: float, n_act: int):
        self.policy = BASE_POLICIES[base](env, duration_scale=duration_scale)
        self.scale = float(scale)
        sl = residual_slices(n_act)
        self._base_sl, self._phase_i = sl["base_action"], sl["plan_phase"].start
        self.base = np.zeros(n_act)  # b_t: the planner's action for the next step
        self._plan: dict = {}
        self._replans = self.policy.replan_on_goal_change
        self._t0, self._goal = 0.0, np.zeros(len(OBS_GOAL_POSE))  # the current plan's start [s] and goal

    def start(self, obs: np.ndarray) -> None:
        """Plan for the episode that starts at ``obs`` and fill its residual fields."""
        self._plan, self._t0, self._goal = self.policy.plan(obs.astype(np.float64)), 0.0, obs[OBS_GOAL_POSE].copy()
        self.observe(obs, 0.0)

    def observe(self, obs: np.ndarray, t: float) -> None:
        """The planner's next action for ``obs`` at ``t`` [s] since reset, into ``obs`` (in place)."""
        if self._replans and not np.array_equal(obs[OBS_GOAL_POSE], self._goal):  # a new goal: a new plan from here
            self._plan, self._t0, self._goal = self.policy.plan(obs.astype(np.float64)), t, obs[OBS_GOAL_POSE].copy()
        b = self.policy.act(obs.astype(np.float64), self._plan, t - self._t0)
        np.clip(b, -1.0, 1.0, out=self.base)
        obs[self._base_sl] = self.base
        obs[self._phase_i] = min((t - self._t0) / self._plan["T"], 1.0)

    def command(self, c: np.ndarray) -> np.ndarray:
        """``clip(b_t + scale * c_t, -1, 1)``: what the projection receives."""
        return np.clip(self.base + self.scale * c, -1.0, 1.0)

    @property
    def duration(self) -> float:
        """The current plan's duration [s]."""
        return float(self._plan["T"])
