"""Carrying made real: arrival at rest, self-collisions, and the imperfect robot's knobs."""

import math

import mujoco
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.layout import OBS
from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy
from dualarm_env.tasks import pose_table

from dualarm_env import model as M
from dualarm_env.exceptions import InvalidInput

TERMS = ("pos", "rot", "success", "action_rate", "joint_jerk", "internal_force", "drop", "collision")


def _start():
    return pose_table("default")[0][0].copy()


# ---------------------------------------------------------------------------------- arrival at rest
def test_success_needs_five_steps_in_tolerance_at_rest():
    """rest_dwell 0.1 s at dt 0.02 s: ceil(0.1 / 0.02) = 5 control steps; the bar sags ~2 mm
    after reset's settling and is then still, so steps 1-4 are in tolerance but not yet a success."""
    env = DualArmCarryEnv()
    env.reset(seed=0, options={"start_pose": _start(), "goal_pose": _start()})
    for k in range(1, 6):
        _, reward, terminated, _, info = env.step(np.zeros(6))
        assert info["in_tolerance"] and info["object_speed"] < 0.01
        assert info["dwell"] == pytest.approx(0.02 * k)
        assert info["is_success"] is (k == 5) and terminated is (k == 5)
        assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in TERMS), abs=1e-12)
    assert info["reward_success"] == 10.0


def test_pass_through_criterion_succeeds_on_the_first_step_in_tolerance():
    env = DualArmCarryEnv(success_criterion="pass_through")
    env.reset(seed=0, options={"start_pose": _start(), "goal_pose": _start()})
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert info["is_success"] and terminated


def _fly_by(criterion):
    """The bar pushed at 5 cm/s (object mode) through a goal 2 cm ahead of the start."""
    start = _start()
    goal = start.copy()
    goal[0] += 0.02
    env = DualArmCarryEnv(action_mode="object", success_criterion=criterion, terminate_on_success=False)
    env.reset(seed=0, options={"start_pose": start, "goal_pose": goal})
    rows = []
    for _ in range(25):
        _, _, _, _, info = env.step(np.array([0.05 / 0.15, 0, 0, 0, 0, 0]))
        rows.append((info["in_tolerance"], info["is_success"], info["object_speed"]))
    return rows


def test_a_bar_passing_through_the_goal_is_no_success_until_it_rests():
    moving = _fly_by("rest")
    assert any(tol for tol, _, _ in moving)  # it passes through the tolerance...
    assert not any(s for _, s, _ in moving)  # ...at about 5 cm/s, never at rest
    assert max(v for tol, _, v in moving if tol) > 0.03
    assert any(s for _, s, _ in _fly_by("pass_through"))


def test_bar_speeds_agree_with_mujocos_object_velocity():
    """MuJoCo's mj_objectVelocity (at the bar's centre of mass, offset here by 3 cm), moved to the
    body origin: v_origin = v_com - w x (x_com - x_origin)."""
    env = DualArmCarryEnv(action_mode="object", terminate_on_success=False)
    env.reset(seed=2, options={"com_offset": [0.03, 0.03, 0.0]})
    m, d = env.model, env.data
    for _ in range(8):
        _, _, _, _, info = env.step(np.array([0.3, 0.0, 0.0, 0.0, 0.5, 0.0]))
        mujoco.mj_forward(m, d)  # after mj_step the velocity-derived quantities are one step old
        v = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, env._obj_body, v, 0)
        w, v_com = v[:3], v[3:]
        v_origin = v_com - np.cross(w, d.xipos[env._obj_body] - d.xpos[env._obj_body])
        assert info["object_speed"] == pytest.approx(np.linalg.norm(v_origin), rel=1e-9)
        assert info["object_angular_speed"] == pytest.approx(np.linalg.norm(w), rel=1e-9)
        assert info["object_speed"] > 0.005


@pytest.mark.parametrize("policy_cls, mode", [(QuinticJointPolicy, "master"), (QuinticCartesianPolicy, "object")])
def test_scripted_baselines_bring_the_bar_to_rest_at_the_goal(policy_cls, mode):
    env = DualArmCarryEnv(action_mode=mode)
    policy = policy_cls(env)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for k in range(250):
            action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert info["is_success"] and info["object_speed"] < 0.01 and info["collision_count"] == 0


def test_a_duration_argument_stretches_the_scripted_plan():
    env = DualArmCarryEnv()
    times = []
    for duration in (2.0, 3.0):
        policy = QuinticJointPolicy(env, duration=duration)
        obs, _ = env.reset(seed=1)
        for k in range(250):
            action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert info["is_success"]
        times.append((k + 1) * env.dt)
    # the quintic's last ~0.1 s are slower than 1 cm/s and within 1 cm: at rest a little early
    assert 1.7 <= times[0] <= 2.3 and 2.7 <= times[1] <= 3.3
    assert times[1] - times[0] == pytest.approx(1.0, abs=0.2)


