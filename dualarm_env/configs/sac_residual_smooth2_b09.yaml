# configs/sac_residual_smooth2.yaml (keep them in sync) with the low-pass coefficient 0.9 in both
# stages instead of 0.8 (time constant 0.2 s per stage instead of 0.1 s). Bolting 0.9 onto a
# trained sac_residual_smooth2 policy at evaluation gave a median jerk ratio of 1.21 on 50 episodes
# (1.77 in its own env on 100), with the same success and time (docs/details.md, "Smoothness routes").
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
  env_kwargs: &b09_env
    action_mode: object
    residual_base: cartesian
    residual_scale: 0.1
    residual_duration_scale: 0.8
    action_smoothing: 0.9
    action_filter_order: 2
    joint_jerk_weight: 5.0e-4

# The same route on the tasks of the suite whose observation is the carry's (issue 25, "Learned"):
# the residual rides the Cartesian quintic planned once.
DualArmCarryHard-v0:
  <<: *defaults
  env_kwargs: *b09_env

DualArmCarryHeavy-v0:
  <<: *defaults
  env_kwargs: *b09_env

DualArmCarryDisturbance-v0:
  <<: *defaults
  env_kwargs: *b09_env

# On the tasks where a plan made once goes to the wrong place (a goal that moves, waypoints, a
# post on the straight path) the residual rides the via-point planner instead: replanned at each
# new goal, through the obstacle's detour, at 0.8 of its duration (via@x0.8 alone: 30/30 on the
# obstacle task). Everything else as above.
DualArmCarryMovingGoal-v0:
  <<: *defaults
  env_kwargs: &b09_via
    <<: *b09_env
    residual_base: via

DualArmCarryWaypoints-v0:
  <<: *defaults
  env_kwargs: *b09_via

DualArmCarryObstacle-v0:
  <<: *defaults
  env_kwargs: *b09_via
