"""Launcher of the benchmark, for a clone: ``python train/benchmark.py ...`` is ``dualarm-benchmark ...``."""

from dualarm_env.evaluation.benchmark import cli

raise SystemExit(cli())