# ---------------------------------------------------------------------------------- self-collision
def _robot_contacts(env):
    m, d = env.model, env.data
    names = set()
    for c in d.contact[: d.ncon]:
        b1, b2 = (m.body(int(m.geom_bodyid[g])).name for g in (c.geom1, c.geom2))
        names.add(tuple(sorted((b1, b2))))
    return names


def test_folding_an_arm_into_the_torso_is_a_collision_that_ends_the_episode():
    env = DualArmCarryEnv(action_mode="free", terminate_on_grasp_break=False)
    env.reset(seed=0)
    action = np.zeros(12)
    action[[0, 1, 5]] = -1.0  # left joints 1, 2 and 6 swing the forearm into the torso
    for _ in range(80):
        _, reward, terminated, _, info = env.step(action)
        if info["collision_count"]:
            break
    assert ("left/link4", "torso") in _robot_contacts(env)
    assert terminated and info["reward_collision"] == -50.0 and info["collision_depth"] > 0
    assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in TERMS), abs=1e-12)


def test_collisions_can_be_reported_without_ending_the_episode():
    env = DualArmCarryEnv(action_mode="free", terminate_on_grasp_break=False, terminate_on_collision=False)
    env.reset(seed=0)
    action = np.zeros(12)
    action[[0, 1, 5]] = -1.0
    hits = 0
    for _ in range(80):
        _, _, terminated, _, info = env.step(action)
        hits += info["collision_count"] > 0
        assert not terminated
    assert hits > 5


def test_every_pose_of_the_tables_and_the_home_pose_are_collision_free():
    env = DualArmCarryEnv()
    m, d = env.model, env.data
    o = env._obj_qpos
    mujoco.mj_resetDataKeyframe(m, d, env._home_key)
    mujoco.mj_forward(m, d)
    assert env._self_collisions() == (0, 0.0)
    for preset in ("default", "hard"):
        poses, qs = pose_table(preset)
        for pose, q in zip(poses, qs):
            d.qpos[:12], d.qpos[o : o + 7] = q, pose
            mujoco.mj_forward(m, d)
            assert env._self_collisions()[0] == 0, (preset, pose)


def test_the_excluded_pairs_touch_by_design():
    """Without the <exclude> rows, every excluded pair is in contact at the home pose."""
    spec = mujoco.MjSpec.from_file(str(M.SCENE_PATH))
    for ex in list(spec.excludes):
        spec.delete(ex)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    touching = set()
    for c in d.contact[: d.ncon]:
        touching.add(tuple(sorted(m.body(int(m.geom_bodyid[g])).name for g in (c.geom1, c.geom2))))
    excluded = {tuple(sorted((b1, b2))) for b1, b2, _ in M.collision_exclusions()}
    assert len(excluded) == 8 and excluded <= touching
    assert touching - excluded <= {("object", "world")} | set()  # nothing else touches (no floor contact)


# ---------------------------------------------------------------------------------- imperfect robot
KNOBS = dict(
    joint_noise_std=1e-3, joint_bias_std=2e-3, observation_delay=2, action_latency=1,
    actuator_gain_spread=0.1, damping_spread=0.2, object_friction_range=(0.5, 1.0),
)  # fmt: skip


