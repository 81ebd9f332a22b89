"""The movement-primitive route: the spline time law, the primitive policy and the episodic task."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dualarm_env  # noqa: F401  (registers the envs)
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.primitive import (
    ACTION_SIZE,
    PRIMITIVE_ID,
    DualArmCarryPrimitiveEnv,
    PrimitiveCarryPolicy,
    decode,
    primitive_policy,
)
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.primitive import QUINTIC_INNER, QUINTIC_JERK_COST, SplineTimeLaw
from dualarm_env.planning.trajectory import PoseInterpolator, quintic_time_scaling

RNG_SEED = 20261223


# ------------------------------------------------------------------------------------------ time law
def test_every_law_starts_and_ends_at_rest_and_stays_on_the_path():
    rng = np.random.default_rng(RNG_SEED)
    for c in rng.uniform(0, 1, (20, 3)):
        law = SplineTimeLaw(c)
        s, ds, dds = law(np.array([0.0, 1.0]))
        np.testing.assert_allclose(s, [0, 1], atol=1e-14)
        np.testing.assert_allclose(ds, 0, atol=1e-12)
        np.testing.assert_allclose(dds, 0, atol=1e-10)
        s, _, _ = law(np.linspace(0, 1, 401))
        assert s.min() >= -1e-15 and s.max() <= 1 + 1e-15  # control points in [0, 1]: s in [0, 1]
    # the corners of the action box: s exactly in [0, 1] (the interpolator refuses 1 + 2e-16, which
    # rounding gave near tau = 1 with c = 1 and stopped a training on the disturbance task)
    for c in np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).reshape(3, -1).T:
        s, _, _ = SplineTimeLaw(c)(np.linspace(0, 1, 100_001))
        assert s.min() >= 0.0 and s.max() <= 1.0, c


def test_derivatives_against_finite_differences_and_the_chain_rule():
    law, h, T = SplineTimeLaw([0.2, 0.7, 0.6]), 1e-6, 1.3
    for tau in (0.1, 0.33, 0.5, 0.81):
        s_m, s_p = law(tau - h)[0], law(tau + h)[0]
        s, ds, dds = law(tau)
        assert ds == pytest.approx((s_p - s_m) / (2 * h), rel=1e-7)
        assert dds == pytest.approx((law(tau + h)[1] - law(tau - h)[1]) / (2 * h), rel=1e-6)
        st, sdt, sddt = law.at(T, tau * T)
        assert (st, sdt, sddt) == pytest.approx((float(s), float(ds) / T, float(dds) / T**2), rel=1e-12)
    assert law.at(T, 2 * T) == (1.0, 0.0, 0.0)  # held at the end


def test_the_quintic_is_in_the_space_and_is_its_minimum_jerk_law():
    law, T = SplineTimeLaw(QUINTIC_INNER), 1.7
    for t in np.linspace(0, T, 23):
        assert law.at(T, t) == pytest.approx(quintic_time_scaling(T, t), abs=1e-12)
    assert law.jerk_cost() == pytest.approx(QUINTIC_JERK_COST, rel=1e-12)  # closed form: 720
    assert law.jerk_ratio() == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(RNG_SEED + 1)
    for c in rng.uniform(0, 1, (30, 3)):
        assert SplineTimeLaw(c).jerk_ratio() > 1.0  # every other law of the space jerks more


def test_jerk_cost_against_a_dense_quadrature():
    law = SplineTimeLaw([0.5, 0.5, 0.5])
    tau = np.linspace(0, 1, 200_001)
    h = np.diff(law(tau)[2]) / np.diff(tau)  # s''' by differencing s''
    dense = float(np.sum(h**2) * (tau[1] - tau[0]))
    assert law.jerk_cost() == pytest.approx(dense, rel=1e-4)


@pytest.mark.parametrize("bad", [[0.1, 0.2], [0.1, np.nan, 0.3], "abc"])
def test_bad_control_points_are_refused(bad):
    with pytest.raises(InvalidInput, match="3 finite numbers"):
        SplineTimeLaw(bad)


# ------------------------------------------------------------------------------------------- decode
def test_decode_maps_the_action_box_onto_duration_and_control_points():
    T, law = decode(np.zeros(ACTION_SIZE))
    assert T == pytest.approx(1.45) and np.allclose(law.inner, 0.5)
    T, law = decode([-1, -1, -1, -1])
    assert T == pytest.approx(0.4) and np.allclose(law.inner, 0.0)
    T, law = decode([5, 1, 1, 1])  # clipped
    assert T == pytest.approx(2.5) and np.allclose(law.inner, 1.0)
    assert decode([0, 0, 0, 0], t_min=1.0, t_max=2.0)[0] == pytest.approx(1.5)
    with pytest.raises(InvalidInput, match="4 finite numbers"):
        decode([0, 0, 0])


# --------------------------------------------------------------------------------------- the policy
def test_with_the_quintic_law_the_primitive_is_the_cartesian_quintic():
    env = gym.make("DualArmCarry-v0", action_mode="object")
    T = 1.2
    ref = QuinticCartesianPolicy(env, duration=T)
    prim = PrimitiveCarryPolicy(env, lambda obs: (T, SplineTimeLaw(QUINTIC_INNER)))
    obs, _ = env.reset(seed=1_000_003)
    start = True
    for _ in range(80):
        a_ref, _ = ref.predict(obs, episode_start=np.array([start]))
        a, _ = prim.predict(obs, episode_start=np.array([start]))
        np.testing.assert_allclose(a, a_ref, atol=1e-9)
        start = False
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.close()


def test_the_primitive_tracks_its_own_law():
    """With the pose feedback off, the action is the reference twist of the law along the path
    (the interpolator's twist at s(t), ds/dt, d2s/dt2), over the speed limit, at every step."""
    env = gym.make("DualArmCarry-v0", action_mode="object")
    T, law = 1.0, SplineTimeLaw([0.3, 0.6, 0.8])
    prim = PrimitiveCarryPolicy(env, lambda obs: (T, law), pose_gain=0.0)  # feed-forward only
    obs, _ = env.reset(seed=1_000_001)
    u = env.unwrapped
    interp = PoseInterpolator(
        obs[OBS["object_pos"]], obs[OBS["object_quat"]], obs[OBS["goal_pos"]], obs[OBS["goal_quat"]]
    )
    start = True
    for k in range(30):
        a, _ = prim.predict(obs, episode_start=np.array([start]))
        start = False
        s, sd, sdd = law.at(T, k * u.dt)
        expect = interp(s, sd, sdd)
        np.testing.assert_allclose(
            a[:3] * u.max_object_speed, np.clip(expect.lin_vel, -u.max_object_speed, u.max_object_speed), atol=1e-6
        )
        obs, *_ = env.step(a)
    env.close()


# -------------------------------------------------------------------------------- the episodic task
def test_the_episodic_env_passes_gymnasiums_checker_and_is_registered():
    env = gym.make(PRIMITIVE_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (ACTION_SIZE,)
    env.close()
    with pytest.raises(InvalidInput, match="action_mode must be 'object'"):
        DualArmCarryPrimitiveEnv(action_mode="master")
    for bad in (-1, "0.3", float("nan"), None):
        with pytest.raises(InvalidInput, match="time_weight must be a finite number >= 0"):
            DualArmCarryPrimitiveEnv(time_weight=bad)
    with pytest.raises(InvalidInput, match="0 < t_min < t_max"):
        DualArmCarryPrimitiveEnv(t_min=2.0, t_max=1.0)
    with pytest.raises(InvalidInput, match="carry_id must be one of"):
        DualArmCarryPrimitiveEnv(carry_id="DualArmCarryObstacle-v0")  # a detour: not a straight line
    with pytest.raises(InvalidInput, match="carry_id must be one of"):
        DualArmCarryPrimitiveEnv(carry_id="DualArmCarryMovingGoal-v0")  # a goal moving while the bar does


def test_the_primitive_wraps_another_carry_task_of_the_suite():
    env = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryHeavy-v0")
    assert env.carry.unwrapped.spec.id == "DualArmCarryHeavy-v0"
    heavy = gym.make("DualArmCarryHeavy-v0", action_mode="object")
    obs, _ = env.reset(seed=1_000_004)
    ref, _ = heavy.reset(seed=1_000_004)
    np.testing.assert_array_equal(obs, ref)  # the heavy task's start, goal and payload
    heavy.close()
    env.close()


def test_one_step_is_the_carry_the_benchmark_would_run_and_its_reward_is_documented():
    from dualarm_env.evaluation.episodes import run_episode

    a = np.array([-0.4, -0.8, 0.1, 0.7], np.float32)
    env = DualArmCarryPrimitiveEnv()
    env.reset(seed=1_000_002)
    _, reward, terminated, truncated, info = env.step(a)
    assert terminated and not truncated and info["is_success"]
    T, law = decode(a)
    expect = 1 - 0.3 * info["time_to_success"] - 0.3 * (min(info["jerk_ratio"], 6) - 1)
    assert reward == pytest.approx(expect, abs=1e-12)
    assert info["duration"] == pytest.approx(T) and info["law_jerk_ratio"] == pytest.approx(law.jerk_ratio())
    with pytest.raises(InvalidInput, match="before reset"):
        env.step(a)  # one step per episode
    env.close()

    carry = gym.make("DualArmCarry-v0", action_mode="object")
    model = type("Fixed", (), {"predict": lambda self, obs, deterministic=True: (a, None)})()
    rec, _ = run_episode(carry, primitive_policy(carry, model), 1_000_002)
    assert rec["success"] and rec["time_to_success"] == pytest.approx(info["time_to_success"])
    assert rec["steps"] == info["steps"]
    assert rec["jerk_ratio"] == pytest.approx(info["jerk_ratio"], rel=1e-12)  # the benchmark's measure
    carry.close()


def test_a_failed_carry_is_penalised_by_its_distance():
    env = DualArmCarryPrimitiveEnv(max_object_speed=0.005)  # too slow to arrive within the time limit
    env.reset(seed=1_000_000)
    _, reward, _, _, info = env.step(np.zeros(ACTION_SIZE, np.float32))
    assert not info["is_success"] and info["time_to_success"] is None
    assert reward == pytest.approx(-1 - min(info["pos_error"] / 0.1, 1.0))
    env.close()


def test_on_the_waypoint_task_each_step_is_one_segment_to_the_next_waypoint():
    """Three decisions per episode: each step carries the bar to the current waypoint and ends
    when the goal moves on (not terminated); the third ends the episode with success. The
    benchmark's per-step policy asks the model once per segment and runs the same carries."""
    from dualarm_env.evaluation.episodes import run_episode

    a = np.array([-0.3, *(2 * QUINTIC_INNER - 1)], np.float32)  # T = 1.03 s (t_max 2.5), the quintic law
    env = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryWaypoints-v0")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1_000_001)
    goals, steps = [obs[OBS["goal_pos"]].copy()], []
    for k in range(3):
        nxt = obs[-8:-5].copy()  # the observed waypoint after the current one
        obs, reward, terminated, truncated, info = env.step(a)
        steps.append(info["steps"])
        assert not truncated and terminated == (k == 2) and info["is_success"] == (k == 2)
        assert info["time_to_success"] == pytest.approx(info["steps"] * env.carry.unwrapped.dt)
        expect = 1 - 0.3 * info["time_to_success"] - 0.3 * (min(info["jerk_ratio"], 6) - 1)
        assert reward == pytest.approx(expect, abs=1e-12)
        if k < 2:  # the goal moved on to the waypoint the observation announced
            np.testing.assert_array_equal(obs[OBS["goal_pos"]], nxt)
            goals.append(obs[OBS["goal_pos"]].copy())
    assert len({g.tobytes() for g in goals}) == 3
    with pytest.raises(InvalidInput, match="before reset"):
        env.step(a)
    env.close()

    carry = gym.make("DualArmCarryWaypoints-v0", action_mode="object")
    calls = []

    class Fixed:
        def predict(self, obs, deterministic=True):
            calls.append(obs[OBS["goal_pos"]].copy())
            return a, None

    rec, _ = run_episode(carry, primitive_policy(carry, Fixed()), 1_000_001)
    carry.close()
    assert rec["success"] and rec["steps"] == sum(steps)
    assert len(calls) == 3 and all(np.array_equal(c, g) for c, g in zip(calls, goals))


# ------------------------------------------------------------------ trained, benchmarked, timed
def test_a_trained_primitive_runs_in_the_benchmark_as_an_object_mode_policy(tmp_path):
    pytest.importorskip("stable_baselines3")
    from dualarm_env.evaluation import benchmark as B
    from dualarm_env.learning import train as T

    run = T.main(
        ["--algo", "ppo", "--config", "ppo_primitive", "--env-id", PRIMITIVE_ID, "--total-timesteps", "64",
         "--eval-freq", "0", "--checkpoint-freq", "0", "--run-dir", str(tmp_path), "--run-name", "prim",
         "--no-progress", "--env-arg", "t_min=0.5"]
    )  # fmt: skip
    res = B.main(
        ["--policies", str(run), "--episodes", "2", "--workers", "1", "--no-plots", "--out", str(tmp_path / "b")]
    )
    row = res["summary"][0]
    assert row["policy"] == "prim" and row["action_mode"] == "object" and row["episodes"] == 2
    # the same carries as the primitive env's own steps with the model's deterministic choice
    from dualarm_env.learning.loading import load_policy

    loaded = load_policy(run)
    env = DualArmCarryPrimitiveEnv(t_min=0.5)
    for rec in res["episodes"]:
        obs, _ = env.reset(seed=rec["seed"])
        _, _, _, _, info = env.step(loaded.predict(obs, deterministic=True)[0])
        assert rec["steps"] == info["steps"] and rec["success"] == info["is_success"]
    env.close()


def test_train_fast_finds_the_first_checkpoint_at_each_target(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("tf", Path(__file__).parents[1] / "tools" / "primitive_train_fast.py")
    tf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tf)
    run, bench = tmp_path / "prim_s0", tmp_path / "checkpoints_s0"
    (run / "eval").mkdir(parents=True)
    bench.mkdir()
    (run / "eval" / "log.csv").write_text("timesteps,time_s\n500,80\n1000,160\n1500,240\n")
    (bench / "summary.csv").write_text(
        "policy,episodes,successes,time_to_rest_median,jerk_ratio_median\n"
        "model_1500_steps,100,100,1.2,1.3\nmodel_500_steps,100,98,1.3,1.2\nmodel_1000_steps,100,99,1.5,1.4\n"
    )
    row = tf.seed_row(run, bench, cartesian_time=1.42)
    assert (row["at99"]["steps"], row["at99"]["wall"]) == (1000, 160.0)  # 98 is not 99
    assert (row["every"]["steps"], row["every"]["wall"]) == (1500, 240.0)  # 1.5 s is slower than 1.42 s
    assert row["last"]["steps"] == 1500
