"""Which task a benchmark-like command runs: ``--task`` names a task preset of ``DualArmCarry-v0``
(``default``, ``hard``) or a registered task of the suite (:data:`dualarm_env.envs.suite.TASK_SUITE`),
which brings its own env class, preset, payloads and horizon."""

from __future__ import annotations

import argparse

from dualarm_env.envs.carry.params import EnvParams
from dualarm_env.envs.carry.tasks import TASK_PRESETS
from dualarm_env.envs.suite import TASK_SUITE

__all__ = ["ENV_ID", "TASK_CHOICES", "add_task_argument", "bench_env_id", "task_kwargs"]

ENV_ID = "DualArmCarry-v0"
TASK_CHOICES = (*TASK_PRESETS, *TASK_SUITE)


def add_task_argument(ap: argparse.ArgumentParser) -> None:
    """The ``--task`` option (default ``default``)."""
    ap.add_argument(
        "--task",
        default="default",
        choices=TASK_CHOICES,
        metavar="TASK",
        help=f"a task preset of {ENV_ID} ({', '.join(TASK_PRESETS)}) or a registered task of the suite "
        f"({', '.join(TASK_SUITE)}) with its own preset, payloads and horizon (default: default)",
    )


def bench_env_id(opts: argparse.Namespace) -> str:
    """The registered id the benchmark runs: ``--task`` when it names a task of the suite, else ``DualArmCarry-v0``."""
    task = getattr(opts, "task", None)
    return task if task in TASK_SUITE else ENV_ID


def task_kwargs(opts: argparse.Namespace) -> dict:
    """The env arguments every policy of a run shares: the task preset and payload distribution of
    ``--task`` (a preset name of ``DualArmCarry-v0``, or a task of the suite, read from its registered preset)."""
    env_id = bench_env_id(opts)
    if env_id == opts.task:
        p = EnvParams.build(TASK_SUITE[env_id].config)
        task, mass, com = p.task, p.object_mass_range, p.com_offset_range
    else:
        d = EnvParams()
        task, mass, com = opts.task, d.object_mass_range, d.com_offset_range
    return {"task": task, "object_mass_range": tuple(mass), "com_offset_range": float(com)}
