"""DualArmCarryEnv: the tests that mutation testing (tools/mutation.py env) found missing.

Each test says which mutants of ``dualarm_env/env.py`` it kills; the behaviour it pins is the
one the env's docstring specifies.
"""

import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv, sync_horizon
from dualarm_env.layout import OBS
from dualarm_env.tasks import pose_table
from gymnasium.wrappers import TimeLimit

import dualarm_env  # noqa: F401  (registers DualArmCarry-v0)
from dualarm_env.exceptions import InvalidInput, ResetNeeded


@pytest.fixture(scope="module")
def env():
    e = DualArmCarryEnv()
    e.reset(seed=3)
    for _ in range(5):
        e.step(np.full(6, 0.5))
    return e


# ------------------------------------------------------------------------------ measurements
def test_internal_force_of_the_current_grasp_and_of_given_wrenches(env):
    # internal_force() without arguments reads the welds (mutants `wrenches is None` -> `is not
    # None` / `and False` read None); with wrenches it uses them (`or True` ignored them)
    obs, _, _, _, info = env.step(np.full(6, 0.5))
    assert env.internal_force() == pytest.approx(info["internal_force"], rel=1e-9, abs=1e-12)
    assert env.internal_force() == pytest.approx(obs[OBS["internal_force"]][0], rel=1e-5, abs=1e-6)
    assert abs(env.internal_force()) > 1e-4  # a real force, not the zero of a released grasp
    p_l, _, p_r, _ = env._hand_poses()
    u = (p_r - p_l) / np.linalg.norm(p_r - p_l)
    w = np.zeros((2, 6))
    w[1, :3] = 4.0 * u  # the right hand pulls 4 N along the bar, the left one pushes 2 N back: 3 N
    w[0, :3] = -2.0 * u
    w[:, 3:] = 7.0  # torques do not count
    assert env.internal_force(w) == pytest.approx(3.0)


def test_internal_force_is_zero_when_the_tool_points_coincide(env, monkeypatch):
    # the n > 0 guard (mutants `n >= 0`, `or True`: 0/0; `else 1.0`): no line between the hands
    p_l, R_l, _, R_r = env._hand_poses()
    monkeypatch.setattr(env, "_hand_poses", lambda: (p_l, R_l, p_l.copy(), R_r))
    assert env.internal_force(np.ones((2, 6))) == 0.0


def test_the_warning_message_names_each_warning_that_occurred():
    # mutants: the ", " separator, `counts[i] > 0` -> `>= 0` (every kind) or `> 1` (only repeats)
    e = DualArmCarryEnv()
    e.reset(seed=0)
    e.data.warning[mujoco.mjtWarning.mjWARN_INERTIA].number = 1
    e.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 3
    assert e._warning_names() == "MuJoCo warning: mjWARN_INERTIA, mjWARN_BADQACC"


# ------------------------------------------------------------------------------ the horizon
def test_sync_horizon_finds_the_time_limit_under_other_wrappers():
    # the loop walks down the wrappers (mutant `e = e.env` -> `e = None` stopped at the first)
    raw = DualArmCarryEnv()
    wrapped = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.OrderEnforcing(TimeLimit(raw, 40)))
    assert sync_horizon(wrapped) is wrapped
    assert raw.max_episode_steps == 40
    wrapped.reset(seed=0)
    obs, *_ = wrapped.step(np.zeros(6))
    assert obs[OBS["elapsed"]][0] == pytest.approx(1 / 40)


# ------------------------------------------------------------------------------ grasp breaks
@pytest.mark.parametrize("side, com_y", [("left", 0.04), ("right", -0.04)])
def test_a_grasp_breaks_alone_on_its_own_hand_force(side, com_y):
    # a payload 4 cm off-centre loads one hand with 3.3 N, the other with 2.5 N: with a 3 N limit
    # only that hand lets go (mutant `MEAS_FORCE_L + k` -> `- k` read another entry for the right)
    e = DualArmCarryEnv(grip_force_limit=3.0)
    e.reset(seed=0, options={"object_mass": 0.5, "com_offset": np.array([0.0, com_y, 0.0])})
    _, reward, terminated, _, info = e.step(np.zeros(6))
    f_l, f_r = info["grasp_force"]
    assert (f_l > 3.0 > f_r) if side == "left" else (f_r > 3.0 > f_l)
    assert terminated and info["grasp_broken"] and not info["is_success"]
    assert info["reward_drop"] == -50.0
    assert e.data.eq_active.tolist() == ([False, True] if side == "left" else [True, False])
    held = 1 if side == "left" else 0
    assert np.any(e.grasp_wrenches()[held] != 0) and np.all(e.grasp_wrenches()[1 - held] == 0)


