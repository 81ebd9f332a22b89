"""Pink (1/f) exploration noise for the trainer's SAC, CAPS and TD3 (config ``noise_type: pink``).

Eberhard et al., "Pink Noise Is All You Need: Colored Noise Exploration in Deep Reinforcement
Learning" (ICLR 2023): exploration noise whose power falls as 1/f is correlated over many steps, so
exploratory moves wander rather than jitter, while it still has power at every frequency. The noise
process is the ``pink-noise-rl`` package's (``pink.cnrl.ColoredNoiseProcess``, beta = 1, one
sequence of ``seq_len`` steps per action dimension and env, a new sequence after each ``seq_len``).

- SAC and CAPS: :class:`PinkRolloutDist` replaces the actor's squashed Gaussian. The actions the
  agent collects are ``tanh(mu + sigma * n_t)`` with ``n_t`` the pink process (unit variance per
  dimension), ``mu`` and ``sigma`` the policy's own; the policy's updates (``action_log_prob``,
  SAC's reparametrised actor and critic targets) keep white Gaussian draws, independent per
  sample of the batch. The package's own ``PinkNoiseDist`` draws its pink sample in the updates
  too: one vector broadcast over the whole batch, advancing the process once per update.
- TD3: the additive action noise is the package's ``PinkActionNoise`` with ``noise_std``.

Deterministic actions (evaluation, the benchmark) have no noise: a saved model does not carry its
exploration distribution; the trainer attaches it again on ``--resume``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution

from dualarm_env.exceptions import ConfigError

__all__ = ["PinkRolloutDist", "attach_pink", "pink_action_noise"]


def _process(shape: tuple[int, ...], seq_len: int, rng: np.random.Generator):
    try:
        from pink.cnrl import ColoredNoiseProcess
    except ImportError as exc:  # pragma: no cover - the train extra installs it
        raise ConfigError("noise_type: pink needs the pink-noise-rl package: pip install 'dualarm-env[train]'") from exc
    return ColoredNoiseProcess(beta=1.0, size=(*shape, seq_len), rng=rng)


def _check(n_envs: int, action_dim: int, seq_len: int) -> None:
    for name, v in (("n_envs", n_envs), ("action_dim", action_dim), ("seq_len", seq_len)):
        if int(v) != v or v < 1:
            raise ConfigError(f"pink noise: {name}={v!r} is invalid: expected an int >= 1")


class PinkRolloutDist(SquashedDiagGaussianDistribution):
    """SAC's squashed diagonal Gaussian, sampling pink noise when it collects actions for ``n_envs`` envs."""

    def __init__(self, action_dim: int, n_envs: int, seq_len: int, rng: np.random.Generator, epsilon: float = 1e-6):
        _check(n_envs, action_dim, seq_len)
        super().__init__(action_dim, epsilon)
        self.n_envs, self.seq_len = n_envs, seq_len
        self.gen = _process((n_envs, action_dim), seq_len, rng)

    def sample(self) -> th.Tensor:
        """A rollout's action (reached through ``actions_from_params``): pink noise for a batch of
        ``n_envs`` observations, white for any other batch (a caller's own ``predict``)."""
        mean = self.distribution.mean
        if mean.shape != (self.n_envs, self.action_dim):
            return super().sample()
        noise = th.as_tensor(self.gen.sample(), dtype=mean.dtype, device=mean.device).reshape(mean.shape)
        self.gaussian_actions = mean + self.distribution.stddev * noise
        return th.tanh(self.gaussian_actions)

    def log_prob_from_params(self, mean_actions: th.Tensor, log_std: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The updates' path: white reparametrised draws, as SB3's SAC has them; the pink process does not advance."""
        self.proba_distribution(mean_actions, log_std)
        action = SquashedDiagGaussianDistribution.sample(self)
        return action, self.log_prob(action, self.gaussian_actions)


def attach_pink(model: Any, n_envs: int, seq_len: int, seed: int) -> PinkRolloutDist:
    """Give a SAC-family model's actor pink rollout noise (seeded); returns the new distribution."""
    actor = model.policy.actor
    if getattr(actor, "use_sde", False):
        raise ConfigError("noise_type: pink and use_sde: true both replace SAC's exploration noise: choose one")
    dist = PinkRolloutDist(int(actor.action_dist.action_dim), n_envs, seq_len, np.random.default_rng(seed))
    actor.action_dist = dist
    return dist


def pink_action_noise(action_dim: int, sigma: float, seq_len: int, seed: int):
    """TD3's additive pink action noise (the package's ``PinkActionNoise``), seeded."""
    _check(1, action_dim, seq_len)
    try:
        from pink import PinkActionNoise
    except ImportError as exc:  # pragma: no cover - the train extra installs it
        raise ConfigError("noise_type: pink needs the pink-noise-rl package: pip install 'dualarm-env[train]'") from exc
    return PinkActionNoise(sigma, seq_len, action_dim, rng=np.random.default_rng(seed))
