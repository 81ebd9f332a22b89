"""Bad or edge inputs get a clear error naming what was wrong; nothing silently blows up."""

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.params import COM_OFFSET_LIMIT, PAYLOAD_MASS_LIMITS

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.exceptions import InvalidInput, ResetNeeded


def test_step_before_reset_says_so():
    env = DualArmCarryEnv()
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(6))
    assert isinstance(ResetNeeded("x"), gym.error.ResetNeeded)


def test_step_after_a_grasp_break_raises_until_reset():
    env = DualArmCarryEnv(grip_force_limit=1e-3)  # the payload's weight alone breaks it
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert terminated and not truncated and info["grasp_broken"]
    assert info["reward_drop"] == -50.0
    for _ in range(3):  # every further step, not only the first
        with pytest.raises(ResetNeeded, match="episode has ended"):
            env.step(np.zeros(6))
    env.reset(seed=1)
    env.step(np.zeros(6))  # a new episode steps again (and breaks again)


def test_grasp_break_without_termination_carries_on():
    env = DualArmCarryEnv(grip_force_limit=1e-3, terminate_on_grasp_break=False)
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.zeros(6))
        assert not terminated and not truncated and info["grasp_broken"]


def test_physics_error_ends_the_episode_and_is_reported_at_reset():
    env = DualArmCarryEnv()
    for prm in (
        env.model.actuator_gainprm[:12, 0],
        env.model.actuator_biasprm[:12, 1],
        env.model.actuator_forcerange[:12],
    ):
        prm *= 1e4  # servos far too stiff (and strong) for the time step: the settling blows up
    _, info = env.reset(seed=0)
    assert info["physics_error"] is not None and info["physics_error"].startswith("MuJoCo warning")
    _, _, _, truncated, step_info = env.step(np.zeros(6))
    assert truncated and step_info["physics_error"] is not None
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(6))


def test_a_clean_reset_reports_no_physics_error():
    _, info = DualArmCarryEnv().reset(seed=0)
    assert info["physics_error"] is None


@pytest.mark.parametrize(
    "options, match",
    [
        (5, "reset options must be a dict"),
        ({"object_mass": 100}, r"object_mass must be a number in the supported range \[0.01, 1.0\] kg, got 100"),
        ({"object_mass": float("nan")}, "object_mass must be a number"),
        ({"com_offset": [10, 0, 0]}, r"com_offset must be within \+-0.04 m per axis"),
        ({"goal_pose": [20.0, 0, 0.3, 1, 0, 0, 0]}, r"goal_pose \[20.0.*cannot be held"),
        ({"start_pose": [0.38, 0, 5.0, 1, 0, 0, 0]}, "start_pose .* cannot be held"),
        ({"goal_pose": [0.38, 0, 0.32, 0, 0, 0, 0]}, "quaternion .* must be non-zero"),
        ({"speed": 1}, r"unknown reset option\(s\) \['speed'\]"),
    ],
)
def test_bad_reset_options_are_named(options, match):
    with pytest.raises(InvalidInput, match=match):
        DualArmCarryEnv().reset(seed=0, options=options)


