"""The shipped trained policies load by name, without training, and carry the bar on every held-out seed."""

import gymnasium as gym
import numpy as np
import pytest
import yaml
from dualarm_env.learned import POLICY_DIR, load_policy, shipped_policies

import dualarm_env  # noqa: F401
from dualarm_env.envs.carry.primitive import PRIMITIVE_ID

pytest.importorskip("stable_baselines3")

SHIPPED = shipped_policies()
SEEDS = (
    2_000_000,
    2_000_001,
    2_000_002,
)  # held out: training uses its run seed (+ 10_000), the benchmark 1_000_000 + i


def test_policies_are_shipped_in_the_package_with_their_records():
    assert set(SHIPPED) == {
        "ppo_primitive",
        "sac_master_lowpass",
        "sac_residual_smooth2",
        "sac_residual_smooth2_b09",
    }, SHIPPED
    for name, folder in SHIPPED.items():
        assert folder == POLICY_DIR / name and folder.is_dir()
        for file in ("model.zip", "config.yaml", "RECORD.md", "vecnormalize.pkl"):
            assert (folder / file).is_file(), f"{name} lacks {file}"
        assert (folder / "model.zip").stat().st_size < 5 * 2**20  # a few MB at most


PER_STEP = sorted(
    n for n in SHIPPED if yaml.safe_load((SHIPPED[n] / "config.yaml").read_text())["env_id"] != PRIMITIVE_ID
)
PRIMITIVES = sorted(set(SHIPPED) - set(PER_STEP))


@pytest.mark.parametrize("name", PRIMITIVES)
def test_shipped_primitive_carries_held_out_episodes(name):
    """A shipped movement primitive: one decision per carry in its own episodic env, and the
    same carry as a per-step object-mode policy of DualArmCarry-v0 (what the benchmark runs)."""
    from dualarm_env.envs.carry.primitive import DualArmCarryPrimitiveEnv, primitive_policy
    from dualarm_env.evaluation.episodes import run_episode

    config = yaml.safe_load((SHIPPED[name] / "config.yaml").read_text())
    policy = load_policy(name)
    env = DualArmCarryPrimitiveEnv(**config["env_kwargs"])
    carry = gym.make("DualArmCarry-v0", action_mode="object")
    per_step = primitive_policy(carry, policy, **config["env_kwargs"])
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        _, _, terminated, _, info = env.step(policy.predict(obs, deterministic=True)[0])
        assert terminated and info["is_success"] and not info["grasp_broken"], f"{name} failed on seed {seed}"
        rec, _ = run_episode(carry, per_step, seed)
        assert rec["success"] and rec["steps"] == info["steps"]
        assert rec["jerk_ratio"] == pytest.approx(info["jerk_ratio"], rel=1e-12)  # the carry, measured alike
    env.close()
    carry.close()


@pytest.mark.parametrize("name", PER_STEP)
def test_shipped_policy_runs_held_out_episodes(name):
    folder = SHIPPED[name]
    config = yaml.safe_load((folder / "config.yaml").read_text())
    env = gym.make("DualArmCarry-v0", **config["env_kwargs"])
    policy = load_policy(name)  # by name, as from any directory
    assert policy.path == folder / "model.zip" and policy.stats_path == folder / "vecnormalize.pkl"
    assert policy.config == config and load_policy(folder).path == policy.path
    assert policy.model.observation_space.shape == env.observation_space.shape
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        for _ in range(250):
            action, _ = policy.predict(obs[None], deterministic=True)
            obs, _, term, trunc, info = env.step(action[0])
            if term or trunc:
                break
        # the benchmark measures 89/100 at rest on its seeds (results/benchmark); on these
        # held-out ones every episode ends the same way: at rest at the goal, grasps intact,
        # no collision, before the time limit (seeds 2_000_000-2_000_009 all do)
        assert info["collision_count"] == 0, f"{name} collided on seed {seed}"
        assert not info["grasp_broken"], f"{name} broke the grasp on seed {seed}"
        assert info["is_success"] and term and not trunc, f"{name} did not reach the goal on seed {seed}"
        assert np.all(np.isfinite(obs))
