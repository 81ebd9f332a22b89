"""Copy a dualarm-train run into the package's shipped policies, for evaluation only.

    python tools/ship_policy.py RUN_DIR NAME --summary "what it is" [--command "how it was trained"]

Writes ``dualarm_env/assets/policies/NAME/``: ``model.zip`` (the run's final model with the
optimisers' state cleared: Adam's moments are only needed to go on training, and the cleared
state compresses to almost nothing, so the zip is about half the size; SB3 loads it as usual),
``vecnormalize.pkl``, ``config.yaml`` (the run's resolved config, the run folder's absolute
path made ``runs/<its parent's name>/<run>``) and ``eval_log.csv`` (the run's evaluations during
training), and ``RECORD.md`` (what, how, the evaluations table).
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

from dualarm_env.common.config import load_yaml
from dualarm_env.common.io import atomic_write_text
from dualarm_env.learning import loading as learned

ASSETS = learned.POLICY_DIR  # dualarm_env/assets/policies


def _clear_optimisers(model) -> None:
    for name in ("actor", "critic", "policy"):
        part = getattr(model, name, None)
        opt = getattr(part, "optimizer", None)
        if opt is not None:
            opt.state.clear()
    opt = getattr(model, "ent_coef_optimizer", None)
    if opt is not None:
        opt.state.clear()


def _eval_table(log: Path) -> str:
    rows = list(csv.DictReader(log.open()))
    lines = [
        "| timesteps | mean reward | success rate | mean episode length | wall time [s] |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['timesteps']} | {float(r['mean_reward']):.2f} | {float(r['success_rate']):.2f} | "
            f"{float(r['mean_ep_length']):.1f} | {float(r['time_s']):.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("name")
    ap.add_argument("--summary", required=True, help="one paragraph: what the policy is")
    ap.add_argument("--command", default="", help="the dualarm-train command that made it")
    ap.add_argument("--conditions", default="", help="the machine's load while it trained")
    args = ap.parse_args(argv)
    run = args.run_dir
    cfg = load_yaml(run / "config.yaml")
    loaded = learned.load_policy(run / "model.zip")
    out = ASSETS / args.name
    out.mkdir(parents=True, exist_ok=True)
    _clear_optimisers(loaded.model)
    loaded.model.save(out / "model.zip", exclude=["replay_buffer"])
    shutil.copy(run / "vecnormalize.pkl", out / "vecnormalize.pkl")
    parent = str(run.resolve().parent)  # the record names no path of the machine that trained it
    config_text = (run / "config.yaml").read_text().replace(parent, f"runs/{run.resolve().parent.name}")
    atomic_write_text(out / "config.yaml", config_text)
    shutil.copy(run / "eval" / "log.csv", out / "eval_log.csv")
    steps = learned.zip_timesteps(run / "model.zip")
    text = [
        f"# {args.name}",
        "",
        args.summary,
        "",
        f"* command: `{args.command}`" if args.command else "",
        f"* algorithm: {str(cfg.get('algo', '')).upper()}, seed {cfg.get('seed')}, {steps} timesteps",
        f"* env: `{cfg.get('env_id', 'DualArmCarry-v0')}`, env_kwargs {cfg.get('env_kwargs')}",
        f"* training conditions: {args.conditions}" if args.conditions else "",
        "* files: `model.zip` (SB3; the optimisers' state cleared: for evaluation, not for resuming), "
        f"`vecnormalize.pkl`, `config.yaml`, `eval_log.csv`; load with `dualarm_env.learning.loading.load_policy({args.name!r})`",
        "",
        "Evaluation during training (10 episodes on the eval env, seed + 10 000, deterministic; the "
        "shipped model is the final one):",
        "",
        _eval_table(run / "eval" / "log.csv"),
        "",
    ]
    atomic_write_text(out / "RECORD.md", "\n".join(line for line in text if line is not None))
    print(f"shipped {run} as {out} ({(out / 'model.zip').stat().st_size / 1e6:.2f} MB model.zip)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
