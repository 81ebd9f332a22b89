"""The task seam: what a dual-arm task defines, apart from what every dual-arm task shares.

:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` is the shared part: the robot and the
grasped bar, the closed chain and its projection, the action modes, filters and the jerk
integrator, physics, the measurements (grasp wrenches, internal force, errors to the goal,
collisions), the imperfect-robot knobs, the episode bookkeeping and rendering. A :class:`Task`
is the rest, in the manner of dm_control's ``Task``:

* :meth:`Task.sample_poses` -- the start and goal distribution;
* :meth:`Task.reset` -- per-episode state, before the first observation;
* :meth:`Task.before_observe` -- after each step's physics, before its observation: a goal that
  moves (``env.set_goal``);
* :meth:`Task.reward` -- the reward terms, success, and what goes into ``info``;
* :meth:`Task.terminated` -- when the episode ends;
* :attr:`Task.obs_fields` and :meth:`Task.observe` -- observation entries of its own, appended
  after the shared ones;
* :meth:`Task.edit_scene` and :attr:`Task.collision_bodies` -- bodies of its own in the scene
  (an obstacle), and which of them collide with the robot and the bar as a self-collision does.

A task gets the env at construction and reads it through public names only (``env.params``,
``env.dt``, ``env.object_pose()``, ``env.goal_pose()``, ...). A new task is a subclass of
:class:`Task` (or of the carry task, :class:`dualarm_env.envs.carry.task.CarryTask`, to change
one rule) and an env class that names it::

    class LiftEnv(DualArmCarryEnv):
        task_class = LiftTask

    gymnasium.register("DualArmLift-v0", entry_point=LiftEnv, max_episode_steps=250)

``docs/adding_a_task.md`` walks through one; ``tests/test_task_seam.py`` builds one in a few
dozen lines.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:  # the env imports this module, not the other way round
    from dualarm_env.envs.carry.layout import ObsField

__all__ = ["StepState", "Task"]


class StepState(NamedTuple):
    """What the env measured on one control step, for the task's reward and termination."""

    pos_error: float  # |p_goal - p_obj| [m]
    rot_error: float  # angle(R_goal R_obj^T) [rad]
    both_grasps: bool  # both grasps intact after the step
    broke: bool  # a grasp broke on this step
    n_collisions: int  # self-collisions at the end of the step
    object_speed: float  # the bar's linear speed [m/s]
    object_angular_speed: float  # its angular speed [rad/s]
    joint_jerk_sq: float  # sum over the 12 joints of jerk^2 [(rad/s^3)^2], third differences
    action_rate_sq: float  # |a_t - a_{t-1}|^2 of the clipped actions
    internal_force: float  # along the line between the tool points [N], + stretch
    command_jerk: float  # the jerk integrator's mean((j / J)^2) on the step (0 without it)
    elapsed: int  # control steps since reset


class Task:
    """Base class of a dual-arm task (see the module docstring). Subclasses override what differs."""

    #: Control steps of the task's registered TimeLimit: the elapsed-time observation's horizon
    #: of an env that no TimeLimit told its length (a raw env, or one rebuilt from a spec without
    #: the ``sync_horizon`` marker, as Minari's ``recover_environment`` does).
    horizon: int = 250

    #: Observation entries of the task, appended after the env's (each ``ObsField``'s size >= 1).
    obs_fields: tuple[ObsField, ...] = ()

    #: Names of bodies the task adds (:meth:`edit_scene`) whose contacts with the robot or the bar
    #: count as collisions (``info["collision_count"]``, ``terminate_on_collision``).
    collision_bodies: tuple[str, ...] = ()

    def __init__(self, env: Any):
        self.env = env

    def edit_scene(self, spec: Any) -> None:
        """Add the task's own bodies to the scene, a ``mujoco.MjSpec`` of the shared one, before it
        is compiled (at construction). The env loads the shared scene file unchanged for a task
        that does not override it."""

    def sample_poses(
        self, rng: np.random.Generator, T_start: np.ndarray | None, q_start: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(T_start (4, 4), q_start (12,) [rad], T_goal (4, 4))``; a given start is kept."""
        raise NotImplementedError

    def reset(self) -> None:
        """Per-episode state; called at the end of reset, before :meth:`observe`."""

    def before_observe(self) -> None:
        """After each step's physics, before the observation and reward (``env.elapsed_steps`` is
        the new step count): where a goal moves, ``self.env.set_goal(pos, quat)``. The env calls it
        only for a task that overrides it."""

    def reward(self, s: StepState) -> tuple[float, dict[str, Any], bool]:
        """``(reward, info entries, success)``; the info entries hold every ``reward_<term>``
        (they sum to the reward) and ``is_success``."""
        raise NotImplementedError

    def terminated(self, s: StepState, success: bool) -> bool:
        """The episode ends (the env's ``terminate_on_*`` parameters)."""
        p = self.env.params
        return (
            (s.broke and p.terminate_on_grasp_break)
            or (success and p.terminate_on_success)
            or (s.n_collisions > 0 and p.terminate_on_collision)
        )

    def observe(self, out: np.ndarray) -> None:
        """Fill ``out``, the view of the observation that :attr:`obs_fields` spans."""
