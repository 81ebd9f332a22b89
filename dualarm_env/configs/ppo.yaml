# PPO hyperparameters for dualarm-train (`--config ppo`), keyed by env id (rl-baselines3-zoo style).
# Two subprocess envs (one per core), observations and rewards normalized with VecNormalize
# (saved as vecnormalize.pkl in the run folder; its gamma defaults to the algorithm's).
_defaults: &defaults
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 2
  vec_env: subproc
  normalize: true
  n_steps: 1024              # per env: 2048 steps (~8 episodes) per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    log_std_init: -0.5

DualArmCarry-v0:
  <<: *defaults
