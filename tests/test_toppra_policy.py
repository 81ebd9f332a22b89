"""The TOPP-RA baseline: limits kept, time-optimal (a limit active at every instant), the path
through the via points, carries that succeed, and its place in the benchmark."""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import dualarm_env  # noqa: F401  (registers the envs)
from dualarm_env.common.transforms import mat_to_quat
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.exceptions import InvalidInput
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

pytest.importorskip("toppra")
from dualarm_env.envs.carry.toppra_carry import DEFAULT_LIMITS, TOPPRACarryPolicy  # noqa: E402

V, A = DEFAULT_LIMITS["max_joint_velocity"], DEFAULT_LIMITS["max_joint_acceleration"]


def _plan(task: str, seed: int):
    env = gym.make(task, action_mode="master")
    policy = TOPPRACarryPolicy(env)
    obs, _ = env.reset(seed=seed)
    return env, policy, obs.astype(np.float64), policy.plan(obs.astype(np.float64))


@pytest.mark.parametrize("task", ["DualArmCarry-v0", "DualArmCarryObstacle-v0"])
def test_the_plan_keeps_the_joint_limits_and_one_is_active_at_every_instant(task):
    env, policy, obs, plan = _plan(task, 1_000_001)
    t = np.linspace(0.0, plan["T"], 3001)
    qd = np.array([plan["traj"](x, 1) for x in t])
    qdd = np.array([plan["traj"](x, 2) for x in t])
    assert np.abs(qd).max() <= V * 1.005 and np.abs(qdd).max() <= A * 1.005  # both arms' 12 joints
    # time-optimal: at (almost) every instant a joint is at its speed or its acceleration limit
    active = (np.abs(qd).max(axis=1) > 0.95 * V) | (np.abs(qdd).max(axis=1) > 0.95 * A)
    assert active.mean() > 0.97
    # the same path with half the acceleration limit takes longer; the velocity limit binds too
    slow = TOPPRACarryPolicy(env, max_joint_acceleration=A / 2).plan(obs)
    fast = TOPPRACarryPolicy(env, max_joint_velocity=2 * V).plan(obs)
    assert slow["T"] > plan["T"] > fast["T"]
    env.close()


def test_the_path_holds_the_bar_at_the_via_points_and_ends_at_the_goal():
    """Forward kinematics of the plan's waypoints: the master's hand holds the bar at the
    detour's via poses (every 10th sample) and at the goal; the trajectory starts and ends there."""
    env, policy, obs, plan = _plan("DualArmCarryObstacle-v0", 1_000_002)
    chain = policy.chain(obs)
    assert len(chain) == 4  # start, the two via poses over the post, goal
    q = policy.waypoints(obs)
    assert len(q) == 3 * policy.samples_per_segment + 1
    hand_T_obj = np.linalg.inv(M.object_T_hand("left"))
    for k, pose in enumerate(chain):
        T = K.fk_world(K.LEFT_ARM, q[k * policy.samples_per_segment, :6]) @ hand_T_obj
        np.testing.assert_allclose(T[:3, 3], pose[:3], atol=1e-6)
        dot = abs(float(np.dot(mat_to_quat(T[:3, :3]), pose[3:])))
        assert dot == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(plan["traj"](0.0), q[0], atol=1e-12)
    np.testing.assert_allclose(plan["traj"](plan["T"]), q[-1], atol=1e-9)
    q_ref, qd_ref = policy.reference(plan, plan["T"] + 1.0)  # held after the end
    np.testing.assert_array_equal(q_ref, q[-1])
    assert not qd_ref.any()
    env.close()


@pytest.mark.parametrize(
    ("task", "decisions"),
    [("DualArmCarry-v0", 1), ("DualArmCarryObstacle-v0", 1), ("DualArmCarryWaypoints-v0", 3)],
)
def test_it_carries_the_bar_to_the_goal_without_a_collision(task, decisions):
    from dualarm_env.evaluation.episodes import run_episode

    env = gym.make(task, action_mode="master")
    policy = TOPPRACarryPolicy(env)
    plans = []
    plan = policy.plan
    policy.plan = lambda obs: plans.append(1) or plan(obs)  # count the plans
    for seed in (1_000_000, 1_000_003):
        plans.clear()
        rec, _ = run_episode(env, policy, seed)
        assert rec["success"] and not rec["collided"], (task, seed)
        assert len(plans) == decisions  # replanned at each new waypoint, not otherwise
    env.close()