# ------------------------------------------------------------------------------ reset options
TABLE, _ = pose_table("default")


def test_reset_with_only_a_start_pose_draws_the_goal_from_the_table():
    # mutants of `start is None or goal is None` and of _sample_task's arguments: the given start
    # is kept (not redrawn), the goal comes from the table, at least min_goal_distance away
    e = DualArmCarryEnv()
    start = TABLE[7]
    obs, _ = e.reset(seed=5, options={"start_pose": start})
    assert np.linalg.norm(obs[OBS["object_pos"]] - start[:3]) < 0.01  # the start, after the payload's sag
    goal = np.concatenate([obs[OBS["goal_pos"]], obs[OBS["goal_quat"]]])
    dist = np.linalg.norm(TABLE[:, :7] - goal, axis=1)
    assert dist.min() < 1e-6 and np.linalg.norm(goal[:3] - start[:3]) >= 0.02  # a table pose, away from it
    obs2, _ = e.reset(seed=5, options={"start_pose": start})
    np.testing.assert_array_equal(obs2[OBS["goal_pos"]], obs[OBS["goal_pos"]])  # seeded


def test_reset_with_only_a_goal_pose_draws_the_start_from_the_table():
    e = DualArmCarryEnv()
    goal = TABLE[11]
    obs, _ = e.reset(seed=5, options={"goal_pose": goal})
    np.testing.assert_allclose(obs[OBS["goal_pos"]], goal[:3], atol=1e-6)
    np.testing.assert_allclose(np.abs(obs[OBS["goal_quat"]] @ goal[3:]), 1.0, atol=1e-6)
    # the start is a table pose: the bar sits within the sag (< 1 cm) of one of them
    assert np.min(np.linalg.norm(TABLE[:, :3] - obs[OBS["object_pos"]], axis=1)) < 0.01


@pytest.mark.parametrize("option", ["start_pose", "goal_pose"])
def test_reset_errors_name_the_option_and_show_the_pose(option):
    # mutants of the option names passed to pose_from_7 and of the messages
    e = DualArmCarryEnv()
    with pytest.raises(InvalidInput, match=rf"^{option} quaternion \(w, x, y, z\) must be non-zero"):
        e.reset(seed=0, options={option: [0.38, 0, 0.32, 0, 0, 0, 0]})
    message = (
        f"{option} [0.38, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0] cannot be held by both arms (IK from the "
        "home pose within the joint limits and away from singularities)"
    )
    with pytest.raises(InvalidInput, match="^" + re.escape(message) + "$"):
        e.reset(seed=0, options={option: [0.38, 0, 5.0, 1, 0, 0, 0]})


def test_reset_refuses_bad_options_listing_what_it_accepts():
    # mutants of the messages: the type name, the list of valid option names
    e = DualArmCarryEnv()
    with pytest.raises(InvalidInput, match=r"^reset options must be a dict \(or None\), got str: 'abc'$"):
        e.reset(seed=0, options="abc")
    with pytest.raises(
        InvalidInput,
        match=r"^unknown reset option\(s\) \['mass'\]; expected start_pose, goal_pose, object_mass, com_offset$",
    ):
        e.reset(seed=0, options={"mass": 0.4})


def test_reset_info_reports_the_errors_to_the_goal():
    # mutants: reset's info without (or with None for) pos_error / rot_error
    e = DualArmCarryEnv()
    obs, info = e.reset(seed=4)
    assert info["pos_error"] == pytest.approx(np.linalg.norm(obs[OBS["pos_error"]]), rel=1e-5)
    assert info["rot_error"] == pytest.approx(np.linalg.norm(obs[OBS["rot_error"]]), rel=1e-5)
    assert info["pos_error"] > 0.02 and info["rot_error"] > 0  # the goal is at least 2 cm away
    _, _, _, _, step_info = e.step(np.zeros(6))  # the same measure as step's
    assert step_info["pos_error"] == pytest.approx(info["pos_error"], abs=2e-3)


