"""Training throughput of SB3 levers, from short dualarm-train runs' TensorBoard ``time/fps``.

    for each lever: dualarm-train --algo sac --config sac_lowpass --seed 0 --total-timesteps 6000 \\
        --eval-freq 1000000 --run-dir runs/levers --run-name NAME --no-progress [LEVER FLAGS]
    python tools/lever_throughput.py runs/levers/base runs/levers/utd025 ... --out results/smoothness/levers.md \\
        --conditions "..."

SB3 logs ``time/fps`` = timesteps / seconds since ``learn()`` started, random warm-up steps
included. The learning phase's rate is taken between the first logged point after
``learning_starts`` and the last: ``(t_b - t_a) / (t_b / fps_b - t_a / fps_a)`` env steps per
second, gradient updates included. Throughput only: what a lever does to learning is not measured here.
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import yaml

from dualarm_env.common.io import atomic_write_text


def learning_rate_of(run: Path) -> tuple[float, int, dict]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = glob.glob(str(run / "tb" / "**" / "events*"), recursive=True)
    if not files:
        raise SystemExit(f"error: {run} has no TensorBoard events under tb/")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    hp = cfg["hyperparams"]
    ea = EventAccumulator(files[0])
    ea.Reload()
    pts = [(e.step, e.value) for e in ea.Scalars("time/fps") if e.step > hp["learning_starts"]]
    if len(pts) < 2:
        raise SystemExit(f"error: {run}: fewer than two time/fps points after learning_starts={hp['learning_starts']}")
    (ta, fa), (tb, fb) = pts[0], pts[-1]
    return (tb - ta) / (tb / fb - ta / fa), tb - ta, {**hp, "torch_threads": cfg.get("torch_threads")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--conditions", default="")
    args = ap.parse_args(argv)
    rows = [(run.name, *learning_rate_of(run)) for run in args.runs]
    base = rows[0][1]
    lines = [
        "# Training throughput of SB3 levers (from-scratch config)",
        "",
        __doc__.split("\n\n")[2].replace("\n", " ").strip(),
        "",
        args.conditions,
        "",
        "| run | train_freq | gradient_steps | net_arch | torch threads | env steps/s while learning | x first row | steps measured |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rate, n, hp in rows:
        net = (hp.get("policy_kwargs") or {}).get("net_arch")
        lines.append(
            f"| {name} | {hp['train_freq']} | {hp['gradient_steps']} | {net} | {hp['torch_threads']} | {rate:.0f} | "
            f"{rate / base:.2f} | {n} |"
        )
    atomic_write_text(args.out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
