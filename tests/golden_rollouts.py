"""Seeded rollouts of every action mode, recorded per software stack and replayed by
``test_golden_rollouts.py``.

What reproducibility promises (README, "Tests"):

* bitwise, on one stack: the same MuJoCo, numpy, numba and llvmlite releases on the same CPU
  model give bitwise-identical observations, rewards, end flags and info values; the pinned stack
  of ``constraints.txt`` is the one CI runs, and its recording is compared bitwise;
* to a tolerance, across releases: on any other stack, every value agrees with every recording to
  :data:`ATOL` + :data:`RTOL` x |value| over the :data:`N_STEPS` steps, and the end flags exactly
  (measured between MuJoCo 4.0.1 and 4.1.0: at most 2.2e-8, in the ``free`` mode's observations).

``python tests/golden_rollouts.py`` writes ``tests/data/golden_rollouts_mujoco-<version>.npz``
for the installed stack (with the stack stored in the file); do that when a new stack is pinned,
or, for a change that is meant to alter behaviour, re-record every pinned stack and say so in
the commit.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_env  # noqa: F401  (registers the env)

DATA = Path(__file__).resolve().parent / "data"
N_STEPS = 120
ATOL = 1e-6  # [the quantity's unit: rad, m, N, ...]
RTOL = 1e-6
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


def stack() -> dict[str, str]:
    """The software and CPU that bitwise equality depends on."""
    import llvmlite
    import llvmlite.binding
    import mujoco
    import numba

    return {
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu": llvmlite.binding.get_host_cpu_name(),
    }


def recordings() -> list[Path]:
    return sorted(DATA.glob("golden_rollouts_mujoco-*.npz"))


def recorded_stack(path: Path, data) -> dict[str, str]:
    """The stack a recording was made on (of the oldest, only MuJoCo's version is known)."""
    if "stack" in data:
        return json.loads(str(data["stack"]))
    return {"mujoco": path.name.removeprefix("golden_rollouts_mujoco-").removesuffix(".npz")}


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


def record() -> Path:
    here = stack()
    data: dict[str, np.ndarray] = {"stack": np.asarray(json.dumps(here, sort_keys=True))}
    for name, kwargs in CASES.items():
        for key, value in rollout(kwargs).items():
            data[f"{name}/{key}"] = value
    path = DATA / f"golden_rollouts_mujoco-{here['mujoco']}.npz"
    DATA.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    tmp.replace(path)
    return path


if __name__ == "__main__":
    print(f"wrote {record()}", file=sys.stdout)
