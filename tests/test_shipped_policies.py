"""The shipped trained policies load by name, without training, and carry the bar on held-out seeds."""

import gymnasium as gym
import numpy as np
import pytest
import yaml

import dualarm_env  # noqa: F401
from dualarm_env.learned import POLICY_DIR, load_policy, shipped_policies

pytest.importorskip("stable_baselines3")

SHIPPED = shipped_policies()


def test_policies_are_shipped_in_the_package_with_their_records():
    assert set(SHIPPED) >= {"sac_master", "sac_master_lowpass", "sac_master_nosmooth"}, SHIPPED
    for name, folder in SHIPPED.items():
        assert folder == POLICY_DIR / name and folder.is_dir()
        for file in ("model.zip", "config.yaml", "RECORD.md", "vecnormalize.pkl"):
            assert (folder / file).is_file(), f"{name} lacks {file}"
        assert (folder / "model.zip").stat().st_size < 5 * 2**20  # a few MB at most


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policy_runs_held_out_episodes(name):
    folder = SHIPPED[name]
    config = yaml.safe_load((folder / "config.yaml").read_text())
    env = gym.make("DualArmCarry-v0", **config["env_kwargs"])
    policy = load_policy(name)  # by name, as from any directory
    assert policy.path == folder / "model.zip" and policy.stats_path == folder / "vecnormalize.pkl"
    assert policy.config == config and load_policy(folder).path == policy.path
    assert policy.model.observation_space.shape == env.observation_space.shape
    successes = 0
    for seed in (2_000_000, 2_000_001, 2_000_002):
        obs, _ = env.reset(seed=seed)
        for _ in range(250):
            action, _ = policy.predict(obs[None], deterministic=True)
            obs, _, term, trunc, info = env.step(action[0])
            if term or trunc:
                break
        assert not info["grasp_broken"], f"{name} broke the grasp on seed {seed}"
        assert np.all(np.isfinite(obs))
        successes += info["is_success"]
    assert successes >= 2, f"{name}: {successes}/3 successes"
