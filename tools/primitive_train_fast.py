"""The train-fast table of the movement-primitive route: per seed, the wall time to the first checkpoint
that reaches each target on the benchmark's 100 held-out episodes.

Reads each run's ``eval/log.csv`` (``time_s``: wall seconds since the trainer started, at every
evaluation; the checkpoints are written at the same timesteps) and the benchmark of its checkpoints,
``<checkpoints>/checkpoints_s<seed>/summary.csv`` (tools/primitive_study.sh makes both). Prints Markdown.

    python tools/primitive_train_fast.py --runs runs/primitive --checkpoints out/primitive --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _num(x: str) -> float | None:
    return float(x) if x not in ("", None) else None


def seed_row(run: Path, bench: Path, cartesian_time: float) -> dict:
    times = {int(r["timesteps"]): float(r["time_s"]) for r in _rows(run / "eval" / "log.csv")}
    points = []
    for r in _rows(bench / "summary.csv"):
        m = re.fullmatch(r"model_(\d+)_steps", r["policy"])
        if m is None:
            continue
        n = int(m.group(1))
        points.append(
            dict(
                steps=n,
                wall=times.get(n),
                successes=int(r["successes"]),
                episodes=int(r["episodes"]),
                time=_num(r["time_to_rest_median"]),
                ratio=_num(r["jerk_ratio_median"]),
            )
        )
    points.sort(key=lambda p: p["steps"])
    if not points:
        raise SystemExit(f"no checkpoint rows (model_<N>_steps) in {bench / 'summary.csv'}")

    def first(ok) -> dict | None:
        return next((p for p in points if ok(p)), None)

    at99 = first(lambda p: p["successes"] >= 0.99 * p["episodes"])
    every = first(
        lambda p: (
            p["successes"] >= 0.99 * p["episodes"]
            and p["ratio"] is not None
            and p["ratio"] <= 1.5
            and p["time"] is not None
            and p["time"] <= cartesian_time
        )
    )
    return dict(run=run.name, at99=at99, every=every, last=points[-1])


def _at(p: dict | None) -> str:
    if p is None:
        return "not reached"
    wall = "?" if p["wall"] is None else f"{p['wall']:.0f} s"
    return f"{p['steps']} carries, {wall}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, required=True, help="folder of the run folders prim_s<seed>")
    ap.add_argument("--checkpoints", type=Path, required=True, help="folder of checkpoints_s<seed>/summary.csv")
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument(
        "--cartesian-time", type=float, default=1.42, help="[s] the Cartesian quintic's median time to rest"
    )
    args = ap.parse_args(argv)
    rows = [
        seed_row(args.runs / f"prim_s{s}", args.checkpoints / f"checkpoints_s{s}", args.cartesian_time)
        for s in args.seeds
    ]
    print(
        "| run | first checkpoint >= 99% held-out | first also at jerk ratio <= 1.5 and time to rest "
        f"<= {args.cartesian_time} s | last checkpoint: success, time to rest [s], jerk ratio |"
    )
    print("|---|---|---|---|")
    for r in rows:
        last = r["last"]
        print(
            f"| {r['run']} | {_at(r['at99'])} | {_at(r['every'])} | {last['successes']}/{last['episodes']}, "
            f"{last['time']:.3g}, {last['ratio']:.3g} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
