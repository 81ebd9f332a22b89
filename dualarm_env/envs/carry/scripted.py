"""Scripted quintic-trajectory baselines for ``DualArmCarry-v0``, with SB3's ``predict`` interface.

Both policies read only the observation (through the named layout :data:`dualarm_env.envs.carry.layout.OBS`), plan when an
episode starts (``episode_start`` true, or the observation's elapsed-time entry is 0) and then
track their plan with feed-forward plus proportional feedback:

* :class:`QuinticJointPolicy` -- solves IK for the master's (and, in ``projected`` mode, the
  slave's) goal configuration, plans a quintic in joint space (:func:`~dualarm_env.planning.trajectory.quintic`)
  and commands ``qd = qd_plan(t) + joint_gain (q_plan(t) - q)``; the slave follows through the
  env's projection.
* :class:`QuinticCartesianPolicy` -- plans the object's pose path: straight line in position and
  slerp in orientation (:class:`~dualarm_env.planning.trajectory.PoseInterpolator`), timed by the quintic
  scaling; each step it commands the object twist ``V = V_plan(t) + pose_gain * error`` directly
  (``object`` mode) or the master joint rates ``J_l^+ G(r) V`` that realise it (``master`` mode).

Durations: the quintic's peak rate is ``1.875 D / T``; the duration is the shortest that keeps it
at ``speed_fraction`` (default 0.5) of the env's speed limit for every joint (joint policy) or for
the object's linear and angular speed (Cartesian policy), and at least ``min_duration`` (1 s);
``duration=T`` [s] fixes it instead (the benchmark runs one planner at several durations), and
``duration_scale`` multiplies the speed-limited duration (the residual action parametrisation,
:mod:`dualarm_env.envs.carry.residual`, runs a faster plan with 0.7). After
the plan's end the policy holds its goal (zero feed-forward, the feedback settling the rest), so
the bar comes to rest at the goal. With ``replan_on_goal_change=True`` (the via-point policy
:class:`ViaPointCartesianPolicy`) a policy plans again, from the measured state, whenever the
observed goal changes: the tasks whose goal moves or steps through waypoints.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.common.transforms import quat_conj, quat_log, quat_mul, quat_to_mat
from dualarm_env.control import projection as P
from dualarm_env.control.modes import ACTION_MODES
from dualarm_env.envs.carry.layout import OBS, OBS_ELAPSED, OBS_GOAL_POSE
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import PoseInterpolator, quintic_time_scaling
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = [
    "OBS",
    "QuinticJointPolicy",
    "QuinticCartesianPolicy",
    "ViaPointCartesianPolicy",
    "RandomPolicy",
    "task_obs_slices",
]


class _ScriptedPolicy:
    """Shared batching, episode bookkeeping and SB3-style ``predict``."""

    supported_modes: tuple[str, ...] = ()

    def __init__(
        self,
        env,
        speed_fraction: float = 0.5,
        min_duration: float = 1.0,
        duration: float | None = None,
        duration_scale: float = 1.0,
        replan_on_goal_change: bool = False,
    ):
        u = _single_env(env)
        if getattr(u, "action_mode", None) not in self.supported_modes:
            raise InvalidInput(
                f"{type(self).__name__} supports action_mode in {self.supported_modes}, "
                f"got {getattr(u, 'action_mode', None)!r} (from {type(env).__name__})"
            )
        if not (_finite(speed_fraction) and 0 < speed_fraction <= 1):
            raise InvalidInput(f"speed_fraction must be in (0, 1], got {speed_fraction!r}")
        if not (_finite(min_duration) and min_duration > 0):
            raise InvalidInput(f"min_duration must be a finite number > 0 [s], got {min_duration!r}")
        if duration is not None and not (_finite(duration) and duration > 0):
            raise InvalidInput(f"duration must be None or a finite number > 0 [s], got {duration!r}")
        if not (_finite(duration_scale) and 0 < duration_scale <= 4):
            raise InvalidInput(f"duration_scale must be a number in (0, 4], got {duration_scale!r}")
        if not isinstance(replan_on_goal_change, (bool, np.bool_)):
            raise InvalidInput(f"replan_on_goal_change must be True or False, got {replan_on_goal_change!r}")
        self.duration = None if duration is None else float(duration)
        self.duration_scale = float(duration_scale)
        self.replan_on_goal_change = bool(replan_on_goal_change)
        self.action_mode = u.action_mode
        self.dt = float(u.dt)
        self.max_episode_steps = int(u.max_episode_steps)
        self.max_joint_speed = float(u.max_joint_speed)
        self.max_object_speed = float(u.max_object_speed)
        self.max_object_angular_speed = float(u.max_object_angular_speed)
        self.speed_fraction = float(speed_fraction)
        self.min_duration = float(min_duration)
        self.action_space = u.action_space
        self.observation_space = u.observation_space
        self._plans: list = []

    def plan(self, obs: np.ndarray):
        """The plan for an episode starting at observation ``obs`` (a dict; ``plan["T"]`` is its
        duration [s] where the policy has one)."""
        raise NotImplementedError  # the subclasses plan

    def act(self, obs: np.ndarray, plan, t: float) -> np.ndarray:
        """The (unclipped) action at ``t`` [s] after the plan's start, observing ``obs``."""
        raise NotImplementedError

    def _duration(self, default: float) -> float:
        """``duration`` if given, else ``duration_scale`` times the speed-limited ``default``."""
        return self.duration or self.duration_scale * default

    def _time(self, obs: np.ndarray) -> float:
        return float(round(obs[OBS_ELAPSED] * self.max_episode_steps)) * self.dt

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for observation(s) ``(obs_dim,)`` or ``(n_envs, obs_dim)``; returns ``(action, state)``."""
        obs, single, starts = batch_observations(observation, episode_start, self.observation_space.shape[0])
        if len(self._plans) != len(obs):
            self._plans = [None] * len(obs)
        actions = np.empty((len(obs),) + self.action_space.shape, dtype=np.float32)
        for i, o in enumerate(obs):
            t = self._time(o)
            if self._plans[i] is None or starts[i] or o[OBS_ELAPSED] == 0:
                self._plans[i] = (t, self.plan(o), o[OBS_GOAL_POSE].copy())
            elif self.replan_on_goal_change and not np.array_equal(o[OBS_GOAL_POSE], self._plans[i][2]):
                self._plans[i] = (t, self.plan(o), o[OBS_GOAL_POSE].copy())  # a new goal: a new plan from here
            t0, plan, _ = self._plans[i]
            actions[i] = np.clip(self.act(o, plan, t - t0), -1.0, 1.0)
        return (actions[0] if single else actions), state

    def reset(self) -> None:
        self._plans = []


class QuinticJointPolicy(_ScriptedPolicy):
    """Quintic joint-space carry (see module docstring). Modes: ``master``, ``projected``."""

    supported_modes = ("master", "projected")

    def __init__(
        self,
        env,
        speed_fraction: float = 0.5,
        min_duration: float = 1.0,
        joint_gain: float = 5.0,
        duration: float | None = None,
        duration_scale: float = 1.0,
        replan_on_goal_change: bool = False,
    ):
        super().__init__(env, speed_fraction, min_duration, duration, duration_scale, replan_on_goal_change)
        self.joint_gain = _gain("joint_gain", joint_gain)
        self._obj_T_hand = {s: M.object_T_hand(s) for s in ("left", "right")}

    def _goal_q(self, arm: K.DHArm, q_now: np.ndarray, world_T_goal: np.ndarray) -> np.ndarray:
        target = np.linalg.inv(arm.world_T_base) @ world_T_goal @ self._obj_T_hand[arm.name]
        return K.ik(arm, target, q_now, restarts=0, max_iter=200).q  # best effort if unreachable

    def plan(self, obs):
        T_goal = _pose(obs[OBS["goal_pos"]], obs[OBS["goal_quat"]])
        arms = [K.LEFT_ARM, K.RIGHT_ARM][: ACTION_MODES[self.action_mode].size // 6]  # the arms the action drives
        q0 = np.concatenate([obs[OBS["q_" + a.name]] for a in arms])
        qf = np.concatenate([self._goal_q(a, obs[OBS["q_" + a.name]], T_goal) for a in arms])
        vmax = self.speed_fraction * self.max_joint_speed
        T = self._duration(max(self.min_duration, 1.875 * float(np.max(np.abs(qf - q0))) / vmax))
        return dict(T=T, q0=q0, qf=qf)

    def act(self, obs, plan, t):
        t = min(max(t, 0.0), plan["T"])
        # jtraj's quintic with zero boundary rates is q0 + s(t) (qf - q0) with the quintic scaling s
        s, sd, _ = quintic_time_scaling(plan["T"], t)
        dq = plan["qf"] - plan["q0"]
        q_des = plan["q0"] + s * dq
        qd_des = sd * dq
        q = np.concatenate([obs[OBS["q_left"]], obs[OBS["q_right"]]])[: len(q_des)]
        qd = qd_des + self.joint_gain * (q_des - q)
        return qd / self.max_joint_speed


class QuinticCartesianPolicy(_ScriptedPolicy):
    """Quintic Cartesian carry of the object's pose (see module docstring). Modes: ``object``, ``master``."""

    supported_modes: tuple[str, ...] = ("object", "master")

    def __init__(
        self,
        env,
        speed_fraction: float = 0.5,
        min_duration: float = 1.0,
        pose_gain: float = 5.0,
        duration: float | None = None,
        duration_scale: float = 1.0,
        replan_on_goal_change: bool = False,
    ):
        super().__init__(env, speed_fraction, min_duration, duration, duration_scale, replan_on_goal_change)
        self.pose_gain = _gain("pose_gain", pose_gain)
        self._l_T_obj = np.linalg.inv(M.object_T_hand("left"))

    def plan(self, obs):
        p0, q0 = obs[OBS["object_pos"]].copy(), _unit(obs[OBS["object_quat"]])
        p1, q1 = obs[OBS["goal_pos"]].copy(), _unit(obs[OBS["goal_quat"]])
        return self._segment(p0, q0, p1, q1)

    def _segment(self, p0, q0, p1, q1) -> dict:
        """The quintic from pose (p0, q0) to (p1, q1), timed by the speed rule: ``{"T": [s], "interp": ...}``."""
        interp = PoseInterpolator(p0, q0, p1, q1)
        dist = float(np.linalg.norm(p1 - p0))
        angle = float(np.linalg.norm(interp.omega_total))
        T = self._duration(
            max(
                self.min_duration,
                1.875 * dist / (self.speed_fraction * self.max_object_speed),
                1.875 * angle / (self.speed_fraction * self.max_object_angular_speed),
            )
        )
        return dict(T=T, interp=interp)

    def _time_scaling(self, plan, t: float) -> tuple[float, float, float]:
        """The path parameter ``(s, ds/dt, d2s/dt2)`` at ``t`` [s] in ``[0, T]``: the quintic."""
        return quintic_time_scaling(plan["T"], t)

    def _object_twist(self, obs, plan, t) -> np.ndarray:
        t = min(max(t, 0.0), plan["T"])
        s, sd, sdd = self._time_scaling(plan, t)
        ref = plan["interp"](s, sd, sdd)
        p, q = obs[OBS["object_pos"]], _unit(obs[OBS["object_quat"]])
        rot_err = quat_log(quat_mul(ref.quat, quat_conj(q)))  # world-frame rotation vector
        return np.concatenate([ref.lin_vel + self.pose_gain * (ref.pos - p), ref.ang_vel + self.pose_gain * rot_err])

    def _twist(self, obs, plan, t) -> np.ndarray:
        return self._object_twist(obs, plan, t)

    def act(self, obs, plan, t):
        V = self._twist(obs, plan, t)
        if self.action_mode == "object":
            return np.concatenate([V[:3] / self.max_object_speed, V[3:] / self.max_object_angular_speed])
        # master mode: the master joint rates whose hand twist carries the object with V
        q_l = obs[OBS["q_left"]]
        T_l = K.fk_world(K.LEFT_ARM, q_l)
        p_obj = T_l[:3, 3] + T_l[:3, :3] @ self._l_T_obj[:3, 3]
        J_pinv, _ = P.damped_pinv(K.jacobian_world(K.LEFT_ARM, q_l))
        qd_l = J_pinv @ (P.twist_transfer(T_l[:3, 3] - p_obj) @ V)
        return qd_l / self.max_joint_speed


