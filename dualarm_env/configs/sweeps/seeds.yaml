# dualarm-sweep --sweep seeds: the three shipped SAC configs, five training seeds each, at their
# full budget (n_timesteps 150000), each final model benchmarked on the benchmark's 100 held-out
# episodes. The README's results come from one seed per config; this sweep gives their spread.
# About 15 CPU hours (~1 h per run at ~40 steps/s): meant for a cluster (--address, shared --out).
configs: [sac, sac_lowpass, sac_nosmooth]
seeds: 0-4
eval_freq: 10000
eval_episodes: 10
checkpoint_freq: 50000
benchmark_episodes: 100
