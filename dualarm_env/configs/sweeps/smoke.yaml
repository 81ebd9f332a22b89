# dualarm-sweep --sweep smoke: the machinery in a minute or two: 2 configs x 2 seeds of 300 steps
# (50-step episodes, one 1-episode evaluation every 150 steps). The numbers mean nothing.
configs: [sac, sac_lowpass]
seeds: [0, 1]
total_timesteps: 300
hyperparams: [learning_starts=100, max_episode_steps=50]
eval_freq: 150
eval_episodes: 1
checkpoint_freq: 0