class ViaPointCartesianPolicy(QuinticCartesianPolicy):
    """Quintic Cartesian segments through via points, rest to rest at each: the Cartesian carry,
    replanned from the measured pose whenever the observed goal changes (a waypoint reached, a
    goal that moves), and through the via points of a task that names them (its
    ``via_points(start, goal, task_obs)``: the obstacle task's detour over its post, computed
    from the observation). Modes: ``object``, ``master``."""

    def __init__(self, env, **kwargs):
        kwargs.setdefault("replan_on_goal_change", True)
        super().__init__(env, **kwargs)
        task = getattr(_single_env(env), "task_impl", None)
        self._via = getattr(task, "via_points", None)
        n = sum(f.size for f in getattr(task, "obs_fields", ()))
        self._task_obs = slice(self.observation_space.shape[0] - n, None)  # the task's entries, last

    def chain(self, obs) -> list[np.ndarray]:
        """The poses the carry passes from observation ``obs``, as 7-vectors (position [m],
        unit quaternion): the bar's, the task's via points (none on most tasks), the goal's."""
        start = np.r_[obs[OBS["object_pos"]], _unit(obs[OBS["object_quat"]])]
        goal = np.r_[obs[OBS["goal_pos"]], _unit(obs[OBS["goal_quat"]])]
        via = [] if self._via is None else self._via(start, goal, np.asarray(obs[self._task_obs], float))
        return [start, *via, goal]

    def plan(self, obs):
        if self._via is None:
            return super().plan(obs)
        chain = self.chain(obs)
        segments, t0 = [], 0.0
        for a, b in zip(chain[:-1], chain[1:]):
            seg = self._segment(a[:3], a[3:], b[:3], b[3:])
            segments.append((t0, seg))
            t0 += seg["T"]
        return dict(T=t0, segments=segments)

    def _twist(self, obs, plan, t):
        if "segments" not in plan:
            return super()._twist(obs, plan, t)
        t0, seg = next((x for x in reversed(plan["segments"]) if x[0] <= t), plan["segments"][0])
        return self._object_twist(obs, seg, t - t0)


