"""Ruckig baseline for ``DualArmCarry-v0``: time-optimal, jerk-limited online trajectory generation of the bar's pose.

:class:`RuckigCarryPolicy` drives the env's ``"object"`` action mode (the action is the bar's
world-frame twist over ``max_object_speed`` / ``max_object_angular_speed``; the env's closed-chain
projection turns it into both arms' joint rates). Each control step it runs **one** Ruckig update
(Berscheid & Kröger, "Jerk-limited Real-time Trajectory Generation with Arbitrary Target
States", RSS 2021) over 6 DOF, replanning from the current state toward the goal the observation
shows at that step (so it follows a goal that moves or steps through waypoints; the target's
velocity is zero, a goal's own motion is not anticipated):

* **State.** Position of each DOF is *measured*: the bar's position ``obs[OBS["object_pos"]]``
  [m] and its orientation as a rotation vector (below). Velocity and acceleration are the
  planner's *own* previous output (Ruckig's ``out.pass_to_input(inp)``, then the position
  overwritten by the measurement), zero at the episode's start: the observation has no bar
  velocity of its own, and differentiating measured poses twice would feed noise into the jerk.
  Because velocity and acceleration carry over continuously, the commanded twists keep the
  velocity/acceleration/jerk limits exactly (by finite differences at the control rate), while
  replanning from the measured position closes the loop: a lag or the payload's sag is absorbed
  by the next plan, and the env's joint reference, which integrates the commanded rates, acts as
  the integrator that removes a steady offset. No separate feedback term is needed (the tests
  check the success tolerance: 1 cm, 5 deg, at rest).
* **Orientation.** The rotation vector of the bar relative to its orientation at the episode's
  start, in the world frame: ``r = log(q q_start^-1)`` (``R = exp([r]) R_start``), target
  ``r_goal = log(q_goal q_start^-1)``. The six DOF are phase-synchronised
  (``Synchronization.Phase``: Ruckig falls back to time synchronisation when the state is off the
  line), so position and orientation arrive together and, from rest at the start, ``r`` moves on
  the straight line from 0 to ``r_goal``: the geodesic (slerp) path. The commanded angular
  velocity is ``w = dr/dt``. On that line this is exact (``w = J_l(r) dr/dt`` with ``J_l`` the left
  Jacobian of SO(3), and ``J_l(r) r = r``); off it (after a replan from a measured orientation
  off the line) the difference is of order ``|r| |dr/dt|`` across the line, and the next replan
  from the measured orientation corrects it. Commanding ``dr/dt`` itself keeps the per-axis
  angular limits exact for the command (``J_l`` exceeded them by about 2 % in the tests' episodes).
* **Command.** The twist of Ruckig's next state (``out.new_velocity``, the state one control step
  ``dt`` ahead), normalised by the env's max speeds and clipped to [-1, 1] (the default limits
  stay inside, so the clip never acts).

Limits (per axis, constructor arguments; the defaults): linear 0.04 m/s, 0.25 m/s^2, 2.5 m/s^3;
angular 0.15 rad/s, 1.0 rad/s^2, 10 rad/s^3 (time constants v/a = 0.16 / 0.15 s, a/j = 0.1 s).
Why: the grasp is not what binds. A 0.5 kg bar at 0.25 m/s^2 needs 0.13 N; the peak grasp force
stays at 3.2-3.5 N (the payload's weight and the servos' sag) for every setting tried up to
0.1 m/s, 1 m/s^2, 20 m/s^3, against the 30 N limit. What binds is ``max_joint_speed`` (1 rad/s):
the wrist joints (4 and 6) reach it first, at bar speeds near 0.1 m/s, and a command asking for more is
scaled down by the env (``info["scale"]`` < 1), which the plan does not know about (its limits
then no longer hold for the motion). At 0.10 m/s per axis the env scaled a third of the steps
(down to 0.55), at 0.05 m/s and 0.2 rad/s 1.5 % (as many as the quintic ``cartesian`` planner),
at the defaults none, on 30 held-out episodes. Per-axis limits let a diagonal move run
sqrt(3) times faster than the limit; the phase synchronisation keeps the path straight.
``duration_scale = k`` time-scales all limits (velocity / k, acceleration / k^2,
jerk / k^3: the same rest-to-rest profile k times as long, as ``cartesian@x<k>`` scales the
quintic), and ``duration = T`` [s] asks Ruckig for at least ``T`` from the episode's start
(``minimum_duration``, the remaining time at every replan): the benchmark's ``ruckig@x0.8``,
``ruckig@1.5s``.

Measured (``dualarm-benchmark``, the default task's 100 held-out episodes): 100/100 successes, median
time to rest 1.46 s (``cartesian`` 1.42 s), median jerk ratio 5.4 (``cartesian`` 1.0): the
time-optimal profile's piecewise-constant jerk costs far more RMS jerk than a quintic of about the
same duration, so on this metric Ruckig is a speed baseline, not a smoothness one.

Needs the optional ``ruckig`` package (``pip install dualarm-env[planners]``), imported when a
policy is built.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.common.transforms import quat_conj, quat_log, quat_mul
from dualarm_env.envs.carry.layout import OBS, OBS_ELAPSED
from dualarm_env.envs.carry.scripted import batch_observations
from dualarm_env.exceptions import InvalidInput

__all__ = ["RuckigCarryPolicy", "DEFAULT_LIMITS"]

#: The default per-axis limits (constructor arguments): linear [m/s, m/s^2, m/s^3], angular [rad/s, rad/s^2, rad/s^3].
DEFAULT_LIMITS: dict[str, float] = {
    "max_linear_velocity": 0.04,
    "max_linear_acceleration": 0.25,
    "max_linear_jerk": 2.5,
    "max_angular_velocity": 0.15,
    "max_angular_acceleration": 1.0,
    "max_angular_jerk": 10.0,
}
_UNITS = {
    "max_linear_velocity": "m/s",
    "max_linear_acceleration": "m/s^2",
    "max_linear_jerk": "m/s^3",
    "max_angular_velocity": "rad/s",
    "max_angular_acceleration": "rad/s^2",
    "max_angular_jerk": "rad/s^3",
}


class RuckigCarryPolicy:
    """Ruckig online trajectory generation of the bar's pose, replanned every step (see module docstring).

    SB3's ``predict`` interface, like the scripted planners of :mod:`dualarm_env.envs.carry.scripted`;
    mode: ``object``. Limits are per axis, in the units of their names (``DEFAULT_LIMITS``).
    """

    supported_modes: tuple[str, ...] = ("object",)

    def __init__(
        self,
        env,
        max_linear_velocity: float = DEFAULT_LIMITS["max_linear_velocity"],
        max_linear_acceleration: float = DEFAULT_LIMITS["max_linear_acceleration"],
        max_linear_jerk: float = DEFAULT_LIMITS["max_linear_jerk"],
        max_angular_velocity: float = DEFAULT_LIMITS["max_angular_velocity"],
        max_angular_acceleration: float = DEFAULT_LIMITS["max_angular_acceleration"],
        max_angular_jerk: float = DEFAULT_LIMITS["max_angular_jerk"],
        duration: float | None = None,
        duration_scale: float = 1.0,
    ):
        u = _single_env(env)
        if getattr(u, "action_mode", None) not in self.supported_modes:
            raise InvalidInput(
                f"{type(self).__name__} supports action_mode in {self.supported_modes}, "
                f"got {getattr(u, 'action_mode', None)!r} (from {type(env).__name__})"
            )
        given = dict(
            max_linear_velocity=max_linear_velocity,
            max_linear_acceleration=max_linear_acceleration,
            max_linear_jerk=max_linear_jerk,
            max_angular_velocity=max_angular_velocity,
            max_angular_acceleration=max_angular_acceleration,
            max_angular_jerk=max_angular_jerk,
        )
        for name, x in given.items():
            if not (_finite(x) and x > 0):
                raise InvalidInput(f"{name} must be a finite number > 0 [{_UNITS[name]}], got {x!r}")
        if duration is not None and not (_finite(duration) and duration > 0):
            raise InvalidInput(f"duration must be None or a finite number > 0 [s], got {duration!r}")
        if not (_finite(duration_scale) and 0 < duration_scale <= 4):
            raise InvalidInput(f"duration_scale must be a number in (0, 4], got {duration_scale!r}")
        try:
            import ruckig
        except ImportError as exc:  # an optional dependency
            raise ImportError(
                "RuckigCarryPolicy needs the ruckig package: pip install 'dualarm-env[planners]'"
            ) from exc
        self._rk = ruckig
        self.limits = {k: float(v) for k, v in given.items()}
        self.duration = None if duration is None else float(duration)
        self.duration_scale = float(duration_scale)
        k = self.duration_scale  # time scaling t -> k t: velocity / k, acceleration / k^2, jerk / k^3
        self._vmax = [self.limits["max_linear_velocity"] / k] * 3 + [self.limits["max_angular_velocity"] / k] * 3
        self._amax = [self.limits["max_linear_acceleration"] / k**2] * 3 + [
            self.limits["max_angular_acceleration"] / k**2
        ] * 3
        self._jmax = [self.limits["max_linear_jerk"] / k**3] * 3 + [self.limits["max_angular_jerk"] / k**3] * 3
        self.action_mode = u.action_mode
        self.dt = float(u.dt)
        self.max_episode_steps = int(u.max_episode_steps)
        self.max_object_speed = float(u.max_object_speed)
        self.max_object_angular_speed = float(u.max_object_angular_speed)
        self.action_space = u.action_space
        self.observation_space = u.observation_space
        self._plans: list = []
        #: the last commanded twist per env, unnormalised [m/s, rad/s] (6,), before the clip
        self.last_twist: list[np.ndarray] = []

    # ------------------------------------------------------------------ the planner
    def plan(self, obs: np.ndarray) -> dict:
        """A fresh Ruckig state for an episode starting at ``obs``: at rest, the goal as target."""
        rk = self._rk
        q_start = _unit(obs[OBS["object_quat"]])
        otg = rk.Ruckig(6, self.dt)
        inp, out = rk.InputParameter(6), rk.OutputParameter(6)
        inp.current_position = self._state(obs, q_start)
        inp.current_velocity = [0.0] * 6
        inp.current_acceleration = [0.0] * 6
        inp.target_position = self._target(obs, q_start)
        inp.target_velocity = [0.0] * 6
        inp.target_acceleration = [0.0] * 6
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = self._vmax, self._amax, self._jmax
        inp.synchronization = rk.Synchronization.Phase
        return dict(otg=otg, inp=inp, out=out, q_start=q_start)

    def _target(self, obs: np.ndarray, q_start: np.ndarray) -> list[float]:
        """The observed goal as a 6-DOF position: its position [m], rotation vector from the start orientation [rad]."""
        goal_r = quat_log(quat_mul(_unit(obs[OBS["goal_quat"]]), quat_conj(q_start)))
        return np.concatenate([obs[OBS["goal_pos"]], goal_r]).tolist()

    def _state(self, obs: np.ndarray, q_start: np.ndarray) -> list[float]:
        """The measured 6-DOF position: bar position [m], rotation vector from the start orientation [rad]."""
        r = quat_log(quat_mul(_unit(obs[OBS["object_quat"]]), quat_conj(q_start)))
        return np.concatenate([obs[OBS["object_pos"]], r]).tolist()

    def twist(self, obs: np.ndarray, plan: dict, t: float) -> np.ndarray:
        """One Ruckig update from the measured pose (own velocity/acceleration); the twist [m/s, rad/s] (6,)."""
        rk, inp, out = self._rk, plan["inp"], plan["out"]
        inp.current_position = self._state(obs, plan["q_start"])
        inp.target_position = self._target(obs, plan["q_start"])  # the goal may move (online generation)
        if self.duration is not None:
            inp.minimum_duration = max(self.duration - t, 0.0)
        result = plan["otg"].update(inp, out)
        if result not in (rk.Result.Working, rk.Result.Finished):
            raise RuntimeError(f"Ruckig update failed ({result}) at t = {t:.3f} s from {list(inp.current_position)}")
        out.pass_to_input(inp)  # velocity and acceleration carry over; the position is measured next step
        return np.asarray(out.new_velocity, dtype=np.float64)  # (linear, angular = dr/dt): see the module docstring

    # ------------------------------------------------------------------ SB3-style interface
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Action(s) for observation(s) ``(obs_dim,)`` or ``(n_envs, obs_dim)``; returns ``(action, state)``."""
        obs, single, starts = batch_observations(observation, episode_start, self.observation_space.shape[0])
        if len(self._plans) != len(obs):
            self._plans = [None] * len(obs)
            self.last_twist = [np.zeros(6)] * len(obs)
        actions = np.empty((len(obs),) + self.action_space.shape, dtype=np.float32)
        scale = np.array([self.max_object_speed] * 3 + [self.max_object_angular_speed] * 3)
        for i, o in enumerate(obs):
            t = float(round(o[OBS_ELAPSED] * self.max_episode_steps)) * self.dt
            if self._plans[i] is None or starts[i] or o[OBS_ELAPSED] == 0:
                self._plans[i] = (t, self.plan(o))
            t0, plan = self._plans[i]
            V = self.twist(o, plan, t - t0)
            self.last_twist[i] = V
            actions[i] = np.clip(V / scale, -1.0, 1.0)
        return (actions[0] if single else actions), state

    def reset(self) -> None:
        self._plans = []
        self.last_twist = []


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


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q)
