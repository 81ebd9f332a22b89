# A residual on the scripted Cartesian quintic carry (dualarm_env.residual): the agent's 6-D
# object-twist action a_t moves the command within +-0.2 of the planner's (u = b + 0.2 a), the
# planner runs its plan in 0.8 of its default duration, and its action and phase are observed.
# The same SAC hyperparameters as configs/sac.yaml (keep them in sync) and the env's default
# reward, smoothness terms included; 50k steps (the budget every route of the smoothness study
# shares: docs/details.md, "Smoothness routes").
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
    residual_scale: 0.2
    residual_duration_scale: 0.8
