"""GoalConditionedCarry: its observation by name, compute_reward against the env's reward and an
independent (scipy) reference, HER relabelling, Gymnasium's checker, SAC + HerReplayBuffer."""

import math
import warnings

import dualarm_env.layout
import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.goal_env import (
    GOAL_FIELDS,
    GOAL_TERMS,
    OBSERVATION_FIELDS,
    TRANSITION_TERMS,
    GoalConditionedCarry,
    make_goal_env,
    pose_errors,
)
from dualarm_env.layout import OBS
from dualarm_env.tasks import pose_table
from scipy.spatial.transform import Rotation

from dualarm_env.exceptions import InvalidInput


def reference_goal_terms(params, achieved, desired, info):
    """The env docstring's pos, rot and success terms for one transition, with scipy's rotations;
    success also needs both grasps and (criterion "rest") the bar at rest on the step."""
    intact = not info["grasp_broken"]
    if params.success_criterion == "rest":
        intact = intact and info["object_speed"] < params.rest_linear_speed
        intact = intact and info["object_angular_speed"] < params.rest_angular_speed
    pos_err = float(np.linalg.norm(desired[:3] - achieved[:3]))
    rel = Rotation.from_quat(desired[3:], scalar_first=True) * Rotation.from_quat(achieved[3:], scalar_first=True).inv()
    rot_err = float(rel.magnitude())
    success = pos_err < params.success_pos_tol and rot_err < math.radians(params.success_rot_tol_deg) and intact
    return {
        "pos": -params.pos_weight * pos_err,
        "rot": -params.rot_weight * rot_err,
        "success": params.success_weight if success else 0.0,
    }


def transition_sum(info):
    return sum(info[f"reward_{t}"] for t in TRANSITION_TERMS)


