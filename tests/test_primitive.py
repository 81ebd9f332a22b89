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
    DETOUR_ACTION_SIZE,
    PRIMITIVE_ID,
    DualArmCarryPrimitiveEnv,
    Primitive,
    PrimitiveCarryPolicy,
    action_size,
    decode,
    primitive_policy,
)
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.primitive import QUINTIC_INNER, QUINTIC_JERK_COST, SplineTimeLaw, plateau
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


def test_the_plateau_rises_holds_and_falls_smoothly():
    """The detour's shape against its closed form's finite differences, its ends and its top."""
    h = 1e-6
    for w in (0.1, 0.25, 0.5):
        assert plateau(0.0, w) == (0.0, 0.0, 0.0) and plateau(1.0, w) == (0.0, 0.0, 0.0)
        assert plateau(0.5, w)[0] == pytest.approx(1.0)
        assert plateau(w / 2, w)[0] == pytest.approx(0.5) and plateau(1 - w / 2, w)[0] == pytest.approx(0.5)
        for s in np.linspace(0.013, 0.987, 29):
            b, db, ddb = plateau(s, w)
            assert 0.0 <= b <= 1.0
            assert db == pytest.approx((plateau(s + h, w)[0] - plateau(s - h, w)[0]) / (2 * h), abs=1e-6)
            assert ddb == pytest.approx((plateau(s + h, w)[1] - plateau(s - h, w)[1]) / (2 * h), abs=1e-3)
        for edge in (w, 1 - w):  # C2 where a ramp meets the level part
            lo, hi = plateau(edge - 1e-9, w), plateau(edge + 1e-9, w)
            np.testing.assert_allclose(lo, hi, atol=1e-3)
    for bad in (0.0, 0.6, -0.1):
        with pytest.raises(InvalidInput, match="width must be in"):
            plateau(0.3, bad)


@pytest.mark.parametrize("bad", [[0.1, 0.2], [0.1, np.nan, 0.3], "abc"])
def test_bad_control_points_are_refused(bad):
    with pytest.raises(InvalidInput, match="3 finite numbers"):
        SplineTimeLaw(bad)


# ------------------------------------------------------------------------------------------- decode
def test_decode_maps_the_action_box_onto_duration_and_control_points():
    T, law, offset, _ = decode(np.zeros(ACTION_SIZE))
    assert T == pytest.approx(1.45) and np.allclose(law.inner, 0.5) and offset is None
    T, law, _, _ = decode([-1, -1, -1, -1])
    assert T == pytest.approx(0.4) and np.allclose(law.inner, 0.0)
    T, law, _, _ = decode([5, 1, 1, 1])  # clipped
    assert T == pytest.approx(2.5) and np.allclose(law.inner, 1.0)
    assert decode([0, 0, 0, 0], t_min=1.0, t_max=2.0)[0] == pytest.approx(1.5)
    with pytest.raises(InvalidInput, match="4 finite numbers"):
        decode([0, 0, 0])
    # the detour's four more: offset [m] and ramp width
    p = decode(np.zeros(DETOUR_ACTION_SIZE), detour=True)
    assert p.T == pytest.approx(1.45) and np.array_equal(p.offset, np.zeros(3)) and p.width == pytest.approx(0.3)
    p = decode([0, 0, 0, 0, 1, -1, 3, -1], detour=True, detour_max=0.05)
    np.testing.assert_allclose(p.offset, [0.05, -0.05, 0.05])  # clipped to the box
    assert p.width == pytest.approx(0.1) and decode([0] * 7 + [1], detour=True).width == pytest.approx(0.5)
    with pytest.raises(InvalidInput, match="8 finite numbers"):
        decode(np.zeros(ACTION_SIZE), detour=True)
    assert action_size() == ACTION_SIZE and action_size(True) == DETOUR_ACTION_SIZE


# --------------------------------------------------------------------------------------- the policy
def _assert_same_actions(env, expected, policy, seed: int, steps: int, atol: float) -> None:
    """``policy`` acts as ``expected`` at every step of one episode of ``env`` (driven by ``policy``)."""
    obs, _ = env.reset(seed=seed)
    start = True
    for _ in range(steps):
        a_ref, _ = expected.predict(obs, episode_start=np.array([start]))
        a, _ = policy.predict(obs, episode_start=np.array([start]))
        np.testing.assert_allclose(a, a_ref, atol=atol)
        start = False
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break


def test_with_the_quintic_law_the_primitive_is_the_cartesian_quintic():
    env = gym.make("DualArmCarry-v0", action_mode="object")
    T = 1.2
    ref = QuinticCartesianPolicy(env, duration=T)
    prim = PrimitiveCarryPolicy(env, lambda obs: (T, SplineTimeLaw(QUINTIC_INNER)))
    _assert_same_actions(env, ref, prim, seed=1_000_003, steps=80, atol=1e-9)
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


