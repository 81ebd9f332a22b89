"""Seeded rollouts of every action mode, recorded once and replayed by ``test_golden_rollouts.py``.

``python tests/golden_rollouts.py`` rewrites ``tests/data/golden_rollouts.npz``; do that only
for a change that is meant to alter behaviour, and say so in the commit. The test checks that
the env's observations, rewards, end flags and info values stay bitwise identical.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_env  # noqa: F401  (registers the env)

GOLDEN = Path(__file__).resolve().parent / "data" / "golden_rollouts.npz"
N_STEPS = 120
CASES = {
    "master": dict(action_mode="master"),
    "object": dict(action_mode="object"),
    "projected": dict(action_mode="projected"),
    "free": dict(action_mode="free"),
    "master_lowpass_hard": dict(action_mode="master", action_smoothing=0.8, task="hard"),
}
INFO_KEYS = (
    "reward_pos",
    "reward_rot",
    "reward_success",
    "reward_action_rate",
    "reward_joint_jerk",
    "reward_internal_force",
    "reward_drop",
    "pos_error",
    "rot_error",
    "grasp_error_pos",
    "grasp_error_rot",
    "internal_force",
    "scale",
    "cond_left",
    "cond_right",
)


def rollout(kwargs: dict, seed: int = 7, n: int = N_STEPS) -> dict[str, np.ndarray]:
    """Seeded random actions (scaled by 0.3 so episodes run long), resetting on episode end."""
    env = gym.make("DualArmCarry-v0", **kwargs)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = {"obs": [obs], "reward": [], "flags": [], "info": []}
    for _ in range(n):
        action = 0.3 * rng.uniform(-1, 1, env.action_space.shape)
        obs, reward, term, trunc, info = env.step(action)
        rows["obs"].append(obs)
        rows["reward"].append(reward)
        rows["flags"].append((term, trunc, info["is_success"], info["grasp_broken"]))
        rows["info"].append([float(info[k]) for k in INFO_KEYS] + list(info["grasp_force"]))
        if term or trunc:
            obs, _ = env.reset()
            rows["obs"].append(obs)
    env.close()
    return {k: np.asarray(v) for k, v in rows.items()}


def record() -> None:
    data = {}
    for name, kwargs in CASES.items():
        for key, value in rollout(kwargs).items():
            data[f"{name}/{key}"] = value
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(GOLDEN, **data)
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    record()
