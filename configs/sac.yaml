# SAC hyperparameters for train/train.py, keyed by env id (rl-baselines3-zoo style).
# Keys: SAC constructor arguments + reserved keys (n_timesteps, n_envs, vec_env, env_kwargs,
# normalize, policy, max_episode_steps, noise_type, noise_std); see train/train.py's docstring.
# The smoothness penalties are raised above the env defaults (action_rate_weight 0.05 -> 0.25,
# joint_jerk_weight 2e-8 -> 2e-7): at the defaults a SAC policy trained for 150k steps had the
# same RMS joint jerk as one trained without them (232 vs 224 rad/s^3 on the benchmark); at
# 1.0 / 1e-6 SAC did not learn the task (0 of 10 eval episodes at 100k steps).
# configs/sac_nosmooth.yaml is the ablation with both set to 0.
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 100000        # fits well within the 60-minute budget on one core of this 2-core machine
  n_envs: 1
  learning_rate: 7.3e-4
  buffer_size: 300000        # the whole run fits: nothing is ever overwritten
  batch_size: 256
  learning_starts: 2000      # 8 random episodes before the first update
  gamma: 0.98                # horizon ~50 steps = 1 s at 50 Hz
  tau: 0.005
  train_freq: 8              # collect 8 steps, then 4 gradient steps: half an update per step,
  gradient_steps: 4          # which doubles the steps that fit the time budget on a CPU
  ent_coef: auto
  normalize: {norm_obs: true, norm_reward: false}   # observations mix rad, m, N: normalise them
  policy_kwargs: {net_arch: [256, 256], activation_fn: relu}

DualArmCarry-v0:
  <<: *defaults
  env_kwargs:
    action_rate_weight: 0.25
    joint_jerk_weight: 2.0e-7
