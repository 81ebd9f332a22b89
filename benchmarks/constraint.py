"""Constraint quality under random actions: does the projection hold the grasp?

Run: ``python benchmarks/constraint.py [--episodes 20]``. For each action mode, ``--episodes``
seeded episodes (reset seed i, uniform random actions from ``numpy.random.default_rng(1000 + i)``;
the same episodes as ``tests/test_env.py::test_constraint_holds_under_random_actions``) and
prints a Markdown table: episodes whose grasp broke, and over all steps before any break the
largest grasp error (hands' relative pose against its value at reset) and the largest weld
force and torque of either hand; for modes that break it, the median step of the break. README's constraint table is this output.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

import dualarm_env  # noqa: E402,F401
from dualarm_env.env import ACTION_MODES  # noqa: E402


def mode_stats(mode: str, episodes: int) -> dict:
    env = gym.make("DualArmCarry-v0", action_mode=mode)
    broken = 0
    break_steps = []
    gp = gr = force = torque = 0.0
    for seed in range(episodes):
        env.reset(seed=seed)
        rng = np.random.default_rng(1000 + seed)
        for k in range(env.spec.max_episode_steps):
            obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            if info["grasp_broken"]:
                broken += 1
                break_steps.append(k + 1)
                break
            gp, gr = max(gp, info["grasp_error_pos"]), max(gr, info["grasp_error_rot"])
            force, torque = max(force, *obs[44:46]), max(torque, *obs[46:48])
            if term or trunc:
                break
    median = f"{np.median(break_steps):.0f}" if break_steps else "-"
    return dict(mode=mode, broken=broken, median=median, gp=gp, gr=gr, force=force, torque=torque)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    lines = [
        "| action mode | grasp broken | median step of the break | max grasp error [mm] | max grasp error [deg] | max hand force [N] | max hand torque [N m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for mode in ACTION_MODES:
        s = mode_stats(mode, args.episodes)
        lines.append(
            f"| {mode} | {s['broken']} / {args.episodes} | {s['median']} | {1e3 * s['gp']:.2f} | {np.degrees(s['gr']):.2f} "
            f"| {s['force']:.1f} | {s['torque']:.2f} |"
        )
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
