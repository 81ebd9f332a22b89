# TD3 hyperparameters for dualarm-train (`--config td3`), keyed by env id (rl-baselines3-zoo style).
# Exploration: Gaussian action noise (reserved keys noise_type / noise_std, in action units).
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 300000
  n_envs: 1
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.005
  train_freq: 8
  gradient_steps: 8
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
