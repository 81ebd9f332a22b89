"""Scripted quintic baselines: SB3-style predict, re-planning, and success on seeded episodes."""

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy, RandomPolicy

import dualarm_env  # noqa: F401
from dualarm_env.exceptions import InvalidInput


def run_episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    start = True
    for _ in range(env.spec.max_episode_steps):
        action, state = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        assert state is None and env.action_space.contains(action)
        start = False
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    return info


@pytest.mark.parametrize(
    "cls, mode",
    [
        (QuinticJointPolicy, "master"),
        (QuinticJointPolicy, "projected"),
        (QuinticCartesianPolicy, "object"),
        (QuinticCartesianPolicy, "master"),
    ],
)
def test_scripted_policies_succeed_on_seeded_episodes(cls, mode):
    env = gym.make("DualArmCarry-v0", action_mode=mode)
    policy = cls(env)
    for seed in (10_000, 10_001, 10_002):
        info = run_episode(env, policy, seed)
        assert info["is_success"], f"{cls.__name__}/{mode} failed seed {seed}: {info['pos_error']:.4f} m"
        assert not info["grasp_broken"]


def test_policies_work_through_wrappers_and_vector_envs():
    venv = gym.make_vec(
        "DualArmCarry-v0", num_envs=2, vectorization_mode="sync", wrappers=[gym.wrappers.RecordEpisodeStatistics]
    )
    policy = QuinticCartesianPolicy(
        venv.envs[0],
    )
    obs, _ = venv.reset(seed=[1, 2])
    starts = np.ones(2, bool)
    done = np.zeros(2, bool)
    for _ in range(250):
        actions, _ = policy.predict(obs, episode_start=starts)
        assert actions.shape == (2, 6)
        obs, _, term, trunc, info = venv.step(actions)
        starts = term | trunc
        done |= term
        if done.all():
            break
    assert done.all()  # both sub-envs reached their goal
    venv.close()


def test_replans_when_an_episode_starts():
    env = gym.make("DualArmCarry-v0", action_mode="object")
    policy = QuinticCartesianPolicy(env)
    obs1, _ = env.reset(seed=1)
    a1, _ = policy.predict(obs1)
    obs2, _ = env.reset(seed=2)
    a2, _ = policy.predict(obs2)  # elapsed == 0: a new plan without episode_start
    fresh, _ = QuinticCartesianPolicy(env).predict(obs2)
    np.testing.assert_array_equal(a2, fresh)
    assert not np.array_equal(a1, a2)


def test_unsupported_mode_and_bad_observation_raise():
    with pytest.raises(InvalidInput, match="action_mode"):
        QuinticJointPolicy(gym.make("DualArmCarry-v0", action_mode="object"))
    policy = QuinticCartesianPolicy(gym.make("DualArmCarry-v0"))
    with pytest.raises(ValueError, match="58 entries"):
        policy.predict(np.zeros(10))


def test_random_policy_is_seeded():
    env = gym.make("DualArmCarry-v0")
    obs, _ = env.reset(seed=0)
    a = RandomPolicy(env, seed=3).predict(obs)[0]
    b = RandomPolicy(env, seed=3).predict(obs)[0]
    np.testing.assert_array_equal(a, b)
    assert env.action_space.contains(a)
