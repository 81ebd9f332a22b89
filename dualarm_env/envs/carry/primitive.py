"""The carry as a movement primitive: a policy picks the primitive's parameters once per carry.

The primitive (:class:`PrimitiveCarryPolicy`) carries the bar along the geodesic from its pose
at the first observation to the observed goal pose (position on the straight line, rotation by
slerp: :class:`~dualarm_env.planning.trajectory.PoseInterpolator`) with the time law
``s(t / T)`` of a :class:`~dualarm_env.planning.primitive.SplineTimeLaw`, and tracks it in
``object`` mode as the Cartesian quintic does: twist = reference twist + ``pose_gain`` (5 1/s)
times the pose error, over ``max_object_speed`` / ``max_object_angular_speed``, clipped to
[-1, 1]. After ``T`` it holds the goal pose. No planner picks ``T`` or the law: the
:func:`decode` of a 4-D action does,

    T = t_min + (a[0] + 1) / 2 (t_max - t_min)   [s]   (t_min 0.4 s, t_max 2.5 s)
    c = 0.5 + 0.5 a[1:4]                         the law's free control points, in [0, 1]

(``a = 0``: T = 1.45 s and c = (0.5, 0.5, 0.5), a law with 3.8 times the minimum-jerk RMS jerk;
the quintic is c = (0.094, 0.5, 0.906)). With every control point in [0, 1], s stays in [0, 1]
(a B-spline lies in the convex hull of its control points): the primitive never leaves the path.

``DualArmCarryPrimitive-v0`` (:class:`DualArmCarryPrimitiveEnv`) is the episodic task a learner
is trained on (the BBRL set-up of Otto et al. 2023: one decision per carry): ``reset`` is the
carry task's reset (same seeds, same observation); ``step(a)`` runs the primitive ``decode(a)`` in
an ``object``-mode carry env until the carry ends (success: at rest at the goal; a broken grasp;
a collision; the time limit: ``terminated=True``, the carry's time limit included, since the
episode's decisions are over) or the observed goal changes (the waypoint task's next waypoint,
``terminated=False``: the next step's primitive starts there, from rest), and returns the last
observation and the reward below. Reward of a step (a segment, from its first to its last
control step):

    reached:  1 - time_weight * segment time [s] - jerk_weight * (min(jerk_ratio, 6) - 1)
    failure: -1 - min(final_pos_error / 0.1 m, 1)

with ``time_weight`` 0.3 1/s and ``jerk_weight`` 0.3; ``jerk_ratio`` is the benchmark's
(:func:`dualarm_env.common.metrics.jerk_ratio` of both arms' simulated joint angles over the
segment): its RMS joint jerk over that of the minimum-jerk move between the same joint angles in
the same time, so a slow settle after T costs too. ``info``: ``is_success`` (the carry's: the
last goal reached), ``time_to_success`` [s] (the segment's time when it reached its goal, else
None), ``jerk_ratio`` (None below 4 samples), ``duration`` T [s], ``law_jerk_ratio`` (the
command's: the law's RMS jerk over the minimum-jerk law's), ``steps`` (the segment's control
steps), ``grasp_broken``, ``pos_error`` [m]. ``carry_id`` (default ``DualArmCarry-v0``) is the
carry task to wrap, any task of the suite whose goal holds still while the bar moves to it
(:data:`CARRY_IDS`: the default, hard, heavy, disturbance and waypoint tasks; one step per
carry, three on the waypoint task); the other keyword arguments go to it (its ``action_mode``
must be ``object``).

At evaluation, :func:`primitive_policy` turns a trained model into a per-step policy of the
ordinary ``DualArmCarry-v0`` (``object`` mode): the benchmark's episodes then measure it like any
other policy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_env.common.metrics import jerk_ratio
from dualarm_env.envs.carry.layout import OBS_GOAL_POSE
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.primitive import SplineTimeLaw

__all__ = [
    "ACTION_SIZE",
    "CARRY_IDS",
    "PRIMITIVE_ARGS",
    "PRIMITIVE_ID",
    "DualArmCarryPrimitiveEnv",
    "PrimitiveCarryPolicy",
    "decode",
    "primitive_policy",
]

#: The primitive's parameters: the duration and the three free control points of the law.
ACTION_SIZE = 4
#: The registered id of the episodic task.
PRIMITIVE_ID = "DualArmCarryPrimitive-v0"
#: The episodic env's own arguments (the rest go to the carry env); what a trained model's
#: per-step policy needs of them: :func:`primitive_policy`'s keywords.
PRIMITIVE_ARGS = ("time_weight", "jerk_weight", "pose_gain", "t_min", "t_max", "carry_id")
#: The carry tasks the primitive can wrap: those whose goal holds still while the bar moves to it.
CARRY_IDS = (
    "DualArmCarry-v0",
    "DualArmCarryHard-v0",
    "DualArmCarryHeavy-v0",
    "DualArmCarryDisturbance-v0",
    "DualArmCarryWaypoints-v0",
)
T_MIN, T_MAX = 0.4, 2.5  # [s]


def decode(a, t_min: float = T_MIN, t_max: float = T_MAX) -> tuple[float, SplineTimeLaw]:
    """The primitive ``(T [s], law)`` of an action ``a`` in [-1, 1]^4 (clipped; see the module docstring)."""
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (ACTION_SIZE,) or not np.all(np.isfinite(a)):
        raise InvalidInput(f"primitive action: expected {ACTION_SIZE} finite numbers, got {a!r}")
    a = np.clip(a, -1.0, 1.0)
    T = t_min + 0.5 * (a[0] + 1.0) * (t_max - t_min)
    return float(T), SplineTimeLaw(0.5 + 0.5 * a[1:])


class PrimitiveCarryPolicy(QuinticCartesianPolicy):
    """The primitive as a per-step policy of an ``object``-mode carry env.

    ``choose(obs) -> (T [s], law)`` is called on each episode's first observation and whenever
    the observed goal changes (the waypoint task's next waypoint); the plan is the geodesic from
    the bar's pose to the goal's with that duration and time law.
    """

    supported_modes: tuple[str, ...] = ("object",)

    def __init__(self, env, choose: Callable[[np.ndarray], tuple[float, SplineTimeLaw]], pose_gain: float = 5.0):
        super().__init__(env, pose_gain=pose_gain, replan_on_goal_change=True)
        self.choose = choose

    def plan(self, obs):
        plan = super().plan(obs)  # the geodesic to the goal (its speed-rule duration replaced)
        plan["T"], plan["law"] = self.choose(obs)
        return plan

    def _time_scaling(self, plan, t: float) -> tuple[float, float, float]:
        return plan["law"].at(plan["T"], t)


def primitive_policy(
    env, model, pose_gain: float = 5.0, t_min: float = T_MIN, t_max: float = T_MAX, **_: Any
) -> PrimitiveCarryPolicy:
    """A trained model of ``DualArmCarryPrimitive-v0`` (anything with SB3's ``predict`` on raw
    observations, e.g. :class:`dualarm_env.learning.loading.LoadedPolicy`) acting, deterministically,
    in the ``object``-mode carry ``env``; ``pose_gain``, ``t_min``, ``t_max``: those it was trained
    with (the reward's weights, also accepted, play no part here)."""

    def choose(obs: np.ndarray) -> tuple[float, SplineTimeLaw]:
        a, _ = model.predict(obs, deterministic=True)
        return decode(a, t_min, t_max)

    return PrimitiveCarryPolicy(env, choose, pose_gain=pose_gain)


class DualArmCarryPrimitiveEnv(gym.Env):
    """``DualArmCarryPrimitive-v0``: one step is one whole carry by the primitive (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        time_weight: float = 0.3,
        jerk_weight: float = 0.3,
        pose_gain: float = 5.0,
        t_min: float = T_MIN,
        t_max: float = T_MAX,
        carry_id: str = "DualArmCarry-v0",
        **env_kwargs: Any,
    ):
        def number(x) -> bool:
            return isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and bool(np.isfinite(x))

        for name, v in (("time_weight", time_weight), ("jerk_weight", jerk_weight), ("pose_gain", pose_gain)):
            if not (number(v) and v >= 0):
                raise InvalidInput(f"{name} must be a finite number >= 0, got {v!r}")
        if not (number(t_min) and number(t_max) and 0 < t_min < t_max):
            raise InvalidInput(f"t_min, t_max: expected 0 < t_min < t_max [s], got {t_min!r}, {t_max!r}")
        if env_kwargs.setdefault("action_mode", "object") != "object":
            raise InvalidInput(
                f"the primitive drives the bar: action_mode must be 'object', got {env_kwargs['action_mode']!r}"
            )
        self.time_weight, self.jerk_weight = float(time_weight), float(jerk_weight)
        self.t_min, self.t_max = float(t_min), float(t_max)
        if carry_id not in CARRY_IDS:
            raise InvalidInput(f"carry_id must be one of {', '.join(CARRY_IDS)}, got {carry_id!r}")
        self.carry = gym.make(carry_id, **env_kwargs)
        self.observation_space = self.carry.observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32)
        self._primitive: tuple[float, SplineTimeLaw] | None = None
        self.policy = PrimitiveCarryPolicy(self.carry, lambda obs: self._chosen(), pose_gain=pose_gain)
        self._obs: np.ndarray | None = None
        self._start = True

    def _chosen(self) -> tuple[float, SplineTimeLaw]:
        assert self._primitive is not None
        return self._primitive

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._obs, info = self.carry.reset(seed=seed, options=options)
        self._start = True
        return self._obs, info

    def step(self, action):
        if self._obs is None:
            raise InvalidInput(f"{PRIMITIVE_ID}: step() before reset() (or after the episode ended)")
        self._primitive = T, law = decode(action, self.t_min, self.t_max)
        obs, steps, info = self._obs, 0, {}
        goal = obs[OBS_GOAL_POSE].copy()
        data = self.carry.unwrapped.data  # type: ignore[attr-defined]
        q = [data.qpos[:12].copy()]
        terminated = truncated = False
        while True:
            a, _ = self.policy.predict(obs, episode_start=np.array([self._start]))
            self._start = False
            obs, _, terminated, truncated, info = self.carry.step(a)
            q.append(data.qpos[:12].copy())
            steps += 1
            if terminated or truncated or not np.array_equal(obs[OBS_GOAL_POSE], goal):
                break
        dt = float(self.carry.unwrapped.dt)  # type: ignore[attr-defined]
        ended = terminated or truncated
        reached = bool(info["is_success"]) or not ended  # the goal reached: the carry's end or a new goal
        ratio = jerk_ratio(np.asarray(q), dt) if len(q) >= 4 and not np.array_equal(q[0], q[-1]) else None
        if reached:
            jerk_term = min(ratio if ratio is not None else 1.0, 6.0) - 1.0
            reward = 1.0 - self.time_weight * steps * dt - self.jerk_weight * jerk_term
        else:
            reward = -1.0 - min(float(info["pos_error"]) / 0.1, 1.0)
        self._obs = None if ended else obs
        out = dict(
            is_success=bool(info["is_success"]),
            time_to_success=steps * dt if reached else None,
            jerk_ratio=ratio,
            duration=T,
            law_jerk_ratio=law.jerk_ratio(),
            steps=steps,
            grasp_broken=bool(info["grasp_broken"]),
            pos_error=float(info["pos_error"]),
        )
        return obs, float(reward), ended, False, out

    def close(self):
        self.carry.close()
