"""Constraint quality under random actions: does the projection hold the grasp?

Run: ``dualarm-constraint [--episodes 20] [--out results/constraint.md]`` (or ``python -m
dualarm_env.evaluation.constraint``). For each action mode, ``--episodes``
seeded episodes (reset seed i, uniform random actions from ``numpy.random.default_rng(1000 + i)``;
the same episodes as ``tests/test_env.py::test_constraint_holds_under_random_actions``) and
prints a Markdown table: episodes whose grasp broke, and over all steps before any break the
largest grasp error (hands' relative pose against its value at reset) and the largest weld
force and torque of either hand; for modes that break it, the median step of the break. ``results/constraint.md`` is this output.
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import git_commit, machine
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.params import ACTION_MODES


def mode_stats(mode: str, episodes: int) -> dict:
    env = gym.make("DualArmCarry-v0", action_mode=mode)
    broken = 0
    break_steps = []
    gp = gr = force = torque = 0.0
    for seed in range(episodes):
        env.reset(seed=seed)
        rng = np.random.default_rng(1000 + seed)
        for k in range(env.unwrapped.max_episode_steps):  # type: ignore[attr-defined]
            obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            if info["grasp_broken"]:
                broken += 1
                break_steps.append(k + 1)
                break
            gp, gr = max(gp, info["grasp_error_pos"]), max(gr, info["grasp_error_rot"])
            force, torque = max(force, *obs[OBS["grasp_force"]]), max(torque, *obs[OBS["grasp_torque"]])
            if term or trunc:
                break
    median = f"{np.median(break_steps):.0f}" if break_steps else "-"
    return dict(mode=mode, broken=broken, median=median, gp=gp, gr=gr, force=force, torque=torque)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(prog="dualarm-constraint", description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="episodes per action mode (default: 20)")
    ap.add_argument("--out", type=Path, default=None, help="also write the Markdown table to this file")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.out is not None:
        ensure_writable(args.out.parent, "--out")
    lines = [
        f"Measured {datetime.date.today().isoformat()} at commit {git_commit()} on {machine()}; "
        f"{args.episodes} episodes per mode.",
        "",
        "| action mode | grasp broken | median step of the break | max grasp error [mm] | max grasp error [deg] | max hand force [N] | max hand torque [N m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for mode in ACTION_MODES:
        s = mode_stats(mode, args.episodes)
        lines.append(
            f"| {mode} | {s['broken']} / {args.episodes} | {s['median']} | {1e3 * s['gp']:.2f} | {np.degrees(s['gr']):.2f} "
            f"| {s['force']:.1f} | {s['torque']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        atomic_write_text(args.out, text)
    return text


def cli(argv: list[str] | None = None) -> int:
    """Console entry point ``dualarm-constraint``."""
    return run_command(main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