def _rollout(n=30, seed=3, **kw):
    env = DualArmCarryEnv(terminate_on_grasp_break=False, terminate_on_collision=False, **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    rows, qpos = [obs], [env.data.qpos[:12].copy()]
    for _ in range(n):
        obs, *_ = env.step(0.3 * rng.uniform(-1, 1, 6))
        rows.append(obs)
        qpos.append(env.data.qpos[:12].copy())
    return np.array(rows), np.array(qpos), env


def test_the_knobs_are_seeded_bitwise():
    a, qa, _ = _rollout(**KNOBS)
    b, qb, _ = _rollout(**KNOBS)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(qa, qb)
    c, _, _ = _rollout(seed=4, **KNOBS)
    assert not np.array_equal(a, c)


def test_observation_delay_returns_the_observation_of_k_steps_ago():
    now, _, _ = _rollout()
    late, _, _ = _rollout(observation_delay=2)
    np.testing.assert_array_equal(late[2:], now[:-2])
    np.testing.assert_array_equal(late[1], now[0])  # before that, the start
    np.testing.assert_array_equal(late[0], now[0])


def test_action_latency_delays_the_commands_motion_by_one_step():
    """With action_latency=1 the arms move as a latency-free env given the same commands one
    step later (a zero command first): the joint angles agree bitwise."""
    rng = np.random.default_rng(1)
    actions = 0.3 * rng.uniform(-1, 1, (20, 6))
    late = DualArmCarryEnv(action_latency=1)
    late.reset(seed=5)
    for a in actions:
        late.step(a)
    np.testing.assert_array_equal(late.data.qpos[:12], _qpos_after(actions, latency=1))
    assert not np.array_equal(late.data.qpos[:12], _qpos_after(actions, latency=0))


def _qpos_after(actions, latency):
    env = DualArmCarryEnv()
    env.reset(seed=5)
    for a in [np.zeros(6)] * latency + list(actions[: len(actions) - latency]):
        env.step(a)
    return env.data.qpos[:12]


def test_encoder_noise_and_bias_have_their_distributions():
    obs, qpos, env = _rollout(n=200, joint_noise_std=1e-3, joint_bias_std=5e-3)
    err = obs[1:, OBS["q"]].astype(float) - qpos[1:]
    assert np.allclose(err.std(axis=0), 1e-3, rtol=0.25)  # per-step noise
    bias = err.mean(axis=0)
    np.testing.assert_allclose(bias, env._bias, atol=4e-4)  # the episode's constant bias
    assert 1e-3 < np.abs(bias).max() < 0.03
    clean, qpos0, _ = _rollout(n=5)
    np.testing.assert_allclose(clean[1:, OBS["q"]], qpos0[1:].astype(np.float32), atol=1e-6)


def test_gain_damping_and_friction_spreads_are_drawn_per_episode_within_bounds():
    env = DualArmCarryEnv(actuator_gain_spread=0.1, damping_spread=0.2, object_friction_range=(0.5, 1.0))
    nominal = DualArmCarryEnv().model
    kps, frictions = [], []
    for seed in range(5):
        env.reset(seed=seed)
        ratio = env.model.actuator_gainprm[:12, 0] / nominal.actuator_gainprm[:12, 0]
        assert np.all((ratio >= 0.9) & (ratio <= 1.1))
        np.testing.assert_array_equal(env.model.actuator_biasprm[:12, 1], -env.model.actuator_gainprm[:12, 0])
        d = env.model.dof_damping[:12] / nominal.dof_damping[:12]
        assert np.all((d >= 0.8) & (d <= 1.2))
        kps.append(ratio)
        frictions.append(env.model.geom_friction[env._obj_geom, 0])
    assert np.ptp(np.array(kps), axis=0).min() > 0.01 and 0.5 <= min(frictions) <= max(frictions) <= 1.0


def test_the_realistic_preset_runs_and_the_cartesian_baseline_still_carries():
    env = DualArmCarryEnv(config="realistic", action_mode="object")
    assert env.params.observation_delay == 1 and env.params.joint_noise_std == 5e-4
    policy = QuinticCartesianPolicy(env)
    successes = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for k in range(250):
            action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += info["is_success"]
        assert info["physics_error"] is None and not info["grasp_broken"]
    assert successes >= 2


@pytest.mark.parametrize("kwargs, match", [
    ({"joint_noise_std": -1e-3}, "joint_noise_std=-0.001 is invalid"),
    ({"joint_bias_std": float("nan")}, "joint_bias_std=nan is invalid"),
    ({"observation_delay": 1.5}, "observation_delay=1.5 is invalid: expected a whole number of control steps"),
    ({"action_latency": True}, "action_latency=True is invalid"),
    ({"action_latency": -1}, "action_latency=-1 is invalid"),
    ({"actuator_gain_spread": 0.7}, r"actuator_gain_spread=0.7 is invalid: expected a fraction in \[0, 0.5\]"),
    ({"damping_spread": "0.1"}, "damping_spread='0.1' is invalid"),
    ({"object_friction_range": (2.0, 1.0)}, r"object_friction_range=\(2.0, 1.0\) is invalid"),
    ({"success_criterion": "touch"}, "success_criterion='touch' is invalid"),
    ({"rest_dwell": -0.1}, "rest_dwell=-0.1 is invalid"),
    ({"rest_linear_speed": 0}, "rest_linear_speed=0 is invalid"),
    ({"collision_weight": -1}, "collision_weight=-1 is invalid"),
    ({"terminate_on_collision": 1}, "terminate_on_collision=1 is invalid"),
])  # fmt: skip
def test_bad_knob_values_are_named(kwargs, match):
    with pytest.raises(InvalidInput, match=match):
        DualArmCarryEnv(**kwargs)


def test_rest_dwell_in_steps_rounds_up():
    assert DualArmCarryEnv(rest_dwell=0.1).dwell_steps == 5
    assert DualArmCarryEnv(rest_dwell=0.11).dwell_steps == 6
    assert DualArmCarryEnv(rest_dwell=0.0).dwell_steps == 1
    assert math.isclose(DualArmCarryEnv(frame_skip=10, rest_dwell=0.1).dwell_steps, 10)
