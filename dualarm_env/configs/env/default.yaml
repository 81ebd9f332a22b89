# DualArmCarry-v0 with its defaults written out (every key is a DualArmCarryEnv argument).
# Load with: gymnasium.make("DualArmCarry-v0", config="configs/env/default.yaml")
action_mode: master
task: default
frame_skip: 20                  # 1 ms physics, 50 Hz control
max_joint_speed: 1.0            # rad/s at action 1
closure_gain: 10.0              # 1/s, grasp-error feedback
pos_weight: 5.0
rot_weight: 1.0
success_weight: 10.0
action_rate_weight: 0.05
joint_jerk_weight: 2.0e-8
internal_force_weight: 0.01
drop_weight: 50.0
success_pos_tol: 0.01           # m
success_rot_tol_deg: 5.0        # deg
terminate_on_success: true
grip_force_limit: 30.0          # N
grip_torque_limit: 3.0          # N m
object_mass_range: [0.3, 0.5]   # kg
com_offset_range: 0.02          # m
