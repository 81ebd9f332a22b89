"""``DualArmCarryObstacle-v0``: the post on the straight path, checked with MuJoCo's own geometry
(``mj_geomDistance`` between the bar and the post) and against the baselines: the straight-line
plans hit the post, the via-point detour clears it."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy, ViaPointCartesianPolicy
from dualarm_env.envs.obstacle import task as T
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import PoseInterpolator
from dualarm_env.robot import model as M

ID = "DualArmCarryObstacle-v0"


@pytest.fixture(scope="module")
def env():
    e = gym.make(ID, action_mode="object")
    yield e
    e.close()


def _distance(u, pose: np.ndarray) -> float:
    """MuJoCo's signed distance [m] between the bar at ``pose`` (7,) and the post, kinematics only."""
    m, d = u.model, mujoco.MjData(u.model)
    d.qpos[:] = u.data.qpos
    d.mocap_pos[:] = u.data.mocap_pos
    j = m.jnt_qposadr[m.joint("object").id]
    d.qpos[j : j + 7] = pose
    mujoco.mj_forward(m, d)
    return float(mujoco.mj_geomDistance(m, d, m.geom("object").id, m.geom("obstacle").id, 1.0, None))


def test_the_post_is_in_this_scene_only_and_where_the_observation_says(env):
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    g = u.model.geom("obstacle")
    np.testing.assert_array_equal(g.size, T.POST_HALF)
    assert u.model.body("obstacle").mocapid[0] >= 0
    mujoco.mj_forward(u.model, u.data)
    top = u.data.geom_xpos[g.id] + [0, 0, T.POST_HALF[2]]
    np.testing.assert_allclose(obs[-3:], top, atol=1e-6)
    np.testing.assert_array_equal(obs[-3:], np.float32(u.task_impl.top))
    plain = gym.make("DualArmCarry-v0")
    try:
        with pytest.raises(KeyError):
            plain.unwrapped.model.body("obstacle")
        assert plain.observation_space.shape[0] == env.observation_space.shape[0] - 3
    finally:
        plain.close()


def test_the_table_keeps_what_the_docstring_says(env):
    t = T.obstacle_table()
    assert all(len(v) == T.TABLE_SIZE for v in t.values())
    u = env.unwrapped
    env.reset(seed=0)
    for k in range(0, T.TABLE_SIZE, 16):
        start, goal, top = t["start"][k], t["goal"][k], t["top"][k]
        d = goal[:3] - start[:3]
        assert abs(d[0]) >= T.MIN_DX and abs(d[1]) <= T.MAX_DY and abs(d[2]) <= T.MAX_DZ
        np.testing.assert_allclose(top[:2], (start[:2] + goal[:2]) / 2, atol=1e-12)
        u.data.mocap_pos[u.model.body("obstacle").mocapid[0]] = top - [0, 0, T.POST_HALF[2]]
        # MuJoCo's distance: the straight line's middle overlaps the post (by at most PENETRATION: the
        # table's bound takes a wider slice of the bar), start and goal clear it, so do the via poses
        mid = PoseInterpolator(start[:3], start[3:], goal[:3], goal[3:])(0.5)
        assert -T.PENETRATION - 1e-6 <= _distance(u, np.r_[mid.pos, mid.quat]) < -0.003
        assert _distance(u, start) >= T.CLEARANCE - 1e-6 and _distance(u, goal) >= T.CLEARANCE - 1e-6
        for via in T.detour(start, goal, top):
            assert _distance(u, via) >= T.LIFT_CLEARANCE - 1e-6
            # the bar's middle (its extent from its 8 corners, computed here) LIFT_CLEARANCE above the top
            R = Rotation.from_quat(via[3:], scalar_first=True).as_matrix()
            hx, _, hz = M.OBJECT["half_size"]
            c = np.array(
                [[a * hx, b * (T.POST_HALF[1] + 0.02), e * hz] for a in (-1, 1) for b in (-1, 1) for e in (-1, 1)]
            )
            assert via[2] - np.max(np.abs(c @ R.T)[:, 2]) - top[2] >= T.LIFT_CLEARANCE - 1e-9


def test_touching_the_post_is_a_collision_that_ends_the_episode(env):
    policy = QuinticCartesianPolicy(env)  # the straight line
    obs, _ = env.reset(seed=3)
    start = True
    while True:
        a, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert terminated and info["collision_count"] > 0 and not info["is_success"]
    assert info["reward_collision"] == -env.unwrapped.params.collision_weight
    u = env.unwrapped
    post = u.model.geom("obstacle").id
    assert any(post in (c.geom1, c.geom2) for c in u.data.contact[: u.data.ncon])


def test_the_via_point_planner_goes_over_the_post(env):
    for seed in (3, 4):
        policy = ViaPointCartesianPolicy(env)
        obs, _ = env.reset(seed=seed)
        start, top = True, env.unwrapped.task_impl.top
        heights = []
        while True:
            a, _ = policy.predict(obs, episode_start=np.array([start]))
            start = False
            obs, _, terminated, truncated, info = env.step(a)
            p = env.unwrapped.object_pose()[0]
            if abs(p[0] - top[0]) < 0.01:
                heights.append(p[2])
            assert info["collision_count"] == 0
            if terminated or truncated:
                break
        assert info["is_success"] and min(heights) > top[2]  # over the post, not through it


def test_reset_options_that_would_move_start_or_goal_are_refused(env):
    pose = T.obstacle_table()["goal"][0]
    for key in ("start_pose", "goal_pose"):
        with pytest.raises(InvalidInput, match="no start_pose/goal_pose reset option|no goal_pose reset option"):
            env.reset(seed=0, options={key: pose})
    env.reset(seed=0)  # and the env still works