def test_a_zero_detour_is_the_straight_primitive():
    env = gym.make("DualArmCarry-v0", action_mode="object")
    law = SplineTimeLaw([0.3, 0.6, 0.8])
    straight = PrimitiveCarryPolicy(env, lambda obs: (1.1, law))
    bent = PrimitiveCarryPolicy(env, lambda obs: Primitive(1.1, law, np.zeros(3), 0.2))
    _assert_same_actions(env, straight, bent, seed=1_000_002, steps=70, atol=1e-7)
    env.close()


def test_the_detour_primitive_tracks_its_bent_path():
    """Pose feedback off: the linear action is the time derivative of the bent path
    ``line(s(t)) + plateau(s(t), w) d`` (central differences of the closed form), at every step."""
    env = gym.make("DualArmCarry-v0", action_mode="object")
    u = env.unwrapped
    T, law, d, w = 2.0, SplineTimeLaw([0.3, 0.6, 0.8]), np.array([0.01, -0.02, 0.02]), 0.5
    prim = PrimitiveCarryPolicy(env, lambda obs: Primitive(T, law, d, w), pose_gain=0.0)
    obs, _ = env.reset(seed=1_000_001)
    line = PoseInterpolator(
        obs[OBS["object_pos"]], obs[OBS["object_quat"]], obs[OBS["goal_pos"]], obs[OBS["goal_quat"]]
    )

    def path(t):
        s = law.at(T, t)[0]
        return line(s).pos + plateau(s, w)[0] * d

    start, h, lifted = True, 1e-5, 0.0
    for k in range(1, 100):
        a, _ = prim.predict(obs, episode_start=np.array([start]))
        assert np.abs(a).max() < 1  # not clipped
        start = False
        t = (k - 1) * u.dt
        expect = (path(t + h) - path(t - h)) / (2 * h) if t > 0 else np.zeros(3)
        np.testing.assert_allclose(a[:3] * u.max_object_speed, expect, atol=2e-5)
        lifted = max(lifted, float(path(t)[2] - line(law.at(T, t)[0]).pos[2]))
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:  # the bar gone off its path (no feedback): the test has its steps
            break
    assert k > 60
    assert lifted == pytest.approx(0.02, abs=5e-4)  # the top of the bump: the whole offset
    env.close()


def test_following_the_goal_feeds_its_motion_forward():
    """On the moving-goal task, pose feedback off: the linear action is the time derivative of
    ``p0 + s(t) (g(t) - p0)`` with the goal g observed at each step (central differences across
    steps), the goal's own velocity included; the plan is made once."""
    env = gym.make("DualArmCarryMovingGoal-v0", action_mode="object")
    u = env.unwrapped
    T, law = 1.0, SplineTimeLaw(QUINTIC_INNER)
    calls = []

    def choose(obs):
        calls.append(1)
        return T, law

    prim = PrimitiveCarryPolicy(env, choose, pose_gain=0.0, follow_goal=True)
    obs, _ = env.reset(seed=1_000_003)
    p0 = obs[OBS["object_pos"]].astype(float)
    acts, refs, start = [], [], True
    for k in range(150):
        a, _ = prim.predict(obs, episode_start=np.array([start]))
        start = False
        s = law.at(T, k * u.dt)[0]
        refs.append(p0 + s * (obs[OBS["goal_pos"]].astype(float) - p0))
        acts.append(a[:3] * u.max_object_speed)
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    refs, acts = np.array(refs), np.array(acts)
    fd = (refs[2:] - refs[:-2]) / (2 * u.dt)
    assert np.abs(fd).max() > 0.02  # the goal moved while followed
    np.testing.assert_allclose(acts[1:-1], fd, atol=2e-3)
    assert len(calls) == 1  # one decision: the moving goal is followed, not replanned
    env.close()


def test_the_detour_passes_the_post_the_straight_primitive_hits():
    a = np.array([0.3, -0.8, 0.0, 0.8, 0.0, 0.0, 0.5, -1.0], np.float32)  # T 2.74 s, 5 cm up, ramps 0.1
    straight = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryObstacle-v0", t_max=4.0)
    bent = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryObstacle-v0", t_max=4.0, detour=True)
    for seed in (1_000_000, 1_000_002, 1_000_004):
        straight.reset(seed=seed)
        info = straight.step(a[:4])[4]
        assert not info["is_success"] and info["collisions"] >= 1  # the straight line meets the post
        bent.reset(seed=seed)
        info = bent.step(a)[4]
        assert info["is_success"] and info["collisions"] == 0
    straight.close()
    bent.close()


