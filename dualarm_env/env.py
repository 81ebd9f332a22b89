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


def _rotvec_between(R_target, R) -> np.ndarray:
    """World-frame rotation vector [rad] taking R to R_target."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (R_target @ R.T).ravel())
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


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
    ``ValueError``. With ``v = max_joint_speed`` [rad/s]:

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
    | 52- | previous action (6 or 12 entries) | - | +-1 |

    ## Rewards
    ``reward = sum of info["reward_<term>"]``:

    | term | value |
    |---|---|
    | ``pos`` | ``-pos_weight * |p_goal - p_obj|`` [per m] |
    | ``rot`` | ``-rot_weight * angle(R_goal R_obj^T)`` [per rad] |
    | ``success`` | ``+success_weight`` on a step that meets the success tolerances |
    | ``action_rate`` | ``-action_rate_weight * |a_t - a_{t-1}|^2`` |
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
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._J_l = np.zeros((6, 6))
        self._J_r = np.zeros((6, 6))
        self._obj_T_l = M.object_T_hand("left")
        self._obj_T_r = M.object_T_hand("right")
        self._l_T_obj = np.linalg.inv(self._obj_T_l)
        # Relative pose of the two grasp frames: right hand in the left hand's frame.
        self._l_T_r = self._l_T_obj @ self._obj_T_r
        self._l_R_r = self._l_T_r[:3, :3].copy()
        self._l_p_r = self._l_T_r[:3, 3].copy()
        self._l_p_obj = self._l_T_obj[:3, 3].copy()
        self._dt_ctrl = self.dt
        self._inv_dt3 = 1.0 / self._dt_ctrl**3
        self._success_rot_tol = math.radians(self.success_rot_tol_deg)
        self._q_ref = np.zeros(12)
        self._prev_action = np.zeros(self._n_act)
        self._q_hist = np.zeros((4, 12))
        self._elapsed = 0
        self._grasp_ok = np.ones(2, bool)
        self._rel0 = np.eye(4)
        self._warn0 = 0

    # ------------------------------------------------------------------ kinematics of q_ref
    def _ref_kinematics(self):
        """Tool poses (world) and Jacobians (world, rows (v, w)) of both arms at q_ref."""
        ref = self._ref
        ref.qpos[:12] = self._q_ref
        mujoco.mj_kinematics(self.model, ref)
        mujoco.mj_comPos(self.model, ref)
        for site, J in ((self._site_l, self._J_l), (self._site_r, self._J_r)):
            mujoco.mj_jacSite(self.model, ref, self._jacp, self._jacr, site)
            off = 0 if J is self._J_l else 6
            J[:3] = self._jacp[:, off : off + 6]
            J[3:] = self._jacr[:, off : off + 6]
        return (
            ref.site_xpos[self._site_l], ref.site_xmat[self._site_l].reshape(3, 3),
            ref.site_xpos[self._site_r], ref.site_xmat[self._site_r].reshape(3, 3),
        )

    def _closure_feedback(self, p_l, R_l, p_r, R_r) -> np.ndarray:
        """Feedback twist for the right hand: ``closure_gain`` times its pose error [m, rad]."""
        R_des = R_l @ self._l_R_r
        p_des = p_l + R_l @ self._l_p_r
        e = np.empty(6)
        e[:3] = p_des - p_r
        e[3:] = _rotvec_between(R_des, R_r)
        return self.closure_gain * e

    def _joint_rates(self, action: np.ndarray):
        """Project the action into both arms' joint rates [rad/s] (the master-slave constraint)."""
        v = self.max_joint_speed
        lo = np.maximum(-v, (self._q_lo - self._q_ref) / self._dt_ctrl)
        hi = np.minimum(v, (self._q_hi - self._q_ref) / self._dt_ctrl)
        p_l, R_l, p_r, R_r = self._ref_kinematics()
        if self.action_mode == "free":  # no projection; conditioning reported all the same
            cond_l = P.condition_number(self._J_l)
            cond_r = P.condition_number(self._J_r)
            return np.clip(v * action, lo, hi), 1.0, cond_l, cond_r
        fb = self._closure_feedback(p_l, R_l, p_r, R_r)
        J_r_pinv, cond_r, damped = P.damped_pinv_info(self._J_r)
        mode = self.action_mode
        if mode == "master":
            cond_l = P.condition_number(self._J_l)
            u_ff, u_fb = P.master_slave(v * action, self._J_l, J_r_pinv, p_r - p_l, fb)
        elif mode == "object":
            J_l_pinv, cond_l, damped_l = P.damped_pinv_info(self._J_l)
            damped = damped or damped_l
            twist = np.concatenate(
                [self.max_object_speed * action[:3], self.max_object_angular_speed * action[3:]]
            )
            p_o = p_l + R_l @ self._l_p_obj
            u_ff, u_fb = P.object_twist(twist, J_l_pinv, J_r_pinv, p_l - p_o, p_r - p_o, fb)
        else:  # projected: the constraint holds exactly (up to 1e-3 damping), no residual
            cond_l = P.condition_number(self._J_l)
            u_ff, u_fb = P.project_joint_velocities(v * action, self._J_l, self._J_r, p_r - p_l, fb)
            damped = False
        # Near a singularity the damped inverse cannot follow exactly: slow everything down so
        # the hands' relative twist stays within the residual bounds. (An exact inverse leaves
        # no residual, so it is only computed when damping was applied.)
        s_max = 1.0
        if damped:
            res = P.constraint_residual(u_ff, self._J_l, self._J_r, p_r - p_l)
            s_max = P.residual_scale(res, _RESIDUAL_LINEAR, _RESIDUAL_ANGULAR)
        s, qd = P.feasible_scale(u_ff, u_fb, lo, hi, s_max)
        return qd, s, cond_l, cond_r

    # ------------------------------------------------------------------ measurements
    def _hand_poses(self):
        d = self.data
        return (
            d.site_xpos[self._site_l], d.site_xmat[self._site_l].reshape(3, 3),
            d.site_xpos[self._site_r], d.site_xmat[self._site_r].reshape(3, 3),
        )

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
        if self._grasp_ok[0] and self._grasp_ok[1]:
            # MuJoCo reports the weld force acting on site1's body (the hand): negate.
            return -d.efc_force[:12].reshape(2, 6)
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

    def _goal_error(self):
        p = self.data.qpos[self._obj_qpos : self._obj_qpos + 3]
        R = self.data.xmat[self._obj_body].reshape(3, 3)
        dp = self._goal_pos - p
        dr = _rotvec_between(self._goal_R, R)
        return dp, dr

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
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise InvalidInput(f"action has non-finite entries at indices {bad}: {a}")
        return np.clip(a, -1.0, 1.0)

    def step(self, action):
        a = self._check_action(action)
        qd, scale, cond_l, cond_r = self._joint_rates(a)
        self._q_ref += qd * self._dt_ctrl
        ctrl = np.clip(self._q_ref + self._ff * qd, self._ctrl_lo, self._ctrl_hi)
        self.do_simulation(ctrl, self.frame_skip)
        self._elapsed += 1
        physics_error = self._physics_error()
        meas = self._measure()
        broke = self._check_grip(meas)  # on a break, obs and info keep the wrench that broke it
        obs = self._get_obs(a, meas)
        reward, info = self._get_rew(a, meas, broke)
        terminated = bool(broke or (info["is_success"] and self.terminate_on_success))
        info.update(
            scale=scale, cond_left=cond_l, cond_right=cond_r,
            grasp_broken=bool(not self._grasp_ok.all()), physics_error=physics_error,
        )
        self._prev_action = a
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, physics_error is not None, info

    def _step_mujoco_simulation(self, ctrl, n_frames):
        # Gymnasium's version also runs mj_rnePostConstraint; nothing here needs cfrc_ext.
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)

    def _physics_error(self) -> str | None:
        d = self.data
        n_warn = int(d.warning.number.sum())
        if n_warn > self._warn0:
            counts = d.warning.number
            names = [mujoco.mjtWarning(i).name for i in range(len(counts)) if counts[i] > 0]
            self._warn0 = n_warn
            return "MuJoCo warning: " + ", ".join(names)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return "non-finite state"
        return None

    def _measure(self) -> dict:
        """Everything the observation and the reward need from the simulator, computed once."""
        d = self.data
        w = self.grasp_wrenches()
        norms = np.sqrt(np.sum(w.reshape(2, 2, 3) ** 2, axis=2))  # rows: hands; cols: force, torque
        p_l, p_r = d.site_xpos[self._site_l], d.site_xpos[self._site_r]
        u = p_r - p_l
        dist = math.sqrt(u @ u)
        f_int = float(0.5 * ((w[1, :3] - w[0, :3]) @ u) / dist) if dist > 0 else 0.0
        if self._grasp_ok.all():
            R_l = d.site_xmat[self._site_l].reshape(3, 3)
            R_r = d.site_xmat[self._site_r].reshape(3, 3)
            e = u @ R_l - self._rel0[:3, 3]  # R_l^T (p_r - p_l) - its value at reset
            gp = math.sqrt(e @ e)
            c = 0.5 * (float(np.sum(self._rel0[:3, :3] * (R_l.T @ R_r))) - 1.0)  # cos of the angle
            gr = math.acos(min(1.0, max(-1.0, c)))
        else:
            gp = gr = 0.0
        dp, dr = self._goal_error()
        return dict(wrench=w, norms=norms, f_int=f_int, gp=gp, gr=gr, dp=dp, dr=dr)

    def _check_grip(self, meas: dict) -> bool:
        broke = False
        norms = meas["norms"]
        for k, eq in enumerate((self._eq_l, self._eq_r)):
            if self._grasp_ok[k] and (norms[k, 0] > self.grip_force_limit or norms[k, 1] > self.grip_torque_limit):
                self._grasp_ok[k] = False
                self.data.eq_active[eq] = 0
                broke = True
        return broke

    def _get_obs(self, action: np.ndarray, meas: dict) -> np.ndarray:
        d = self.data
        self._q_hist[1:] = self._q_hist[:-1]  # newest first
        self._q_hist[0] = d.qpos[:12]
        n = meas["norms"]
        extra = (n[0, 0], n[1, 0], n[0, 1], n[1, 1], meas["f_int"], meas["gp"], meas["gr"],
                 min(self._elapsed / self.max_episode_steps, 1.0))
        obs = np.concatenate([
            d.qpos[:12], d.qvel[:12], d.qpos[self._obj_qpos : self._obj_qpos + 7],
            self._goal_pos, self._goal_quat, meas["dp"], meas["dr"], extra, action,
        ])
        return np.clip(obs, self._obs_low, self._obs_high).astype(np.float32)

    def _get_rew(self, action: np.ndarray, meas: dict, broke: bool):
        dp, dr = meas["dp"], meas["dr"]
        pos_err = math.sqrt(dp @ dp)
        rot_err = math.sqrt(dr @ dr)
        success = bool(
            pos_err < self.success_pos_tol and rot_err < self._success_rot_tol and self._grasp_ok.all()
        )
        h = self._q_hist
        da = action - self._prev_action
        if self._elapsed >= 3:
            jerk = (h[0] - 3 * h[1] + 3 * h[2] - h[3]) * self._inv_dt3
            jerk_term = -self.joint_jerk_weight * float(jerk @ jerk) / 12.0
        else:
            jerk_term = 0.0
        f_int = meas["f_int"]
        terms = {
            "reward_pos": -self.pos_weight * pos_err,
            "reward_rot": -self.rot_weight * rot_err,
            "reward_success": self.success_weight * success,
            "reward_action_rate": -self.action_rate_weight * float(da @ da),
            "reward_joint_jerk": jerk_term,
            "reward_internal_force": -self.internal_force_weight * abs(f_int),
            "reward_drop": -self.drop_weight * broke,
        }
        reward = float(sum(terms.values()))
        n = meas["norms"]
        info = dict(
            terms, is_success=success, pos_error=pos_err, rot_error=rot_err,
            grasp_error_pos=meas["gp"], grasp_error_rot=meas["gr"], internal_force=f_int,
            grasp_force=(float(n[0, 0]), float(n[1, 0])),
        )
        return reward, info

    # ------------------------------------------------------------------ reset
    def reset_model(self):
        opts = getattr(self, "_reset_options", None) or {}
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        d.eq_active[self._eq_l] = d.eq_active[self._eq_r] = 1
        self._grasp_ok[:] = True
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
        d.mocap_pos[self._goal_mocap] = self._goal_pos
        d.mocap_quat[self._goal_mocap] = self._goal_quat
        # Let the arms settle under the payload (0.1 s, servos holding q_start) so an episode
        # does not start with the payload's sag transient.
        mujoco.mj_step(m, d, nstep=_SETTLE_STEPS)
        mujoco.mj_forward(m, d)
        self._q_ref = np.array(q_start, dtype=float)
        self._rel0 = self._relative_hand_pose()
        self._warn0 = int(d.warning.number.sum())
        self._prev_action = np.zeros(self._n_act)
        self._q_hist = np.tile(d.qpos[:12], (4, 1))
        self._elapsed = 0
        self._last_meas = self._measure()
        return self._get_obs(self._prev_action, self._last_meas)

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
        dp, dr = self._last_meas["dp"], self._last_meas["dr"]
        info = dict(info, pos_error=float(np.linalg.norm(dp)), rot_error=float(np.linalg.norm(dr)),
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