def test_the_supported_payload_limits_settle_cleanly():
    env = DualArmCarryEnv()
    lo, hi = PAYLOAD_MASS_LIMITS
    for seed, mass in enumerate((lo, hi, hi, hi)):
        com = np.random.default_rng(seed).choice([-COM_OFFSET_LIMIT, COM_OFFSET_LIMIT], 3)
        _, info = env.reset(seed=seed, options={"object_mass": mass, "com_offset": com})
        assert info["physics_error"] is None and info["object_mass"] == mass


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"object_mass_range": (50, 100)}, r"object_mass_range=\(50, 100\).*supported payloads \[0.01, 1.0\]"),
        ({"com_offset_range": 0.1}, r"com_offset_range=0.1.*at most 0.04"),
        ({"closure_gain": 1e4}, r"closure_gain=10000.0.*at most 1 / dt = 50"),
        ({"closure_gain": 60.0, "frame_skip": 20}, "at most 1 / dt = 50"),
        ({"frame_skip": True}, "frame_skip=True"),
        ({"frame_skip": 2.5}, "frame_skip=2.5"),
        ({"task": ["default"]}, r"task=\['default'\] is invalid: expected one of"),
        ({"action_mode": "sideways"}, "action_mode='sideways'"),
        ({"terminate_on_success": "yes"}, "terminate_on_success='yes'.*a bool"),
        ({"width": 0}, r"width=0 is invalid: expected an int in \[1, 8192\]"),
        ({"height": -1}, "height=-1 is invalid"),
        ({"width": 100000}, "width=100000 is invalid"),
        ({"width": "480"}, "width='480' is invalid"),
        ({"width": True}, "width=True is invalid"),
        ({"camera_name": "frnt"}, r"camera_name='frnt' is not a camera of the scene; cameras: \['front', 'overview'\]"),
        ({"camera_id": 7}, r"camera_id=7 is invalid: expected -1 \(the free camera\) to 1"),
        ({"camera_id": 0, "camera_name": "front"}, "not both"),
        ({"render_mode": "rgb"}, "render_mode='rgb' is invalid"),
    ],
)
def test_bad_constructor_arguments_are_named(kwargs, match):
    with pytest.raises(InvalidInput, match=match):
        DualArmCarryEnv(**kwargs)


def test_closure_gain_at_the_bound_is_accepted_and_holds_the_grasp():
    env = DualArmCarryEnv(closure_gain=50.0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 6))
        assert not info["grasp_broken"] and info["physics_error"] is None
        if terminated or truncated:
            break


def test_camera_by_id_and_numpy_sizes_render():
    env = DualArmCarryEnv(render_mode="rgb_array", width=np.int64(64), height=48, camera_id=0)
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)


def test_render_without_a_render_mode_names_the_fix():
    env = DualArmCarryEnv()
    env.reset(seed=0)
    with pytest.raises(InvalidInput, match="render_mode='rgb_array'"):
        env.render()


def test_complex_and_non_finite_actions_are_refused():
    env = DualArmCarryEnv()
    env.reset(seed=0)
    with pytest.raises(InvalidInput, match="action must be real"):
        env.step(np.zeros(6, dtype=complex) + 0.5j)
    with pytest.raises(InvalidInput, match=r"non-finite entries at indices \[2\]"):
        env.step([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(InvalidInput, match=r"shape \(6,\).*got shape \(5,\)"):
        env.step(np.zeros(5))


def test_scripted_policy_inputs_are_checked():
    from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy

    env = gym.make("DualArmCarry-v0")
    with pytest.raises(InvalidInput, match="joint_gain must be a finite number >= 0"):
        QuinticJointPolicy(env, joint_gain=float("nan"))
    with pytest.raises(InvalidInput, match="pose_gain must be"):
        QuinticCartesianPolicy(env, pose_gain=-1)
    with pytest.raises(InvalidInput, match="speed_fraction must be in"):
        QuinticJointPolicy(env, speed_fraction=float("nan"))
    policy = QuinticJointPolicy(env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(InvalidInput, match="episode_start must have one entry per observation \\(2\\), got 1"):
        policy.predict(np.stack([obs, obs]), episode_start=[True])
    bad = obs.copy()
    bad[5] = np.nan
    with pytest.raises(InvalidInput, match=r"observation has non-finite entries at indices \[5\]"):
        policy.predict(bad)


def test_scripted_policy_on_vector_envs():
    from dualarm_env.policies import QuinticJointPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("DualArmCarry-v0")] * 2)
    policy = QuinticJointPolicy(venv)
    obs = venv.reset()
    action, _ = policy.predict(obs, episode_start=np.ones(2, bool))
    assert action.shape == (2, 6) and np.isfinite(action).all()
    gvenv = gym.make_vec("DualArmCarry-v0", num_envs=2, vectorization_mode="sync")
    assert QuinticJointPolicy(gvenv).max_episode_steps == 250
