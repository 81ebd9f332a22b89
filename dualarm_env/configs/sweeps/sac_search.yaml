# dualarm-sweep --sweep sac_search: an Optuna (TPE) search over SAC's main hyperparameters for the
# low-pass config, 16 points of 50000 steps at seed 0, maximising the final evaluation's mean
# reward. Then confirm the best over seeds:
#   dualarm-sweep --configs <out>/sac_best.yaml --seeds 0-4 --benchmark-episodes 100
configs: [sac_lowpass]
seeds: [0]
search: optuna
num_samples: 16
search_seed: 0
metric: mean_reward
total_timesteps: 50000
eval_freq: 10000
eval_episodes: 10
space:
  learning_rate: {loguniform: [1.0e-4, 2.0e-3]}
  gamma: [0.95, 0.98, 0.99]
  tau: {loguniform: [0.002, 0.02]}
  batch_size: [128, 256, 512]
  gradient_steps: [2, 4, 8]
  policy_kwargs.net_arch: [[256, 256], [400, 300]]
