# configs/sac_residual.yaml (keep them in sync) with pink exploration noise (dualarm_env.pink,
# Eberhard et al. 2023): the actions SAC collects are its own squashed Gaussian sampled with 1/f
# noise, correlated over the 250-step episode, instead of white noise; its updates and the
# deterministic policy are unchanged. 50k steps, the study's shared budget.
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 50000
  n_envs: 1
  learning_rate: 7.3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto
  normalize: {norm_obs: true, norm_reward: false}
  noise_type: pink
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_mode: object
    residual_base: cartesian
    residual_scale: 0.2
    residual_duration_scale: 0.8
