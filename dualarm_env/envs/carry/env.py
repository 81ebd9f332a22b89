"""``DualArmCarry-v0``: two arms carry one grasped bar to a goal pose (MuJoCo, Gymnasium).

The class is the env's specification (its docstring), its construction, the step and the reset,
read top to bottom; what they call lives in the layers below it, each a module
(:mod:`~dualarm_env.envs.carry.scene` < :mod:`~dualarm_env.envs.carry.sensing` <
:mod:`~dualarm_env.envs.carry.imperfect` < :mod:`~dualarm_env.envs.carry.pipeline` < this one);
argument checks and pose helpers are in :mod:`dualarm_env.envs.carry.checks`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.wrappers import TimeLimit

from dualarm_env.control.integrator import JerkIntegrator
from dualarm_env.control.modes import ACTION_MODES as MODES
from dualarm_env.envs.carry.checks import check_reset_options, mat2quat, validate_render
from dualarm_env.envs.carry.layout import MEAS_POS_ERR, MEAS_ROT_ERR
from dualarm_env.envs.carry.params import ACTION_MODES, PARAM_NAMES, EnvParams, ReadOnlyParam
from dualarm_env.envs.carry.pipeline import ActionPipeline
from dualarm_env.envs.carry.residual import ResidualBase
from dualarm_env.envs.carry.task import CarryTask
from dualarm_env.envs.carry.tasks import TASK_PRESETS
from dualarm_env.envs.task import Task
from dualarm_env.exceptions import InvalidInput, ResetNeeded
from dualarm_env.robot import model as M

__all__ = ["DualArmCarryEnv", "ACTION_MODES", "TASK_PRESETS", "sync_horizon"]

_SETTLE_STEPS = 100  # physics steps (0.1 s) the arms settle under the payload at reset


class DualArmCarryEnv(ActionPipeline):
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

    Residual actions (``residual_base="cartesian"``, ``"joint"`` or ``"via"``, :mod:`dualarm_env.envs.carry.residual`):
    the command the table above reads is ``u_t = clip(b_t + residual_scale c_t, -1, 1)``, with
    ``b_t`` the scripted quintic carry's action (:mod:`dualarm_env.envs.carry.scripted`, its plan made at
    reset from the first observation, ``via``: again at each new goal, duration times
    ``residual_duration_scale``) for the latest observation; a zero action is the scripted carry.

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
    | residual_base | None | None, or the scripted carry the action corrects: "cartesian" (modes object, master), "joint" (master, projected) or "via" (object, master: the via-point carry, replanned at each new goal, through the obstacle's detour) |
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
        MujocoEnv.__init__(
            self,
            str(M.SCENE_PATH),
            self.params.frame_skip,
            observation_space=self._observation_space(),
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
        for layer_setup in (self._setup_scene, self._setup_sensing, self._setup_imperfections, self._setup_pipeline):
            layer_setup()
        self._needs_reset = "call reset() before step()"
        self._bind_views()
        p = self.params
        self._integrator: JerkIntegrator | None = None  # the action is the command's jerk
        if p.action_integrator is not None:
            self._integrator = JerkIntegrator(self._n_act, self.dt, p.command_max_acceleration, p.command_max_jerk)
        self._residual: ResidualBase | None = None  # the scripted carry a residual action corrects
        if p.residual_base is not None:
            self._residual = ResidualBase(
                self, p.residual_base, p.residual_scale, p.residual_duration_scale, self._n_act
            )

    def _set_horizon(self, steps: int) -> None:
        """Called by :func:`sync_horizon` with the TimeLimit's length."""
        given = self.params.max_episode_steps
        if given is not None and given != steps:
            raise InvalidInput(
                f"max_episode_steps={given} (env argument) disagrees with the TimeLimit's {steps}; "
                "give it once, to gymnasium.make(..., max_episode_steps=N)"
            )
        self._horizon = int(steps)

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded(self._needs_reset)
        a = self._check_action(action)
        c, u = self._command_of(a)
        scale, cond_l, cond_r = self._drive(u)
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
        self._controller_view(obs)
        self._prev_action = a
        self._command = c
        if self.render_mode == "human":
            self.render()
        terminated = self.task_impl.terminated(self._last_state, info["is_success"])
        if terminated or physics_error is not None:
            self._needs_reset = "the episode has ended (terminated or physics error): call reset() before step()"
        return obs, reward, terminated, physics_error is not None, info

    def reset_model(self):
        opts = getattr(self, "_reset_options", None) or {}
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        d.eq_active[self._eq_l] = d.eq_active[self._eq_r] = 1
        self._grasp_ok = [True, True]
        self._both_ok = True
        self._draw_payload(opts, rng)
        T_start, q_start, T_goal = self._start_and_goal(opts, rng)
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
        obs = self._reset_sensors(obs)
        if self._residual is not None:
            self._residual.start(obs)
        self._reset_controller(obs)
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_reset_options(options)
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
