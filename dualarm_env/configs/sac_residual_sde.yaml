# configs/sac_residual.yaml (keep them in sync) with SB3's gSDE exploration: use_sde makes the
# exploration noise a function of the state, resampled every 8 steps (0.16 s), so exploratory
# moves are smooth rather than white noise on every step. 50k steps, the study's shared budget.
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
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_mode: object
    residual_base: cartesian
    residual_scale: 0.2
    residual_duration_scale: 0.8