def test_bad_limits_and_a_missing_package_are_named(monkeypatch):
    env = gym.make("DualArmCarry-v0", action_mode="master")
    for name, unit in (("max_joint_velocity", "rad/s"), ("max_joint_acceleration", "rad/s\\^2")):
        for bad in (0, -1.0, float("nan"), "1", True):
            with pytest.raises(InvalidInput, match=f"{name} must be a finite number > 0 \\[{unit}\\]"):
                TOPPRACarryPolicy(env, **{name: bad})
    with pytest.raises(InvalidInput, match="samples_per_segment must be an integer in"):
        TOPPRACarryPolicy(env, samples_per_segment=1)
    with pytest.raises(InvalidInput, match="supports action_mode in"):
        TOPPRACarryPolicy(gym.make("DualArmCarry-v0", action_mode="object"))
    monkeypatch.setitem(sys.modules, "toppra", None)
    with pytest.raises(ImportError, match=r"pip install 'dualarm-env\[planners\]'"):
        TOPPRACarryPolicy(env)
    env.close()


def test_the_benchmark_runs_it_on_a_task(tmp_path):
    from dualarm_env.evaluation import benchmark as B

    res = B.main(
        ["--policies", "toppra,via", "--task", "DualArmCarryObstacle-v0", "--episodes", "2", "--workers", "1",
         "--no-plots", "--out", str(tmp_path)]
    )  # fmt: skip
    rows = {r["policy"]: r for r in res["summary"]}
    assert rows["toppra"]["action_mode"] == "master" and rows["toppra"]["successes"] == 2
    # it does not stop at the via points: faster than the via-point quintics on the same episodes
    assert rows["toppra"]["time_to_rest_median"] < rows["via"]["time_to_rest_median"]
    assert np.isfinite(rows["toppra"]["jerk_ratio_median"])


def test_the_command_is_the_reference_rate_plus_the_joint_feedback():
    env, policy, obs, plan = _plan("DualArmCarry-v0", 1_000_004)
    t = 0.4 * plan["T"]
    q_ref, qd_ref = policy.reference(plan, t)
    assert np.abs(qd_ref[:6]).max() > 0.05  # moving
    on = obs.copy()
    on[OBS["q_left"]] = q_ref[:6]  # on the reference: the rate alone
    np.testing.assert_allclose(policy.act(on, plan, t) * policy.max_joint_speed, qd_ref[:6], atol=1e-12)
    off = on.copy()
    off[OBS["q_left"]] -= 0.01  # 10 mrad behind: joint_gain (5 1/s) times that on top
    np.testing.assert_allclose(policy.act(off, plan, t) * policy.max_joint_speed, qd_ref[:6] + 0.05, atol=1e-12)
    env.close()


def test_a_plan_toppra_cannot_time_holds_its_end_and_is_counted(monkeypatch):
    import toppra.algorithm

    env, policy, obs, _ = _plan("DualArmCarry-v0", 1_000_005)
    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_trajectory", lambda self, *a, **k: None)
    plan = policy.plan(obs)
    assert plan["T"] == 0.0 and policy.fallbacks == 1
    q_ref, qd_ref = policy.reference(plan, 0.3)
    np.testing.assert_allclose(q_ref, policy.waypoints(obs)[-1], atol=1e-12)  # the goal's angles
    assert not qd_ref.any()
    still = obs.copy()
    still[OBS["goal_pos"]], still[OBS["goal_quat"]] = obs[OBS["object_pos"]], obs[OBS["object_quat"]]
    assert policy.plan(still)["T"] == 0.0 and policy.fallbacks == 1  # at the goal: held, not a failure
    env.close()
