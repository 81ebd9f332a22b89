"""The shipped trained policies load without training and carry the bar on held-out seeds."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import dualarm_env  # noqa: F401
from train.train import load_policy

POLICY_DIR = Path(__file__).resolve().parents[1] / "benchmarks" / "policies"
SHIPPED = sorted(p.parent for p in POLICY_DIR.glob("*/model.zip"))


def test_policies_are_shipped_with_their_records():
    assert SHIPPED, f"no shipped policy under {POLICY_DIR}"
    for folder in SHIPPED:
        for name in ("config.yaml", "RECORD.md", "vecnormalize.pkl"):
            assert (folder / name).is_file(), f"{folder.name} lacks {name}"
        assert (folder / "model.zip").stat().st_size < 5 * 2**20  # a few MB at most


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: p.name)
def test_shipped_policy_runs_held_out_episodes(folder):
    config = yaml.safe_load((folder / "config.yaml").read_text())
    env = gym.make("DualArmCarry-v0", **config["env_kwargs"])
    policy = load_policy(folder)
    assert policy.model.observation_space.shape == env.observation_space.shape
    successes = 0
    for seed in (2_000_000, 2_000_001, 2_000_002):
        obs, _ = env.reset(seed=seed)
        for _ in range(250):
            action, _ = policy.predict(obs[None], deterministic=True)
            obs, _, term, trunc, info = env.step(action[0])
            if term or trunc:
                break
        assert not info["grasp_broken"], f"{folder.name} broke the grasp on seed {seed}"
        assert np.all(np.isfinite(obs))
        successes += info["is_success"]
    assert successes >= 2, f"{folder.name}: {successes}/3 successes"
