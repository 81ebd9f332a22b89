"""The scene every dual-arm task shares: the MuJoCo model of the two arms holding the bar, its
indices and grasp geometry, the payload, the self-collision geoms, the start and goal of an
episode, rendering and the horizon.

:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` is built in layers, each a class over the
one below in a module of its own, each using only what it and the layers below set up:
:class:`CarryScene` (here) < :class:`~dualarm_env.envs.carry.sensing.CarrySensing` (what is
measured and observed) < :class:`~dualarm_env.envs.carry.imperfect.ImperfectRobot` (the
sim-to-real knobs) < :class:`~dualarm_env.envs.carry.pipeline.ActionPipeline` (action to joint
reference) < the env (its specification, construction, step and reset).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from dualarm_env.envs.carry.checks import com_offset, payload_mass, pose_from_7
from dualarm_env.envs.carry.params import EnvParams
from dualarm_env.envs.carry.tasks import hold
from dualarm_env.envs.task import Task
from dualarm_env.exceptions import InvalidInput
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = ["CarryScene"]


class CarryScene(MujocoEnv):
    """The model, its indices and the episode's scene (see the module docstring)."""

    params: EnvParams
    _p: EnvParams
    task_impl: Task  # set before MujocoEnv's constructor: the task may add bodies to the scene
    _horizon: int
    _camera_index: int
    _human_ready: bool

    def _initialize_simulation(self):
        if type(self.task_impl).edit_scene is Task.edit_scene:
            return super()._initialize_simulation()
        spec = mujoco.MjSpec.from_file(self.fullpath)  # the shared scene, and the task's own bodies
        self.task_impl.edit_scene(spec)
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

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

    def _setup_scene(self) -> None:
        """Indices into the model, the grasp geometry, the nominal payload and the collision geoms."""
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
        robot = {"torso"} | {f"{s}/link{i}" for s in ("left", "right") for i in range(1, 7)}
        # geoms whose contacts with each other are self-collisions: the robot's and the bar's
        # (not the floor, not the goal ghost); model.collision_exclusions() lists the pairs that
        # touch by design and never make contacts
        robot = set(robot) | set(self.task_impl.collision_bodies)  # and the task's own (an obstacle)
        self._col_geom = np.array(
            [m.body(int(m.geom_bodyid[g])).name in robot or g == self._obj_geom for g in range(m.ngeom)]
        )

    def _draw_payload(self, opts: dict, rng: np.random.Generator) -> None:
        """The episode's payload: ``reset(options=...)``'s mass [kg] and CoM offset [m], else drawn."""
        mass = opts.get("object_mass")
        if mass is None:
            mass = rng.uniform(*self._p.object_mass_range)
        com = opts.get("com_offset")
        if com is None:
            com = rng.uniform(-self._p.com_offset_range, self._p.com_offset_range, 3)
        self._set_payload(payload_mass(mass), com_offset(com))

    def _start_and_goal(self, opts: dict, rng: np.random.Generator) -> tuple[Any, Any, Any]:
        """``(T_start (4, 4), q_start (12,) [rad], T_goal (4, 4))``: ``reset(options=...)``'s poses
        (refused when both arms cannot hold them), the task's draws for the rest."""
        start = opts.get("start_pose")
        goal = opts.get("goal_pose")
        q_start = T_start = T_goal = None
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
        return T_start, q_start, T_goal

    def _set_payload(self, mass: float, com: np.ndarray) -> None:
        m = self.model
        m.body_mass[self._obj_body] = mass
        m.body_inertia[self._obj_body] = self._nominal_inertia * (mass / self._nominal_mass)
        m.body_ipos[self._obj_body] = self._nominal_ipos + com

    def _step_mujoco_simulation(self, ctrl, n_frames):
        # Gymnasium's version also runs mj_rnePostConstraint; nothing here needs cfrc_ext.
        # (step() inlines this; do_simulation() stays usable.)
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)
