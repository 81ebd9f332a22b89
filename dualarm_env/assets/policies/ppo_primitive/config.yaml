# Resolved by dualarm-train; resume with: dualarm-train --resume runs/primitive/prim_s4
algo: ppo
env_id: DualArmCarryPrimitive-v0
seed: 4
config_file: ppo_primitive
n_timesteps: 6000
n_envs: 1
vec_env: dummy
normalize: {norm_obs: true, norm_reward: false, gamma: 0.99}
policy: MlpPolicy
max_episode_steps: null
noise_type: null
noise_std: 0.1
env_kwargs: {time_weight: 0.6}
env_config: null
env_kwargs_effective: {time_weight: 0.6}
hyperparams:
  n_steps: 64
  batch_size: 32
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
eval: {freq: 500, episodes: 10, seed: 10004, deterministic: true}
checkpoint_freq: 500
device: cpu
torch_threads: 1
command: dualarm-train --algo ppo --config ppo_primitive --env-id DualArmCarryPrimitive-v0 --seed 4 --eval-freq
  500 --checkpoint-freq 500 --run-dir runs/primitive --run-name prim_s4 --no-progress
created: '2026-12-23T16:39:24'
versions: {python: 3.11.7, stable_baselines3: 2.9.2, torch: 2.13.0+cpu, gymnasium: 1.4.0, mujoco: 4.1.0,
  numpy: 2.4.6, dualarm_env: 0.1.0}
resumes: []
run_dir: runs/primitive/prim_s4
