"""The tasks whose goal changes during an episode: ``DualArmCarryMovingGoal-v0`` (one move, A to B)
and ``DualArmCarryWaypoints-v0`` (three goals in order), checked against what their docstrings say
(closed-form quintic and SciPy's slerp for the path, finite differences for the observed velocity)
and against the baselines: a plan made once fails, a replanning one succeeds."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy, ViaPointCartesianPolicy
from dualarm_env.envs.carry.tasks import pose_table
from dualarm_env.envs.moving_goal import MOVE_DURATION, MOVE_START
from dualarm_env.envs.waypoints import N_WAYPOINTS

MOVING, WAYPOINTS = "DualArmCarryMovingGoal-v0", "DualArmCarryWaypoints-v0"


def _in_table(pos: np.ndarray) -> bool:
    return bool(np.min(np.linalg.norm(pose_table("default")[0][:, :3] - pos, axis=1)) < 1e-12)


def _rollout(env, policy=None, seed=0, options=None, steps=None):
    """(goals (T+1, 7), task observations (T+1, n), infos): the goal and the task's entries at reset and after each step."""
    obs, _ = env.reset(seed=seed, options=options)
    u = env.unwrapped
    goals, extra, infos = [np.concatenate(u.goal_pose())], [obs[u.observation_space.shape[0] - _n_task(u) :]], []
    start = True
    while steps is None or len(infos) < steps:
        if policy is None:
            a = np.zeros(env.action_space.shape, np.float32)
        else:
            a, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(a)
        goals.append(np.concatenate(u.goal_pose()))
        extra.append(obs[u.observation_space.shape[0] - _n_task(u) :])
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(goals), np.array(extra), infos


def _n_task(u) -> int:
    return sum(f.size for f in u.task_impl.obs_fields)


