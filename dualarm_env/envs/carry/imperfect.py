"""The imperfect robot: the sim-to-real knobs every dual-arm task shares (encoder noise and
bias, observation delay, command latency, servo gain and damping spreads, the bar's friction),
drawn per episode from the env's generator only for the knobs that are on.

The third layer of :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` (see
:mod:`dualarm_env.envs.carry.scene`).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.sensing import CarrySensing

__all__ = ["ImperfectRobot"]


class ImperfectRobot(CarrySensing):
    """The sim-to-real knobs (see the module docstring)."""

    def _setup_imperfections(self) -> None:
        """The nominal values the per-episode spreads scale, and the delay lines."""
        m, p = self.model, self._p
        self._kp0 = m.actuator_gainprm[:12, 0].copy()
        self._bias0 = m.actuator_biasprm[:12, 1:3].copy()
        self._damping0 = m.dof_damping[:12].copy()
        self._friction0 = m.geom_friction[self._obj_geom].copy()
        self._noisy = p.joint_noise_std > 0 or p.joint_bias_std > 0
        self._bias = np.zeros(12)
        self._cmd_fifo: deque = deque()
        self._obs_fifo: deque = deque()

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

    def _reset_sensors(self, obs: np.ndarray) -> np.ndarray:
        """Empty delay lines at reset (the command's filled with zeros); the first observation as sensed."""
        self._cmd_fifo = deque(np.zeros(self._n_act) for _ in range(self._p.action_latency))
        self._obs_fifo = deque()
        if self._noisy or self._p.observation_delay:
            for _ in range(self._p.observation_delay):  # until then the delayed view sees the start
                self._obs_fifo.append(self._noisy_copy(obs))
            obs = self._sensor_view(obs)
        return obs
