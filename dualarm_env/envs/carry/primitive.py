"""The carry as a movement primitive: a policy picks the primitive's parameters once per carry.

The primitive (:class:`PrimitiveCarryPolicy`) carries the bar from its pose at the first
observation to the observed goal pose along the geodesic (position on the straight line,
rotation by slerp: :class:`~dualarm_env.planning.trajectory.PoseInterpolator`), optionally bent by
a detour, with the time law ``s(t / T)`` of a
:class:`~dualarm_env.planning.primitive.SplineTimeLaw`, and tracks it in ``object`` mode as the
Cartesian quintic does: twist = reference twist + ``pose_gain`` (5 1/s) times the pose error,
over ``max_object_speed`` / ``max_object_angular_speed``, clipped to [-1, 1]. After ``T`` it
holds the goal pose. No planner picks ``T``, the law or the detour: the :func:`decode` of the
action does,

    T = t_min + (a[0] + 1) / 2 (t_max - t_min)   [s]   (t_min 0.4 s, t_max 2.5 s)
    c = 0.5 + 0.5 a[1:4]                         the law's free control points, in [0, 1]
    d = detour_max a[4:7]                        [m] the detour's offset (world frame; detour_max 0.1 m)
    w = 0.1 + 0.2 (a[7] + 1)                     the detour's ramp width, in [0.1, 0.5] of the path

(``a = 0``: T = 1.45 s and c = (0.5, 0.5, 0.5), a law with 3.8 times the minimum-jerk RMS jerk;
the quintic is c = (0.094, 0.5, 0.906); no detour, the straight line). With every control point
in [0, 1], s stays in [0, 1] (a B-spline lies in the convex hull of its control points).

Two forms beyond the straight carry, for the tasks where it cannot succeed:

* ``detour=True`` (action 8-D, :func:`action_size`): the reference position is
  ``p(s) = line(s) + plateau(s, w) d``, the line displaced by ``d`` over the middle of the path
  (:func:`~dualarm_env.planning.primitive.plateau`: 0 at both ends, up to 1 over the first
  fraction ``w`` of the path by the quintic smoothstep, level, down over the last ``w``), with
  reference velocity ``(line'(s) + plateau'(s) d) ds/dt``. The obstacle task's post is passed by
  lifting the bar over it (``d`` up), as its via-point planner does, without stopping at the via
  points.
* ``follow_goal=True``: the path's end is the goal observed at each control step, not the goal at
  the start (goal adaptation, as in dynamic movement primitives, Ijspeert et al. 2013): reference
  pose ``(p0 + s (g(t) - p0), slerp(q0, q_g(t), s))``, reference twist the path's plus ``s`` times
  the goal's own twist where the task observes it (the moving-goal task's ``goal_lin_vel``,
  ``goal_ang_vel``; the angular part is exact when the two rotations share an axis, the pose
  feedback takes up the rest). One decision per episode: the moving goal is followed, not replanned.

``DualArmCarryPrimitive-v0`` (:class:`DualArmCarryPrimitiveEnv`) is the episodic task a learner
is trained on (the BBRL set-up of Otto et al. 2023: one decision per carry): ``reset`` is the
carry task's reset (same seeds, same observation); ``step(a)`` runs the primitive ``decode(a)`` in
an ``object``-mode carry env until the carry ends (success: at rest at the goal; a broken grasp;
a collision; the time limit: ``terminated=True``, the carry's time limit included, since the
episode's decisions are over) or, without ``follow_goal``, the observed goal changes (the
waypoint task's next waypoint, ``terminated=False``: the next step's primitive starts there, from
rest), and returns the last observation and the reward below. Reward of a step (a segment, from
its first to its last control step):

    reached:  1 - time_weight * segment time [s] - jerk_weight * (min(jerk_ratio, 6) - 1)
    failure:  failure_reward - min(final_pos_error / 0.1 m, 1)

with ``time_weight`` 0.3 1/s, ``jerk_weight`` 0.3 and ``failure_reward`` -1. With
``jerk_log=True`` the jerk term is ``jerk_weight * ln(jerk_ratio)`` instead, not capped (the same
near a ratio of 1; a detour's ratios run to the hundreds, where the capped term no longer
tells one from another). On a long carry ``failure_reward`` must lie below every success's
reward (with the defaults a success slower than 2 s can score below a collision): the
obstacle and moving-goal trainings use -5. ``jerk_ratio`` is the benchmark's
(:func:`dualarm_env.common.metrics.jerk_ratio` of both arms' simulated joint angles over the
segment): its RMS joint jerk over that of the minimum-jerk move between the same joint angles in
the same time, so a slow settle after T costs too. ``info``: ``is_success`` (the carry's: the
last goal reached), ``time_to_success`` [s] (the segment's time when it reached its goal, else
None), ``jerk_ratio`` (None below 4 samples), ``duration`` T [s], ``law_jerk_ratio`` (the
command's: the law's RMS jerk over the minimum-jerk law's), ``steps`` (the segment's control
steps), ``grasp_broken``, ``collisions`` (the carry's ``collision_count``), ``pos_error`` [m]. ``carry_id`` (default ``DualArmCarry-v0``) is the
carry task to wrap, any task of the suite (:data:`CARRY_IDS`; the moving-goal task only with
``follow_goal=True``, since its goal changes at every step while it moves; one step per carry,
three on the waypoint task without ``follow_goal``); the other keyword arguments go to it (its
``action_mode`` must be ``object``).

At evaluation, :func:`primitive_policy` turns a trained model into a per-step policy of the
ordinary carry env (``object`` mode): the benchmark's episodes then measure it like any other policy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from dualarm_env.common.metrics import jerk_ratio
from dualarm_env.common.transforms import quat_conj, quat_log, quat_mul
from dualarm_env.envs.carry.layout import OBS, OBS_GOAL_POSE
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy, task_obs_slices
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.primitive import SplineTimeLaw, plateau
from dualarm_env.planning.trajectory import PoseInterpolator

__all__ = [
    "ACTION_SIZE",
    "DETOUR_ACTION_SIZE",
    "CARRY_IDS",
    "DETOUR_MAX",
    "PRIMITIVE_ARGS",
    "PRIMITIVE_ID",
    "DualArmCarryPrimitiveEnv",
    "Primitive",
    "PrimitiveCarryPolicy",
    "action_size",
    "decode",
    "primitive_policy",
]

#: The primitive's parameters: the duration and the three free control points of the law.
ACTION_SIZE = 4
#: With ``detour=True``: and the detour's offset (3) and ramp width (1).
DETOUR_ACTION_SIZE = 8
#: The registered id of the episodic task.
PRIMITIVE_ID = "DualArmCarryPrimitive-v0"
#: The episodic env's own arguments (the rest go to the carry env); what a trained model's
#: per-step policy needs of them: :func:`primitive_policy`'s keywords.
PRIMITIVE_ARGS = (
    "time_weight",
    "jerk_weight",
    "jerk_log",
    "failure_reward",
    "pose_gain",
    "t_min",
    "t_max",
    "carry_id",
    "detour",
    "detour_max",
    "follow_goal",
)
#: The carry tasks the primitive can wrap (the moving-goal task with ``follow_goal=True`` only).
CARRY_IDS = (
    "DualArmCarry-v0",
    "DualArmCarryHard-v0",
    "DualArmCarryHeavy-v0",
    "DualArmCarryDisturbance-v0",
    "DualArmCarryWaypoints-v0",
    "DualArmCarryObstacle-v0",
    "DualArmCarryMovingGoal-v0",
)
_MOVING_GOAL = "DualArmCarryMovingGoal-v0"
T_MIN, T_MAX = 0.4, 2.5  # [s]
DETOUR_MAX = 0.1  # [m] the detour offset's largest component
WIDTH_RANGE = (0.1, 0.5)  # the detour's ramp width, a fraction of the path


class Primitive(NamedTuple):
    """One primitive: duration ``T`` [s], time law, detour offset ``offset`` (3,) [m] or None
    (the straight line) and the detour's ramp ``width`` (a fraction of the path)."""

    T: float
    law: SplineTimeLaw
    offset: np.ndarray | None = None
    width: float = 0.5