def test_on_the_moving_goal_task_one_step_follows_the_goal_to_its_end():
    from dualarm_env.evaluation.episodes import run_episode

    a = np.array([0.0, -0.8, 0.0, 0.8], np.float32)
    env = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryMovingGoal-v0", follow_goal=True, t_max=4.0)
    check_env(env, skip_render_check=True)
    env.reset(seed=1_000_005)
    task = env.carry.unwrapped.task_impl
    obs, reward, terminated, truncated, info = env.step(a)
    assert terminated and not truncated and info["is_success"] and task.goal_final
    np.testing.assert_allclose(obs[OBS["goal_pos"]], task.final_goal[0], atol=1e-6)  # at rest at B
    expect = 1 - 0.3 * info["time_to_success"] - 0.3 * (min(info["jerk_ratio"], 6) - 1)
    assert reward == pytest.approx(expect, abs=1e-12)
    env.close()

    carry = gym.make("DualArmCarryMovingGoal-v0", action_mode="object")
    calls = []

    class Fixed:
        def predict(self, obs, deterministic=True):
            calls.append(1)
            return a, None

    rec, _ = run_episode(carry, primitive_policy(carry, Fixed(), t_max=4.0, follow_goal=True), 1_000_005)
    carry.close()
    assert rec["success"] and rec["steps"] == info["steps"] and len(calls) == 1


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
        DualArmCarryPrimitiveEnv(carry_id="DualArmCarry-v9")
    with pytest.raises(InvalidInput, match="must follow it"):
        DualArmCarryPrimitiveEnv(carry_id="DualArmCarryMovingGoal-v0")  # a goal moving while the bar does
    for name in ("detour", "follow_goal"):
        with pytest.raises(InvalidInput, match=f"{name} must be True or False"):
            DualArmCarryPrimitiveEnv(**{name: 1})
    for bad in (0, -0.1, 0.5, float("nan")):
        with pytest.raises(InvalidInput, match="detour_max must be a number in"):
            DualArmCarryPrimitiveEnv(detour_max=bad)
    env = gym.make(PRIMITIVE_ID, carry_id="DualArmCarryObstacle-v0", detour=True)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (DETOUR_ACTION_SIZE,)
    env.close()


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
    T, law, _, _ = decode(a)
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
    env = DualArmCarryPrimitiveEnv(max_object_speed=0.005, failure_reward=-5.0)  # a long carry's penalty
    env.reset(seed=1_000_000)
    _, reward, _, _, info = env.step(np.zeros(ACTION_SIZE, np.float32))
    assert reward == pytest.approx(-5 - min(info["pos_error"] / 0.1, 1.0)) and reward <= -5
    env.close()


def test_the_log_jerk_term_is_not_capped():
    a = np.array([-0.9, 0.9, -0.9, 0.9], np.float32)  # 0.5 s, a rough law: a jerk ratio above the cap
    rewards = {}
    for log in (False, True):
        env = DualArmCarryPrimitiveEnv(jerk_log=log)
        env.reset(seed=1_000_002)
        _, rewards[log], _, _, info = env.step(a)
        env.close()
    assert info["is_success"] and info["jerk_ratio"] > 6
    assert rewards[False] == pytest.approx(1 - 0.3 * info["time_to_success"] - 0.3 * 5, abs=1e-12)
    expect = 1 - 0.3 * info["time_to_success"] - 0.3 * np.log(info["jerk_ratio"])
    assert rewards[True] == pytest.approx(expect, abs=1e-12)
    for bad in (float("nan"), "-5", None):
        with pytest.raises(InvalidInput, match="failure_reward must be a finite number"):
            DualArmCarryPrimitiveEnv(failure_reward=bad)
    with pytest.raises(InvalidInput, match="jerk_log must be True or False"):
        DualArmCarryPrimitiveEnv(jerk_log="yes")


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


def test_a_trained_detour_primitive_runs_in_the_benchmark_on_its_task(tmp_path):
    """The primitive's own arguments (detour, t_max) travel from the training config to the
    benchmark's per-step policy: the benchmark's carries are the episodic env's."""
    pytest.importorskip("stable_baselines3")
    from dualarm_env.evaluation import benchmark as B
    from dualarm_env.learning import train as T
    from dualarm_env.learning.loading import load_policy

    run = T.main(
        ["--algo", "ppo", "--config", "ppo_primitive", "--env-id", PRIMITIVE_ID, "--total-timesteps", "64",
         "--eval-freq", "0", "--checkpoint-freq", "0", "--run-dir", str(tmp_path), "--run-name", "det",
         "--no-progress", "--env-arg", "carry_id=DualArmCarryObstacle-v0", "--env-arg", "detour=true",
         "--env-arg", "t_max=4.0"]
    )  # fmt: skip
    res = B.main(
        ["--policies", str(run), "--task", "DualArmCarryObstacle-v0", "--episodes", "2", "--workers", "1",
         "--no-plots", "--out", str(tmp_path / "b")]
    )  # fmt: skip
    loaded = load_policy(run)
    assert loaded.model.action_space.shape == (DETOUR_ACTION_SIZE,)
    env = DualArmCarryPrimitiveEnv(carry_id="DualArmCarryObstacle-v0", detour=True, t_max=4.0)
    for rec in res["episodes"]:
        obs, _ = env.reset(seed=rec["seed"])
        _, _, _, _, info = env.step(loaded.predict(obs, deterministic=True)[0])
        assert rec["steps"] == info["steps"] and rec["success"] == info["is_success"]
        assert rec["collided"] == (info["collisions"] > 0)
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
