# Resolved by dualarm-train; resume with: dualarm-train --resume runs/seeds/sac_residual_smooth2_b09_50k_s4
algo: sac
env_id: DualArmCarry-v0
seed: 4
config_file: sac_residual_smooth2_b09
n_timesteps: 50000
n_envs: 1
vec_env: dummy
normalize: {norm_obs: true, norm_reward: false, gamma: 0.98}
policy: MlpPolicy
max_episode_steps: null
noise_type: null
noise_std: 0.1
env_kwargs: {action_mode: object, residual_base: cartesian, residual_scale: 0.1, residual_duration_scale: 0.8,
  action_smoothing: 0.9, action_filter_order: 2, joint_jerk_weight: 0.0005}
env_config: null
env_kwargs_effective:
  action_mode: object
  task: default
  frame_skip: 20
  max_joint_speed: 1.0
  max_object_speed: 0.15
  max_object_angular_speed: 0.5
  closure_gain: 10.0
  action_smoothing: 0.9
  action_filter_order: 2
  pos_weight: 5.0
  rot_weight: 1.0
  success_weight: 10.0
  action_rate_weight: 0.05
  joint_jerk_weight: 0.0005
  internal_force_weight: 0.01
  drop_weight: 50.0
  collision_weight: 50.0
  success_pos_tol: 0.01
  success_rot_tol_deg: 5.0
  success_criterion: rest
  rest_linear_speed: 0.01
  rest_angular_speed: 0.05
  rest_dwell: 0.1
  terminate_on_success: true
  terminate_on_grasp_break: true
  terminate_on_collision: true
  grip_force_limit: 30.0
  grip_torque_limit: 3.0
  object_mass_range: [0.3, 0.5]
  com_offset_range: 0.02
  joint_noise_std: 0.0
  joint_bias_std: 0.0
  observation_delay: 0
  action_latency: 0
  actuator_gain_spread: 0.0
  damping_spread: 0.0
  object_friction_range: null
  residual_base: cartesian
  residual_scale: 0.1
  residual_duration_scale: 0.8
  max_episode_steps: 250
hyperparams:
  learning_rate: 0.00073
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
    activation_fn: relu
eval: {freq: 5000, episodes: 10, seed: 10004, deterministic: true}
checkpoint_freq: 50000
device: cpu
torch_threads: 1
command: dualarm-train --algo sac --config sac_residual_smooth2_b09 --seed 4 --total-timesteps 50000 --eval-freq
  5000 --eval-episodes 10 --run-dir runs/seeds --run-name sac_residual_smooth2_b09_50k_s4 --no-progress
created: '2026-12-13T14:14:20'
versions: {python: 3.11.7, stable_baselines3: 2.9.2, torch: 2.13.0+cpu, gymnasium: 1.4.0, mujoco: 4.0.1,
  numpy: 2.4.6, dualarm_env: 0.1.0}
resumes: []
run_dir: runs/seeds/sac_residual_smooth2_b09_50k_s4
