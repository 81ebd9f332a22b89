"""The action pipeline every dual-arm task shares: the action through the low-pass or the jerk
integrator and the residual's scripted base into a command, the command through the action
mode's projection (the master-slave constraint, compiled: :func:`dualarm_env.control.kernels.joint_rates`;
its numpy reference: :mod:`dualarm_env.control.projection`) into joint rates, integrated into the
servos' joint reference; and the views of MuJoCo's buffers that the compiled kernels read.

The fourth layer of :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` (see
:mod:`dualarm_env.envs.carry.scene`).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from dualarm_env.control import kernels as kernels
from dualarm_env.control import projection as P
from dualarm_env.control.modes import ACTION_MODES as MODES
from dualarm_env.envs.carry import measure
from dualarm_env.envs.carry.checks import check_action, vector
from dualarm_env.envs.carry.imperfect import ImperfectRobot
from dualarm_env.envs.carry.residual import ResidualBase

__all__ = ["ActionPipeline"]


class ActionPipeline(ImperfectRobot):
    """Action -> command -> joint rates -> joint reference (see the module docstring)."""

    _residual: ResidualBase | None
    _filter_sl: slice | None
    _rate_sl: slice | None

    def _setup_pipeline(self) -> None:
        """The projection's parameters, the scratch data for the reference's kinematics, the command state."""
        m, p = self.model, self._p
        kp = m.actuator_gainprm[:12, 0]
        kv = -m.actuator_biasprm[:12, 2]
        self._ff = kv / kp  # velocity feed-forward shift [s]
        self._ref = mujoco.MjData(m)  # scratch data: kinematics of the joint reference q_ref
        # Jacobians at q_ref (world, rows (v, w)): [0] left tool, [1] right tool, [2] the left
        # chain at the right tool point (G(r) J_l); see _ref_kinematics.
        self._jac = np.zeros((3, 6, m.nv))
        self._need_gj = MODES[p.action_mode].needs_left_jacobian_at_right_tool
        self._mode_id = MODES[p.action_mode].kernel_id
        self._prm = kernels.projection_parameters(
            p.max_joint_speed, p.max_object_speed, p.max_object_angular_speed, p.closure_gain, self.dt
        )
        self._q_ref = np.zeros(12)
        self._command = np.zeros(self._n_act)
        self._stage = np.zeros(self._n_act)

    def _check_action(self, action) -> np.ndarray:
        return check_action(action, self._n_act, self._p.action_mode)

    def _ref_kinematics(self, q_ref: np.ndarray) -> None:
        """Kinematics of the joint reference ``q_ref`` (12,) in the scratch data.

        Fills the tool poses ``_ref_poses``, the tool Jacobians ``_J_l``, ``_J_r`` (world frame,
        rows (v, w)) and, where the mode needs it (its registry entry), ``_GJ_l = G(r) J_l``: the
        left chain's Jacobian at the right tool point (``v_r = v_l + w_l x r``), which MuJoCo computes directly.
        """
        m, ref = self.model, self._ref
        self._ref_qpos[:] = q_ref
        mujoco.mj_kinematics(m, ref)
        mujoco.mj_comPos(m, ref)
        (pl, rl), (pr, rr), (pg, rg) = self._jac_rows
        mujoco.mj_jacSite(m, ref, pl, rl, self._site_l)
        mujoco.mj_jacSite(m, ref, pr, rr, self._site_r)
        if self._need_gj:
            mujoco.mj_jac(m, ref, pg, rg, self._ref_poses[2], self._body_l)

    def joint_rates(self, action: np.ndarray):
        """Project the action into both arms' joint rates [rad/s] (the master-slave constraint).

        Returns ``(qd, scale, cond_left, cond_right)``. The arithmetic is
        :func:`dualarm_env.control.kernels.joint_rates` (compiled); :mod:`dualarm_env.control.projection` holds
        the numpy reference of each mode, and the tests check the two against each other.
        """
        self._ref_kinematics(self._q_ref)
        qd = np.empty(12)
        scale, cond_l, cond_r = kernels.joint_rates(self._rate_in, action, qd)
        return qd, scale, cond_l, cond_r

    def projection_inputs(self, action, q_ref=None) -> P.ProjectionInputs:
        """What this step's projection reads, as a :class:`~dualarm_env.control.projection.ProjectionInputs`
        (copies): at the current joint reference, or at ``q_ref`` (12,) [rad] if given.

        ``projection.joint_rates(inputs)`` is the numpy reference of what ``step`` computes
        (compiled) from the same inputs, ``kernels.project(inputs)``.
        """
        a = self._check_action(action)
        q = self._q_ref.copy() if q_ref is None else vector("q_ref", q_ref, 12)
        self._ref_kinematics(q)
        p_l, R_l, p_r, R_r = (x.copy() for x in self._ref_poses)
        p = self._p
        return P.ProjectionInputs(
            mode=p.action_mode,
            action=a,
            q_ref=q,
            q_lo=self._q_lo.copy(),
            q_hi=self._q_hi.copy(),
            J_l=self._J_l.copy(),
            J_r=self._J_r.copy(),
            GJ_l=self._GJ_l.copy(),
            p_l=p_l,
            R_l=R_l,
            p_r=p_r,
            R_r=R_r,
            l_R_r=self._l_R_r.copy(),
            l_p_r=self._l_p_r.copy(),
            l_p_obj=self._l_p_obj.copy(),
            dt=self.dt,
            max_joint_speed=p.max_joint_speed,
            max_object_speed=p.max_object_speed,
            max_object_angular_speed=p.max_object_angular_speed,
            closure_gain=p.closure_gain,
        )

    def _command_of(self, a: np.ndarray) -> tuple[np.ndarray, Any]:
        """``(c, u)``: the command the clipped action ``a`` makes (through the low-pass or the jerk
        integrator, when on) and what the projection is given (with a residual base: the scripted
        carry's action plus ``c``)."""
        b = self._p.action_smoothing
        if self._integrator is not None:  # the action is the command's jerk
            c = self._integrator.step(a)
        elif self._filter_sl is not None:  # two stages: d_t = b d_t-1 + (1 - b) a_t, c_t = b c_t-1 + (1 - b) d_t
            self._stage = b * self._stage + (1.0 - b) * a
            c = b * self._command + (1.0 - b) * self._stage
        else:
            c = a if b == 0 else b * self._command + (1.0 - b) * a  # the low-pass, when on
        return c, (c if self._residual is None else self._residual.command(c))  # the scripted carry + c

    def _drive(self, u) -> tuple[float, float, float]:
        """Project ``u`` (``action_latency`` steps late, when set) into joint rates, advance the
        joint reference and run the control step's physics. Returns ``(scale, cond_l, cond_r)``."""
        if self._p.action_latency:  # the servos get the command of action_latency steps ago
            self._cmd_fifo.append(u)
            qd, scale, cond_l, cond_r = self.joint_rates(self._cmd_fifo.popleft())
        else:
            qd, scale, cond_l, cond_r = self.joint_rates(u)
        kernels.advance_reference(self._q_ref, qd, self._dt_ctrl, self._ff, self._ctrl_lo, self._ctrl_hi, self._ctrl)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        return scale, cond_l, cond_r

    def _controller_view(self, obs: np.ndarray) -> None:
        """The controller's own observed state: the low-pass's first stage, or the integrator's rate."""
        if self._filter_sl is not None:
            obs[self._filter_sl] = self._stage
        elif self._rate_sl is not None:
            obs[self._rate_sl] = self._integrator.observed_rate()  # type: ignore[union-attr]

    def _reset_controller(self, obs: np.ndarray) -> None:
        """At reset: the filter stage and the integrator at rest, and observed so."""
        self._stage = np.zeros(self._n_act)
        if self._filter_sl is not None:
            obs[self._filter_sl] = 0.0
        if self._integrator is not None:
            self._integrator.reset()
            obs[self._rate_sl] = 0.0

    # Attributes that are views into MuJoCo's buffers (or into self._jac): pickling would turn
    # them into copies, so they are dropped from the state and bound again on unpickling.
    _VIEWS = (
        "_qpos",
        "_qvel",
        "_ctrl",
        "_warn_n",
        "_ref_qpos",
        "_ref_poses",
        "_poses",
        "_J_l",
        "_J_r",
        "_GJ_l",
        "_jac_rows",
        "_rate_in",
        "_obs_in",
    )

    def _bind_views(self) -> None:
        d, ref, jac = self.data, self._ref, self._jac
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._warn_n = d.warning.number
        self._ref_qpos = ref.qpos[:12]
        sl, sr = self._site_l, self._site_r
        # (p_l, R_l, p_r, R_r) of the tool sites, views: at q_ref (scratch data) and measured
        self._ref_poses = (
            ref.site_xpos[sl],
            ref.site_xmat[sl].reshape(3, 3),
            ref.site_xpos[sr],
            ref.site_xmat[sr].reshape(3, 3),
        )
        self._poses = (d.site_xpos[sl], d.site_xmat[sl].reshape(3, 3), d.site_xpos[sr], d.site_xmat[sr].reshape(3, 3))
        self._J_l, self._J_r, self._GJ_l = jac[0, :, :6], jac[1, :, 6:12], jac[2, :, :6]
        self._jac_rows = tuple((jac[k, :3], jac[k, 3:]) for k in range(3))
        # The kernels' named inputs: these very buffers, which the step rewrites in place.
        (p_l, R_l, p_r, R_r), (mp_l, mR_l, mp_r, mR_r) = self._ref_poses, self._poses
        self._rate_in = kernels.RateInputs(
            mode=self._mode_id, J_l=self._J_l, J_r=self._J_r, GJ_l=self._GJ_l, p_l=p_l, R_l=R_l, p_r=p_r, R_r=R_r,
            l_R_r=self._l_R_r, l_p_r=self._l_p_r, l_p_obj=self._l_p_obj, q_ref=self._q_ref, q_lo=self._q_lo,
            q_hi=self._q_hi, prm=self._prm,
        )  # fmt: skip
        self._obs_in = measure.ObserveBuffers(
            p_l=mp_l, R_l=mR_l, p_r=mp_r, R_r=mR_r, rel0_R=self._rel0_R, rel0_p=self._rel0_p, qpos=self._qpos,
            qvel=self._qvel, obj=self._obj_qpos, goal_pos=self._goal_pos, goal_quat=self._goal_quat,
            q_hist=self._q_hist, jerk_coef=self._jerk_coef, warnings=self._warn_n, lo=self._obs_low64,
            hi=self._obs_high64, buf=self._obs_buf, meas=self._meas,
        )  # fmt: skip

    def __getstate__(self):
        state = self.__dict__.copy()
        for key in self._VIEWS:
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()
