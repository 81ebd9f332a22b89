"""The residual observation fields past the base plan's end and beside the two-stage filter's state.

Written for the mutations of 2026-12-19 (``results/mutation.md``) that no other test caught. The
references: an independent planner (the scripted policy on a plain env, planned from the same
reset observation), the filter recursions computed by hand, and the observation's slots written
out as numbers (65 = 52 fixed entries + a 6-entry command + a 6-entry base action + the phase).
"""

import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.layout import OBS
from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy

# object/master mode (6 actions), residual base and two-stage filter: the slots, written out
COMMAND, BASE, PHASE, STAGE = slice(52, 58), slice(58, 64), 64, slice(65, 71)


def test_plan_phase_stays_at_one_after_the_base_plans_duration():
    """phase = min(t / T, 1): exactly 1 (the top of its range) from the plan's end on, and the
    observation stays inside the observation space; the base action keeps following the planner."""
    scale = 0.5
    env = DualArmCarryEnv(residual_base="joint", residual_duration_scale=scale, terminate_on_success=False)
    planner = QuinticJointPolicy(DualArmCarryEnv(), duration_scale=scale)
    obs, _ = env.reset(seed=4)
    plan = planner.plan(obs.astype(np.float64))
    T = plan["T"]
    assert T == pytest.approx(env._residual.duration) and T < 1.5
    phase = OBS["command"].start + 12
    assert env.observation_space.low[phase] == 0.0 and env.observation_space.high[phase] == 1.0
    after = 0
    for k in range(1, 120):
        obs, _, terminated, truncated, _ = env.step(np.zeros(6))
        t = k * env.dt
        base = np.clip(planner.act(obs.astype(np.float64), plan, t), -1, 1)
        np.testing.assert_allclose(obs[OBS["command"].start + 6 : phase], base, atol=1e-6)
        assert env.observation_space.contains(obs), k
        if t >= T:
            assert obs[phase] == 1.0
            after += 1
        else:
            assert obs[phase] == pytest.approx(t / T, abs=1e-6) and obs[phase] < 1.0
        assert not (terminated or truncated)
    assert after > 40


def test_residual_and_two_stage_filter_each_keep_their_slot():
    b, scale = 0.6, 0.3
    kw = dict(action_mode="object", terminate_on_success=False)
    env = DualArmCarryEnv(
        residual_base="cartesian", residual_scale=scale, action_smoothing=b, action_filter_order=2, **kw
    )
    plain = DualArmCarryEnv(**kw)  # fed the command the projection should receive
    planner = QuinticCartesianPolicy(DualArmCarryEnv(action_mode="object"))
    assert env.observation_space.shape == (71,)
    low, high = env.observation_space.low, env.observation_space.high
    assert (low[PHASE], high[PHASE]) == (0.0, 1.0) and (low[STAGE] == -1).all() and (high[STAGE] == 1).all()
    obs, _ = env.reset(seed=6)
    plain.reset(seed=6)
    plan = planner.plan(obs.astype(np.float64))
    assert not obs[STAGE].any() and not obs[COMMAND].any() and obs[PHASE] == 0.0
    np.testing.assert_allclose(obs[BASE], np.clip(planner.act(obs.astype(np.float64), plan, 0.0), -1, 1), atol=1e-6)
    rng = np.random.default_rng(2)
    d, c = np.zeros(6), np.zeros(6)
    for k in range(1, 16):
        a = rng.uniform(-1, 1, 6)
        d = b * d + (1 - b) * a
        c = b * c + (1 - b) * d
        u = np.clip(obs[BASE].astype(np.float64) + scale * c, -1, 1)
        obs, *_ = env.step(a)
        obs_plain, *_ = plain.step(u)
        t = k * env.dt
        np.testing.assert_allclose(obs[STAGE], d, atol=1e-6)
        np.testing.assert_allclose(obs[COMMAND], c, atol=1e-6)
        np.testing.assert_allclose(obs[BASE], np.clip(planner.act(obs.astype(np.float64), plan, t), -1, 1), atol=1e-6)
        assert obs[PHASE] == pytest.approx(min(t / plan["T"], 1.0), abs=1e-6)
        np.testing.assert_allclose(obs[:52], obs_plain[:52], atol=1e-4)
        assert env.observation_space.contains(obs)
    assert np.abs(obs[BASE]).max() > 0.05  # the planner moves (a zero written over its slot would show)
    assert np.abs(obs[BASE] - obs[STAGE]).max() > 0.05  # and differs from the filter's state
    # a second episode starts both stages from zero again
    obs, _ = env.reset(seed=7)
    assert not obs[STAGE].any() and not obs[COMMAND].any() and obs[PHASE] == 0.0
    a = np.full(6, 0.5)
    obs, *_ = env.step(a)
    np.testing.assert_allclose(obs[STAGE], (1 - b) * a, atol=1e-6)
    np.testing.assert_allclose(obs[COMMAND], (1 - b) ** 2 * a, atol=1e-6)


def test_a_saturating_residual_and_planner_are_clipped_to_the_action_box():
    """residual_scale 1 and full actions: the base action plus the residual leaves [-1, 1] (the
    command is clipped: the projection gets what a plain env fed the clipped sum gets), and pushed
    off its plan the planner's feedback asks for more than -1 (observed clipped, in range)."""
    kw = dict(action_mode="object", terminate_on_success=False)
    env = DualArmCarryEnv(residual_base="cartesian", residual_scale=1.0, **kw)
    plain = DualArmCarryEnv(**kw)
    planner = QuinticCartesianPolicy(DualArmCarryEnv(action_mode="object"))
    obs, _ = env.reset(seed=4)
    plain.reset(seed=4)
    plan = planner.plan(obs.astype(np.float64))
    push = np.array([1.0, -1.0, 1.0, 0.0, 0.0, 0.0])  # 30 steps off the plan, then 10 along the base
    sums, raw = [], []
    for k in range(1, 41):
        base = obs[BASE].astype(np.float64)
        a = push if k <= 30 else np.where(np.abs(base) > 0.05, np.sign(base), 0.0)
        total = base + a
        sums.append(total)
        obs, *_ = env.step(a)
        obs_plain, *_ = plain.step(np.clip(total, -1, 1))
        np.testing.assert_allclose(obs[:52], obs_plain[:52], atol=1e-4)
        b = planner.act(obs.astype(np.float64), plan, k * env.dt)
        raw.append(b)
        np.testing.assert_allclose(obs[BASE], np.clip(b, -1, 1), atol=1e-6)
        assert env.observation_space.contains(obs)
    assert np.max(sums) > 1.05 and np.min(sums) < -1.05  # the sum did leave the box on both sides
    assert np.min(raw) < -1.03  # and so did the planner
