# The b09 route plus CAPS regularisation of the actor: configs/sac_residual_smooth2_b09.yaml (keep
# them in sync: the same env_kwargs, SAC hyperparameters and 50k budget) trained with
# dualarm_env.caps.CAPSSAC, which adds to the SAC actor's loss (Mysore et al. 2021)
#   caps_temporal * mean_t (1 - done_t) ||mu(s_t) - mu(s_{t+1})||_2      (temporal smoothness)
#   caps_spatial  * mean_t ||mu(s_t) - mu(s_t + N(0, caps_sigma^2))||_2  (spatial smoothness)
# with mu the deterministic (tanh-squashed) action in the [-1, 1] box and caps_sigma in the units
# the policy sees (VecNormalize-normalised observations). Train with:
#   dualarm-train --algo caps --config caps_residual
# rl_zoo3 has no CAPS: this config has no generated file in configs/zoo.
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
  caps_temporal: 1.0
  caps_spatial: 0.5
  caps_sigma: 0.05

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_mode: object
    residual_base: cartesian
    residual_scale: 0.1
    residual_duration_scale: 0.8
    action_smoothing: 0.9
    action_filter_order: 2
    joint_jerk_weight: 5.0e-4
