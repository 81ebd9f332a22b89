"""``DualArmCarry-v0``: two arms carry one grasped bar to a goal pose (MuJoCo, Gymnasium).

(Over 600 lines: about 280 of them are the class docstring, which is the env's specification,
and the rest is one step pipeline and its reset, kept together so it reads top to bottom. The
collision bookkeeping and the sim-to-real knobs, added last, are the next to move into a module
of their own; argument checks and pose helpers live in :mod:`dualarm_env.envs.carry.checks`.)
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.wrappers import TimeLimit

from dualarm_env.control import kernels as kernels
from dualarm_env.control import projection as P
from dualarm_env.control.integrator import JerkIntegrator
from dualarm_env.control.modes import ACTION_MODES as MODES
from dualarm_env.envs.carry import measure
from dualarm_env.envs.carry.checks import (
    check_action,
    com_offset,
    mat2quat,
    payload_mass,
    pose_from_7,
    validate_render,
    vector,
)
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
from dualarm_env.envs.carry.params import ACTION_MODES, PARAM_NAMES, EnvParams, ReadOnlyParam
from dualarm_env.envs.carry.residual import ResidualBase
from dualarm_env.envs.carry.task import CarryTask
from dualarm_env.envs.carry.tasks import TASK_PRESETS, hold
from dualarm_env.envs.task import StepState, Task
from dualarm_env.exceptions import InvalidInput, ResetNeeded
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = ["DualArmCarryEnv", "ACTION_MODES", "TASK_PRESETS", "sync_horizon"]

_SETTLE_STEPS = 100  # physics steps (0.1 s) the arms settle under the payload at reset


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
    default) gives ``c_t = a_t``. ``action_filter_order=2`` cascades two such stages,
    ``d_t = b d_{t-1} + (1 - b) a_t`` and ``c_t = b c_{t-1} + (1 - b) d_t`` (a second-order,
    critically damped filter: the command's rate, not only its value, changes gradually), and
    appends ``d_t`` to the observation. With ``action_integrator="jerk"`` the action is instead the
    command's jerk, ``c`` integrated twice within rate and jerk limits (``command_max_acceleration``
    [1/s], ``command_max_jerk`` [1/s^2], :mod:`dualarm_env.control.integrator`), its rate observed.
    With ``v = max_joint_speed`` [rad/s] (the modes are the registry
    :data:`dualarm_env.control.modes.ACTION_MODES`; a test holds this table to it):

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

    Residual actions (``residual_base="cartesian"`` or ``"joint"``, :mod:`dualarm_env.envs.carry.residual`):
    the command the table above reads is ``u_t = clip(b_t + residual_scale c_t, -1, 1)``, with
    ``b_t`` the scripted quintic carry's action (:mod:`dualarm_env.envs.carry.scripted`, its plan made at
    reset from the first observation, duration times ``residual_duration_scale``) for the latest
    observation; a zero action is the scripted carry.

    ## Observation Space
    ``Box(low, high, (58,) or (64,), float32)`` (65 or 77 with a residual base; 6 or 12 more with
    a two-stage low-pass); the residual and filter entries are the controller's own state, never
    delayed; world frame, quaternions (w, x, y, z); every entry
    is clipped to the range below. The layout is defined once, by name, in
    :data:`dualarm_env.envs.carry.layout.OBS` (``obs[OBS["goal_pos"]]``); a test holds this table to it:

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
    | 51 | fraction of the episode elapsed, step / ``max_episode_steps`` (the TimeLimit's horizon) | - | 0 to 1 |
    | 52- | previous command ``c_t`` (6 or 12 entries; the clipped action when ``action_smoothing`` = 0) | - | +-1 |
    | next (residual only) | the scripted carry's action ``b_t`` for the next step (6 or 12) | - | +-1 |
    | last (residual only) | plan phase, time since reset / the base plan's duration, clipped | - | 0 to 1 |
    | last (``action_filter_order=2``) | the low-pass's first stage ``d_t`` (6 or 12) | - | +-1 |
    | last (``action_integrator="jerk"``) | the command's rate over ``command_max_acceleration`` (6 or 12) | - | +-1 |

    ## Rewards
    ``reward = sum of info["reward_<term>"]``:

    | term | value |
    |---|---|
    | ``pos`` | ``-pos_weight * |p_goal - p_obj|`` [per m] |
    | ``rot`` | ``-rot_weight * angle(R_goal R_obj^T)`` [per rad] |
    | ``success`` | ``+success_weight`` on a success step (see Episode End) |
    | ``action_rate`` | ``-action_rate_weight * |a_t - a_{t-1}|^2`` (the agent's clipped actions; ``a_0 = 0``) |
    | ``joint_jerk`` | ``-joint_jerk_weight * mean(jerk^2)``, jerk [rad/s^3] of the measured joint angles by third differences at the control rate |
    | ``internal_force`` | ``-internal_force_weight * |f_int|`` [per N] |
    | ``drop`` | ``-drop_weight`` on the step a grasp breaks |
    | ``collision`` | ``-collision_weight`` on a step that ends with a self-collision |
    | ``command_jerk`` | ``-command_jerk_weight * mean((j / command_max_jerk)^2)``, ``j`` the jerk the integrator applied (0 without it) |

    ## Starting State
    The bar's start and goal poses are drawn uniformly from the task preset's table of 2048
    holdable poses (``dualarm_env.envs.carry.tasks``; argument ``task``). ``"default"``: centre uniform in a
    box of +-(4, 5, 4) cm around (0.38, 0, 0.32) m, tilt up to 10 deg about a uniform axis;
    ``"hard"``: +-(8, 10, 8) cm, up to 25 deg. A pose is holdable when both arms reach it by IK
    from the home pose with 0.05 rad margin to every joint limit and manipulability >= 2e-4.
    The goal is redrawn (at most 16 times) while it is within ``min_goal_distance`` = 2 cm of the
    start. Reset never runs IK unless ``start_pose`` is given. The arms start at the table's
    joint angles and settle for 0.1 s under the payload with the servos holding those angles
    (the bar sags by about 2 mm and 0.5 deg at 0.45 kg), the payload mass is uniform in
    ``object_mass_range`` [kg] and its centre-of-mass offset uniform in
    ``[-com_offset_range, com_offset_range]^3`` [m]. ``reset(options=...)`` accepts
    ``start_pose``/``goal_pose`` (7-vectors: position [m], quaternion; each must be holdable
    by both arms, checked by IK), ``object_mass`` [kg] and ``com_offset`` (3,) [m] within the
    supported payloads (0.01 to 1.0 kg, at most 0.04 m per axis; ``params.PAYLOAD_MASS_LIMITS``).

    ## The imperfect robot (off by default; ``config="realistic"`` turns on a realistic set)
    Encoder noise and bias (``joint_noise_std``, ``joint_bias_std``) and the observation delay
    change only what the agent observes (the joint angles entries, then the whole observation);
    the reward, ``info`` and the success test use the simulated state. ``action_latency`` delays
    the (smoothed) command on its way to the servos; ``actuator_gain_spread`` and
    ``damping_spread`` change the servos' kp, kv and the joint damping per episode (the
    velocity feed-forward keeps the nominal ratio kv / kp, as a controller tuned for the nominal
    robot would); ``object_friction_range`` draws the bar's friction. Every draw comes from the
    env's seeded RNG at reset (per-step noise during steps): the same seed gives the same episode,
    bitwise, and a knob that is off draws nothing.

    ## Episode End
    Success (``success_criterion="rest"``, the default): the bar within ``success_pos_tol`` [m]
    and ``success_rot_tol_deg`` [deg] of the goal with both grasps intact, *and* at rest (linear
    speed below ``rest_linear_speed`` [m/s], angular below ``rest_angular_speed`` [rad/s]) at the
    end of ``ceil(rest_dwell / dt)`` consecutive control steps (0.1 s = 5 steps). With
    ``"pass_through"`` the first step in tolerance counts, moving or not (the criterion before
    v0.2, for comparison). Terminates on success (if ``terminate_on_success``), on a
    self-collision (if ``terminate_on_collision``, the default: a real arm would be damaged, and
    the episode's end makes the constraint one a policy cannot trade against reward; the
    ``collision`` penalty matches ``drop`` so that ending early never pays) — a contact, at the end of
    a control step, between two robot bodies or the robot and the bar, other than the pairs that
    touch by design (``model.collision_exclusions()``: each shoulder in the torso, the links that
    meet inside a joint housing, each hand with its end of the bar) — or when a grasp breaks:
    a hand's grasp force exceeds ``grip_force_limit`` [N] or its torque ``grip_torque_limit``
    [N m]; that weld is released (with ``terminate_on_grasp_break=False`` the episode goes on
    with the other hand). Truncates on a physics error (MuJoCo warning or non-finite state;
    ``info["physics_error"]`` says which; a warning while reset settles the payload is reported
    in reset's ``info["physics_error"]`` and ends the first step) and, through
    ``gymnasium.make``, after ``max_episode_steps`` = 250. After an end (termination or physics
    error), ``step`` raises ``ResetNeeded`` until ``reset``, as it does before the first reset.

    ## Info
    Every ``reward_<term>``; ``is_success`` (bool); ``pos_error`` [m] and ``rot_error`` [rad] to
    the goal; ``grasp_error_pos`` [m] / ``grasp_error_rot`` [rad] (the hands' relative pose against
    its value at reset, measured); ``internal_force`` [N]; ``grasp_force`` (left, right) [N];
    ``grasp_broken`` (bool); ``scale`` (the command's scale factor); ``cond_left``/``cond_right``;
    ``in_tolerance`` (bool: the position and orientation tolerances met, grasps intact);
    ``object_speed`` [m/s] and ``object_angular_speed`` [rad/s] of the bar; ``dwell`` [s] in
    tolerance at rest so far; ``collision_count`` and ``collision_depth`` [m] (deepest
    penetration) of the self-collisions; ``physics_error`` (None or the reason). ``metadata["mujoco_version"]`` is MuJoCo's version.

    ## Arguments
    Precedence: the defaults below < the preset ``config`` < explicit keyword arguments. The
    parameters (all rows but ``config`` and the rendering ones) form the frozen
    :class:`~dualarm_env.envs.carry.params.EnvParams` ``env.params``; ``env.<name>`` reads one, and
    assigning it raises ``AttributeError``. Bad values raise ``InvalidInput`` naming the argument
    (and the preset file it came from).

    | argument | default | meaning |
    |---|---|---|
    | config | None | env preset: a shipped name ("default", "hard", "free") or a YAML path |
    | action_mode | "master" | one of "master", "object", "projected", "free" |
    | task | "default" | task preset name ("default", "hard") |
    | frame_skip | 20 | physics steps (1 ms each) per control step; ``render_fps`` = 1 / dt |
    | max_joint_speed | 1.0 | joint rate at action 1 [rad/s] |
    | max_object_speed | 0.15 | object speed at action 1, "object" mode [m/s] |
    | max_object_angular_speed | 0.5 | object angular speed at action 1, "object" mode [rad/s] |
    | closure_gain | 10.0 | grasp-error feedback gain k [1/s], at most 1 / dt |
    | action_smoothing | 0.0 | low-pass coefficient b of the action, in [0, 1); 0 = off |
    | action_filter_order | 1 | stages of the low-pass, 1 or 2 (with b > 0: 2 observes the first stage ``d_t``) |
    | action_integrator | None | None, or "jerk": the action is the command's jerk (not with action_smoothing or residual_base) |
    | command_max_acceleration | 3.0 | with the integrator: the command's rate limit [1/s] (action units per second) |
    | command_max_jerk | 20.0 | with the integrator: the command's jerk at action 1 [1/s^2] |
    | pos_weight | 5.0 | weight of the position error term [per m] |
    | rot_weight | 1.0 | weight of the orientation error term [per rad] |
    | success_weight | 10.0 | success bonus |
    | action_rate_weight | 0.05 | weight of the action-rate term |
    | joint_jerk_weight | 2e-08 | weight of the joint-jerk term [per (rad/s^3)^2] |
    | command_jerk_weight | 0.0 | weight of the command-jerk term (with the integrator) |
    | internal_force_weight | 0.01 | weight of the internal-force term [per N] |
    | drop_weight | 50.0 | penalty when a grasp breaks |
    | collision_weight | 50.0 | penalty on a step with a self-collision |
    | success_pos_tol | 0.01 | success position tolerance [m] |
    | success_rot_tol_deg | 5.0 | success orientation tolerance [deg] |
    | success_criterion | "rest" | "rest" (in tolerance and at rest for rest_dwell) or "pass_through" (in tolerance) |
    | rest_linear_speed | 0.01 | the bar is at rest below this linear speed [m/s] |
    | rest_angular_speed | 0.05 | the bar is at rest below this angular speed [rad/s] |
    | rest_dwell | 0.1 | time the bar must stay in tolerance at rest [s], 0 to 2 |
    | terminate_on_success | True | end the episode on success |
    | terminate_on_grasp_break | True | end the episode when a grasp breaks (off: carry on with the other hand) |
    | terminate_on_collision | True | end the episode on a self-collision |
    | grip_force_limit | 30.0 | grasp force that breaks a hand's grasp [N] |
    | grip_torque_limit | 3.0 | grasp torque that breaks a hand's grasp [N m] |
    | object_mass_range | (0.3, 0.5) | payload mass range [kg], within the supported [0.01, 1.0] |
    | com_offset_range | 0.02 | payload centre-of-mass offset half range [m], at most 0.04 |
    | joint_noise_std | 0.0 | encoder noise on the observed joint angles, N(0, std) per step [rad] |
    | joint_bias_std | 0.0 | encoder bias on the observed joint angles, N(0, std) per joint, drawn at reset [rad] |
    | observation_delay | 0 | the observation returned is this many control steps old, 0 to 25 |
    | action_latency | 0 | a command reaches the servos this many control steps late, 0 to 25 |
    | actuator_gain_spread | 0.0 | servo kp and kv each scaled by U(1 - s, 1 + s) per actuator at reset, s in [0, 0.5] |
    | damping_spread | 0.0 | joint damping scaled by U(1 - s, 1 + s) per joint at reset, s in [0, 0.5] |
    | object_friction_range | None | the bar's sliding friction U(low, high) at reset; None: the model's (1.0) |
    | residual_base | None | None, or the scripted carry the action corrects: "cartesian" (modes object, master) or "joint" (master, projected) |
    | residual_scale | 0.2 | with residual_base: the command is ``clip(b_t + residual_scale c_t)``, in (0, 1] |
    | residual_duration_scale | 1.0 | with residual_base: the base plan's duration over the planner's default, in (0, 4] |
    | max_episode_steps | None | horizon of the elapsed-time observation [steps]: None takes ``gymnasium.make``'s TimeLimit (``make(..., max_episode_steps=N)``), else 250; give it only for a raw env |
    | render_mode | None | "human", "rgb_array" or "depth_array" |
    | width | 480 | render width [px], 1 to 8192 |
    | height | 480 | render height [px], 1 to 8192 |
    | camera_name | None | render camera by name ("front" when neither it nor camera_id is given); unknown names are refused with the list |
    | camera_id | None | render camera by index (-1: the free camera) |

    ## Version History
    * v0: initial release (MuJoCo >= 3.2, Gymnasium >= 1.0).
    """

    metadata = {  # render_fps is set per instance from dt (it depends on frame_skip)
        "render_modes": ["human", "rgb_array", "depth_array"],
        "mujoco_version": mujoco.__version__,
    }
    #: What the task defines (start and goal, reward, success, termination, its observation
    #: entries): a :class:`~dualarm_env.envs.task.Task` subclass; a new task's env overrides it.
    task_class: type[Task] = CarryTask

    def __init__(
        self,
        config: str | Path | None = None,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        camera_id: int | None = None,
        **params: Any,
    ):
        self.params = EnvParams.build(config, **params)
        self._p = self.params  # the hot path reads the frozen params through one attribute
        validate_render(render_mode, width, height, camera_name, camera_id)
        if camera_name is None and camera_id is None:
            camera_name = "front"
        self.task_impl: Task = self.task_class(self)  # what the task defines (dualarm_env.envs.task)
        self._task_moves_goal = type(self.task_impl).before_observe is not Task.before_observe
        self._n_act = MODES[self.params.action_mode].size
        residual, second = self.params.residual_base is not None, self._second_order(self.params)
        integ = self.params.action_integrator is not None
        self._obs_low, self._obs_high = obs_bounds(self._n_act, residual=residual, second_order=second or integ)
        self._filter_sl = filter_slice(self._n_act, residual) if second else None
        self._rate_sl = filter_slice(self._n_act, residual) if integ else None
        self._task_sl = None  # the task's own observation entries, last
        if self.task_impl.obs_fields:
            n0, fields = len(self._obs_low), self.task_impl.obs_fields
            self._task_sl = slice(n0, n0 + sum(f.size for f in fields))
            self._obs_low = np.concatenate([self._obs_low, *(np.full(f.size, f.low, np.float32) for f in fields)])
            self._obs_high = np.concatenate([self._obs_high, *(np.full(f.size, f.high, np.float32) for f in fields)])
        observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        MujocoEnv.__init__(
            self,
            str(M.SCENE_PATH),
            self.params.frame_skip,
            observation_space=observation_space,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            camera_id=camera_id,
        )
        self._check_camera(camera_name, camera_id)
        self._camera_index = camera_id if camera_id is not None else self.model.camera(camera_name).id
        self._human_ready = False
        self.metadata = {**type(self).metadata, "render_fps": int(np.round(1.0 / self.dt))}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._n_act,), dtype=np.float32)
        steps = self.params.max_episode_steps
        self._horizon = self.task_impl.horizon if steps is None else steps  # sync_horizon sets the TimeLimit's
        self._setup_indices()
        p = self.params
        self._integrator: JerkIntegrator | None = None  # the action is the command's jerk
        if p.action_integrator is not None:
            self._integrator = JerkIntegrator(self._n_act, self.dt, p.command_max_acceleration, p.command_max_jerk)
        self._residual: ResidualBase | None = None  # the scripted carry a residual action corrects
        if p.residual_base is not None:
            self._residual = ResidualBase(
                self, p.residual_base, p.residual_scale, p.residual_duration_scale, self._n_act
            )

    def _initialize_simulation(self):
        if type(self.task_impl).edit_scene is Task.edit_scene:
            return super()._initialize_simulation()
        spec = mujoco.MjSpec.from_file(self.fullpath)  # the shared scene, and the task's own bodies
        self.task_impl.edit_scene(spec)
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    @staticmethod
    def _second_order(p: EnvParams) -> bool:
        return p.action_filter_order == 2 and p.action_smoothing > 0

    def _check_camera(self, camera_name: str | None, camera_id: int | None) -> None:
        cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
        if camera_name is not None and camera_name not in cameras:
            raise InvalidInput(f"camera_name={camera_name!r} is not a camera of the scene; cameras: {cameras}")
        if camera_id is not None and not -1 <= camera_id < len(cameras):
            raise InvalidInput(
                f"camera_id={camera_id!r} is invalid: expected -1 (the free camera) to {len(cameras) - 1} "
                f"(cameras: {cameras})"
            )

    def render(self):
        """The frame for ``render_mode`` ("rgb_array": (height, width, 3) uint8; "depth_array":
        (height, width) float32; "human": shows the window)."""
        if self.render_mode is None:
            raise InvalidInput(
                "render() needs a render mode: make the env with render_mode='rgb_array', 'depth_array' or 'human'"
            )
        if self.render_mode == "human" and not self._human_ready:
            # The window opens on the env's camera (default "front"), without Gymnasium's menu overlay.
            viewer = self.mujoco_renderer._get_viewer("human")
            viewer._hide_menu = True
            viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            viewer.cam.fixedcamid = self._camera_index
            self._human_ready = True
        return super().render()

    @property
    def max_episode_steps(self) -> int:
        """Horizon of the elapsed-time observation [steps]: ``gymnasium.make``'s TimeLimit when
        made through it, else the ``max_episode_steps`` argument (default 250)."""
        return self._horizon

    def _set_horizon(self, steps: int) -> None:
        """Called by :func:`sync_horizon` with the TimeLimit's length."""
        given = self.params.max_episode_steps
        if given is not None and given != steps:
            raise InvalidInput(
                f"max_episode_steps={given} (env argument) disagrees with the TimeLimit's {steps}; "
                "give it once, to gymnasium.make(..., max_episode_steps=N)"
            )
        self._horizon = int(steps)

    # ------------------------------------------------------------------ construction helpers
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
        self._obj_geom = name2id(mujoco.mjtObj.mjOBJ_GEOM, "object")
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
        p = self._p
        self._need_gj = MODES[p.action_mode].needs_left_jacobian_at_right_tool
        self._mode_id = MODES[p.action_mode].kernel_id
        self._prm = kernels.projection_parameters(
            p.max_joint_speed, p.max_object_speed, p.max_object_angular_speed, p.closure_gain, self.dt
        )
        self._meas = np.zeros(MEAS_SIZE)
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
        self._goal_pos, self._goal_quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        self._warn0 = 0
        self._needs_reset = "call reset() before step()"
        self._setup_contacts_and_imperfections()
        self._bind_views()

    def _setup_contacts_and_imperfections(self) -> None:
        """Self-collision bookkeeping and the nominal values the per-episode spreads scale."""
        m, p = self.model, self._p
        robot = {"torso"} | {f"{s}/link{i}" for s in ("left", "right") for i in range(1, 7)}
        # geoms whose contacts with each other are self-collisions: the robot's and the bar's
        # (not the floor, not the goal ghost); model.collision_exclusions() lists the pairs that
        # touch by design and never make contacts
        robot = set(robot) | set(self.task_impl.collision_bodies)  # and the task's own (an obstacle)
        self._col_geom = np.array(
            [m.body(int(m.geom_bodyid[g])).name in robot or g == self._obj_geom for g in range(m.ngeom)]
        )
        self._dwell_needed = max(1, math.ceil(p.rest_dwell / self.dt - 1e-9))  # control steps
        self._kp0 = m.actuator_gainprm[:12, 0].copy()
        self._bias0 = m.actuator_biasprm[:12, 1:3].copy()
        self._damping0 = m.dof_damping[:12].copy()
        self._friction0 = m.geom_friction[self._obj_geom].copy()
        self._noisy = p.joint_noise_std > 0 or p.joint_bias_std > 0
        self._bias = np.zeros(12)
        self._cmd_fifo: deque = deque()
        self._obs_fifo: deque = deque()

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

    # ------------------------------------------------------------------ kinematics of q_ref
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

    @property
    def dwell_steps(self) -> int:
        """Control steps the bar must stay in tolerance and at rest for success (``rest_dwell`` / dt, at least 1)."""
        return self._dwell_needed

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

    # ------------------------------------------------------------------ the step pipeline
    def _check_action(self, action) -> np.ndarray:
        return check_action(action, self._n_act, self._p.action_mode)

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded(self._needs_reset)
        a = self._check_action(action)
        b = self._p.action_smoothing
        if self._integrator is not None:  # the action is the command's jerk
            c = self._integrator.step(a)
        elif self._filter_sl is not None:  # two stages: d_t = b d_t-1 + (1 - b) a_t, c_t = b c_t-1 + (1 - b) d_t
            self._stage = b * self._stage + (1.0 - b) * a
            c = b * self._command + (1.0 - b) * self._stage
        else:
            c = a if b == 0 else b * self._command + (1.0 - b) * a  # the low-pass, when on
        u = c if self._residual is None else self._residual.command(c)  # the scripted carry + c
        if self._p.action_latency:  # the servos get the command of action_latency steps ago
            self._cmd_fifo.append(u)
            qd, scale, cond_l, cond_r = self.joint_rates(self._cmd_fifo.popleft())
        else:
            qd, scale, cond_l, cond_r = self.joint_rates(u)
        kernels.advance_reference(self._q_ref, qd, self._dt_ctrl, self._ff, self._ctrl_lo, self._ctrl_hi, self._ctrl)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._elapsed += 1
        if self._task_moves_goal:
            self.task_impl.before_observe()
        obs, finite, n_warn = self._observe(c, a)
        if self._task_sl is not None:
            self.task_impl.observe(obs[self._task_sl])
        physics_error = self._physics_error(finite, n_warn)
        broke = self._check_grip()  # on a break, obs and info keep the wrench that broke it
        n_col, depth = self._self_collisions() if self.data.ncon else (0, 0.0)
        reward, info = self._get_rew(broke, n_col)
        info.update(
            scale=scale,
            cond_left=cond_l,
            cond_right=cond_r,
            grasp_broken=not self._both_ok,
            collision_count=n_col,
            collision_depth=depth,
            physics_error=physics_error,
        )
        if self._noisy or self._p.observation_delay:
            obs = self._sensor_view(obs)
        if self._residual is not None:
            self._residual.observe(obs, self._elapsed * self._dt_ctrl)
        if self._filter_sl is not None:
            obs[self._filter_sl] = self._stage
        elif self._rate_sl is not None:
            obs[self._rate_sl] = self._integrator.observed_rate()  # type: ignore[union-attr]
        self._prev_action = a
        self._command = c
        if self.render_mode == "human":
            self.render()
        terminated = self.task_impl.terminated(self._last_state, info["is_success"])
        if terminated or physics_error is not None:
            self._needs_reset = "the episode has ended (terminated or physics error): call reset() before step()"
        return obs, reward, terminated, physics_error is not None, info

    def _step_mujoco_simulation(self, ctrl, n_frames):
        # Gymnasium's version also runs mj_rnePostConstraint; nothing here needs cfrc_ext.
        # (step() inlines this; do_simulation() stays usable.)
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)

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
            mass = rng.uniform(*self._p.object_mass_range)
        com = opts.get("com_offset")
        if com is None:
            com = rng.uniform(-self._p.com_offset_range, self._p.com_offset_range, 3)
        self._set_payload(payload_mass(mass), com_offset(com))
        # start and goal
        start = opts.get("start_pose")
        goal = opts.get("goal_pose")
        q_start = T_start = None
        if start is not None:
            T_start = pose_from_7("start_pose", start)
            q_start, ok = hold(T_start)
            if not ok:
                raise InvalidInput(
                    f"start_pose {np.asarray(start).tolist()} cannot be held by both arms (IK from the "
                    "home pose within the joint limits and away from singularities)"
                )
        if goal is not None:
            T_goal = pose_from_7("goal_pose", goal)
            if not hold(T_goal)[1]:
                raise InvalidInput(
                    f"goal_pose {np.asarray(goal).tolist()} cannot be held by both arms (IK from the "
                    "home pose within the joint limits and away from singularities)"
                )
        if start is None or goal is None:
            T_s, q_s, T_g = self.task_impl.sample_poses(rng, T_start, q_start)
            T_start, q_start = T_s, q_s
            if goal is None:
                T_goal = T_g
        d.qpos[:12] = q_start
        d.qpos[self._obj_qpos : self._obj_qpos + 3] = T_start[:3, 3]
        d.qpos[self._obj_qpos + 3 : self._obj_qpos + 7] = mat2quat(T_start[:3, :3])
        d.qvel[:] = 0
        d.ctrl[:12] = q_start
        self.set_goal(T_goal[:3, 3], mat2quat(T_goal[:3, :3]))
        self._draw_imperfections(rng)
        # Let the arms settle under the payload (0.1 s, servos holding q_start) so an episode
        # does not start with the payload's sag transient.
        mujoco.mj_step(m, d, nstep=_SETTLE_STEPS)
        mujoco.mj_forward(m, d)
        self._q_ref[:] = q_start
        self._rel0 = self._relative_hand_pose()
        self._rel0_R[:] = self._rel0[:3, :3]
        self._rel0_p[:] = self._rel0[:3, 3]
        # Warnings while settling (the counters were cleared by the keyframe reset) stay counted:
        # reset's info and the first step report them as a physics error.
        self._warn0 = 0
        self._needs_reset = ""
        self.task_impl.reset()
        self._prev_action = np.zeros(self._n_act)
        self._q_hist[:] = d.qpos[:12]
        self._hist_i = 0
        self._elapsed = 0
        self._command = np.zeros(self._n_act)
        obs, _, _ = self._observe(self._command, self._prev_action)
        if self._task_sl is not None:
            self.task_impl.observe(obs[self._task_sl])
        self._cmd_fifo = deque(np.zeros(self._n_act) for _ in range(self._p.action_latency))
        self._obs_fifo = deque()
        if self._noisy or self._p.observation_delay:
            for _ in range(self._p.observation_delay):  # until then the delayed view sees the start
                self._obs_fifo.append(self._noisy_copy(obs))
            obs = self._sensor_view(obs)
        if self._residual is not None:
            self._residual.start(obs)
        self._stage = np.zeros(self._n_act)
        if self._filter_sl is not None:
            obs[self._filter_sl] = 0.0
        if self._integrator is not None:
            self._integrator.reset()
            obs[self._rate_sl] = 0.0
        return obs

    # ------------------------------------------------------------------ the imperfect robot
    def _draw_imperfections(self, rng) -> None:
        """Per-episode draws of the sim-to-real knobs, from the env's RNG, only for knobs that
        are on (so an env with all of them off draws exactly what it did without them)."""
        m, p = self.model, self._p
        if p.joint_bias_std > 0:
            self._bias = rng.normal(0.0, p.joint_bias_std, 12)
        if p.actuator_gain_spread > 0:
            k = rng.uniform(1 - p.actuator_gain_spread, 1 + p.actuator_gain_spread, (2, 12))
            m.actuator_gainprm[:12, 0] = self._kp0 * k[0]
            m.actuator_biasprm[:12, 1] = self._bias0[:, 0] * k[0]
            m.actuator_biasprm[:12, 2] = self._bias0[:, 1] * k[1]
        if p.damping_spread > 0:
            m.dof_damping[:12] = self._damping0 * rng.uniform(1 - p.damping_spread, 1 + p.damping_spread, 12)
        if p.object_friction_range is not None:
            m.geom_friction[self._obj_geom, 0] = rng.uniform(*p.object_friction_range)

    def _noisy_copy(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the encoders read it: joint angles + bias + N(0, joint_noise_std)."""
        if not self._noisy:
            return obs
        out = obs.copy()
        q = OBS["q"]
        noise = self.np_random.normal(0.0, self._p.joint_noise_std, 12) if self._p.joint_noise_std > 0 else 0.0
        out[q] = np.clip(obs[q] + self._bias + noise, self._obs_low[q], self._obs_high[q])
        return out

    def _sensor_view(self, obs: np.ndarray) -> np.ndarray:
        """Encoder noise and bias, then the observation delay (a FIFO of observation_delay steps)."""
        obs = self._noisy_copy(obs)
        if not self._p.observation_delay:
            return obs
        self._obs_fifo.append(obs)
        return self._obs_fifo.popleft()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise InvalidInput(f"reset options must be a dict (or None), got {type(options).__name__}: {options!r}")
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
        n_warn = int(self.data.warning.number.sum())
        info = dict(
            info,
            pos_error=self._m[MEAS_POS_ERR],
            rot_error=self._m[MEAS_ROT_ERR],
            object_mass=float(self.model.body_mass[self._obj_body]),
            physics_error=self._warning_names() if n_warn else None,
        )
        return obs, info

    def _set_payload(self, mass: float, com: np.ndarray) -> None:
        m = self.model
        m.body_mass[self._obj_body] = mass
        m.body_inertia[self._obj_body] = self._nominal_inertia * (mass / self._nominal_mass)
        m.body_ipos[self._obj_body] = self._nominal_ipos + com


for _name in PARAM_NAMES:
    if _name != "max_episode_steps":  # a property: the horizon in force
        setattr(DualArmCarryEnv, _name, ReadOnlyParam(_name))


def sync_horizon(env: gym.Env) -> gym.Env:
    """``gymnasium.make`` hook, registered as an additional wrapper of ``DualArmCarry-v0``: gives
    the env the length of its TimeLimit, so ``gymnasium.make(..., max_episode_steps=N)`` sets the
    elapsed-time observation's horizon too. Returns ``env`` itself (no wrapper is added)."""
    e = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, TimeLimit):
            unwrapped = env.unwrapped
            if isinstance(unwrapped, DualArmCarryEnv):
                unwrapped._set_horizon(e._max_episode_steps)
            break
        e = e.env
    return env
