"""CAPS: SAC whose actor is regularised towards smooth actions (Mysore et al. 2021).

S. Mysore, B. Mabsout, R. Mancuso, K. Saenko, "Regularizing Action Policies for Smooth Control
with Reinforcement Learning", ICRA 2021 (arXiv:2012.06644). :class:`CAPSSAC` is Stable-Baselines3's
SAC with two terms added to the actor's loss, on each sampled batch ``(s_t, a_t, r_t, s_{t+1}, d_t)``
of ``B`` transitions::

    J_actor = J_SAC + lambda_T * L_T + lambda_S * L_S
    L_T = 1/B * sum_t (1 - d_t) * || mu(s_t) - mu(s_{t+1}) ||_2        temporal smoothness
    L_S = 1/B * sum_t || mu(s_t) - mu(s~_t) ||_2,  s~_t = s_t + N(0, sigma^2 I)   spatial smoothness

with ``||x||_2 = sqrt(sum_i x_i^2 + 1e-12)``: the Euclidean norm (not squared, as in the paper)
kept differentiable where the two actions coincide. ``lambda_T``, ``lambda_S``, ``sigma`` are the
constructor arguments ``caps_temporal``, ``caps_spatial``, ``caps_sigma``. What the symbols are:

* ``mu(s)``: the actor's deterministic action, ``self.actor(s, deterministic=True)``: the mode of
  the squashed Gaussian, ``tanh(mean)`` (with gSDE the same, through its tanh bijector). It is
  what ``predict(deterministic=True)`` and every evaluation run, in the [-1, 1] box the actor
  outputs (SB3 rescales it to the action space's bounds afterwards). Gradients flow through
  both actions of each pair, as in the paper's implementation.
* ``s_t``, ``s_{t+1}``: the replay buffer's observations and next observations as SAC's own update
  sees them: normalised by VecNormalize's current statistics when the env has them. ``sigma`` is
  therefore in the units the policy sees (standard deviations of the running statistics under
  VecNormalize; raw observation units without it).
* ``d_t``: the replay buffer's ``dones``: 1 where the episode terminated. SB3 stores the true
  final observation as ``s_{t+1}`` (never the next episode's first one) and, with
  ``handle_timeout_termination`` (its default), a time-limit truncation as ``d_t = 0``: a
  truncated step's pair is a real pair of consecutive states and is kept; a terminal step's is
  dropped (no action is taken in a terminal state). The mean divides by ``B``, masked terms
  included (the formula above).

The two terms are computed only when their weight is positive: with both weights 0 no extra
forward pass or random draw happens, and training reproduces SAC's parameters exactly. The
logger gets ``train/caps_temporal_loss`` and ``train/caps_spatial_loss`` (``L_T`` and ``L_S``,
unweighted, means over the gradient steps; only for a positive weight); ``train/actor_loss`` stays
SAC's own term, so it compares with plain SAC runs. ``L_T`` needs consecutive states: n-step
returns (``n_steps > 1``, whose ``s_{t+1}`` is ``s_{t+n}``) are refused with ``caps_temporal > 0``.

:meth:`CAPSSAC.train` is ``stable_baselines3.sac.SAC.train`` of **stable-baselines3 2.9.2**,
copied unchanged except for the lines added (those marked ``# CAPS`` and the block they open); re-copy
it when SB3 changes ``SAC.train`` (a test compares the copy with the installed SB3's and fails then). :func:`caps_losses` computes ``L_T`` and ``L_S`` on its own (the tests use it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch.nn import functional as F

__all__ = ["NORM_EPS", "CAPSSAC", "action_distance", "caps_losses"]

#: Added under the square root of the norm: its gradient is NaN where two actions are equal.
NORM_EPS = 1e-12

Obs = th.Tensor | dict[str, th.Tensor]


def action_distance(a: th.Tensor, b: th.Tensor) -> th.Tensor:
    """Euclidean distance of two batches of actions ``(B, n)`` -> ``(B,)``, differentiable at ``a == b``."""
    return th.sqrt(((a - b) ** 2).sum(dim=-1) + NORM_EPS)


def _perturbed(obs: Obs, sigma: float, generator: th.Generator | None) -> Obs:
    """``obs + N(0, sigma^2)`` (each tensor of a dict observation), drawn from ``generator`` (None: torch's global RNG)."""

    def noisy(x: th.Tensor) -> th.Tensor:
        return x + sigma * th.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)

    return {k: noisy(v) for k, v in obs.items()} if isinstance(obs, dict) else noisy(obs)


def caps_losses(
    actor: Actor,
    obs: Obs,
    next_obs: Obs,
    dones: th.Tensor,
    sigma: float,
    generator: th.Generator | None = None,
    temporal: bool = True,
    spatial: bool = True,
) -> tuple[th.Tensor | None, th.Tensor | None]:
    """The CAPS terms ``(L_T, L_S)`` of one batch (the module docstring's formulas); None for a term not asked for.

    Args:
        actor: SB3's SAC actor; ``mu(s) = actor(s, deterministic=True)``.
        obs, next_obs: observations ``s_t`` and ``s_{t+1}`` as the actor takes them, ``(B, ...)``.
        dones: ``d_t``, 1 where the episode terminated, ``(B,)`` or ``(B, 1)``.
        sigma: standard deviation of the perturbation ``s~ - s``, in observation units.
        generator: the perturbation's RNG (None: torch's global one).
        temporal, spatial: which terms to compute (a term not computed costs no forward pass or draw).
    """
    if not (temporal or spatial):
        return None, None
    mu = actor(obs, deterministic=True)
    loss_t = loss_s = None
    if temporal:
        mask = 1.0 - dones.reshape(-1).to(mu.dtype)
        loss_t = (mask * action_distance(mu, actor(next_obs, deterministic=True))).mean()
    if spatial:
        loss_s = action_distance(mu, actor(_perturbed(obs, sigma, generator), deterministic=True)).mean()
    return loss_t, loss_s


