"""What an episode means: each branch of the step (break, release, termination, success, the
reward's terms, the goal redraw, physics errors, the payload draw), hit by an episode built for it
and checked against hand-computed values."""

import math

import dualarm_env.env as env_module
import mujoco
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.layout import OBS
from dualarm_env.tasks import pose_table

TERMS = ("pos", "rot", "success", "action_rate", "joint_jerk", "internal_force", "drop", "collision")


def _start_pose(seed=0):
    """A holdable pose from the default table (position [m], quaternion (w, x, y, z))."""
    return pose_table("default")[0][seed].copy()


def test_torque_limit_alone_breaks_the_grasp():
    env = DualArmCarryEnv(grip_force_limit=1e4, grip_torque_limit=1e-4)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert terminated and info["grasp_broken"]
    env = DualArmCarryEnv(grip_force_limit=1e4, grip_torque_limit=1e4)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert not terminated and not info["grasp_broken"]


def test_force_limit_alone_breaks_the_grasp():
    env = DualArmCarryEnv(grip_force_limit=1e-3, grip_torque_limit=1e4)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(6))
    assert terminated and info["grasp_broken"] and info["reward_drop"] == -50.0


def test_a_broken_grasp_releases_its_weld_and_the_bar_falls():
    env = DualArmCarryEnv(grip_force_limit=1e-3, terminate_on_grasp_break=False)
    env.reset(seed=0)
    z0 = env.object_pose()[0][2]
    env.step(np.zeros(6))
    assert env.data.eq_active.tolist() == [0, 0]  # both welds released
    np.testing.assert_array_equal(env.grasp_wrenches(), 0.0)
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(6))
        assert info["reward_drop"] == 0.0  # the penalty is paid once, on the breaking step
    assert env.object_pose()[0][2] < z0 - 0.05  # 0.2 s of free fall: about 0.2 m


def test_drop_penalty_is_the_weight_negated():
    env = DualArmCarryEnv(grip_force_limit=1e-3, drop_weight=7.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(6))
    assert info["reward_drop"] == -7.0
    assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in TERMS), abs=1e-12)


def test_a_forced_success_terminates_with_the_bonus_in_the_sum():
    """Pass-through success here (the rest criterion's dwell: tests/test_carry_real.py)."""
    start = _start_pose()
    env = DualArmCarryEnv(success_criterion="pass_through")
    env.reset(seed=0, options={"start_pose": start, "goal_pose": start})
    _, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert info["is_success"] and terminated and not truncated
    assert info["reward_success"] == 10.0
    assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in TERMS), abs=1e-12)
    assert reward > 9.0  # the bonus dominates the small errors of the sag


@pytest.mark.parametrize("offset, success", [(0.007, True), (0.015, False), (0.025, False)])
def test_success_needs_the_position_tolerance(offset, success):
    """Goal displaced along x by ``offset`` from the start: within 1 cm succeeds, beyond does not."""
    start = _start_pose()
    goal = start.copy()
    goal[0] += offset
    env = DualArmCarryEnv(terminate_on_success=False, success_criterion="pass_through")
    env.reset(seed=0, options={"start_pose": start, "goal_pose": goal})
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["pos_error"] == pytest.approx(offset, abs=3e-3)  # the payload sags by ~2 mm
    assert info["is_success"] is success


@pytest.mark.parametrize("angle_deg, success", [(3.0, True), (7.0, False)])
def test_success_needs_the_orientation_tolerance(angle_deg, success):
    start = _start_pose()
    goal = start.copy()
    dq = np.empty(4)
    mujoco.mju_axisAngle2Quat(dq, np.array([0.0, 1.0, 0.0]), math.radians(angle_deg))
    q = np.empty(4)
    mujoco.mju_mulQuat(q, dq, start[3:])
    goal[3:] = q
    env = DualArmCarryEnv(terminate_on_success=False, success_pos_tol=0.05, success_criterion="pass_through")
    try:
        env.reset(seed=0, options={"start_pose": start, "goal_pose": goal})
    except ValueError:
        pytest.skip("goal tilt not holdable from this start")
    _, _, _, _, info = env.step(np.zeros(6))
    assert math.degrees(info["rot_error"]) == pytest.approx(angle_deg, abs=1.0)
    assert info["is_success"] is success


def test_success_needs_both_grasps():
    start = _start_pose()
    env = DualArmCarryEnv(grip_force_limit=1e-3, terminate_on_grasp_break=False, terminate_on_success=False)
    env.reset(seed=0, options={"start_pose": start, "goal_pose": start})
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["grasp_broken"] and info["pos_error"] < 0.01  # in tolerance on this step...
    assert not info["is_success"] and info["reward_success"] == 0.0  # ...but not held


def test_position_and_rotation_terms_are_linear_in_the_errors():
    env = DualArmCarryEnv(pos_weight=3.0, rot_weight=2.0)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 6))
        p_obj, _ = env.object_pose()
        p_goal, _ = env.goal_pose()
        err = float(np.linalg.norm(p_goal - p_obj))
        assert info["pos_error"] == pytest.approx(err, rel=1e-12)
        assert info["reward_pos"] == pytest.approx(-3.0 * err, rel=1e-12)
        assert info["reward_rot"] == pytest.approx(-2.0 * info["rot_error"], rel=1e-12)
        assert info["reward_internal_force"] == pytest.approx(-0.01 * abs(info["internal_force"]), rel=1e-12)


def test_the_goal_is_redrawn_when_it_lands_near_the_start():
    """min_goal_distance = 2 cm between the table's start and goal; the observed start has sagged
    by about 2 mm under the payload, so the observed distance is at least 1.5 cm."""
    poses = pose_table("default")[0]
    rng = np.random.default_rng(0)
    i, j = rng.integers(len(poses), size=(2, 4000))
    near = np.linalg.norm(poses[i, :3] - poses[j, :3], axis=1) < 0.015
    assert near.mean() > 0.01  # without the redraw, 300 resets would see several such goals
    env = DualArmCarryEnv()
    distances = []
    for seed in range(300):
        obs, _ = env.reset(seed=seed)
        distances.append(np.linalg.norm(env.goal_pose()[0] - obs[OBS["object_pos"]]))
    assert min(distances) >= 0.015


def test_a_non_finite_state_is_a_physics_error(monkeypatch):
    env = DualArmCarryEnv()
    env.reset(seed=0)
    real_step = mujoco.mj_step

    def nan_step(m, d, nstep=1):
        real_step(m, d, nstep=nstep)
        d.qvel[0] = np.nan  # a NaN MuJoCo did not flag (no warning)

    monkeypatch.setattr(env_module.mujoco, "mj_step", nan_step)
    _, _, terminated, truncated, info = env.step(np.zeros(6))
    assert truncated and info["physics_error"] == "non-finite state"


@pytest.mark.parametrize("mass_range", [(0.9, 1.0), (0.3, 0.3), (0.05, 0.06)])
def test_the_payload_is_drawn_from_object_mass_range(mass_range):
    env = DualArmCarryEnv(object_mass_range=mass_range)
    masses = [env.reset(seed=s)[1]["object_mass"] for s in range(20)]
    assert min(masses) >= mass_range[0] and max(masses) <= mass_range[1]
    if mass_range[0] < mass_range[1]:
        assert np.ptp(masses) > 0.5 * (mass_range[1] - mass_range[0])  # spread over the range
