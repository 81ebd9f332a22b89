"""``DualArmCarryDisturbance-v0`` (envs/disturbance): seeded pushes and a lasting load on the bar,
applied as MuJoCo's ``xfrc_applied`` on the documented schedule, felt by the physics, unobserved."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import dualarm_env  # noqa: F401  (registers the ids)
from dualarm_env.envs.disturbance import task as T

ID = "DualArmCarryDisturbance-v0"


def _bar(env) -> int:
    return mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_BODY, "object")


def test_draws_follow_the_documented_distribution():
    env = gym.make(ID)
    starts, lengths, forces, torques, loads = [], [], [], [], []
    for seed in range(200):
        env.reset(seed=seed)
        t = env.unwrapped.task_impl
        n = T.N_PUSHES
        starts.append(t.start)
        lengths.append(t.stop[:n] - t.start[:n])
        forces.append(np.linalg.norm(t.wrench[:n, :3], axis=1))
        torques.append(np.linalg.norm(t.wrench[:n, 3:], axis=1))
        loads.append((np.linalg.norm(t.wrench[n, :3]), np.linalg.norm(t.wrench[n, 3:]), t.stop[n]))
    s, ln, f, tq, ld = map(np.asarray, (starts, lengths, forces, torques, loads))
    for values, (lo, hi) in ((s, T.PUSH_START), (ln, T.PUSH_LENGTH), (f, T.PUSH_FORCE), (tq, T.PUSH_TORQUE)):
        assert lo <= values.min() and values.max() <= hi
        assert values.min() < lo + 0.1 * (hi - lo) and values.max() > hi - 0.1 * (hi - lo)  # spans the range
    assert T.LOAD_FORCE[0] <= ld[:, 0].min() and ld[:, 0].max() <= T.LOAD_FORCE[1]
    assert T.LOAD_TORQUE[0] <= ld[:, 1].min() and ld[:, 1].max() <= T.LOAD_TORQUE[1]
    assert np.all(np.isinf(ld[:, 2]))  # the load stays to the end
    env.close()


def test_the_wrench_on_the_bar_follows_the_schedule_step_by_step():
    env = gym.make(ID)
    u = env.unwrapped
    env.reset(seed=5)
    task, bar = u.task_impl, _bar(env)
    # only the bar is pushed, and nothing before the first push starts
    assert np.all(u.data.xfrc_applied == 0.0) and task.start.min() > 0.0
    seen_on = 0
    for _ in range(150):
        t = u.elapsed_steps * u.dt  # the wrench for this step's physics is set from its start time
        want = sum((task.wrench[k] for k in range(len(task.start)) if task.start[k] <= t < task.stop[k]), np.zeros(6))
        np.testing.assert_array_equal(u.data.xfrc_applied[bar], want)
        others = np.delete(u.data.xfrc_applied, bar, axis=0)
        assert np.all(others == 0.0)
        seen_on += bool(np.any(want))
        env.step(np.zeros(6))
    assert seen_on > 50  # the load comes on within 1.5 s and stays
    env.close()


def test_the_physics_feels_the_push_from_its_start_and_not_before():
    """Against the same episode with the wrenches zeroed: identical until the first push's step."""
    pushed, calm = gym.make(ID), gym.make(ID)
    pushed.reset(seed=3)
    calm.reset(seed=3)
    calm.unwrapped.task_impl.wrench[:] = 0.0
    first = int(np.ceil(pushed.unwrapped.task_impl.start.min() / pushed.unwrapped.dt - 1e-9))
    for k in range(first + 5):
        a = np.full(6, 0.2)
        o1, *_ = pushed.step(a)
        o2, *_ = calm.step(a)
        if k < first:
            np.testing.assert_array_equal(o1, o2)
    assert not np.array_equal(o1, o2)
    pushed.close()
    calm.close()


def test_a_reset_clears_the_previous_episodes_wrench():
    env, fresh = gym.make(ID), gym.make(ID)
    env.reset(seed=1)
    for _ in range(100):  # into the load
        env.step(np.zeros(6))
    assert np.any(env.unwrapped.data.xfrc_applied[_bar(env)])
    o1, _ = env.reset(seed=2)
    o2, _ = fresh.reset(seed=2)
    np.testing.assert_array_equal(o1, o2)
    for _ in range(20):
        o1, *_ = env.step(np.full(6, 0.1))
        o2, *_ = fresh.step(np.full(6, 0.1))
    np.testing.assert_array_equal(o1, o2)
    env.close()
    fresh.close()


@pytest.mark.parametrize("policy", ["cartesian", "ruckig"])
def test_a_planner_that_feeds_back_the_bar_still_carries_it(policy):
    """Feasible: the bar-pose feedback planners bring it to rest at the goal under the wrenches."""
    from dualarm_env.envs.carry.ruckig_carry import RuckigCarryPolicy
    from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy
    from dualarm_env.evaluation.episodes import run_episode

    env = gym.make(ID, action_mode="object")
    p = {"cartesian": QuinticCartesianPolicy, "ruckig": RuckigCarryPolicy}[policy](env.unwrapped)
    wins, loaded = 0, 0
    for seed in range(2_000_000, 2_000_006):
        record, _ = run_episode(env, p, seed)
        wins += bool(record["success"])
        loaded += bool(np.any(env.unwrapped.data.xfrc_applied[_bar(env)]))
    assert wins >= 5 and loaded >= 3  # a push can break a grasp (measured: 0-2 in 100); most arrive loaded
    env.close()
