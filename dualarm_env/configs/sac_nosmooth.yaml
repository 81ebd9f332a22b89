# Smoothness ablation of configs/sac.yaml: the same SAC hyperparameters (keep them in sync), but
# the env's action-rate and joint-jerk penalties switched off. Everything else is the env default.
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 150000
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
  normalize: {norm_obs: true, norm_reward: false}   # observations mix rad, m, N: normalise them
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_rate_weight: 0.0
    joint_jerk_weight: 0.0
