"""Is the joint jerk the env penalises Markov in what the agent sees?

    python tools/jerk_markov.py      # about 20 s; the numbers are in docs/details.md, "Smoothness routes"

The ``joint_jerk`` reward term at step t+1 is the third difference q_{t+1} - 3 q_t + 3 q_{t-1} -
q_{t-2} of the joint angles. A transition shows (obs_t, a_t, obs_{t+1}): angles and velocities at
t and t+1, the previous command, the action. This fits each master joint's jerk linearly on
those (held-out R^2), then with the previous observation's angles and velocities added. If the
first R^2 is well below 1, part of the penalty depends on a state the agent does not observe.
Actions: a seeded random walk (c = 0.7 c + 0.3 U(-1, 1)), 60 episodes of up to 100 steps.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.envs.carry.layout import OBS


def transitions(episodes: int = 60, steps: int = 100):
    rng = np.random.default_rng(0)
    env = gym.make("DualArmCarry-v0", terminate_on_success=False)
    rows = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=ep)
        hist, acts, a = [obs], [], np.zeros(6)
        for _ in range(steps):
            a = np.clip(0.7 * a + 0.3 * rng.uniform(-1, 1, 6), -1, 1)
            obs, _, term, trunc, _ = env.step(a)
            hist.append(obs)
            acts.append(a)
            if term or trunc:
                break
        H = np.array(hist, float)
        q, qd = H[:, OBS["q_left"]], H[:, OBS["qd_left"]]
        for t in range(3, len(H) - 1):
            jerk = (q[t + 1] - 3 * q[t] + 3 * q[t - 1] - q[t - 2]) / 0.02**3
            seen = np.concatenate([q[t], qd[t], q[t + 1], qd[t + 1], H[t, OBS["command"]], acts[t]])
            rows.append((jerk, seen, np.concatenate([seen, q[t - 1], qd[t - 1]])))
    return (np.array([r[i] for r in rows]) for i in range(3))


def held_out_r2(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = len(y) * 2 // 3
    X = np.c_[X, np.ones(len(X))]
    W, *_ = np.linalg.lstsq(X[:n], y[:n], rcond=None)
    resid = y[n:] - X[n:] @ W
    return 1 - (resid**2).sum(0) / ((y[n:] - y[n:].mean(0)) ** 2).sum(0)


if __name__ == "__main__":
    jerk, seen, more = transitions()
    print("transitions", len(jerk))
    print("R^2 per master joint from (obs_t, a_t, obs_t+1):    ", np.round(held_out_r2(seen, jerk), 3))
    print("R^2 per master joint adding obs_t-1's q and qd:     ", np.round(held_out_r2(more, jerk), 3))
