"""The module names of the flat layout (before 0.2), kept as aliases of their new homes.

``import dualarm_env.policies``, ``from dualarm_env import learned``, ``python -m
dualarm_env.benchmark`` and old pickles or Minari datasets that name ``dualarm_env.env`` keep
working: a finder on ``sys.meta_path`` answers each old name with the module at its new home
(the same module object, so a patch of one is a patch of the other). ``python -m <old name>``
runs the new module's code with its own package, as ``python -m <new name>`` would.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys

#: old module name (under dualarm_env) -> its home now
MOVED: dict[str, str] = {
    "io": "common.io",
    "config": "common.config",
    "provenance": "common.provenance",
    "kinematics": "robot.kinematics",
    "model": "robot.model",
    "projection": "control.projection",
    "kernels": "control.kernels",
    "trajectory": "planning.trajectory",
    "env": "envs.carry.env",
    "tasks": "envs.carry.tasks",
    "layout": "envs.carry.layout",
    "params": "envs.carry.params",
    "env_checks": "envs.carry.checks",
    "residual": "envs.carry.residual",
    "policies": "envs.carry.scripted",
    "goal_env": "views.goal_env",
    "multiagent": "views.multiagent",
    "train": "learning.train",
    "train_config": "learning.config",
    "train_schema": "learning.schema",
    "learned": "learning.loading",
    "zoo": "learning.zoo",
    "imitation": "learning.imitation",
    "caps": "learning.algos.caps",
    "pink": "learning.algos.pink",
    "sbx_backend": "learning.algos.sbx",
    "benchmark": "evaluation.benchmark",
    "benchmark_episodes": "evaluation.episodes",
    "benchmark_report": "evaluation.report",
    "metrics": "common.metrics",
    "evaluation.metrics": "common.metrics",
    "robustness": "evaluation.robustness",
    "seed_stats": "evaluation.seed_stats",
    "video": "evaluation.video",
    "speed_benchmark": "evaluation.speed",
    "constraint_benchmark": "evaluation.constraint",
    "demos": "datasets.demos",
    "lerobot_format": "datasets.lerobot",
    "paper": "analysis.paper",
    "workspace": "analysis.workspace",
}
# ``dualarm_env.sweep`` is now the package of the sweep command: it re-exports the command's names.


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):
        return importlib.import_module(self.target)

    def exec_module(self, module) -> None:
        module.__spec__ = importlib.util.find_spec(self.target)  # the import system set the alias's

    def get_code(self, fullname):  # python -m <old name> (runpy)
        return importlib.util.find_spec(self.target).loader.get_code(self.target)


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        prefix, _, old = fullname.partition(".")
        if prefix != "dualarm_env" or old not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(f"dualarm_env.{MOVED[old]}"))


def install() -> None:
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
