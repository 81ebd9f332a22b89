# configs/sac_residual.yaml made smooth (keep the SAC settings in sync): the residual within +-0.1
# instead of 0.2, through the env's action low-pass (c_t = 0.8 c_{t-1} + 0.2 a_t, observed), and
# the joint-jerk penalty 25000 times the default (5e-4 per (rad/s^3)^2: jerk of 30 rad/s^3, ten
# times the quintic's, costs 0.45 a step, as much as being 9 cm from the goal).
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
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_mode: object
    residual_base: cartesian
    residual_scale: 0.1
    residual_duration_scale: 0.8
    action_smoothing: 0.8
    joint_jerk_weight: 5.0e-4