def _check_weight(name: str, value: Any, positive: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        expected = "a finite number > 0" if positive else "a finite number >= 0"
        raise ValueError(f"{name}={value!r} is invalid: expected {expected}")
    return float(value)


class CAPSSAC(SAC):
    """SAC with the CAPS smoothness terms in the actor's loss (see the module docstring).

    Takes SAC's arguments (the same names, defaults and meaning), and:

    Args:
        caps_temporal: ``lambda_T``, weight of the temporal term ``L_T`` (>= 0; 0: not computed).
        caps_spatial: ``lambda_S``, weight of the spatial term ``L_S`` (>= 0; 0: not computed).
        caps_sigma: ``sigma``, standard deviation of the observation perturbation of ``L_S`` (> 0), in
            the units the policy sees (after VecNormalize when the env normalises observations).

    Raises ValueError naming the argument for a negative, infinite or non-numeric weight, a
    ``caps_sigma`` that is not > 0, or ``caps_temporal > 0`` with n-step returns.
    """

    def __init__(
        self,
        policy: str | type[SACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,  # 1e6
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        caps_temporal: float = 0.0,
        caps_spatial: float = 0.0,
        caps_sigma: float = 0.05,
    ):
        self.caps_temporal = _check_weight("caps_temporal", caps_temporal)
        self.caps_spatial = _check_weight("caps_spatial", caps_spatial)
        self.caps_sigma = _check_weight("caps_sigma", caps_sigma, positive=True)
        n_step = max(n_steps, int((replay_buffer_kwargs or {}).get("n_steps", 1)))
        if self.caps_temporal > 0 and n_step > 1:
            raise ValueError(
                f"caps_temporal={caps_temporal!r} needs consecutive states, but n_steps={n_step} makes the replay "
                "buffer's next observation s_{t+n}: expected n_steps=1 (or caps_temporal=0)"
            )
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update optimizers learning rate
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]

        # Update learning rate according to lr schedule
        self._update_learning_rate(optimizers)

        ent_coef_losses, ent_coefs = [], []
        actor_losses, critic_losses = [], []
        caps_temporal_losses, caps_spatial_losses = [], []  # CAPS

        for gradient_step in range(gradient_steps):
            # Sample replay buffer
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            # For n-step replay, discount factor is gamma**n_steps (when no early termination)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

            # We need to sample because `log_std` may have changed between two gradient steps
            if self.use_sde:
                self.actor.reset_noise()

            # Action by the current actor for the sampled state
            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                # Important: detach the variable from the graph
                # so we don't change it with other losses
                # see https://github.com/rail-berkeley/softlearning/issues/60
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor

            ent_coefs.append(ent_coef.item())

            # Optimize entropy coefficient, also called
            # entropy temperature or alpha in the paper
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                # Select action according to policy
                next_actions, next_log_prob = self.actor.action_log_prob(replay_data.next_observations)
                # Compute the next Q values: min over all critics targets
                next_q_values = th.cat(self.critic_target(replay_data.next_observations, next_actions), dim=1)
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                # add entropy term
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                # td error + entropy term
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values

            # Get current Q-values estimates for each critic network
            # using action from the replay buffer
            current_q_values = self.critic(replay_data.observations, replay_data.actions)

            # Compute critic loss
            critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            assert isinstance(critic_loss, th.Tensor)  # for type checker
            critic_losses.append(critic_loss.item())  # type: ignore[union-attr]

            # Optimize the critic
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            # Compute actor loss
            # Alternative: actor_loss = th.mean(log_prob - qf1_pi)
            # Min over all critic networks
            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            actor_losses.append(actor_loss.item())

            # CAPS: the smoothness terms, each only when its weight is positive (no extra random draw otherwise)
            loss_t, loss_s = caps_losses(
                self.actor,
                replay_data.observations,
                replay_data.next_observations,
                replay_data.dones,
                self.caps_sigma,
                temporal=self.caps_temporal > 0,
                spatial=self.caps_spatial > 0,
            )
            if loss_t is not None:  # CAPS
                actor_loss = actor_loss + self.caps_temporal * loss_t
                caps_temporal_losses.append(loss_t.item())
            if loss_s is not None:  # CAPS
                actor_loss = actor_loss + self.caps_spatial * loss_s
                caps_spatial_losses.append(loss_s.item())

            # Optimize the actor
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            # Update target networks
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                # Copy running stats, see GH issue #996
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if len(ent_coef_losses) > 0:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))
        if len(caps_temporal_losses) > 0:  # CAPS
            self.logger.record("train/caps_temporal_loss", np.mean(caps_temporal_losses))
        if len(caps_spatial_losses) > 0:  # CAPS
            self.logger.record("train/caps_spatial_loss", np.mean(caps_spatial_losses))
