# SAC hyperparameters for train/train.py, keyed by env id (rl-baselines3-zoo style).
# Keys: SAC constructor arguments + reserved keys (n_timesteps, n_envs, vec_env, env_kwargs,
# normalize, policy, max_episode_steps, noise_type, noise_std); see train/train.py's docstring.
# The env's reward terms keep their defaults, smoothness penalties (action_rate_weight 0.05,
# joint_jerk_weight 2e-8) included; configs/sac_nosmooth.yaml is the ablation without them.
# This config made benchmarks/policies/sac_master (100/100 on the benchmark, RMS joint jerk
# 232 rad/s^3 against 289 for the ablation); configs/sac_lowpass.yaml adds the env's action
# low-pass and made sac_master_lowpass (100/100, 126 rad/s^3). Raising the smoothness weights did not help SAC
# within the budget: at 0.25 / 2e-7 it solved 32/100 after 100k steps (jerk 293), at 1.0 / 1e-6
# none of 10 evaluation episodes after 100k steps.
# configs/sac_nosmooth.yaml is the ablation with both set to 0.
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 150000        # 41 min on one core of this 2-core machine (two runs side by side)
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
