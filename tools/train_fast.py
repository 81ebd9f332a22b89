"""Wall time to the first evaluation at >= 99% success, per training run, from the runs' eval logs.

    python tools/train_fast.py runs/seeds/sac_residual_smooth_50k_s* ... --out results/smoothness/train_fast.md \
        --conditions "what else ran on the machine"

Reads each run folder's ``eval/log.csv`` (written by dualarm-train: timesteps, success_rate over
the evaluation's episodes, time_s since the start of training) and its ``config.yaml`` (the
algorithm and the evaluation schedule, reported per run), and reports, per run and per config
(runs named ``<config>_s<seed>``), the first evaluation whose success rate is >= 0.99 (with 10
evaluation episodes: all 10), its timesteps and wall time, and the final evaluation.
"""

from __future__ import annotations

import argparse
import csv
import re
import statistics
import sys
from pathlib import Path

from dualarm_env.common.config import load_yaml
from dualarm_env.common.io import atomic_write_text


def first_at(rows: list[dict], threshold: float) -> dict | None:
    return next((r for r in rows if float(r["success_rate"]) >= threshold), None)


def schedule(run: Path) -> tuple[str, str]:
    """The run's algorithm and its evaluations, "every <freq> steps x <episodes>", from config.yaml."""
    cfg = load_yaml(run / "config.yaml", "run config")
    ev = cfg["eval"]
    return str(cfg["algo"]), f"{int(ev['freq'])} x {int(ev['episodes'])}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--threshold", type=float, default=0.99)
    ap.add_argument("--conditions", default="", help="the machine's load while the runs trained")
    args = ap.parse_args(argv)
    lines = [
        "# Time to the first evaluation at >= 99% success",
        "",
        "Each run's evaluations during training (deterministic episodes on the eval env, seed + 10 000; "
        "'every' = the run's eval.freq [steps] x its eval.episodes, from its config.yaml); wall time since "
        f"training started, evaluations included. {args.conditions}",
        "",
        "| run | algo | evaluations every [steps x episodes] | first eval >= 99% [steps] | wall time to it [s] | "
        "best eval success | final eval success | total wall time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    by_config: dict[str, list[float | None]] = {}
    for run in sorted(args.runs):
        log = run / "eval" / "log.csv"
        for need in (log, run / "config.yaml"):
            if not need.is_file():
                print(f"error: {need} does not exist (not a dualarm-train run folder?)", file=sys.stderr)
                return 2
        algo, every = schedule(run)
        rows = list(csv.DictReader(log.open()))
        hit = first_at(rows, args.threshold)
        m = re.fullmatch(r"(.+)_s\d+", run.name)
        by_config.setdefault(m.group(1) if m else run.name, []).append(float(hit["time_s"]) if hit else None)
        lines.append(
            f"| {run.name} | {algo} | {every} | {hit['timesteps']} | {float(hit['time_s']):.0f} | "
            if hit
            else f"| {run.name} | {algo} | {every} | never | - | "
        )
        best = max(float(r["success_rate"]) for r in rows)
        lines[-1] += f"{best:.2f} | {float(rows[-1]['success_rate']):.2f} | {float(rows[-1]['time_s']):.0f} |"
    lines += ["", "| config | runs | reached | median wall time to it [s] |", "|---|---|---|---|"]
    for cfg, times in by_config.items():
        hits = [t for t in times if t is not None]
        med = f"{statistics.median(hits):.0f}" if hits else "-"
        lines.append(f"| {cfg} | {len(times)} | {len(hits)} | {med} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
