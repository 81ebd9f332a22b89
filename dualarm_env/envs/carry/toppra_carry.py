"""TOPP-RA baseline: the time-optimal motion along the via-point path under joint velocity and acceleration limits.

:class:`TOPPRACarryPolicy` plans once per goal (replanned when the observed goal changes: the
waypoint task's next waypoint) and drives the env's ``"master"`` action mode:

* **Path.** The bar's poses the via-point planner passes (:class:`ViaPointCartesianPolicy`'s
  :meth:`~dualarm_env.envs.carry.scripted.ViaPointCartesianPolicy.chain`: the bar's pose, the
  task's via points, such as the obstacle task's detour over its post, and the goal), each
  segment sampled at ``samples_per_segment`` poses on its geodesic (straight line, slerp). Both
  arms' joint angles holding each sample (:func:`~dualarm_env.envs.carry.tasks.hold`, the batched
  IK of the env's reset, seeded with the observed angles) are the waypoints of a 12-D joint path,
  a cubic spline (``toppra.SplineInterpolator``) in the cumulative joint distance. Unlike the
  via-point quintics, the motion does not stop at the via points.
* **Time law.** TOPP-RA (Pham & Pham, "A New Approach to Time-Optimal Path Parameterization
  based on Reachability Analysis", IEEE T-RO 2018; the ``toppra`` package): the fastest
  rest-to-rest parameterisation of that path with every joint's speed at most ``max_joint_velocity``
  (default 0.5 rad/s: the quintics' speed rule, half of ``max_joint_speed``, on the default env's
  1 rad/s; a fixed limit, not scaled with a task's ``max_joint_speed``) and its
  acceleration at most ``max_joint_acceleration`` (3 rad/s^2), both arms' joints included. The
  acceleration is piecewise constant (bang-bang between the limits), so the jerk is not limited:
  this is the time baseline along a path, as Ruckig is the jerk-limited one in free space.
* **Command.** The master arm's joint rates ``qd_ref(t) + joint_gain (q_ref(t) - q)`` (joint_gain
  5 1/s) over ``max_joint_speed``, clipped to [-1, 1]; the env's closed chain moves the slave.
  After the plan's duration it holds the last waypoint; so does a plan whose path is shorter
  than :data:`MIN_PATH` or that TOPP-RA cannot parameterise (numerically uncontrollable, seen on
  short replans toward a moving goal; counted in ``fallbacks``): the joint feedback moves it there.

A path-based planner: on a goal that moves (``DualArmCarryMovingGoal-v0``) it replans at every
step while the goal moves, each plan from rest from the measured angles (TOPP-RA's start rate is
zero), which the suite measures too (it arrives, slowly and roughly). Needs the optional ``toppra`` package
(``pip install dualarm-env[planners]``), imported when a policy is built.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.common.transforms import quat_to_mat
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.scripted import ViaPointCartesianPolicy
from dualarm_env.envs.carry.tasks import hold
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import PoseInterpolator

__all__ = ["TOPPRACarryPolicy", "DEFAULT_LIMITS", "MIN_PATH"]

#: The default limits [rad/s, rad/s^2], per joint of both arms.
DEFAULT_LIMITS: dict[str, float] = {"max_joint_velocity": 0.5, "max_joint_acceleration": 3.0}
#: [rad] a path shorter than this (the joint distance summed over its waypoints) is held, not timed
MIN_PATH = 1e-4


def _positive(name: str, x, unit: str) -> float:
    ok = isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and bool(np.isfinite(x)) and x > 0
    if not ok:
        raise InvalidInput(f"{name} must be a finite number > 0 [{unit}], got {x!r}")
    return float(x)


class TOPPRACarryPolicy(ViaPointCartesianPolicy):
    """TOPP-RA along the via-point path, tracked in joint space (module docstring). Mode: ``master``."""

    supported_modes: tuple[str, ...] = ("master",)

    def __init__(
        self,
        env,
        max_joint_velocity: float = DEFAULT_LIMITS["max_joint_velocity"],
        max_joint_acceleration: float = DEFAULT_LIMITS["max_joint_acceleration"],
        joint_gain: float = 5.0,
        samples_per_segment: int = 10,
    ):
        super().__init__(env)
        self.max_joint_velocity = _positive("max_joint_velocity", max_joint_velocity, "rad/s")
        self.max_joint_acceleration = _positive("max_joint_acceleration", max_joint_acceleration, "rad/s^2")
        self.joint_gain = _positive("joint_gain", joint_gain, "1/s")
        if not (isinstance(samples_per_segment, (int, np.integer)) and 2 <= samples_per_segment <= 200):
            raise InvalidInput(f"samples_per_segment must be an integer in [2, 200], got {samples_per_segment!r}")
        self.samples_per_segment = int(samples_per_segment)
        try:
            import toppra
            import toppra.algorithm
            import toppra.constraint
        except ImportError as exc:  # an optional dependency
            raise ImportError(
                "TOPPRACarryPolicy needs the toppra package: pip install 'dualarm-env[planners]'"
            ) from exc
        toppra.setup_logging("ERROR")  # a failed parameterisation is counted in ``fallbacks`` instead
        self._ta = toppra
        #: plans TOPP-RA could not parameterise (a badly conditioned path), held at their end instead
        self.fallbacks = 0

    def waypoints(self, obs) -> np.ndarray:
        """Both arms' joint angles (n, 12) [rad] holding the sampled poses of the via-point path from ``obs``."""
        chain = self.chain(obs)
        poses = []
        for k, (a, b) in enumerate(zip(chain[:-1], chain[1:])):
            seg = PoseInterpolator(a[:3], a[3:], b[:3], b[3:])
            for s in np.linspace(0.0, 1.0, self.samples_per_segment + 1)[(1 if k else 0) :]:
                x = seg(float(s))
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = quat_to_mat(x.quat), x.pos
                poses.append(T)
        q, _ = hold(np.array(poses), np.concatenate([obs[OBS["q_left"]], obs[OBS["q_right"]]]))
        return q

    def plan(self, obs):
        ta = self._ta
        q = self.waypoints(obs)
        gap = np.linalg.norm(np.diff(q, axis=0), axis=1)
        keep = np.r_[True, gap > 1e-9]  # the spline needs increasing knots
        q, gap = q[keep], np.r_[0.0, gap][keep]
        if float(np.sum(gap)) < MIN_PATH:  # already there: hold
            return dict(T=0.0, traj=None, q_end=q[-1])
        ss = np.cumsum(gap) / np.sum(gap)
        path = ta.SplineInterpolator(ss, q)
        limits = [
            ta.constraint.JointVelocityConstraint(np.full(12, self.max_joint_velocity)),
            ta.constraint.JointAccelerationConstraint(np.full(12, self.max_joint_acceleration)),
        ]
        traj = ta.algorithm.TOPPRA(limits, path, parametrizer="ParametrizeConstAccel").compute_trajectory(0.0, 0.0)
        if traj is None:  # numerically uncontrollable (seen on short replans toward a moving goal): hold the end
            self.fallbacks += 1
            return dict(T=0.0, traj=None, q_end=q[-1])
        return dict(T=float(traj.duration), traj=traj, q_end=q[-1])

    def reference(self, plan, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_ref (12,) [rad], qd_ref (12,) [rad/s])`` of a plan at ``t`` [s] after its start."""
        if plan["traj"] is None or t >= plan["T"]:
            return plan["q_end"], np.zeros(12)
        t = max(t, 0.0)
        return np.asarray(plan["traj"](t), float), np.asarray(plan["traj"](t, 1), float)

    def act(self, obs, plan, t):
        q_ref, qd_ref = self.reference(plan, t)
        qd = qd_ref[:6] + self.joint_gain * (q_ref[:6] - obs[OBS["q_left"]])
        return qd / self.max_joint_speed
