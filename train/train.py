"""Launcher of the trainer, for a clone: ``python train/train.py ...`` is ``dualarm-train ...``."""

from dualarm_env.train import cli

raise SystemExit(cli())