def action_size(detour: bool = False) -> int:
    """The primitive's action size: 4, or 8 with a detour."""
    return DETOUR_ACTION_SIZE if detour else ACTION_SIZE


def decode(
    a, t_min: float = T_MIN, t_max: float = T_MAX, detour: bool = False, detour_max: float = DETOUR_MAX
) -> Primitive:
    """The :class:`Primitive` of an action ``a`` in [-1, 1]^4 (or ^8 with ``detour``; clipped; see
    the module docstring)."""
    n = action_size(detour)
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InvalidInput(f"primitive action: expected {n} finite numbers, got {a!r}")
    a = np.clip(a, -1.0, 1.0)
    T = t_min + 0.5 * (a[0] + 1.0) * (t_max - t_min)
    law = SplineTimeLaw(0.5 + 0.5 * a[1:4])
    if not detour:
        return Primitive(float(T), law)
    lo, hi = WIDTH_RANGE
    return Primitive(float(T), law, detour_max * a[4:7], float(lo + 0.5 * (a[7] + 1.0) * (hi - lo)))


class PrimitiveCarryPolicy(QuinticCartesianPolicy):
    """The primitive as a per-step policy of an ``object``-mode carry env.

    ``choose(obs) -> Primitive`` (or ``(T [s], law)``) is called on each episode's first
    observation and, without ``follow_goal``, whenever the observed goal changes (the waypoint
    task's next waypoint); the plan runs from the bar's pose to the goal's with that duration,
    time law and detour; with ``follow_goal`` its end is the goal observed at each step.
    """

    supported_modes: tuple[str, ...] = ("object",)

    def __init__(
        self,
        env,
        choose: Callable[[np.ndarray], Primitive | tuple],
        pose_gain: float = 5.0,
        follow_goal: bool = False,
    ):
        if not isinstance(follow_goal, (bool, np.bool_)):
            raise InvalidInput(f"follow_goal must be True or False, got {follow_goal!r}")
        super().__init__(env, pose_gain=pose_gain, replan_on_goal_change=not follow_goal)
        self.choose = choose
        self.follow_goal = bool(follow_goal)
        task = task_obs_slices(env)
        self._goal_twist = (task["goal_lin_vel"], task["goal_ang_vel"]) if "goal_lin_vel" in task else None

    def plan(self, obs):
        plan = super().plan(obs)  # the geodesic to the goal (its speed-rule duration replaced)
        prim = Primitive(*self.choose(obs))
        plan["T"], plan["law"], plan["prim"] = prim.T, prim.law, prim
        return plan

    def _time_scaling(self, plan, t: float) -> tuple[float, float, float]:
        return plan["law"].at(plan["T"], t)

    def _object_twist(self, obs, plan, t) -> np.ndarray:
        prim: Primitive = plan["prim"]
        if prim.offset is None and not self.follow_goal:
            return super()._object_twist(obs, plan, t)  # the straight carry to a fixed goal
        s, sd, _ = prim.law.at(prim.T, min(max(t, 0.0), prim.T))
        interp = plan["interp"]
        if self.follow_goal:
            interp = PoseInterpolator(interp.p0, interp.quat0, obs[OBS["goal_pos"]], obs[OBS["goal_quat"]])
        ref = interp(s, sd)
        pos, lin, ang = ref.pos, ref.lin_vel, ref.ang_vel
        if self.follow_goal and self._goal_twist is not None:
            lin, ang = lin + s * obs[self._goal_twist[0]], ang + s * obs[self._goal_twist[1]]
        if prim.offset is not None:
            b, db, _ = plateau(s, prim.width)
            pos, lin = pos + b * prim.offset, lin + (db * sd) * prim.offset
        p, q = obs[OBS["object_pos"]], obs[OBS["object_quat"]]
        rot_err = quat_log(quat_mul(ref.quat, quat_conj(q / np.linalg.norm(q))))  # world-frame rotation vector
        return np.concatenate([lin + self.pose_gain * (pos - p), ang + self.pose_gain * rot_err])


