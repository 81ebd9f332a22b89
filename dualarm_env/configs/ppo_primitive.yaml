# PPO on DualArmCarryPrimitive-v0 (`--config ppo_primitive --env-id DualArmCarryPrimitive-v0`):
# one step = one whole carry, whose 4-D action is a movement primitive's duration and time-law
# control points (dualarm_env.envs.carry.primitive); episodic RL as in BBRL (Otto et al. 2023).
# A timestep is an episode: 64 carries per update, 10 epochs of minibatches of 32. time_weight
# 0.6 1/s (the env's default is 0.3): with 0.3, five seeds settled 0.05-0.13 s slower than the
# Cartesian quintic at a jerk ratio of 1.0-1.1 (results/primitive, the time_weight ablation).
DualArmCarryPrimitive-v0:
  policy: MlpPolicy
  env_kwargs: {time_weight: 0.6}
  n_timesteps: 6000
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 64
  batch_size: 32
  n_epochs: 10
  learning_rate: 1.0e-3
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -1.0