class RandomPolicy(_ScriptedPolicy):
    """Uniform random actions in the action box, seeded (a lower bound for the benchmark)."""

    supported_modes = tuple(ACTION_MODES)  # every registered mode

    def __init__(self, env, seed: int = 0):
        super().__init__(env)
        self._rng = np.random.default_rng(seed)

    def plan(self, obs):
        return None

    def act(self, obs, plan, t):
        return self._rng.uniform(-1.0, 1.0, self.action_space.shape)


def batch_observations(observation, episode_start, n_obs: int) -> tuple[np.ndarray, bool, np.ndarray]:
    """Checked ``(obs (n, n_obs) float64, whether one observation was given, episode starts (n,) bool)``
    of an SB3-style ``predict`` call; bad shapes and non-finite entries raise ``InvalidInput``."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    obs = obs.reshape(1, -1) if single else obs
    if obs.ndim != 2 or obs.shape[1] != n_obs:
        raise InvalidInput(f"observation must have {n_obs} entries, got {obs.shape}")
    if not np.isfinite(obs).all():
        bad = np.argwhere(~np.isfinite(obs))[:, -1]
        raise InvalidInput(f"observation has non-finite entries at indices {sorted(set(bad.tolist()))}")
    starts = np.zeros(len(obs), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
    if len(starts) != len(obs):
        raise InvalidInput(f"episode_start must have one entry per observation ({len(obs)}), got {len(starts)}")
    return obs, single, starts


def task_obs_slices(env) -> dict[str, slice]:
    """Name -> slice of the observation of each of the task's own fields (``task_impl.obs_fields``,
    appended last) of the carry env behind ``env``; empty for a task without any."""
    fields = getattr(getattr(_single_env(env), "task_impl", None), "obs_fields", ())
    out, start = {}, _single_env(env).observation_space.shape[0] - sum(f.size for f in fields)
    for f in fields:
        out[f.name] = slice(start, start + f.size)
        start += f.size
    return out


def _single_env(env):
    """The DualArmCarryEnv behind a Gymnasium env, wrapper, or a vector env (SB3's or Gymnasium's)."""
    if hasattr(env, "num_envs") and hasattr(env, "get_attr"):
        try:
            return env.get_attr("unwrapped", [0])[0]  # SB3 VecEnv: get_attr(name, indices)
        except TypeError:
            return env.get_attr("unwrapped")[0]  # Gymnasium VectorEnv: get_attr(name)
    return env.unwrapped if hasattr(env, "unwrapped") else env


def _finite(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _gain(name: str, x) -> float:
    if not (_finite(x) and x >= 0):
        raise InvalidInput(f"{name} must be a finite number >= 0 [1/s], got {x!r}")
    return float(x)


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q)


def _pose(p, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_mat(_unit(quat))
    T[:3, 3] = p
    return T
