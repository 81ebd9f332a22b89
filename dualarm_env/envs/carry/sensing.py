"""What every dual-arm task measures and observes: the hands' and the bar's poses, the grasp
wrenches and the internal force, the grasps breaking, self-collisions, MuJoCo's warnings, the
observation (one compiled pass, :func:`dualarm_env.envs.carry.measure.observe`), and the step's
:class:`~dualarm_env.envs.task.StepState` for the task's reward.

The second layer of :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` (see
:mod:`dualarm_env.envs.carry.scene`).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from dualarm_env.control.integrator import JerkIntegrator
from dualarm_env.envs.carry import measure
from dualarm_env.envs.carry.layout import (
    MEAS_ACTION_RATE,
    MEAS_F_INT,
    MEAS_FORCE_L,
    MEAS_FORCE_R,
    MEAS_GRASP_POS,
    MEAS_GRASP_ROT,
    MEAS_JERK_SQ,
    MEAS_POS_ERR,
    MEAS_ROT_ERR,
    MEAS_SIZE,
    MEAS_TORQUE_L,
    OBS,
    filter_slice,
    obs_bounds,
)
from dualarm_env.envs.carry.params import EnvParams
from dualarm_env.envs.carry.scene import CarryScene
from dualarm_env.envs.task import StepState
from dualarm_env.robot import kinematics as K

__all__ = ["CarrySensing"]


class CarrySensing(CarryScene):
    """Measurements, the observation and the step state (see the module docstring)."""

    _n_act: int
    _obs_in: measure.ObserveBuffers  # bound with the other views (pipeline._bind_views)
    _poses: tuple[Any, ...]
    _qvel: np.ndarray
    _integrator: JerkIntegrator | None
    _last_state: StepState

    @staticmethod
    def _second_order(p: EnvParams) -> bool:
        return p.action_filter_order == 2 and p.action_smoothing > 0

    def _observation_space(self) -> spaces.Box:
        """The observation's box (:mod:`dualarm_env.envs.carry.layout`): the shared entries, the
        controller's own state (residual, filter stage or integrator rate), the task's entries last."""
        p = self.params
        residual, second, integ = p.residual_base is not None, self._second_order(p), p.action_integrator is not None
        self._obs_low, self._obs_high = obs_bounds(self._n_act, residual=residual, second_order=second or integ)
        self._filter_sl = filter_slice(self._n_act, residual) if second else None
        self._rate_sl = filter_slice(self._n_act, residual) if integ else None
        self._task_sl = None  # the task's own observation entries, last
        if self.task_impl.obs_fields:
            n0, fields = len(self._obs_low), self.task_impl.obs_fields
            self._task_sl = slice(n0, n0 + sum(f.size for f in fields))
            self._obs_low = np.concatenate([self._obs_low, *(np.full(f.size, f.low, np.float32) for f in fields)])
            self._obs_high = np.concatenate([self._obs_high, *(np.full(f.size, f.high, np.float32) for f in fields)])
        return spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)

    def _setup_sensing(self) -> None:
        """The measurement and observation buffers (the compiled observe pass writes into them)."""
        p = self._p
        self._meas = np.zeros(MEAS_SIZE)
        self._m = self._meas.tolist()
        # Third difference of the joint history at the control rate, per newest ring slot i.
        coef = np.array([1.0, -3.0, 3.0, -1.0]) / self._dt_ctrl**3
        self._jerk_coef = np.array([[coef[(i - j) % 4] for j in range(4)] for i in range(4)])
        self._obs_low64 = self._obs_low.astype(np.float64)
        self._obs_high64 = self._obs_high.astype(np.float64)
        self._obs_buf = np.zeros(self._obs_low.shape)
        self._prev_action = np.zeros(self._n_act)
        self._q_hist = np.zeros((4, 12))
        self._hist_i = 0
        self._elapsed = 0
        self._grasp_ok = [True, True]
        self._both_ok = True
        self._rel0 = np.eye(4)
        self._rel0_R = np.eye(3)
        self._rel0_p = np.zeros(3)
        self._goal_pos, self._goal_quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        self._warn0 = 0
        self._dwell_needed = max(1, math.ceil(p.rest_dwell / self.dt - 1e-9))  # control steps

    @property
    def dwell_steps(self) -> int:
        """Control steps the bar must stay in tolerance and at rest for success (``rest_dwell`` / dt, at least 1)."""
        return self._dwell_needed

    def _hand_poses(self):
        """Measured tool poses ``(p_l, R_l, p_r, R_r)`` (views into MuJoCo's data)."""
        return self._poses

    def _relative_hand_pose(self) -> np.ndarray:
        p_l, R_l, p_r, R_r = self._hand_poses()
        T = np.eye(4)
        T[:3, :3] = R_l.T @ R_r
        T[:3, 3] = R_l.T @ (p_r - p_l)
        return T

    def grasp_error(self) -> tuple[float, float]:
        """Hands' relative pose against its value at reset: (position [m], rotation [rad])."""
        T = self._relative_hand_pose()
        dp = float(np.linalg.norm(T[:3, 3] - self._rel0[:3, 3]))
        dr = float(K.rotation_angle(self._rel0[:3, :3].T @ T[:3, :3]))
        return dp, dr

    def grasp_wrenches(self) -> np.ndarray:
        """(2, 6) force [N] and torque [N m] each hand applies to the object (world frame).

        From the weld constraints' forces; a released grasp reports zeros. Equality rows come
        first in MuJoCo's constraint arrays, in equality-id order, 6 rows per active weld.
        """
        d = self.data
        out = np.zeros((2, 6))
        row = 0
        for k in range(2):
            if self._grasp_ok[k]:
                # MuJoCo reports the weld force acting on site1's body (the hand): negate.
                out[k] = -d.efc_force[row : row + 6]
                row += 6
        return out

    def internal_force(self, wrenches: np.ndarray | None = None) -> float:
        """Internal force [N] along the line between the tool points: + stretch, - squeeze.

        Half the difference of the hands' forces on the object, projected on the unit vector
        from the left to the right tool point: ``0.5 (f_r - f_l) . u``.
        """
        w = self.grasp_wrenches() if wrenches is None else wrenches
        p_l, _, p_r, _ = self._hand_poses()
        u = p_r - p_l
        n = np.linalg.norm(u)
        return float(0.5 * (w[1, :3] - w[0, :3]) @ u / n) if n > 0 else 0.0

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Object position [m] (3,) and quaternion (4,) (copies)."""
        q = self.data.qpos[self._obj_qpos : self._obj_qpos + 7]
        return q[:3].copy(), q[3:].copy()

    @property
    def elapsed_steps(self) -> int:
        """Control steps since the last reset."""
        return self._elapsed

    def goal_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Goal position [m] (3,) and quaternion (w, x, y, z) (4,) (copies)."""
        return self._goal_pos.copy(), self._goal_quat.copy()

    def set_goal(self, pos, quat) -> None:
        """Move the goal to ``pos`` [m] (3,), unit quaternion ``quat`` (w, x, y, z) (4,), world frame.

        For a task whose goal changes during an episode (:meth:`~dualarm_env.envs.task.Task.before_observe`);
        the next observation, goal errors and reward use it. Not checked for holdability.
        """
        self._goal_pos[:] = pos  # in place: the kernels' named inputs hold these buffers
        self._goal_quat[:] = quat
        self._obs_buf[OBS["goal_pos"]] = self._goal_pos
        self._obs_buf[OBS["goal_quat"]] = self._goal_quat
        self.data.mocap_pos[self._goal_mocap] = self._goal_pos
        self.data.mocap_quat[self._goal_mocap] = self._goal_quat

    def _physics_error(self, finite: bool, n_warn: int) -> str | None:
        if n_warn > self._warn0:
            self._warn0 = n_warn
            return self._warning_names()
        return None if finite else "non-finite state"

    def _warning_names(self) -> str:
        counts = self.data.warning.number
        return "MuJoCo warning: " + ", ".join(mujoco.mjtWarning(i).name for i in range(len(counts)) if counts[i] > 0)

    def _observe(self, command: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, bool, int]:
        """Measure once (``self._meas``, named ``MEAS_*`` in :mod:`dualarm_env.envs.carry.layout`), push
        the joint angles into the jerk history, build the observation. Returns ``(obs, state is
        finite, MuJoCo's total warning count)``."""
        if self._both_ok:
            f = self.data.efc_force[:12]  # weld forces on the hands, left then right
        else:
            f = -self.grasp_wrenches().ravel()
        obs = np.empty(self._obs_buf.shape, np.float32)
        self._hist_i = slot = (self._hist_i + 1) & 3
        finite, n_warn = measure.observe(
            self._obs_in, f, self._both_ok, min(self._elapsed / self._horizon, 1.0), command, action,
            self._prev_action, slot, obs,
        )  # fmt: skip
        self._m = self._meas.tolist()
        return obs, finite, n_warn

    def _check_grip(self) -> bool:
        broke = False
        m, p = self._m, self._p
        for k, eq in enumerate((self._eq_l, self._eq_r)):
            if self._grasp_ok[k] and (
                m[MEAS_FORCE_L + k] > p.grip_force_limit or m[MEAS_TORQUE_L + k] > p.grip_torque_limit
            ):
                self._grasp_ok[k] = False
                self.data.eq_active[eq] = 0
                broke = True
        self._both_ok = self._grasp_ok[0] and self._grasp_ok[1]
        return broke

    def _self_collisions(self) -> tuple[int, float]:
        """Contacts between robot parts, or the robot and the bar, at the end of the control step:
        ``(count, deepest penetration [m])``. The floor's contacts are not self-collisions."""
        col, n, depth = self._col_geom, 0, 0.0
        for c in self.data.contact[: self.data.ncon]:
            if col[c.geom1] and col[c.geom2]:
                n += 1
                depth = max(depth, -float(c.dist))
        return n, depth

    def _bar_speeds(self) -> tuple[float, float]:
        """The bar's linear [m/s] and angular [rad/s] speed (its free joint's velocity)."""
        o = self._obj_qvel
        vx, vy, vz, wx, wy, wz = self._qvel[o : o + 6].tolist()
        return math.sqrt(vx * vx + vy * vy + vz * vz), math.sqrt(wx * wx + wy * wy + wz * wz)

    def _step_state(self, broke: bool, n_collisions: int) -> StepState:
        m = self._m
        v_lin, v_ang = self._bar_speeds()
        return StepState(
            m[MEAS_POS_ERR], m[MEAS_ROT_ERR], self._both_ok, broke, n_collisions, v_lin, v_ang, m[MEAS_JERK_SQ],
            m[MEAS_ACTION_RATE], m[MEAS_F_INT], self._integrator.jerk_cost() if self._integrator is not None else 0.0,
            self._elapsed,
        )  # fmt: skip

    def _get_rew(self, broke: bool, n_collisions: int = 0):
        """``(reward, info)`` of the step: the task's terms and success, then what every task reports."""
        s = self._step_state(broke, n_collisions)
        reward, info, _ = self.task_impl.reward(s)
        m = self._m
        info.update(
            object_speed=s.object_speed,
            object_angular_speed=s.object_angular_speed,
            pos_error=s.pos_error,
            rot_error=s.rot_error,
            grasp_error_pos=m[MEAS_GRASP_POS],
            grasp_error_rot=m[MEAS_GRASP_ROT],
            internal_force=s.internal_force,
            grasp_force=(m[MEAS_FORCE_L], m[MEAS_FORCE_R]),
        )
        self._last_state = s
        return reward, info