# ------------------------------------------------------------------ moving goal
def test_the_goal_moves_once_on_the_documented_path():
    env = gym.make(MOVING)
    try:
        goals, extra, _ = _rollout(env, seed=3, steps=200)
        task, dt = env.unwrapped.task_impl, env.unwrapped.dt
        assert MOVE_START[0] <= task.t_move <= MOVE_START[1]
        a, b = goals[0], np.concatenate(task.final_goal)
        assert _in_table(b[:3]) and np.linalg.norm(b[:3] - a[:3]) >= 0.02
        t = np.arange(len(goals)) * dt
        tau = np.clip((t - task.t_move) / MOVE_DURATION, 0.0, 1.0)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # the quintic scaling, closed form
        np.testing.assert_allclose(goals[:, :3], a[:3] + s[:, None] * (b[:3] - a[:3]), atol=1e-12)
        slerp = Slerp([0.0, 1.0], Rotation.from_quat([a[3:], b[3:]], scalar_first=True))
        dots = np.abs(np.sum(goals[:, 3:] * slerp(s).as_quat(scalar_first=True), axis=1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-9)  # the same rotation (q and -q alike)
        before, after = t < task.t_move, t >= task.t_move + MOVE_DURATION
        assert before.any() and after.any()
        assert np.all(goals[before] == a) and np.all(goals[after] == b)
        # observed: the goal's velocity (central differences of the goal positions) and the time left
        fd = (goals[2:, :3] - goals[:-2, :3]) / (2 * dt)
        np.testing.assert_allclose(extra[1:-1, :3], fd, atol=2e-3)
        assert np.all(extra[after, :6] == 0) and np.all(extra[after, 6] == 0)
        np.testing.assert_allclose(extra[before, 6], task.t_move + MOVE_DURATION - t[before], atol=1e-6)
    finally:
        env.close()


def test_the_same_seed_moves_the_goal_the_same_way():
    env = gym.make(MOVING)
    try:
        g1, _, _ = _rollout(env, seed=11, steps=150)
        g2, _, _ = _rollout(env, seed=11, steps=150)
        g3, _, _ = _rollout(env, seed=12, steps=150)
    finally:
        env.close()
    assert np.array_equal(g1, g2) and not np.array_equal(g1[-1], g3[-1])


def test_no_success_counts_while_the_goal_moves():
    pose = np.concatenate([pose_table("default")[0][5]])
    opts = dict(start_pose=pose, goal_pose=pose)  # the bar starts at rest on the first goal
    carry = gym.make("DualArmCarry-v0")
    moving = gym.make(MOVING)
    try:
        _, _, infos = _rollout(carry, options=opts, steps=40)
        assert infos[-1]["is_success"] and len(infos) < 20  # the carry task: done after the dwell
        _, _, infos = _rollout(moving, options=opts, steps=int(MOVE_START[0] / moving.unwrapped.dt))
        assert not any(i["is_success"] for i in infos) and all(i["dwell"] == 0 for i in infos)
        assert min(i["in_tolerance"] for i in infos[5:])  # in tolerance and at rest all the while
    finally:
        carry.close()
        moving.close()


def test_a_plan_for_the_first_goal_fails_a_replanning_one_succeeds():
    env = gym.make(MOVING, action_mode="object")
    try:
        for seed in (0, 1):
            goals, _, infos = _rollout(env, QuinticCartesianPolicy(env), seed=seed)
            assert not infos[-1]["is_success"] and len(infos) == 250
            np.testing.assert_allclose(env.unwrapped.object_pose()[0], goals[0, :3], atol=0.01)  # it went to A
            _, _, infos = _rollout(env, ViaPointCartesianPolicy(env), seed=seed)
            assert infos[-1]["is_success"]
            np.testing.assert_allclose(env.unwrapped.object_pose()[0], env.unwrapped.task_impl.final_goal[0], atol=0.01)
    finally:
        env.close()


# ------------------------------------------------------------------ waypoints
def test_waypoints_are_table_poses_apart_and_the_first_is_the_goal():
    env = gym.make(WAYPOINTS)
    try:
        for seed in range(5):
            env.reset(seed=seed)
            w = env.unwrapped.task_impl.waypoints
            assert w.shape == (N_WAYPOINTS, 7)
            assert np.array_equal(w[0], np.concatenate(env.unwrapped.goal_pose()))
            start = env.unwrapped.object_pose()[0]
            for k in range(N_WAYPOINTS):
                assert _in_table(w[k, :3])
                prev = w[k - 1, :3] if k else start
                assert np.linalg.norm(w[k, :3] - prev) >= 0.02 - (0.005 if k == 0 else 0)  # the start sags a few mm
        task, rng = env.unwrapped.task_impl, np.random.default_rng(0)
        for _ in range(500):  # the draws themselves, without physics
            _, _, T_goal = task.sample_poses(rng)
            d = np.linalg.norm(np.diff(np.vstack([T_goal[:3, 3], task.waypoints[1:, :3]]), axis=0), axis=1)
            assert np.all(d >= 0.02)
        pose = pose_table("default")[0][7]
        env.reset(seed=0, options=dict(goal_pose=pose))
        assert np.allclose(env.unwrapped.task_impl.waypoints[0], pose)
    finally:
        env.close()


def test_reaching_a_waypoint_moves_the_goal_to_the_next_and_only_the_last_succeeds():
    env = gym.make(WAYPOINTS, action_mode="object")
    try:
        goals, extra, infos = _rollout(env, ViaPointCartesianPolicy(env), seed=2)
        w = env.unwrapped.task_impl.waypoints
        reached = [i["waypoints_reached"] for i in infos]
        assert reached == sorted(reached) and reached[-1] == N_WAYPOINTS
        assert infos[-1]["is_success"] and sum(i["is_success"] for i in infos) == 1
        for k in (1, 2):
            n = reached.index(k)  # the step that reached waypoint k-1: its success bonus, then the next goal
            assert infos[n]["reward_success"] > 0 and not infos[n]["is_success"]
            assert np.array_equal(goals[n + 1], w[k - 1]) and np.array_equal(goals[n + 2], w[k])
        # the observation's next waypoint and the count left, at the start and at the end
        np.testing.assert_allclose(extra[0, :7], w[1], atol=1e-6)
        assert extra[0, 7] == N_WAYPOINTS - 1 and extra[-1, 7] == 0
        np.testing.assert_allclose(extra[-1, :7], w[-1], atol=1e-6)
    finally:
        env.close()


def test_a_plan_made_once_stops_at_the_first_waypoint():
    env = gym.make(WAYPOINTS, action_mode="object")
    try:
        _, _, infos = _rollout(env, QuinticCartesianPolicy(env), seed=2)
        assert len(infos) == 500 and not infos[-1]["is_success"] and infos[-1]["waypoints_reached"] == 1
    finally:
        env.close()


@pytest.mark.parametrize("env_id", (MOVING, WAYPOINTS))
def test_ruckig_follows_the_goal(env_id):
    pytest.importorskip("ruckig")
    from dualarm_env.envs.carry.ruckig_carry import RuckigCarryPolicy

    env = gym.make(env_id, action_mode="object")
    try:
        _, _, infos = _rollout(env, RuckigCarryPolicy(env), seed=4)
        assert infos[-1]["is_success"] and math.isfinite(infos[-1]["reward_pos"])
    finally:
        env.close()
