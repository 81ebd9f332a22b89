"""The carry under pushes (``DualArmCarryDisturbance-v0``): seeded wrenches on the bar.

What this task changes from the carry task (:class:`~dualarm_env.envs.carry.task.CarryTask`):

* **Pushes.** At reset the task draws, from the episode's generator (``env.np_random``),
  :data:`N_PUSHES` short pushes and one lasting load, independently:

  ========== ================ ============== =============== ================
  wrench      starts at [s]    lasts [s]      force [N]       torque [N m]
  ========== ================ ============== =============== ================
  each push   U(PUSH_START)    U(PUSH_LENGTH) U(PUSH_FORCE)   U(PUSH_TORQUE)
  the load    U(PUSH_START)    to the end     U(LOAD_FORCE)   U(LOAD_TORQUE)
  ========== ================ ============== =============== ================

  each force and torque along a direction uniform on the sphere (world frame). While a wrench is
  on it acts on the bar at its centre of mass (MuJoCo's ``xfrc_applied``; overlapping ones add).
  A control step's wrench is set before its physics from the time at the step's start, so a
  wrench covers whole control steps (50 Hz).
* **Unobserved.** The observation is the carry task's: a policy sees a wrench only through the
  bar's pose and velocity and the grasp wrenches it causes.
* **Success.** As in the carry task: at rest at the goal, the load still on.

The position servos hold the arms' joint reference stiffly, so a short push moves the held bar
only while it lasts and the lasting load moves it by less than the 1 cm success tolerance: a plan
that does not look at the bar (the joint quintic) still ends at the goal. What fails is the grasp:
a push that meets a carry's peak grasp force can break it (docs/details.md, "Task suite").
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from dualarm_env.envs.carry.task import CarryTask

__all__ = [
    "DisturbanceTask",
    "N_PUSHES",
    "PUSH_START",
    "PUSH_LENGTH",
    "PUSH_FORCE",
    "PUSH_TORQUE",
    "LOAD_FORCE",
    "LOAD_TORQUE",
]

N_PUSHES = 2
PUSH_START = (0.1, 1.5)  # [s] during the carry (the planners arrive after 1.0-2.0 s)
PUSH_LENGTH = (0.1, 0.5)  # [s]
PUSH_FORCE = (5.0, 15.0)  # [N]
PUSH_TORQUE = (0.1, 0.5)  # [N m]
LOAD_FORCE = (5.0, 10.0)  # [N]
LOAD_TORQUE = (0.1, 0.3)  # [N m]


def _directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


class DisturbanceTask(CarryTask):
    """Carry the bar to the goal while pushes and a lasting load act on it (see the module docstring)."""

    def __init__(self, env: Any):
        super().__init__(env)
        self.body = -1  # the bar's body id, once the env has its model (the task is made before it)
        self.start = np.zeros(N_PUSHES + 1)  # [s]; the last row is the load
        self.stop = np.zeros(N_PUSHES + 1)  # [s]
        self.wrench = np.zeros((N_PUSHES + 1, 6))  # (force [N], torque [N m]), world frame

    def reset(self) -> None:
        super().reset()
        if self.body < 0:
            self.body = mujoco.mj_name2id(self.env.model, mujoco.mjtObj.mjOBJ_BODY, "object")
        rng, n = self.env.np_random, N_PUSHES
        self.start = rng.uniform(*PUSH_START, n + 1)
        self.stop = np.r_[self.start[:n] + rng.uniform(*PUSH_LENGTH, n), np.inf]
        force = np.r_[rng.uniform(*PUSH_FORCE, n), rng.uniform(*LOAD_FORCE)][:, None] * _directions(rng, n + 1)
        torque = np.r_[rng.uniform(*PUSH_TORQUE, n), rng.uniform(*LOAD_TORQUE)][:, None] * _directions(rng, n + 1)
        self.wrench = np.hstack([force, torque])
        self._apply(0.0)

    def before_observe(self) -> None:
        env = self.env
        self._apply(env.elapsed_steps * env.dt)  # for the next step's physics

    def wrench_at(self, t: float) -> np.ndarray:
        """The total wrench on the bar at time ``t`` [s] since reset: (force [N], torque [N m]) (6,)."""
        on = (self.start <= t) & (t < self.stop)
        return self.wrench[on].sum(axis=0)

    def _apply(self, t: float) -> None:
        self.env.data.xfrc_applied[self.body] = self.wrench_at(t)
