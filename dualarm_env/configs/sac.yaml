# SAC hyperparameters for dualarm-train (`--config sac`), keyed by env id (rl-baselines3-zoo style).
# Keys: SAC constructor arguments + reserved keys (n_timesteps, n_envs, vec_env, env_kwargs,
# normalize, policy, max_episode_steps, noise_type, noise_std); see `dualarm-train --help`.
# The env's reward terms keep their defaults, smoothness penalties (action_rate_weight 0.05,
# joint_jerk_weight 2e-8) included; sac_nosmooth is the ablation with both set to 0 and
# sac_lowpass adds the env's action low-pass. What each made: docs/details.md, "Training".
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 150000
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
