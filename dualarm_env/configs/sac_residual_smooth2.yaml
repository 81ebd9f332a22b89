# configs/sac_residual_smooth.yaml (keep them in sync) with the low-pass of second order:
# two stages d_t = 0.8 d_{t-1} + 0.2 a_t, c_t = 0.8 c_{t-1} + 0.2 d_t, both observed, so the
# residual's rate changes gradually too and a jump of the action no longer kinks the command.
# Bolting that second stage onto a sac_residual_smooth policy at evaluation brought its median
# jerk ratio from 2.8 to 1.6 on 40 episodes (docs/details.md, "Smoothness routes").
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
    action_filter_order: 2
    joint_jerk_weight: 5.0e-4
