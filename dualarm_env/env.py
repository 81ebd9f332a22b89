"""``DualArmCarry-v0``: two arms carry one grasped bar to a goal pose (MuJoCo, Gymnasium)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from . import kinematics as K
from . import model as M
from . import kernels
from . import projection as P
from .config import load_env_config
from .exceptions import InvalidInput
from .tasks import TASK_PRESETS, hold, pose_table

__all__ = ["DualArmCarryEnv", "ACTION_MODES", "TASK_PRESETS"]

ACTION_MODES = ("master", "object", "projected", "free")

_SETTLE_STEPS = 100  # physics steps (0.1 s) the arms settle under the payload at reset
_MAX_GOAL_DRAWS = 16  # redraws of a goal closer than min_goal_distance to the start
# Largest relative twist of the hands the feed-forward command may leave [m/s], [rad/s].
_RESIDUAL_LINEAR = 0.002
_RESIDUAL_ANGULAR = 0.02


class DualArmCarryEnv(MujocoEnv):
    r"""Two 6R arms (Zhuang et al., Table 1; right = mirror of left) carry a grasped bar to a goal.

    ## Description
    The dual-arm robot of "Structure Design and Kinematic Analysis of Dual-arm Robot" holds a
    0.16 m bar (0.06 m square section, 0.3-0.5 kg) between its two tool tips, each hand welded to one end of the bar (MuJoCo weld
    equality constraints: the grasp). The left arm is the master; the right arm, the slave,
    follows through the paper's closed-chain velocity constraint, enforced as a projection of the
    agent's action. The task: bring the bar from a random start pose to a random goal pose
    (green ghost) without breaking the grasp.

    Each step the action becomes joint rates ``qd`` [rad/s] for both arms (see Action Space),
    which are integrated into a joint reference ``q_ref += qd * dt``; position servos track
    ``q_ref + (kv/kp) qd`` (the shift is velocity feed-forward). Physics: timestep 1 ms
    (``model.opt.timestep``), ``frame_skip`` = 20, so control runs at 50 Hz; 250 steps (5 s, the
    paper's trajectory duration) before truncation when made with ``gymnasium.make``.

    ## Action Space
    ``Box(-1, 1)``; values outside are clipped to the box; NaN/inf or a wrong shape raise
    ``ValueError``. With ``action_smoothing = b > 0`` the clipped action ``a_t`` first passes a
    first-order low-pass, ``c_t = b c_{t-1} + (1 - b) a_t`` (``c = 0`` at reset; time constant
    ``dt / (1 - b)``), and ``c_t`` is what the table below calls the action; ``b = 0`` (the
    default) gives ``c_t = a_t``. With ``v = max_joint_speed`` [rad/s]:

    | action_mode | dim | meaning of the action |
    |---|---|---|
    | ``"master"`` (default) | 6 | master joint rates ``qd_l = v a``; slave ``qd_r = J_r^+ (G(r) J_l qd_l + k e)`` |
    | ``"object"`` | 6 | object twist: linear ``max_object_speed a[:3]`` [m/s], angular ``max_object_angular_speed a[3:]`` [rad/s], world frame; both arms follow through their Jacobians |
    | ``"projected"`` | 12 | both arms' rates ``v a``, projected onto the closest rates (Euclidean metric on joint rates [rad/s]) that satisfy ``G(r) J_l qd_l - J_r qd_r = -k e`` |
    | ``"free"`` | 12 | both arms' rates ``v a``, no projection (the ablation) |

    ``J`` are the tool Jacobians at the joint reference (world frame, rows (v, w)), ``r`` the
    vector from the left to the right tool point, ``G(r)`` moves a twist's reference point by
    ``r``, ``e`` the reference's grasp error (right hand pose against where the grasp puts it)
    and ``k = closure_gain`` [1/s]. ``J^+`` is a damped pseudo-inverse (singular-value filtered
    below 0.02). When the resulting rates exceed ``max_joint_speed``, would cross a joint limit,
    or (near a singularity, where the damped inverse cannot follow) would leave the hands a
    relative twist above 2 mm/s or 0.02 rad/s, the whole command (both arms) is scaled down so
    the constraint still holds; ``info["scale"]``
    is that factor and ``info["cond_left"]``/``info["cond_right"]`` the Jacobians' condition
    numbers. In ``"free"`` mode rates are clipped per joint.

    ## Observation Space
    ``Box(low, high, (58,) or (64,), float32)``; world frame, quaternions (w, x, y, z); every entry
    is clipped to the range below:

    | index | meaning | unit | range |
    |---|---|---|---|
    | 0-5 | left (master) joint angles | rad | +-2 pi |
    | 6-11 | right (slave) joint angles | rad | +-2 pi |
    | 12-17 | left joint velocities | rad/s | +-50 |
    | 18-23 | right joint velocities | rad/s | +-50 |
    | 24-26 | object position | m | +-5 |
    | 27-30 | object orientation quaternion | - | +-1 |
    | 31-33 | goal position | m | +-5 |
    | 34-37 | goal orientation quaternion | - | +-1 |
    | 38-40 | position error, goal - object | m | +-10 |
    | 41-43 | orientation error, rotation vector from object to goal | rad | +-pi |
    | 44-45 | left, right grasp force magnitude | N | 0 to 1e4 |
    | 46-47 | left, right grasp torque magnitude | N m | 0 to 1e4 |
    | 48 | internal force between the hands (+ stretch, - squeeze) | N | +-1e4 |
    | 49 | grasp position error (hands' relative pose vs. at reset) | m | 0 to 10 |
    | 50 | grasp rotation error | rad | 0 to pi |
    | 51 | fraction of the episode elapsed, step / max_episode_steps | - | 0 to 1 |
    | 52- | previous command ``c_t`` (6 or 12 entries; the clipped action when ``action_smoothing`` = 0) | - | +-1 |

    ## Rewards
    ``reward = sum of info["reward_<term>"]``:

    | term | value |
    |---|---|
    | ``pos`` | ``-pos_weight * |p_goal - p_obj|`` [per m] |
    | ``rot`` | ``-rot_weight * angle(R_goal R_obj^T)`` [per rad] |
    | ``success`` | ``+success_weight`` on a step that meets the success tolerances |
    | ``action_rate`` | ``-action_rate_weight * |a_t - a_{t-1}|^2`` (the agent's clipped actions; ``a_0 = 0``) |
    | ``joint_jerk`` | ``-joint_jerk_weight * mean(jerk^2)``, jerk [rad/s^3] of the measured joint angles by third differences at the control rate |
    | ``internal_force`` | ``-internal_force_weight * |f_int|`` [per N] |
    | ``drop`` | ``-drop_weight`` on the step a grasp breaks |

    ## Starting State
    The bar's start and goal poses are drawn uniformly from the task preset's table of 2048
    holdable poses (``dualarm_env.tasks``; argument ``task``). ``"default"``: centre uniform in a
    box of +-(4, 5, 4) cm around (0.38, 0, 0.32) m, tilt up to 10 deg about a uniform axis;
    ``"hard"``: +-(8, 10, 8) cm, up to 25 deg. A pose is holdable when both arms reach it by IK
    from the home pose with 0.05 rad margin to every joint limit and manipulability >= 2e-4.
    The goal is redrawn (at most 16 times) while it is within ``min_goal_distance`` = 2 cm of the
    start. Reset never runs IK unless ``start_pose`` is given. The arms start at the table's
    joint angles and settle for 0.1 s under the payload with the servos holding those angles
    (the bar sags by about 2 mm and 0.5 deg at 0.45 kg), the payload mass is uniform in
    ``object_mass_range`` [kg] and its centre-of-mass offset uniform in
    ``[-com_offset_range, com_offset_range]^3`` [m]. ``reset(options=...)`` accepts
    ``start_pose``/``goal_pose`` (7-vectors: position [m], quaternion) and ``object_mass``
    [kg], ``com_offset`` (3,) [m].

    ## Episode End
    Terminates on success (if ``terminate_on_success``) — bar within ``success_pos_tol`` [m] and
    ``success_rot_tol_deg`` [deg] of the goal with both grasps intact — or when a grasp breaks:
    a hand's grasp force exceeds ``grip_force_limit`` [N] or its torque ``grip_torque_limit``
    [N m]; that weld is released. Truncates on a physics error (MuJoCo warning or non-finite
    state; ``info["physics_error"]`` says which) and, through ``gymnasium.make``, after
    ``max_episode_steps`` = 250.

    ## Info
    Every ``reward_<term>``; ``is_success`` (bool); ``pos_error`` [m] and ``rot_error`` [rad] to
    the goal; ``grasp_error_pos`` [m] / ``grasp_error_rot`` [rad] (the hands' relative pose against
    its value at reset, measured); ``internal_force`` [N]; ``grasp_force`` (left, right) [N];
    ``grasp_broken`` (bool); ``scale`` (the command's scale factor); ``cond_left``/``cond_right``;
    ``physics_error`` (None or the reason). ``metadata["mujoco_version"]`` is MuJoCo's version.

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | action_mode | "master" | one of "master", "object", "projected", "free" |
    | task | "default" | task preset name ("default", "hard") |
    | frame_skip | 20 | physics steps per control step |
    | max_joint_speed | 1.0 | joint rate at action 1 [rad/s] |
    | max_object_speed | 0.15 | object speed at action 1, "object" mode [m/s] |
    | max_object_angular_speed | 0.5 | object angular speed at action 1, "object" mode [rad/s] |
    | closure_gain | 10.0 | grasp-error feedback gain k [1/s] |
    | action_smoothing | 0.0 | low-pass coefficient b of the action, in [0, 1); 0 = off |
    | pos_weight | 5.0 | weight of the position error term |
    | rot_weight | 1.0 | weight of the orientation error term |
    | success_weight | 10.0 | success bonus |
    | action_rate_weight | 0.05 | weight of the action-rate term |
    | joint_jerk_weight | 2e-08 | weight of the joint-jerk term [per (rad/s^3)^2] |
    | internal_force_weight | 0.01 | weight of the internal-force term |
    | drop_weight | 50.0 | penalty when a grasp breaks |
    | success_pos_tol | 0.01 | success position tolerance [m] |
    | success_rot_tol_deg | 5.0 | success orientation tolerance [deg] |
    | terminate_on_success | True | end the episode on success |
    | grip_force_limit | 30.0 | grasp force that breaks a hand's grasp [N] |
    | grip_torque_limit | 3.0 | grasp torque that breaks a hand's grasp [N m] |
    | object_mass_range | (0.3, 0.5) | payload mass range [kg] |
    | com_offset_range | 0.02 | payload centre-of-mass offset half range [m] |
    | max_episode_steps | 250 | used for the elapsed-time observation |
    | config | None | path of a YAML preset whose keys are these arguments |
    | render_mode | None | "human", "rgb_array" or "depth_array" |
    | width | 480 | render width [px] |
    | height | 480 | render height [px] |
    | camera_name | "front" | render camera |

    ## Version History
    * v0: initial release (MuJoCo >= 3.2, Gymnasium >= 1.0).
    """

    metadata = {
        "render_modes": ["human", "rgb_array", "depth_array"],
        "render_fps": 50,
        "mujoco_version": mujoco.__version__,
    }

    def __init__(
        self,
        action_mode: str = "master",
        task: str = "default",
        frame_skip: int = 20,
        max_joint_speed: float = 1.0,
        max_object_speed: float = 0.15,
        max_object_angular_speed: float = 0.5,
        closure_gain: float = 10.0,
        action_smoothing: float = 0.0,
        pos_weight: float = 5.0,
        rot_weight: float = 1.0,
        success_weight: float = 10.0,
        action_rate_weight: float = 0.05,
        joint_jerk_weight: float = 2e-8,
        internal_force_weight: float = 0.01,
        drop_weight: float = 50.0,
        success_pos_tol: float = 0.01,
        success_rot_tol_deg: float = 5.0,
        terminate_on_success: bool = True,
        grip_force_limit: float = 30.0,
        grip_torque_limit: float = 3.0,
        object_mass_range: tuple[float, float] = (0.3, 0.5),
        com_offset_range: float = 0.02,
        max_episode_steps: int = 250,
        config: str | Path | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str = "front",
    ):
        kwargs = dict(locals())
        for key in ("self", "__class__", "config"):
            kwargs.pop(key, None)
        if config is not None:
            kwargs.update(load_env_config(config, allowed=set(kwargs)))
        self._kwargs = kwargs
        self._validate(kwargs)
        for key, value in kwargs.items():
            if key not in ("render_mode", "width", "height", "camera_name", "frame_skip"):
                setattr(self, key, value)
        self.object_mass_range = tuple(float(v) for v in self.object_mass_range)
        self._task = dict(TASK_PRESETS[self.task])
        self._table = pose_table(self.task)
        self._n_act = 6 if self.action_mode in ("master", "object") else 12
        self._obs_low, self._obs_high = _observation_bounds(self._n_act)
        observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        MujocoEnv.__init__(
            self,
            str(M.SCENE_PATH),
            kwargs["frame_skip"],
            observation_space=observation_space,
            render_mode=kwargs["render_mode"],
            width=kwargs["width"],
            height=kwargs["height"],
            camera_name=kwargs["camera_name"],
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._n_act,), dtype=np.float32)
        self._setup_indices()

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _validate(kw: dict[str, Any]) -> None:
        def need(cond: bool, key: str, expected: str):
            if not cond:
                raise InvalidInput(f"{key}={kw[key]!r} is invalid: expected {expected}")

        need(kw["action_mode"] in ACTION_MODES, "action_mode", f"one of {ACTION_MODES}")
        need(kw["task"] in TASK_PRESETS, "task", f"one of {tuple(TASK_PRESETS)}")
        need(isinstance(kw["frame_skip"], int) and kw["frame_skip"] >= 1, "frame_skip", "an int >= 1")
        for key in (
            "max_joint_speed", "max_object_speed", "max_object_angular_speed",
            "success_pos_tol", "success_rot_tol_deg", "grip_force_limit", "grip_torque_limit",
        ):
            need(_finite_number(kw[key]) and kw[key] > 0, key, "a finite number > 0")
        for key in (
            "closure_gain", "pos_weight", "rot_weight", "success_weight", "action_rate_weight",
            "joint_jerk_weight", "internal_force_weight", "drop_weight", "com_offset_range",
        ):
            need(_finite_number(kw[key]) and kw[key] >= 0, key, "a finite number >= 0")
        need(_finite_number(kw["action_smoothing"]) and 0 <= kw["action_smoothing"] < 1,
             "action_smoothing", "a number in [0, 1)")
        mr = kw["object_mass_range"]
        need(
            isinstance(mr, (tuple, list)) and len(mr) == 2 and all(_finite_number(v) for v in mr)
            and 0 < mr[0] <= mr[1],
            "object_mass_range", "(low, high) with 0 < low <= high [kg]",
        )
        need(isinstance(kw["max_episode_steps"], int) and kw["max_episode_steps"] >= 1,
             "max_episode_steps", "an int >= 1")
        need(isinstance(kw["terminate_on_success"], bool), "terminate_on_success", "a bool")
        need(kw["render_mode"] in (None, "human", "rgb_array", "depth_array"), "render_mode",
             "None, 'human', 'rgb_array' or 'depth_array'")

    def _setup_indices(self) -> None:
        m = self.model
        name2id = lambda kind, name: mujoco.mj_name2id(m, kind, name)  # noqa: E731
        self._site_l = name2id(mujoco.mjtObj.mjOBJ_SITE, "left/ee")
        self._site_r = name2id(mujoco.mjtObj.mjOBJ_SITE, "right/ee")
        self._obj_body = name2id(mujoco.mjtObj.mjOBJ_BODY, "object")
        self._goal_mocap = m.body_mocapid[name2id(mujoco.mjtObj.mjOBJ_BODY, "goal")]
        self._eq_l = name2id(mujoco.mjtObj.mjOBJ_EQUALITY, "left/grasp")
        self._eq_r = name2id(mujoco.mjtObj.mjOBJ_EQUALITY, "right/grasp")
        self._home_key = name2id(mujoco.mjtObj.mjOBJ_KEY, "home")
        self._home_q = m.key_qpos[self._home_key][:12].copy()
        self._obj_qpos = m.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, "object")]
        self._obj_qvel = m.jnt_dofadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, "object")]
        self._nominal_mass = float(m.body_mass[self._obj_body])
        self._nominal_inertia = m.body_inertia[self._obj_body].copy()
        self._nominal_ipos = m.body_ipos[self._obj_body].copy()
        # The compiler marks a body whose inertial frame is its own frame as "same frame" and then
        # ignores body_ipos; the payload's centre-of-mass offset needs it read.
        m.body_sameframe[self._obj_body] = 0
        self._q_lo = np.concatenate([K.LEFT_ARM.q_min, K.RIGHT_ARM.q_min])
        self._q_hi = np.concatenate([K.LEFT_ARM.q_max, K.RIGHT_ARM.q_max])
        self._ctrl_lo, self._ctrl_hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
        kp = m.actuator_gainprm[:12, 0]
        kv = -m.actuator_biasprm[:12, 2]
        self._ff = kv / kp  # velocity feed-forward shift [s]
        self._ref = mujoco.MjData(m)  # scratch data: kinematics of the joint reference q_ref
        # Jacobians at q_ref (world, rows (v, w)): [0] left tool, [1] right tool, [2] the left
        # chain at the right tool point (G(r) J_l); see _ref_kinematics.
        self._jac = np.zeros((3, 6, m.nv))
        self._need_gj = self.action_mode != "free"
        self._mode_id = kernels.MODE_IDS[self.action_mode]
        # kernels.joint_rates' parameters; entries 0-3 are refreshed from the attributes each step
        self._prm = np.array([
            self.max_joint_speed, self.max_object_speed, self.max_object_angular_speed,
            self.closure_gain, 1.0 / self.dt, P.PINV_EPS, P.PINV_LAMBDA_MAX, _RESIDUAL_LINEAR,
            _RESIDUAL_ANGULAR, P.PROJECTION_DAMPING,
        ])
        self._meas = np.zeros(kernels.MEAS_SIZE)
        self._m = self._meas.tolist()
        self._body_l = int(m.site_bodyid[self._site_l])
        self._obj_T_l = M.object_T_hand("left")
        self._obj_T_r = M.object_T_hand("right")
        self._l_T_obj = np.linalg.inv(self._obj_T_l)
        # Relative pose of the two grasp frames: right hand in the left hand's frame.
        self._l_T_r = self._l_T_obj @ self._obj_T_r
        self._l_R_r = self._l_T_r[:3, :3].copy()
        self._l_p_r = self._l_T_r[:3, 3].copy()
        self._l_p_obj = self._l_T_obj[:3, 3].copy()
        self._dt_ctrl = self.dt
        # Third difference of the joint history at the control rate, per newest ring slot i.
        coef = np.array([1.0, -3.0, 3.0, -1.0]) / self._dt_ctrl**3
        self._jerk_coef = np.array([[coef[(i - j) % 4] for j in range(4)] for i in range(4)])
        self._success_rot_tol = math.radians(self.success_rot_tol_deg)
        self._obs_low64 = self._obs_low.astype(np.float64)
        self._obs_high64 = self._obs_high.astype(np.float64)
        self._obs_buf = np.zeros(self._obs_low.shape)
        self._q_ref = np.zeros(12)
        self._prev_action = np.zeros(self._n_act)
        self._command = np.zeros(self._n_act)
        self._q_hist = np.zeros((4, 12))
        self._hist_i = 0
        self._elapsed = 0
        self._grasp_ok = [True, True]
        self._both_ok = True
        self._rel0 = np.eye(4)
        self._rel0_R = np.eye(3)
        self._rel0_p = np.zeros(3)
        self._warn0 = 0
        self._bind_views()

    # Attributes that are views into MuJoCo's buffers (or into self._jac): pickling would turn
    # them into copies, so they are dropped from the state and bound again on unpickling.
    _VIEWS = (
        "_qpos", "_qvel", "_ctrl", "_warn_n", "_ref_qpos", "_ref_poses", "_poses",
        "_J_l", "_J_r", "_GJ_l", "_jac_rows",
    )

    def _bind_views(self) -> None:
        d, ref, jac = self.data, self._ref, self._jac
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._warn_n = d.warning.number
        self._ref_qpos = ref.qpos[:12]
        sl, sr = self._site_l, self._site_r
        # (p_l, R_l, p_r, R_r) of the tool sites, views: at q_ref (scratch data) and measured
        self._ref_poses = (ref.site_xpos[sl], ref.site_xmat[sl].reshape(3, 3),
                           ref.site_xpos[sr], ref.site_xmat[sr].reshape(3, 3))
        self._poses = (d.site_xpos[sl], d.site_xmat[sl].reshape(3, 3),
                       d.site_xpos[sr], d.site_xmat[sr].reshape(3, 3))
        self._J_l, self._J_r, self._GJ_l = jac[0, :, :6], jac[1, :, 6:12], jac[2, :, :6]
        self._jac_rows = tuple((jac[k, :3], jac[k, 3:]) for k in range(3))

    def __getstate__(self):
        state = self.__dict__.copy()
        for key in self._VIEWS:
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()

    # ------------------------------------------------------------------ kinematics of q_ref
    def _ref_kinematics(self) -> None:
        """Kinematics of the joint reference ``q_ref`` in the scratch data.

        Fills the tool poses ``_ref_poses``, the tool Jacobians ``_J_l``, ``_J_r`` (world frame,
        rows (v, w)) and, except in "free" mode, ``_GJ_l = G(r) J_l``: the left chain's Jacobian
        at the right tool point (``v_r = v_l + w_l x r``), which MuJoCo computes directly.
        """
        m, ref = self.model, self._ref
        self._ref_qpos[:] = self._q_ref
        mujoco.mj_kinematics(m, ref)
        mujoco.mj_comPos(m, ref)
        (pl, rl), (pr, rr), (pg, rg) = self._jac_rows
        mujoco.mj_jacSite(m, ref, pl, rl, self._site_l)
        mujoco.mj_jacSite(m, ref, pr, rr, self._site_r)
        if self._need_gj:
            mujoco.mj_jac(m, ref, pg, rg, self._ref_poses[2], self._body_l)

    def _joint_rates(self, action: np.ndarray):
        """Project the action into both arms' joint rates [rad/s] (the master-slave constraint).

        Returns ``(qd, scale, cond_left, cond_right)``. The arithmetic is
        :func:`dualarm_env.kernels.joint_rates` (compiled); :mod:`dualarm_env.projection` holds
        the numpy reference of each mode, and the tests check the two against each other.
        """
        self._ref_kinematics()
        p_l, R_l, p_r, R_r = self._ref_poses
        prm = self._prm
        prm[0], prm[1], prm[2], prm[3] = (
            self.max_joint_speed, self.max_object_speed, self.max_object_angular_speed,
            self.closure_gain,
        )
        qd = np.empty(12)
        scale, cond_l, cond_r = kernels.joint_rates(
            self._mode_id, action, self._J_l, self._J_r, self._GJ_l, p_l, R_l, p_r, R_r,
            self._l_R_r, self._l_p_r, self._l_p_obj, self._q_ref, self._q_lo, self._q_hi, prm, qd,
        )
        return qd, scale, cond_l, cond_r

    # ------------------------------------------------------------------ measurements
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
        dr = K.rotation_angle(self._rel0[:3, :3].T @ T[:3, :3])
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

    def goal_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self._goal_pos.copy(), self._goal_quat.copy()

    # ------------------------------------------------------------------ the step pipeline
    def _check_action(self, action) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"action must be numeric, got {action!r}") from exc
        if a.shape != (self._n_act,):
            raise InvalidInput(
                f"action must have shape ({self._n_act},) for action_mode={self.action_mode!r}, "
                f"got shape {a.shape}"
            )
        out = np.empty(self._n_act)  # a new array: never the caller's
        if not kernels.clip_action(a, out):
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise InvalidInput(f"action has non-finite entries at indices {bad}: {a}")
        return out

    def step(self, action):
        a = self._check_action(action)
        b = self.action_smoothing
        c = a if b == 0 else b * self._command + (1.0 - b) * a  # the low-pass, when on
        qd, scale, cond_l, cond_r = self._joint_rates(c)
        kernels.advance_reference(
            self._q_ref, qd, self._dt_ctrl, self._ff, self._ctrl_lo, self._ctrl_hi, self._ctrl
        )
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._elapsed += 1
        obs, finite, n_warn = self._observe(c, a)
        physics_error = self._physics_error(finite, n_warn)
        broke = self._check_grip()  # on a break, obs and info keep the wrench that broke it
        reward, info = self._get_rew(broke)
        info.update(
            scale=scale, cond_left=cond_l, cond_right=cond_r,
            grasp_broken=not self._both_ok, physics_error=physics_error,
        )
        self._prev_action = a
        self._command = c
        if self.render_mode == "human":
            self.render()
        terminated = broke or (info["is_success"] and self.terminate_on_success)
        return obs, reward, terminated, physics_error is not None, info

    def _step_mujoco_simulation(self, ctrl, n_frames):
        # Gymnasium's version also runs mj_rnePostConstraint; nothing here needs cfrc_ext.
        # (step() inlines this; do_simulation() stays usable.)
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)

    def _physics_error(self, finite: bool, n_warn: int) -> str | None:
        if n_warn > self._warn0:
            counts = self._warn_n
            names = [mujoco.mjtWarning(i).name for i in range(len(counts)) if counts[i] > 0]
            self._warn0 = n_warn
            return "MuJoCo warning: " + ", ".join(names)
        return None if finite else "non-finite state"

    def _observe(self, command: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, bool, int]:
        """Measure once (``self._meas``, layout in :data:`dualarm_env.kernels.MEAS_SIZE`), push
        the joint angles into the jerk history, build the observation. Returns ``(obs, state is
        finite, MuJoCo's total warning count)``."""
        if self._both_ok:
            f = self.data.efc_force[:12]  # weld forces on the hands, left then right
        else:
            f = -self.grasp_wrenches().ravel()
        p_l, R_l, p_r, R_r = self._poses
        obs = np.empty(self._obs_buf.shape, np.float32)
        self._hist_i = slot = (self._hist_i + 1) & 3
        finite, n_warn = kernels.observe(
            f, p_l, R_l, p_r, R_r, self._rel0_R, self._rel0_p, self._both_ok, self._qpos,
            self._qvel, self._obj_qpos, self._goal_pos, self._goal_quat,
            min(self._elapsed / self.max_episode_steps, 1.0), command, action, self._prev_action,
            self._q_hist, slot, self._jerk_coef, self._warn_n,
            self._obs_low64, self._obs_high64, self._obs_buf, obs, self._meas,
        )
        self._m = self._meas.tolist()
        return obs, finite, n_warn

    def _check_grip(self) -> bool:
        broke = False
        m = self._m
        for k, eq in enumerate((self._eq_l, self._eq_r)):
            if self._grasp_ok[k] and (m[6 + k] > self.grip_force_limit or m[8 + k] > self.grip_torque_limit):
                self._grasp_ok[k] = False
                self.data.eq_active[eq] = 0
                broke = True
        self._both_ok = self._grasp_ok[0] and self._grasp_ok[1]
        return broke

    def _get_rew(self, broke: bool):
        m = self._m
        pos_err, rot_err, f_int = m[13], m[14], m[10]
        success = pos_err < self.success_pos_tol and rot_err < self._success_rot_tol and self._both_ok
        # mean squared jerk of the 12 joints (third differences need 3 steps of history)
        jerk_term = -self.joint_jerk_weight * m[15] / 12.0 if self._elapsed >= 3 else 0.0
        r_pos = -self.pos_weight * pos_err
        r_rot = -self.rot_weight * rot_err
        r_success = self.success_weight if success else 0.0
        r_rate = -self.action_rate_weight * m[16]
        r_force = -self.internal_force_weight * abs(f_int)
        r_drop = -self.drop_weight if broke else 0.0
        reward = r_pos + r_rot + r_success + r_rate + jerk_term + r_force + r_drop
        info = {
            "reward_pos": r_pos, "reward_rot": r_rot, "reward_success": r_success,
            "reward_action_rate": r_rate, "reward_joint_jerk": jerk_term,
            "reward_internal_force": r_force, "reward_drop": r_drop,
            "is_success": success, "pos_error": pos_err, "rot_error": rot_err,
            "grasp_error_pos": m[11], "grasp_error_rot": m[12], "internal_force": f_int,
            "grasp_force": (m[6], m[7]),
        }
        return reward, info

    # ------------------------------------------------------------------ reset
    def reset_model(self):
        opts = getattr(self, "_reset_options", None) or {}
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        d.eq_active[self._eq_l] = d.eq_active[self._eq_r] = 1
        self._grasp_ok = [True, True]
        self._both_ok = True
        # payload
        mass = opts.get("object_mass")
        if mass is None:
            mass = rng.uniform(*self.object_mass_range)
        com = opts.get("com_offset")
        if com is None:
            com = rng.uniform(-self.com_offset_range, self.com_offset_range, 3)
        self._set_payload(_positive("object_mass", mass), _vector("com_offset", com, 3))
        # start and goal
        start = opts.get("start_pose")
        goal = opts.get("goal_pose")
        q_start = T_start = None
        if start is not None:
            T_start = _pose_from_7("start_pose", start)
            q_start, ok = hold(T_start)
            if not ok:
                raise InvalidInput(
                    f"start_pose {np.asarray(start).tolist()} cannot be held by both arms (IK from the "
                    "home pose within the joint limits and away from singularities)"
                )
        if goal is not None:
            T_goal = _pose_from_7("goal_pose", goal)
        if start is None or goal is None:
            T_s, q_s, T_g = self._sample_task(rng, T_start, q_start)
            T_start, q_start = T_s, q_s
            if goal is None:
                T_goal = T_g
        d.qpos[:12] = q_start
        d.qpos[self._obj_qpos : self._obj_qpos + 3] = T_start[:3, 3]
        d.qpos[self._obj_qpos + 3 : self._obj_qpos + 7] = _mat2quat(T_start[:3, :3])
        d.qvel[:] = 0
        d.ctrl[:12] = q_start
        self._goal_pos = T_goal[:3, 3].copy()
        self._goal_R = T_goal[:3, :3].copy()
        self._goal_quat = _mat2quat(self._goal_R)
        self._obs_buf[31:34] = self._goal_pos
        self._obs_buf[34:38] = self._goal_quat
        d.mocap_pos[self._goal_mocap] = self._goal_pos
        d.mocap_quat[self._goal_mocap] = self._goal_quat
        # Let the arms settle under the payload (0.1 s, servos holding q_start) so an episode
        # does not start with the payload's sag transient.
        mujoco.mj_step(m, d, nstep=_SETTLE_STEPS)
        mujoco.mj_forward(m, d)
        self._q_ref = np.array(q_start, dtype=float)
        self._rel0 = self._relative_hand_pose()
        self._rel0_R = self._rel0[:3, :3].copy()
        self._rel0_p = self._rel0[:3, 3].copy()
        self._warn0 = int(d.warning.number.sum())
        self._prev_action = np.zeros(self._n_act)
        self._q_hist[:] = d.qpos[:12]
        self._hist_i = 0
        self._elapsed = 0
        self._command = np.zeros(self._n_act)
        obs, _, _ = self._observe(self._command, self._prev_action)
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None:
            unknown = set(options) - {"start_pose", "goal_pose", "object_mass", "com_offset"}
            if unknown:
                raise InvalidInput(
                    f"unknown reset option(s) {sorted(unknown)}; expected start_pose, goal_pose, "
                    "object_mass, com_offset"
                )
        self._reset_options = options
        try:
            obs, info = super().reset(seed=seed, options=options)
        finally:
            self._reset_options = None
        info = dict(info, pos_error=self._m[13], rot_error=self._m[14],
                    object_mass=float(self.model.body_mass[self._obj_body]))
        return obs, info

    def _set_payload(self, mass: float, com: np.ndarray) -> None:
        m = self.model
        m.body_mass[self._obj_body] = mass
        m.body_inertia[self._obj_body] = self._nominal_inertia * (mass / self._nominal_mass)
        m.body_ipos[self._obj_body] = self._nominal_ipos + com

    def _sample_task(self, rng, T_start=None, q_start=None):
        """(start pose, its joint angles, goal pose) drawn from the preset's pose table."""
        poses, qs = self._table
        if T_start is None:
            i = int(rng.integers(len(poses)))
            T_start, q_start = _pose_from_7("start", poses[i]), qs[i].copy()
        for _ in range(_MAX_GOAL_DRAWS):
            j = int(rng.integers(len(poses)))
            if np.linalg.norm(poses[j, :3] - T_start[:3, 3]) >= self._task["min_goal_distance"]:
                break
        return T_start, q_start, _pose_from_7("goal", poses[j])


def _observation_bounds(n_act: int) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of the observation table in the class docstring."""
    two_pi = 2 * math.pi
    spans = [
        (12, -two_pi, two_pi), (12, -50.0, 50.0), (3, -5.0, 5.0), (4, -1.0, 1.0), (3, -5.0, 5.0),
        (4, -1.0, 1.0), (3, -10.0, 10.0), (3, -math.pi, math.pi), (4, 0.0, 1e4), (1, -1e4, 1e4),
        (1, 0.0, 10.0), (1, 0.0, math.pi), (1, 0.0, 1.0), (n_act, -1.0, 1.0),
    ]
    low = np.concatenate([np.full(n, lo) for n, lo, _ in spans]).astype(np.float32)
    high = np.concatenate([np.full(n, hi) for n, _, hi in spans]).astype(np.float32)
    return low, high


def _finite_number(x) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool) and math.isfinite(x)


def _positive(name: str, x) -> float:
    if not _finite_number(x) or x <= 0:
        raise InvalidInput(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def _vector(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,) or not np.isfinite(a).all():
        raise InvalidInput(f"{name} must be {n} finite numbers, got {x!r}")
    return a


def _mat2quat(R) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def _pose_from_7(name: str, x) -> np.ndarray:
    a = _vector(name, x, 7)
    n = np.linalg.norm(a[3:])
    if n < 1e-9:
        raise InvalidInput(f"{name} quaternion (w, x, y, z) must be non-zero, got {a[3:]}")
    T = np.eye(4)
    T[:3, 3] = a[:3]
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, a[3:] / n)
    T[:3, :3] = R.reshape(3, 3)
    return T