def rollout(env, seed, n_steps, options=None, zero_action=False):
    """[(obs, reward, info)] of one seeded episode with uniform random (or zero) actions."""
    obs, _ = env.reset(seed=seed, options=options)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_steps):
        a = np.zeros(env.action_space.shape) if zero_action else rng.uniform(-1, 1, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return out


def test_reward_terms_are_split_completely():
    env = make_goal_env()
    (_, _, info), *_ = rollout(env, 0, 1)
    terms = {k.removeprefix("reward_") for k in info if k.startswith("reward_")}
    assert set(GOAL_TERMS) | set(TRANSITION_TERMS) == terms
    assert not set(GOAL_TERMS) & set(TRANSITION_TERMS)


def test_goal_fields_are_the_ones_the_goal_changes():
    """Two resets that differ only in the goal: the flat fields that differ are GOAL_FIELDS."""
    env = gym.make("DualArmCarry-v0")
    poses = pose_table("default")[0]
    obs1, _ = env.reset(seed=11, options={"goal_pose": poses[1]})
    obs2, _ = env.reset(seed=11, options={"goal_pose": poses[2]})
    names = [f.name for f in dualarm_env.layout.OBS_FIELDS]
    changed = {name for name in names if not np.array_equal(obs1[OBS[name]], obs2[OBS[name]])}
    assert changed == set(GOAL_FIELDS)
    assert set(OBSERVATION_FIELDS) == set(names) - changed


@pytest.mark.parametrize("mode", ["master", "projected"])
def test_observation_is_the_flat_one_without_goal_fields(mode):
    flat_env = gym.make("DualArmCarry-v0", action_mode=mode)
    env = make_goal_env(action_mode=mode)
    flat, _ = flat_env.reset(seed=3)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    layout = env.observation_layout
    assert set(layout) == set(OBSERVATION_FIELDS) and not set(layout) & set(GOAL_FIELDS)
    size = lambda name: len(np.arange(flat.size)[OBS[name]])
    assert obs["observation"].size == flat.size - sum(size(name) for name in GOAL_FIELDS)
    assert obs["observation"].shape == ({"master": 45, "projected": 51}[mode],)  # the module docstring's table
    obj_adr = env.unwrapped.model.joint("object").qposadr[0]
    for _ in range(20):
        for name in OBSERVATION_FIELDS:
            np.testing.assert_array_equal(obs["observation"][layout[name]], flat[OBS[name]], err_msg=name)
        # the goals: float64 from the simulator, the flat observation's values to float32 precision
        np.testing.assert_array_equal(obs["achieved_goal"], env.unwrapped.data.qpos[obj_adr : obj_adr + 7])
        np.testing.assert_allclose(obs["achieved_goal"][:3], flat[OBS["object_pos"]], atol=1e-6)
        np.testing.assert_allclose(obs["achieved_goal"][3:], flat[OBS["object_quat"]], atol=1e-6)
        np.testing.assert_allclose(obs["desired_goal"][:3], flat[OBS["goal_pos"]], atol=1e-6)
        np.testing.assert_allclose(obs["desired_goal"][3:], flat[OBS["goal_quat"]], atol=1e-6)
        assert obs["achieved_goal"].dtype == obs["desired_goal"].dtype == np.float64
        a = rng.uniform(-1, 1, env.action_space.shape)
        flat, *_ = flat_env.step(a)
        obs, *_ = env.step(a)


def test_pose_errors_against_scipy():
    rng = np.random.default_rng(0)
    a = np.concatenate([rng.normal(size=(200, 3)), Rotation.random(200, random_state=1).as_quat(scalar_first=True)], 1)
    d = np.concatenate([rng.normal(size=(200, 3)), Rotation.random(200, random_state=2).as_quat(scalar_first=True)], 1)
    d[::2, 3:] *= -1  # q and -q are one orientation
    pos_err, rot_err = pose_errors(a, d)
    ref = Rotation.from_quat(d[:, 3:], scalar_first=True) * Rotation.from_quat(a[:, 3:], scalar_first=True).inv()
    np.testing.assert_allclose(rot_err, ref.magnitude(), atol=1e-12)
    np.testing.assert_allclose(pos_err, np.linalg.norm(d[:, :3] - a[:, :3], axis=1), atol=1e-15)


@pytest.mark.parametrize("mode", ["master", "projected", "free"])
def test_compute_reward_reproduces_the_step_reward(mode):
    """Random episodes (in "free" mode the grasp breaks: the drop term) and one that starts at its
    goal (a success on the first step), each term and the sum to 1e-9."""
    env = make_goal_env(action_mode=mode)
    params = env.unwrapped.params
    p = pose_table("default")[0][5]
    steps = rollout(env, 0, 250) + rollout(env, 1, 250)
    steps += rollout(env, 2, 5, options={"start_pose": p, "goal_pose": p}, zero_action=True)
    seen = {"success": 0, "drop": 0}
    for obs, reward, info in steps:
        assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == pytest.approx(reward, abs=1e-9)
        ref = reference_goal_terms(params, obs["achieved_goal"], obs["desired_goal"], info)
        terms = env.goal_terms(obs["achieved_goal"], obs["desired_goal"], not info["grasp_broken"])
        for t in GOAL_TERMS:
            assert terms[f"reward_{t}"] == pytest.approx(info[f"reward_{t}"], abs=1e-9), t
            assert ref[t] == pytest.approx(info[f"reward_{t}"], abs=1e-9), t
        seen["success"] += info["reward_success"] > 0
        seen["drop"] += info["reward_drop"] < 0
    assert seen["success"] >= 1
    assert (seen["drop"] >= 1) == (mode == "free")


def test_success_needs_both_grasps_from_info():
    env = make_goal_env()
    p = pose_table("default")[0][5]
    [(obs, reward, info)] = rollout(env, 0, 5, options={"start_pose": p, "goal_pose": p}, zero_action=True)
    assert info["is_success"] and not info["grasp_broken"]
    broken = dict(info, grasp_broken=True)
    bonus = env.unwrapped.params.success_weight
    args = obs["achieved_goal"], obs["desired_goal"]
    assert env.compute_reward(*args, info) - env.compute_reward(*args, broken) == pytest.approx(bonus)


def test_batches_match_single_calls():
    """One dict, a list of dicts and SB3's 1-D object array give what single calls give."""
    env = make_goal_env()
    steps = rollout(env, 4, 30)
    ag = np.array([o["achieved_goal"] for o, _, _ in steps])
    dg = np.array([o["desired_goal"] for o, _, _ in steps])
    infos = [i for _, _, i in steps]
    single = np.array([env.compute_reward(a, d, i) for a, d, i in zip(ag, dg, infos)])
    assert isinstance(env.compute_reward(ag[0], dg[0], infos[0]), float)
    np.testing.assert_array_equal(env.compute_reward(ag, dg, infos), single)
    stored = np.array([{} for _ in infos])  # as HerReplayBuffer stores and passes them
    stored[:] = infos
    np.testing.assert_array_equal(env.compute_reward(ag, dg, stored), single)
    one = env.compute_reward(ag, dg, infos[0])
    np.testing.assert_array_equal(one, [env.compute_reward(a, d, infos[0]) for a, d in zip(ag, dg)])
    assert env.compute_reward(ag, dg[0], infos).shape == (len(steps),)


def test_relabelling_changes_only_the_goal_terms():
    env = make_goal_env()
    params = env.unwrapped.params
    poses = pose_table("default")[0]
    rng = np.random.default_rng(7)
    for obs, reward, info in rollout(env, 5, 40):
        ag = obs["achieved_goal"]
        goals = np.vstack([poses[rng.integers(len(poses), size=5)], ag])  # the last one: a hindsight success
        relabelled = env.compute_reward(np.tile(ag, (len(goals), 1)), goals, np.array([info] * len(goals)))
        for g, r in zip(goals, relabelled):
            ref = reference_goal_terms(params, ag, g, info)
            assert r - sum(ref.values()) == pytest.approx(transition_sum(info), abs=1e-9)
        original_goal_part = sum(info[f"reward_{t}"] for t in GOAL_TERMS)
        assert reward - original_goal_part == pytest.approx(transition_sum(info), abs=1e-9)
        bonus = reference_goal_terms(params, ag, ag, info)["success"]
        assert relabelled[-1] - transition_sum(info) == pytest.approx(bonus, abs=1e-9)


def test_compute_reward_refuses_what_it_cannot_use():
    env = make_goal_env()
    (obs, _, info), *_ = rollout(env, 0, 1)
    with pytest.raises(InvalidInput, match="copy_info_dict=True"):
        env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
    with pytest.raises(InvalidInput, match=r"\(7,\)"):
        env.compute_reward(obs["achieved_goal"][:3], obs["desired_goal"], info)
    with pytest.raises(InvalidInput, match="broadcast"):
        env.compute_reward(np.zeros((3, 7)), np.zeros((4, 7)), info)


def test_wrapper_refuses_other_envs_and_changed_observations():
    with pytest.raises(InvalidInput, match="DualArmCarryEnv"):
        GoalConditionedCarry(gym.make("Pendulum-v1"))
    with pytest.raises(InvalidInput, match="flat observation"):
        GoalConditionedCarry(
            gym.wrappers.FlattenObservation(gym.wrappers.FrameStackObservation(gym.make("DualArmCarry-v0"), 2))
        )


def test_gymnasium_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = make_goal_env()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # a wrapper is, by construction, not its unwrapped env: the one warning check_env must give
    messages = [str(w.message) for w in caught if "different from the unwrapped version" not in str(w.message)]
    assert messages == []


def test_sac_with_her_replay_buffer_relabels_as_compute_reward():
    """300 steps of SAC + HerReplayBuffer; then the buffer's relabelled rewards against the scipy
    reference: the new goals are future achieved goals of the same episode, the goal terms are
    recomputed and the transition terms are the stored ones."""
    sb3 = pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    # HER samples finished episodes only: short ones, some before learning_starts. Pass-through
    # success, so that hindsight successes occur while the early policy keeps the bar moving
    # (the rest criterion's relabelling is checked in test_relabelling_changes_only_the_goal_terms).
    env = make_goal_env(max_episode_steps=50, success_criterion="pass_through")
    model = sb3.SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=sb3.HerReplayBuffer,
        replay_buffer_kwargs=dict(copy_info_dict=True, n_sampled_goal=4, goal_selection_strategy="future"),
        learning_starts=100,
        batch_size=64,
        buffer_size=1000,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    )
    model.learn(300)
    buf = model.replay_buffer
    assert buf.pos == 300
    idx = np.flatnonzero(buf.ep_length[: buf.pos, 0] > 0)  # transitions of finished episodes
    env_idx = np.zeros_like(idx)
    np.random.seed(0)  # the buffer draws its goals with numpy's global generator
    samples = buf._get_virtual_samples(idx, env_idx)
    np.random.seed(0)
    goals = buf._sample_goals(idx, env_idx)
    np.testing.assert_array_equal(samples.observations["desired_goal"].numpy(), goals)
    params = env.unwrapped.params
    rewards = samples.rewards.numpy().ravel()
    n_success = 0
    for k, i in enumerate(idx):
        info = buf.infos[i, 0]
        ag = buf.next_observations["achieved_goal"][i, 0]
        ref = reference_goal_terms(params, ag, goals[k], info)
        assert rewards[k] == pytest.approx(sum(ref.values()) + transition_sum(info), rel=1e-6, abs=1e-5)
        n_success += ref["success"] > 0
        # the stored (not relabelled) reward is compute_reward of the stored goals, to round-off
        stored = env.compute_reward(ag, buf.observations["desired_goal"][i, 0], info)
        assert buf.rewards[i, 0] == pytest.approx(stored, rel=1e-6, abs=1e-5)
    assert n_success >= 1  # "future" includes the transition's own achieved goal


def test_a_dwell_longer_than_one_step_cannot_be_relabelled():
    import gymnasium as gym

    with pytest.raises(InvalidInput, match=r"rest_dwell=0.1 s spans 5 control steps"):
        GoalConditionedCarry(gym.make("DualArmCarry-v0"))
    assert make_goal_env().unwrapped.params.rest_dwell == 0.0


def test_a_relabelled_success_needs_the_bar_at_rest():
    env = make_goal_env()
    (obs, _, info), *_ = rollout(env, 0, 1)
    ag = obs["achieved_goal"]
    moving = dict(info, object_speed=0.05)
    resting = dict(info, object_speed=0.001, object_angular_speed=0.001)
    assert env.compute_reward(ag, ag, resting) - env.compute_reward(ag, ag, moving) == pytest.approx(10.0)