def test_the_goal_ghost_is_drawn_at_the_goal():
    # mutants: reset_model leaving the goal's mocap body where it was (or at NaN)
    e = DualArmCarryEnv()
    obs, _ = e.reset(seed=6)
    body = e.model.body("goal").id
    mocap = e.model.body_mocapid[body]
    np.testing.assert_array_equal(e.data.mocap_pos[mocap], e.goal_pose()[0])
    np.testing.assert_array_equal(e.data.mocap_quat[mocap], e.goal_pose()[1])
    np.testing.assert_allclose(e.data.xpos[body], obs[OBS["goal_pos"]], atol=1e-6)  # after reset's mj_forward


# ------------------------------------------------------------------------------ messages
def test_step_after_the_end_says_why_and_what_to_do():
    e = DualArmCarryEnv(grip_force_limit=1e-3)
    e.reset(seed=0)
    _, _, terminated, _, _ = e.step(np.zeros(6))
    assert terminated
    message = "the episode has ended (terminated or physics error): call reset() before step()"
    with pytest.raises(ResetNeeded, match="^" + re.escape(message) + "$"):
        e.step(np.zeros(6))


def test_a_horizon_given_twice_and_different_is_refused_with_the_fix():
    message = (
        "max_episode_steps=30 (env argument) disagrees with the TimeLimit's 40; "
        "give it once, to gymnasium.make(..., max_episode_steps=N)"
    )
    with pytest.raises(InvalidInput, match="^" + re.escape(message) + "$"):
        sync_horizon(TimeLimit(DualArmCarryEnv(max_episode_steps=30), 40))


# ------------------------------------------------------------------------------ self-collisions, encoders
ROBOT_AND_BAR = {"torso", "object"} | {f"{s}/link{i}" for s in ("left", "right") for i in range(1, 7)}


def test_collision_count_and_depth_are_those_of_the_robot_and_bar_contacts():
    # mutants: the count `n += 1` -> `n = 1` / `n += 2`; no contact -> depth 1.0 instead of 0.0.
    # The left forearm folds into the torso: 1 contact at step 39, 2 from step 46, 3 from step 57.
    env = DualArmCarryEnv(action_mode="free", terminate_on_grasp_break=False, terminate_on_collision=False)
    env.reset(seed=0)
    action = np.zeros(12)
    action[[0, 1, 5]] = -1.0
    m, d = env.model, env.data
    counts = []
    for _ in range(70):
        _, _, _, _, info = env.step(action)
        ours = [
            -c.dist
            for c in d.contact[: d.ncon]
            if {m.body(int(m.geom_bodyid[c.geom1])).name, m.body(int(m.geom_bodyid[c.geom2])).name} <= ROBOT_AND_BAR
        ]
        assert info["collision_count"] == len(ours)
        assert info["collision_depth"] == (max(ours) if ours else 0.0)
        counts.append(len(ours))
    assert counts[0] == 0 and {1, 2, 3} <= set(counts)


def test_encoder_noise_is_drawn_per_joint():
    # mutants: normal(0, std, None) / normal(0, std): one draw shared by the 12 joints
    env = DualArmCarryEnv(joint_noise_std=1e-3, terminate_on_grasp_break=False, terminate_on_collision=False)
    obs, _ = env.reset(seed=2)
    for _ in range(3):
        err = obs[OBS["q"]] - env.data.qpos[:12]
        assert np.ptp(err) > 1e-4  # 12 different draws of N(0, 1 mm rad)
        obs, *_ = env.step(np.zeros(6))


def test_bias_alone_is_constant_and_leaves_the_random_stream_alone():
    # mutants: `else 0.0` -> `else 1.0` (1 rad on every reading), `joint_noise_std > 0` -> `>= 0`
    # or `or True` (zero-width draws that still advance the env's random stream: the next
    # reset would depend on how many steps the episode had)
    starts = []
    for steps in (1, 6):
        env = DualArmCarryEnv(joint_bias_std=2e-3, terminate_on_grasp_break=False, terminate_on_collision=False)
        obs, _ = env.reset(seed=8)
        for _ in range(steps):
            np.testing.assert_allclose(obs[OBS["q"]] - env.data.qpos[:12], env._bias, atol=1e-6)
            obs, *_ = env.step(np.zeros(6))
        assert 0 < np.abs(env._bias).max() < 0.02
        starts.append(env.reset()[0][OBS["object_pos"]])
    np.testing.assert_array_equal(starts[0], starts[1])
