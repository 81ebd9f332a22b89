"""Why a detour primitive hits the obstacle task's post: the clearance its plan leaves, and the bar's.

For each run folder (a ``DualArmCarryPrimitive-v0`` training with ``carry_id=DualArmCarryObstacle-v0``
and ``detour=true``), runs the benchmark's held-out episodes (seeds 1 000 000 + i) of the primitive
as a per-step policy and measures, over the part of the carry where the bar's middle is above the
post (along x, within the post's half thickness plus the middle's half extent):

* the planned clearance: the least height [m] of the bar middle's bottom above the post's top along
  the primitive's reference path ``line(s) + plateau(s, w) d`` (before any tracking), and
* the simulated clearance: the same along the bar's simulated path (the bar's observed pose).

The bar middle's extent is :func:`dualarm_env.envs.obstacle.task.bar_extent`, as in the task's
table. Prints a Markdown table per run (collided and clear episodes apart).

    python tools/obstacle_clearance.py runs/suite_primitive/prim_obstacle_s0 [...] --episodes 100
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
from pathlib import Path

import numpy as np


def clearances(run: Path, episodes: int, seed_base: int) -> np.ndarray:
    """Per episode: success, collided, T [s], width, offset z [m], planned and simulated clearance [m]."""
    import gymnasium as gym
    import torch
    import yaml

    import dualarm_env  # noqa: F401  (registers the tasks)
    from dualarm_env.common.transforms import quat_to_mat
    from dualarm_env.envs.carry.layout import OBS
    from dualarm_env.envs.carry.primitive import primitive_policy
    from dualarm_env.envs.obstacle.task import POST_HALF, bar_extent
    from dualarm_env.learning.loading import load_policy
    from dualarm_env.planning.primitive import plateau
    from dualarm_env.planning.trajectory import PoseInterpolator

    torch.set_num_threads(1)
    kwargs = yaml.safe_load((run / "config.yaml").read_text()).get("env_kwargs_effective", {})
    if kwargs.get("carry_id") != "DualArmCarryObstacle-v0" or not kwargs.get("detour"):
        raise SystemExit(f"{run}: not a detour primitive of the obstacle task (env_kwargs {kwargs})")
    env = gym.make("DualArmCarryObstacle-v0", action_mode="object", max_episode_steps=500, disable_env_checker=True)
    prim_kw = {k: kwargs[k] for k in ("pose_gain", "t_min", "t_max", "detour", "detour_max") if k in kwargs}
    policy = primitive_policy(env, load_policy(run), **prim_kw)
    chosen: list = []
    choose = policy.choose
    policy.choose = lambda obs: chosen.append(choose(obs)) or chosen[-1]

    def over_post(pos, quat, top) -> float:
        ext = bar_extent(quat_to_mat(quat))
        return pos[2] - ext[2] - top[2] if abs(pos[0] - top[0]) < ext[0] + POST_HALF[0] else np.inf

    rows = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed_base + i)
        top = obs[-3:].copy()  # the task's last observation entries: the post's top centre [m]
        line = PoseInterpolator(
            obs[OBS["object_pos"]], obs[OBS["object_quat"]], obs[OBS["goal_pos"]], obs[OBS["goal_quat"]]
        )
        sim, done, info = np.inf, False, {}
        while not done:
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            sim = min(sim, over_post(obs[OBS["object_pos"]], obs[OBS["object_quat"]], top))
        prim = chosen[-1]
        planned = np.inf
        for s in np.linspace(0.0, 1.0, 2001):
            ref = line(float(s))
            planned = min(planned, over_post(ref.pos + plateau(float(s), prim.width)[0] * prim.offset, ref.quat, top))
        rows.append(
            [
                bool(info.get("is_success")),
                info.get("collision_count", 0) > 0,
                prim.T,
                prim.width,
                prim.offset[2],
                planned,
                sim,
            ]
        )
    env.close()
    return np.array(rows, dtype=float)


def table(name: str, a: np.ndarray) -> str:
    out = [
        f"### {name}: {int(a[:, 0].sum())}/{len(a)} carried, {int(a[:, 1].sum())} collided",
        "",
        "| episodes | n | median T [s] | median ramp width | median offset z [cm] | planned clearance [cm]: median (min) | simulated clearance [cm]: median (min) | planned clearance < 0 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, m in (("collided", a[:, 1] > 0), ("clear", a[:, 1] == 0)):
        if m.any():
            b = a[m]
            out.append(
                f"| {label} | {m.sum()} | {np.median(b[:, 2]):.2f} | {np.median(b[:, 3]):.2f} | {100 * np.median(b[:, 4]):.1f} | "
                f"{100 * np.median(b[:, 5]):.2f} ({100 * b[:, 5].min():.2f}) | {100 * np.median(b[:, 6]):.2f} ({100 * b[:, 6].min():.2f}) | "
                f"{int((b[:, 5] < 0).sum())} |"
            )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders of detour primitives on the obstacle task")
    ap.add_argument("--episodes", type=int, default=100, help="held-out episodes per run (default: 100)")
    ap.add_argument("--seed-base", type=int, default=1_000_000, help="episode i uses this + i (default: 1000000)")
    opts = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    print("# The detour primitive's clearance over the post (tools/obstacle_clearance.py)\n")
    command = " ".join(["python tools/obstacle_clearance.py", *map(str, opts.runs), f"--episodes {opts.episodes}"])
    print(f"Measured {datetime.date.today().isoformat()}: `{command}`.\n")
    print(
        f"Held-out episodes: seeds {opts.seed_base} + i, i < {opts.episodes}; clearance: the bar middle's "
        "bottom above the post's top where the middle is over the post, along the plan (the primitive's "
        "reference path) and along the simulated carry (until the contact that ends a collided episode). "
        "The middle's extent is the task table's box around the bar's middle, wider along the bar than "
        "the post, so a carry without contact can show a slightly negative clearance.\n"
    )
    for run in opts.runs:
        print(table(run.name, clearances(run, opts.episodes, opts.seed_base)))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
