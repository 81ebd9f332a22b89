# configs/sac.yaml (same SAC hyperparameters and the env's default smoothness terms: keep them in
# sync) with the env's action low-pass on: c_t = 0.8 c_{t-1} + 0.2 a_t, a 0.1 s time constant at
# 50 Hz. The learned policies' jerk comes mostly from jumps of the command (from rest at the start
# of an episode, between steps); the low-pass removes them before they reach the arms.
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
    action_smoothing: 0.8