def primitive_policy(
    env,
    model,
    pose_gain: float = 5.0,
    t_min: float = T_MIN,
    t_max: float = T_MAX,
    detour: bool = False,
    detour_max: float = DETOUR_MAX,
    follow_goal: bool = False,
    **_: Any,
) -> PrimitiveCarryPolicy:
    """A trained model of ``DualArmCarryPrimitive-v0`` (anything with SB3's ``predict`` on raw
    observations, e.g. :class:`dualarm_env.learning.loading.LoadedPolicy`) acting, deterministically,
    in the ``object``-mode carry ``env``; ``pose_gain``, ``t_min``, ``t_max``, ``detour``,
    ``detour_max``, ``follow_goal``: those it was trained with (the reward's weights and the
    carry id, also accepted, play no part here)."""

    def choose(obs: np.ndarray) -> Primitive:
        a, _ = model.predict(obs, deterministic=True)
        return decode(a, t_min, t_max, detour, detour_max)

    return PrimitiveCarryPolicy(env, choose, pose_gain=pose_gain, follow_goal=follow_goal)


class DualArmCarryPrimitiveEnv(gym.Env):
    """``DualArmCarryPrimitive-v0``: one step is one whole carry by the primitive (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        time_weight: float = 0.3,
        jerk_weight: float = 0.3,
        jerk_log: bool = False,
        failure_reward: float = -1.0,
        pose_gain: float = 5.0,
        t_min: float = T_MIN,
        t_max: float = T_MAX,
        carry_id: str = "DualArmCarry-v0",
        detour: bool = False,
        detour_max: float = DETOUR_MAX,
        follow_goal: bool = False,
        **env_kwargs: Any,
    ):
        def number(x) -> bool:
            return isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and bool(np.isfinite(x))

        for name, v in (("time_weight", time_weight), ("jerk_weight", jerk_weight), ("pose_gain", pose_gain)):
            if not (number(v) and v >= 0):
                raise InvalidInput(f"{name} must be a finite number >= 0, got {v!r}")
        if not number(failure_reward):
            raise InvalidInput(f"failure_reward must be a finite number, got {failure_reward!r}")
        if not (number(detour_max) and 0 < detour_max <= 0.3):
            raise InvalidInput(f"detour_max must be a number in (0, 0.3] [m], got {detour_max!r}")
        for name, v in (("detour", detour), ("follow_goal", follow_goal), ("jerk_log", jerk_log)):
            if not isinstance(v, (bool, np.bool_)):
                raise InvalidInput(f"{name} must be True or False, got {v!r}")
        if not (number(t_min) and number(t_max) and 0 < t_min < t_max):
            raise InvalidInput(f"t_min, t_max: expected 0 < t_min < t_max [s], got {t_min!r}, {t_max!r}")
        if env_kwargs.setdefault("action_mode", "object") != "object":
            raise InvalidInput(
                f"the primitive drives the bar: action_mode must be 'object', got {env_kwargs['action_mode']!r}"
            )
        self.time_weight, self.jerk_weight = float(time_weight), float(jerk_weight)
        self.jerk_log, self.failure_reward = bool(jerk_log), float(failure_reward)
        self.t_min, self.t_max = float(t_min), float(t_max)
        if carry_id not in CARRY_IDS:
            raise InvalidInput(f"carry_id must be one of {', '.join(CARRY_IDS)}, got {carry_id!r}")
        if carry_id == _MOVING_GOAL and not follow_goal:
            raise InvalidInput(
                f"on {_MOVING_GOAL} the goal changes at every step while it moves: the primitive must follow "
                "it (follow_goal=True)"
            )
        self.detour, self.detour_max, self.follow_goal = bool(detour), float(detour_max), bool(follow_goal)
        self.carry = gym.make(carry_id, **env_kwargs)
        self.observation_space = self.carry.observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (action_size(self.detour),), np.float32)
        self._primitive: Primitive | None = None
        self.policy = PrimitiveCarryPolicy(
            self.carry, lambda obs: self._chosen(), pose_gain=pose_gain, follow_goal=self.follow_goal
        )
        self._obs: np.ndarray | None = None
        self._start = True

    def _chosen(self) -> Primitive:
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
        self._primitive = prim = decode(action, self.t_min, self.t_max, self.detour, self.detour_max)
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
            if terminated or truncated or (not self.follow_goal and not np.array_equal(obs[OBS_GOAL_POSE], goal)):
                break
        dt = float(self.carry.unwrapped.dt)  # type: ignore[attr-defined]
        ended = terminated or truncated
        reached = bool(info["is_success"]) or not ended  # the goal reached: the carry's end or a new goal
        ratio = jerk_ratio(np.asarray(q), dt) if len(q) >= 4 and not np.array_equal(q[0], q[-1]) else None
        if reached:
            r = ratio if ratio is not None else 1.0
            jerk_term = float(np.log(max(r, 1e-6))) if self.jerk_log else min(r, 6.0) - 1.0
            reward = 1.0 - self.time_weight * steps * dt - self.jerk_weight * jerk_term
        else:
            reward = self.failure_reward - min(float(info["pos_error"]) / 0.1, 1.0)
        self._obs = None if ended else obs
        out = dict(
            is_success=bool(info["is_success"]),
            time_to_success=steps * dt if reached else None,
            jerk_ratio=ratio,
            duration=prim.T,
            law_jerk_ratio=prim.law.jerk_ratio(),
            steps=steps,
            grasp_broken=bool(info["grasp_broken"]),
            collisions=int(info["collision_count"]),
            pos_error=float(info["pos_error"]),
        )
        return obs, float(reward), ended, False, out

    def close(self):
        self.carry.close()
