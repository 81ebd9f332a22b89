"""Launcher of the trainer, for a clone: ``python train/train.py ...`` is ``dualarm-train ...``."""

from dualarm_env.learning.train import cli

raise SystemExit(cli())
