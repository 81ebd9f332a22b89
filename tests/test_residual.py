"""The residual action parametrisation (dualarm_env.residual): a zero action is the scripted
carry, an action moves the command by residual_scale, and the observation carries the planner's
action and phase (the policy stays Markov)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.layout import OBS, obs_bounds, residual_slices
from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy
from gymnasium.utils.env_checker import check_env

from dualarm_env.exceptions import InvalidInput

CASES = [("cartesian", "object", QuinticCartesianPolicy), ("joint", "master", QuinticJointPolicy)]


def _run(env, actions_fn, seed, steps=250):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for k in range(steps):
        obs, _, term, trunc, info = env.step(actions_fn(obs, k))
        trace.append(obs)
        if term or trunc:
            break
    return np.array(trace), info, k + 1


@pytest.mark.parametrize("base,mode,cls", CASES)
def test_zero_action_is_the_scripted_carry(base, mode, cls):
    res = DualArmCarryEnv(action_mode=mode, residual_base=base, residual_duration_scale=0.8)
    plain = DualArmCarryEnv(action_mode=mode)
    policy = cls(plain, duration_scale=0.8)
    n = res.action_space.shape[0]
    for seed in (3, 11):
        tr_res, info_res, k_res = _run(res, lambda o, k: np.zeros(n, np.float32), seed)
        tr_plain, info_plain, k_plain = _run(
            plain, lambda o, k: policy.predict(o, episode_start=np.array([k == 0]))[0], seed
        )
        assert info_res["is_success"] and info_plain["is_success"]
        assert k_res == k_plain
        # the scripted policy hands the env float32 actions, the residual base float64 ones; the
        # command entries differ by design (the agent's zero action, the policy's action)
        cmd = OBS["command"].start
        np.testing.assert_allclose(tr_res[:, :cmd], tr_plain[:, :cmd], atol=2e-4)


@pytest.mark.parametrize("task", ["DualArmCarryObstacle-v0", "DualArmCarryWaypoints-v0", "DualArmCarryMovingGoal-v0"])
def test_zero_action_on_the_via_base_is_the_via_point_carry(task):
    """residual_base="via": a zero action is the via-point planner, replanned at each new goal
    (waypoints, a moving goal) and through the detour (the obstacle): the same carry, to success."""
    from dualarm_env.envs.carry.scripted import ViaPointCartesianPolicy

    res = gym.make(task, action_mode="object", residual_base="via", residual_duration_scale=1.0)
    plain = gym.make(task, action_mode="object")
    policy = ViaPointCartesianPolicy(plain)
    n_task = sum(f.size for f in plain.unwrapped.task_impl.obs_fields)  # the task's entries, last
    for seed in (1_000_000, 1_000_003):
        tr_res, info_res, k_res = _run(res, lambda o, k: np.zeros(6, np.float32), seed, steps=500)
        tr_plain, info_plain, k_plain = _run(
            plain, lambda o, k: policy.predict(o, episode_start=np.array([k == 0]))[0], seed, steps=500
        )
        assert info_res["is_success"] and info_plain["is_success"] and k_res == k_plain
        cmd = OBS["command"].start
        np.testing.assert_allclose(tr_res[:, :cmd], tr_plain[:, :cmd], atol=2e-4)
        if n_task:
            np.testing.assert_allclose(tr_res[:, -n_task:], tr_plain[:, -n_task:], atol=2e-4)
    res.close()
    plain.close()


def test_the_action_moves_the_command_by_residual_scale():
    scale = 0.3
    res = DualArmCarryEnv(action_mode="object", residual_base="cartesian", residual_scale=scale)
    plain = DualArmCarryEnv(action_mode="object")
    base_sl = residual_slices(6)["base_action"]
    rng = np.random.default_rng(5)
    obs_r, _ = res.reset(seed=7)
    obs_p, _ = plain.reset(seed=7)
    for _ in range(20):
        a = rng.uniform(-1, 1, 6)
        u = np.clip(obs_r[base_sl].astype(np.float64) + scale * a, -1, 1)
        obs_r, *_ = res.step(a)
        obs_p, *_ = plain.step(u)
        cmd = OBS["command"].start
        np.testing.assert_allclose(obs_r[:cmd], obs_p[:cmd], atol=1e-4)
        np.testing.assert_allclose(obs_r[OBS["command"].start : OBS["command"].start + 6], np.clip(a, -1, 1), atol=1e-6)


def test_observation_carries_the_planners_action_and_phase():
    env = DualArmCarryEnv(action_mode="object", residual_base="cartesian", residual_duration_scale=0.8)
    policy = QuinticCartesianPolicy(DualArmCarryEnv(action_mode="object"), duration_scale=0.8)
    sl = residual_slices(6)
    obs, _ = env.reset(seed=2)
    assert env.observation_space.shape == (65,)
    plan = policy.plan(obs.astype(np.float64))
    for k in range(1, 250):
        np.testing.assert_allclose(
            obs[sl["base_action"]],
            np.clip(policy.act(obs.astype(np.float64), plan, (k - 1) * env.dt), -1, 1),
            atol=1e-6,
        )
        assert obs[sl["plan_phase"]][0] == pytest.approx(min((k - 1) * env.dt / plan["T"], 1.0), abs=1e-6)
        obs, _, term, trunc, _ = env.step(np.zeros(6))
        if term or trunc:
            break
    assert obs[sl["plan_phase"]][0] > 0.9  # at rest near the plan's end (its last steps are slow)


def test_bounds_and_checkers():
    low, high = obs_bounds(12, residual=True)
    assert low.shape == (77,) and low[-1] == 0 and high[-1] == 1 and low[-2] == -1
    env = gym.make("DualArmCarry-v0", action_mode="projected", residual_base="joint")
    check_env(env.unwrapped, skip_render_check=True)
    env = DualArmCarryEnv(action_mode="master", residual_base="cartesian")
    env.reset(seed=4)
    clone = pickle.loads(pickle.dumps(env))
    a = np.full(6, 0.5)
    np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])


def test_same_seed_same_episode():
    env = DualArmCarryEnv(action_mode="object", residual_base="cartesian")
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (30, 6))
    a = _run(env, lambda o, k: acts[k], 9, steps=30)[0]
    b = _run(env, lambda o, k: acts[k], 9, steps=30)[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        (dict(residual_base="quintic"), "residual_base"),
        (dict(residual_base="cartesian", action_mode="projected"), "action_mode"),
        (dict(residual_base="joint", action_mode="object"), "action_mode"),
        (dict(residual_base="cartesian", action_mode="object", residual_scale=0.0), "residual_scale"),
        (dict(residual_base="cartesian", action_mode="object", residual_scale=True), "residual_scale"),
        (dict(residual_base="cartesian", action_mode="object", residual_duration_scale=5), "residual_duration_scale"),
        (
            dict(residual_base="cartesian", action_mode="object", residual_duration_scale=float("nan")),
            "residual_duration_scale",
        ),
    ],
)
def test_bad_residual_arguments(kwargs, needle):
    with pytest.raises(InvalidInput, match=needle):
        DualArmCarryEnv(**kwargs)


# ------------------------------------------------------------------ the two-stage low-pass
def test_second_order_low_pass_cascades_two_stages_and_observes_the_first():
    b = 0.8
    env = DualArmCarryEnv(action_smoothing=b, action_filter_order=2)
    plain = DualArmCarryEnv(action_smoothing=b)
    assert env.observation_space.shape == (64,) and plain.observation_space.shape == (58,)
    rng = np.random.default_rng(3)
    obs, _ = env.reset(seed=5)
    assert not obs[-6:].any()
    d, c = np.zeros(6), np.zeros(6)
    cmd = OBS["command"]
    for _ in range(15):
        a = rng.uniform(-1, 1, 6)
        d = b * d + (1 - b) * a
        c = b * c + (1 - b) * d
        obs, *_ = env.step(a)
        np.testing.assert_allclose(obs[-6:], d, atol=1e-6)
        np.testing.assert_allclose(obs[cmd.start : cmd.start + 6], c, atol=1e-6)
    # what reaches the projection is c: the same step as a one-stage env fed the stage d
    env.reset(seed=5)
    plain.reset(seed=5)
    d = np.zeros(6)
    for _ in range(10):
        a = rng.uniform(-1, 1, 6)
        d = b * d + (1 - b) * a
        o2, *_ = env.step(a)
        o1, *_ = plain.step(d)
        np.testing.assert_allclose(o2[: cmd.start + 6], o1[: cmd.start + 6], atol=1e-5)


def test_second_order_with_a_residual_observes_both_and_checks():
    env = gym.make(
        "DualArmCarry-v0", action_mode="object", residual_base="cartesian", action_smoothing=0.8, action_filter_order=2
    )
    assert env.observation_space.shape == (71,)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("order", [0, 3, "2", 2.0, True])
def test_bad_filter_order(order):
    with pytest.raises(InvalidInput, match="action_filter_order"):
        DualArmCarryEnv(action_smoothing=0.8, action_filter_order=order)
