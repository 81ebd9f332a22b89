"""Sweeps of seeds, configs and hyperparameters: many ``dualarm-train`` runs on a Ray cluster, local by default.

(Over 600 lines for now: the command, the trial supervisor that lets a trainer save when Ray
kills its worker, and the results tables are in one file; they are to split into the three.)

Usage (after ``pip install dualarm-env[train,sweep]``; ``python -m dualarm_env.sweep.command`` works the same)::

    dualarm-sweep --configs sac,sac_lowpass --seeds 0-2                  # 2 configs x 3 seeds on this machine
    dualarm-sweep --sweep smoke                                          # the machinery in a minute or two
    dualarm-sweep --configs sac --seeds 0,1 --env-configs default,hard   # x env presets
    dualarm-sweep --configs sac --seeds 0,1 --space 'gamma=[0.98, 0.99]' --space 'tau=[0.005, 0.01]'  # a grid
    dualarm-sweep --sweep sac_search                                     # Optuna search (a shipped sweep file)
    dualarm-sweep --sweep my_sweep.yaml --address 10.0.0.1:6379 --out /shared/sweeps/s1   # on a cluster
    dualarm-sweep --resume out/sweeps/<name>                             # continue an interrupted sweep

Every trial is one ordinary training run: ``dualarm-train --algo A --config C --seed S [--env-config E]
[--hyperparams k=v ...] --run-dir <out>/runs --run-name <trial>``, so each run folder is exactly
what a single run writes (model.zip, config.yaml, eval/log.csv, ...; see :mod:`dualarm_env.learning.train`)
and each can be resumed, benchmarked (``dualarm-benchmark --policies <out>/runs/<trial>``) or
trained further by hand.

What a sweep trains (a sweep file, ``--sweep``: a shipped name from ``configs/sweeps/`` or a YAML
path, read with :func:`dualarm_env.common.config.load_yaml`; the command line overrides it; the keys are
the fields of :class:`SweepSpec`)::

    configs: [sac, sac_lowpass]     # training configs: shipped names or YAML paths
    seeds: 0-4                      # or [0, 1, 2]
    env_configs: [default, hard]    # env presets (optional; none: each config's own env_kwargs)
    search: grid                    # grid (every combination) or optuna (Ray Tune's OptunaSearch)
    space:                          # searched config keys (dotted keys nest, as --hyperparams)
      gamma: [0.98, 0.99]                      # a list: grid values / Optuna's categorical choice
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}   # optuna only: uniform, loguniform,
      batch_size: {randint: [64, 513]}         # randint, lograndint (upper bound excluded, as in Tune)
    num_samples: 16                 # optuna: points to train
    metric: mean_reward             # or success_rate: the final evaluation's, maximised
    hyperparams: [learning_starts=1000]   # fixed for every trial (--hyperparams)
    total_timesteps: 50000          # else each config's n_timesteps
    eval_freq: 10000                # --eval-freq, --eval-episodes, --checkpoint-freq of every trial
    benchmark_episodes: 100         # > 0: dualarm-benchmark of each final model on held-out episodes

A grid trains configs x env presets x space x seeds. A search trains ``num_samples`` points drawn by
Optuna (TPE, seeded with ``search_seed``) from configs x env presets x space, each at one seed
(a search takes one seed; confirm its best with a seed grid: ``dualarm-sweep --configs
<out>/<algo>_best.yaml --seeds 0-4``). A trial is named by what it trains,
``<config>[__<env preset>][__h<hash of its hyperparameters>]__s<seed>``, so the same point is the
same run folder however often it is scheduled. Everything is validated before Ray starts: each
trial's trainer arguments go through the trainer's own parser and config resolution, so a bad key
or value fails at once, naming it.

Where it runs. Without ``--address`` the sweep starts Ray on this machine (``ray.init(address=
"local")``, no dashboard, every socket on 127.0.0.1: Ray's local-only mode,
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``) with ``--num-cpus`` (default: all cores) and runs
``num_cpus / cpus_per_trial`` trials side by side (``--cpus-per-trial``, default 1: one trial per
core; give 2 for configs with two subprocess envs). ``--address HOST:PORT`` joins a running
cluster instead::

    ray start --head --port 6379 --num-cpus 8          # on the head machine
    ray start --address HEAD_IP:6379 --num-cpus 8      # on every other machine
    dualarm-sweep --address HEAD_IP:6379 --out /shared/sweeps/s1 ...   # on the head
    ray stop                                           # afterwards, on every machine

(A one-machine cluster that only listens on 127.0.0.1: ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray
start --head --node-ip-address 127.0.0.1 ...``; ``--address 127.0.0.1:6379``.) Every machine needs
this package installed in the same Python, and ``--out`` must be a folder that every machine sees
at the same path (NFS or similar): the trials write their run folders and records there, the
driver reads them back from there, and Ray Tune keeps its experiment state there
(``storage_path``); nothing is copied between machines. On one machine any local folder works.
Trials print nothing to the driver; each trial's output is in ``trials/<trial>.log``.

Fault tolerance. A trial runs the trainer as a separate process (a new interpreter: the trainer's
Ctrl-C handling needs a main thread, which a Ray trial's thread is not) under a small supervisor in
a session of its own (when Ray stops a worker it kills the worker's children and process group),
and holds a lock on the trial meanwhile. If the trial's Ray worker dies, or Ray kills the
supervisor, the trainer is told within 0.2 s and stops as on Ctrl-C: it saves model.zip, the
replay buffer and the VecNormalize statistics into the run folder and exits. Ray Tune retries the
trial (``--max-failures``, default 2); the retry waits for the lock (the old trainer still saving),
finds the run folder with a model or checkpoint and continues it with ``dualarm-train --resume``
(a run folder stopped before its first save starts afresh). A finished trial is recorded
(``trials/<trial>.json``, state done) and never trained again: run again, it reports its results
and returns. Ctrl-C stops the sweep (Ray Tune saves its state, the running trainers save their
models); ``dualarm-sweep --resume <out>`` continues it with ``Tuner.restore``: finished trials are
kept, unfinished and failed ones continue from their run folders. If the machine itself dies, a
trial continues from its last checkpoint (``checkpoint_freq``) instead. The trainer evaluates
every ``eval_freq`` steps counted from where it (re)started, so a resumed run's last evaluation
may lie before its final step; the tables give both (timesteps, eval at).

Sweep folder (``--out``, default ``out/sweeps/<name>`` in the working directory)::

    sweep.yaml          the sweep as resolved (what --resume reads), command, versions
    runs/<trial>/       each trial's run folder, as dualarm-train writes it
    trials/<trial>.json state, attempts, host, process ids of the trial's Ray worker and supervisor
    trials/<trial>.log  the trainer's (and benchmark's) output, every attempt
    benchmark/<trial>/  dualarm-benchmark of the final model (with benchmark_episodes > 0)
    tune/               Ray Tune's experiment state (Tuner.restore reads it)
    results.md          the results table (also printed), per config and per trial
    summary.csv         per config: mean, std over seeds of the final evaluation (and benchmark)
    trials.csv          per trial: state, attempts, resumes, final evaluation, run folder
    <algo>_best.yaml    the best config as a training config: dualarm-train --algo <algo> --config it

Statistics (per config, over its finished seeds): mean and sample standard deviation (ddof 1,
undefined for one seed) of each seed's final evaluation (the last row of ``eval/log.csv``:
``eval_episodes`` deterministic episodes on the eval env), and the pooled success: all seeds'
final-evaluation successes over their episodes with the 95% Wilson interval
(:func:`dualarm_env.evaluation.report.wilson_interval`); with ``benchmark_episodes``, the same for
each seed's benchmark summary (held-out episodes: success, return, time to success, RMS joint
jerk). Configs are ranked by the mean of ``metric``; the best one's run config (the config file with
the sweep's overrides and its searched values, its env presets merged into ``env_kwargs``) becomes
``<algo>_best.yaml``, which the trainer's loader reads back unchanged.

Progress: a line whenever it changes (and once a minute): trials done, running, pending, failed
(and retried), and the best ``metric`` so far with its trial, steps and success rate.

In-process use: :func:`main` (``argv`` list; returns a dict with the output files, the trial and
config rows, the best config and the trial counts); :func:`cli` is the ``dualarm-sweep`` command
(exit code 0 done, 1 bad input, 3 a trial failed after its retries, 130 interrupted). Ray and
Optuna are imported only when a sweep runs (the ``sweep`` extra); the spec, the trial names and the
results tables work without them.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import datetime as _dt
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dualarm_env.common.cli import run_command
from dualarm_env.common.config import CONFIG_DIR, load_yaml, parse_yaml, resolve
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import versions
from dualarm_env.evaluation.report import git_commit, machine, mean_std, wilson_interval, write_csv
from dualarm_env.exceptions import ConfigError, DualArmError

__all__ = [
    "DEFAULT_OUT",
    "SEARCHES",
    "SweepSpec",
    "TrialPoint",
    "cli",
    "collect",
    "load_spec",
    "main",
    "summarize_configs",
    "trial_points",
    "write_best_config",
    "write_results",
]

PROG = "dualarm-sweep"
DEFAULT_OUT = Path("out") / "sweeps"  # relative to the working directory (git ignores /out/ in a clone)
SWEEP_DIR = CONFIG_DIR / "sweeps"
SEARCHES = ("grid", "optuna")
METRICS = ("mean_reward", "success_rate")
ALGO_NAMES = ("sac", "td3", "ppo", "caps", "sbx_sac")  # the trainer's (train_schema.ALGOS), without importing SB3 here
#: Distributions a search space may name (Ray Tune's; ``randint``/``lograndint`` exclude the upper bound).
DISTRIBUTIONS = ("uniform", "loguniform", "randint", "lograndint", "choice")
#: Trainer flags the sweep sets itself (train_args may not).
SWEEP_OWNED_FLAGS = (
    "--algo",
    "--config",
    "--seed",
    "--env-config",
    "--run-dir",
    "--run-name",
    "--resume",
    "--total-timesteps",
    "--eval-freq",
    "--eval-episodes",
    "--checkpoint-freq",
    "--hyperparams",
)
#: What ``--resume`` may change; the rest is fixed by sweep.yaml (and Ray Tune's saved state).
RESUME_FLAGS = ("resume", "address", "num_cpus")
POLL_S = 0.5  # how often a trial reads its eval log
WATCH_S = 0.2  # how often a trial's supervisor and trainer check that their parent is alive
_CHILD = "from dualarm_env.sweep.command import _child_main; raise SystemExit(_child_main())"
# The process between a trial's Ray worker and its trainer. When Ray stops a worker it SIGKILLs the
# worker's children and its process group, so the trainer is a grandchild, in a session of its own.
# Standard library only (it starts in milliseconds): it ignores Ctrl-C, hands the trial's lock on,
# asks the trainer to stop (SIGINT: it saves, as on Ctrl-C) when the worker dies, and exits with the
# trainer's code (128 + signal if the trainer was killed).
_SUPERVISOR = """
import os, signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])  # Ray's thread blocked it; the trainer inherits the mask
worker = int(sys.argv[1])
os.environ["DUALARM_SWEEP_SUPERVISOR"] = str(os.getpid())
child = subprocess.Popen(sys.argv[2:], close_fds=False)
while child.poll() is None:
    if worker and os.getppid() != worker:
        child.send_signal(signal.SIGINT)
        worker = 0
    time.sleep(0.2)  # WATCH_S
sys.exit(child.returncode if child.returncode >= 0 else 128 - child.returncode)
"""
_LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray takes 127.0.0.1 as the node address


# ---------------------------------------------------------------------------------------------
# The sweep: one typed structure (defaults < sweep file < command line)
# ---------------------------------------------------------------------------------------------
def _f(default: Any = None, help: str = "", factory: Callable[[], Any] | None = None) -> Any:
    meta = {"help": help}
    return field(default_factory=factory, metadata=meta) if factory else field(default=default, metadata=meta)


@dataclass
class SweepSpec:
    """What a sweep trains and how its trials run; the keys of a sweep file."""

    configs: list[str] = _f(
        help="training configs: shipped names or YAML paths (default: sac)", factory=lambda: ["sac"]
    )
    algo: str | None = _f(
        None, "sac, td3, ppo, caps or sbx_sac for every config (default: the config name's first word)"
    )
    seeds: list[int] = _f(help="seeds: 0-4 or 0,1,2 (default: 0)", factory=lambda: [0])
    env_configs: list[str] = _f(help="env presets crossed with the configs (default: none)", factory=list)
    search: str = _f("grid", "grid (every combination) or optuna (Ray Tune's OptunaSearch)")
    space: dict[str, Any] = _f(help="a searched config key: KEY=[values] or KEY={loguniform: [lo, hi]}", factory=dict)
    num_samples: int | None = _f(None, "optuna: points to train (default 8)")
    search_seed: int = _f(0, "optuna: seed of the sampler")
    metric: str = _f("mean_reward", "mean_reward or success_rate of the final evaluation, maximised")
    hyperparams: list[str] = _f(help="a KEY=VALUE config override for every trial", factory=list)
    total_timesteps: int | None = _f(None, "training timesteps of every trial (default: each config's n_timesteps)")
    eval_freq: int = _f(10_000, "evaluate every N training timesteps (at least once per trial)")
    eval_episodes: int = _f(10, "episodes per evaluation")
    checkpoint_freq: int = _f(50_000, "checkpoint every N training timesteps (0: only the final save)")
    train_args: list[str] = _f(
        help="more dualarm-train flags for every trial, e.g. --train-args='--n-envs 2'", factory=list
    )
    benchmark_episodes: int = _f(0, "> 0: benchmark each final model on this many held-out episodes")
    cpus_per_trial: float = _f(1.0, "CPUs Ray reserves per trial (default 1: one trial per core)")
    max_failures: int = _f(2, "retries of a trial whose worker or trainer dies")

    def __post_init__(self) -> None:
        self.configs = _str_list(self.configs, "configs")
        if not self.configs:
            raise ConfigError("configs is empty: expected at least one training config")
        self.seeds = _seed_list(self.seeds)
        self.env_configs = _str_list(self.env_configs, "env_configs")
        self.hyperparams = _str_list(self.hyperparams, "hyperparams")
        if isinstance(self.train_args, str):
            self.train_args = shlex.split(self.train_args)
        self.train_args = _str_list(self.train_args, "train_args")
        self.space = _check_space(self.space or {}, self.search)
        self._check_scalars()
        fixed = {kv.partition("=")[0].strip() for kv in self.hyperparams}
        both = sorted(fixed & set(self.space))
        if both:
            raise ConfigError(f"{both}: both fixed (hyperparams) and searched (space); keep one")
        owned = sorted({a.split("=")[0] for a in self.train_args} & set(SWEEP_OWNED_FLAGS))
        if owned:
            raise ConfigError(f"train_args {owned}: set by the sweep itself; use the sweep's own keys")

    def _check_scalars(self) -> None:
        if self.search not in SEARCHES:
            raise ConfigError(f"search={self.search!r} is invalid: expected one of {list(SEARCHES)}")
        if self.metric not in METRICS:
            raise ConfigError(f"metric={self.metric!r} is invalid: expected one of {list(METRICS)}")
        if self.search == "grid" and self.num_samples is not None:
            raise ConfigError("num_samples is for search: optuna; a grid trains every combination once")
        if self.search == "optuna" and self.num_samples is None:
            self.num_samples = 8
        ints = {"search_seed": 0, "eval_freq": 1, "eval_episodes": 1, "checkpoint_freq": 0}
        ints.update({"num_samples": 1} if self.num_samples is not None else {})
        ints.update(benchmark_episodes=0, max_failures=0)
        for name, lo in ints.items():
            setattr(self, name, _as_int(name, getattr(self, name), lo))
        if self.total_timesteps is not None:
            self.total_timesteps = _as_int("total_timesteps", self.total_timesteps, 1)
        c = self.cpus_per_trial
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) or c <= 0:
            raise ConfigError(f"cpus_per_trial={c!r} is invalid: expected a number > 0")
        self.cpus_per_trial = float(c)
        if self.search == "optuna" and len(self.seeds) != 1:
            raise ConfigError(
                f"seeds={self.seeds}: a search trains each point at one seed; give one, and confirm the best "
                f"config with a seed grid afterwards ({PROG} --configs <out>/<algo>_best.yaml --seeds 0-4)"
            )
        if self.algo is not None and self.algo not in ALGO_NAMES:
            raise ConfigError(f"algo={self.algo!r} is invalid: expected one of {', '.join(ALGO_NAMES)}")

    def algo_of(self, config: str) -> str:
        """The algorithm a config trains: ``algo`` if given, else the config name's first word (sac_lowpass: sac)."""
        if self.algo is not None:
            return self.algo
        word = Path(config).stem.split("_")[0].lower()
        if word not in ALGO_NAMES:
            raise ConfigError(
                f"cannot tell the algorithm of config {config!r} from its name: give algo (--algo {'|'.join(ALGO_NAMES)})"
            )
        return word


SPEC_FIELDS = tuple(f.name for f in dataclasses.fields(SweepSpec))


def _as_int(name: str, x: Any, lo: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < lo:
        raise ConfigError(f"{name}={x!r} is invalid: expected an int >= {lo}")
    return x


def _str_list(x: Any, name: str) -> list[str]:
    if x is None:
        return []
    if isinstance(x, str):
        x = [s.strip() for s in x.split(",") if s.strip()]
    if not isinstance(x, list) or not all(isinstance(s, (str, int, float)) for s in x):
        raise ConfigError(f"{name}={x!r} is invalid: expected a list of names (or a comma-separated string)")
    return [str(s) for s in x]


def _seed_list(x: Any) -> list[int]:
    """Seeds from ``[0, 1]``, ``"0,1,5"`` or ``"0-4"`` (both ends included)."""
    items = x if isinstance(x, list) else [x]
    seeds: list[int] = []
    for item in items:
        for part in str(item).split(","):
            part = part.strip()
            m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
            if m and int(m.group(1)) <= int(m.group(2)):
                seeds += range(int(m.group(1)), int(m.group(2)) + 1)
            elif re.fullmatch(r"\d+", part):
                seeds.append(int(part))
            else:
                raise ConfigError(f"seeds {x!r} is invalid: expected ints >= 0, e.g. [0, 1], '0,1,5' or '0-4'")
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds {x!r} is invalid: expected at least one seed, none twice")
    return seeds


def _check_space(space: Any, search: str) -> dict[str, Any]:
    """A search space: KEY -> list of values, or KEY -> {distribution: [args]} (optuna only)."""
    if not isinstance(space, dict):
        raise ConfigError(f"space={space!r} is invalid: expected a mapping of config key to values")
    out: dict[str, Any] = {}
    for key, spec in space.items():
        what = f"space {key!r}"
        if isinstance(spec, list):
            spec = {"choice": spec}
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS):
            raise ConfigError(
                f"{what}: expected a list of values or one of {{{': [...], '.join(DISTRIBUTIONS)}: [...]}}"
            )
        ((kind, args),) = spec.items()
        if kind == "choice":
            if not isinstance(args, list) or not args:
                raise ConfigError(f"{what}: expected a non-empty list of values")
            out[str(key)] = {"choice": [json.dumps(v) for v in args]}  # the text --hyperparams gets
            continue
        if search == "grid":
            raise ConfigError(f"{what}: {kind} needs search: optuna; a grid takes a list of values")
        numbers = isinstance(args, list) and len(args) == 2 and all(_is_num(a) for a in args)
        if not numbers or not args[0] < args[1]:
            raise ConfigError(f"{what}: {kind} expects [low, high] with low < high, got {args!r}")
        if kind in ("randint", "lograndint") and not all(isinstance(a, int) for a in args):
            raise ConfigError(f"{what}: {kind} expects two ints, got {args!r}")
        if kind.startswith("log") and args[0] <= 0:
            raise ConfigError(f"{what}: {kind} expects low > 0, got {args!r}")
        out[str(key)] = {kind: list(args)}
    return out


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def load_spec(sweep: str | None = None, overrides: dict[str, Any] | None = None) -> SweepSpec:
    """A sweep file (a shipped name or a path; None: defaults only) with ``overrides`` on top, validated."""
    data: dict[str, Any] = {}
    if sweep is not None:
        path = _resolve_sweep(sweep)
        loaded = load_yaml(path, "sweep file") or {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"sweep file {str(path)!r} must be a mapping of {', '.join(SPEC_FIELDS)}")
        data.update(loaded)
    data.update(overrides or {})
    unknown = sorted(set(data) - set(SPEC_FIELDS))
    if unknown:
        raise ConfigError(f"unknown sweep key(s) {unknown}; allowed: {list(SPEC_FIELDS)}")
    try:
        return SweepSpec(**data)
    except TypeError as exc:  # a wrong type reaching a list helper
        raise ConfigError(f"sweep: {exc}") from exc


def _resolve_sweep(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = SWEEP_DIR / f"{path.name.removesuffix('.yaml')}.yaml"
    if "/" not in name_or_path and shipped.is_file():
        return shipped
    names = sorted(p.stem for p in SWEEP_DIR.glob("*.yaml"))
    raise ConfigError(f"sweep file {name_or_path!r} is neither an existing file nor a shipped name; shipped: {names}")


# ---------------------------------------------------------------------------------------------
# Trials: what each trains, its name, its trainer command
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialPoint:
    """One trial: a config, an env preset (or none), searched values (config key -> YAML text) and a seed."""

    config: str
    env_config: str | None
    seed: int
    hp: tuple[tuple[str, str], ...] = ()

    @classmethod
    def from_tune(cls, config: dict) -> TrialPoint:
        """From a Ray Tune trial config (``{"config", "env_config", "seed", "hp": {key: value}}``)."""
        hp = config.get("hp") or {}
        text = {k: v if isinstance(v, str) else json.dumps(v) for k, v in hp.items()}
        return cls(config["config"], config.get("env_config"), int(config["seed"]), tuple(sorted(text.items())))

    @property
    def group(self) -> str:
        """The config this trial is a seed of: the trial name without its seed."""
        parts = [_slug(Path(self.config).stem)]
        if self.env_config:
            parts.append(_slug(Path(self.env_config).stem))
        if self.hp:
            parts.append("h" + hashlib.sha1(json.dumps(self.hp).encode()).hexdigest()[:8])
        return "__".join(parts)

    @property
    def key(self) -> str:
        """The trial's name: its run folder, record and log file are named after it."""
        return f"{self.group}__s{self.seed}"

    def record(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "group": self.group,
            "config": self.config,
            "env_config": self.env_config,
            "seed": self.seed,
            "hyperparameters": dict(self.hp),
        }


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", s).strip("-") or "x"


@dataclass(frozen=True)
class TrialSettings:
    """What every trial of a sweep shares (given to the trial function with ``tune.with_parameters``)."""

    out: str
    algos: dict[str, str]  # config (as the trials get it) -> algorithm, in the sweep's order
    hyperparams: tuple[str, ...]
    train_args: tuple[str, ...]
    total_timesteps: int | None
    eval_freq: int
    eval_episodes: int
    checkpoint_freq: int
    benchmark_episodes: int
    cpus_per_trial: float

    def trainer_argv(self, point: TrialPoint, run_dir: str | None = None) -> list[str]:
        """The ``dualarm-train`` arguments of a fresh run of ``point``."""
        argv = ["--algo", self.algos[point.config], "--config", point.config, "--seed", str(point.seed)]
        argv += ["--run-dir", run_dir or str(Path(self.out) / "runs"), "--run-name", point.key, "--no-progress"]
        argv += ["--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes)]
        argv += ["--checkpoint-freq", str(self.checkpoint_freq)]
        if point.env_config:
            argv += ["--env-config", point.env_config]
        if self.total_timesteps is not None:
            argv += ["--total-timesteps", str(self.total_timesteps)]
        for kv in (*self.hyperparams, *(f"{k}={v}" for k, v in point.hp)):
            argv += ["--hyperparams", kv]
        return argv + list(self.train_args)


def _as_given(arg: str, kind: str) -> str:
    """A config argument as the trials get it: a shipped name stays a name, a file becomes absolute."""
    path = resolve(arg, kind)  # type: ignore[arg-type]
    return arg if Path(arg) != path else str(path.resolve())


def settings_for(spec: SweepSpec, out: Path) -> TrialSettings:
    configs = [_as_given(c, "train") for c in spec.configs]
    stems = [Path(c).stem for c in configs]
    if len(set(stems)) != len(stems):
        raise ConfigError(f"configs {spec.configs}: two have the same name; trials are named after it")
    return TrialSettings(
        out=str(out.resolve()),
        algos={c: spec.algo_of(c) for c in configs},
        hyperparams=tuple(spec.hyperparams),
        train_args=tuple(spec.train_args),
        total_timesteps=spec.total_timesteps,
        eval_freq=spec.eval_freq,
        eval_episodes=spec.eval_episodes,
        checkpoint_freq=spec.checkpoint_freq,
        benchmark_episodes=spec.benchmark_episodes,
        cpus_per_trial=spec.cpus_per_trial,
    )


def _env_configs(spec: SweepSpec) -> list[str | None]:
    return [_as_given(e, "env") for e in spec.env_configs] or [None]


def trial_points(spec: SweepSpec, settings: TrialSettings) -> list[TrialPoint]:
    """A grid's trials (configs x env presets x space x seeds), in order; a search's are drawn as it runs."""
    if spec.search != "grid":
        raise ConfigError("a search's trials are drawn by Optuna while it runs")
    keys = list(spec.space)
    points = []
    for config, env, values, seed in itertools.product(
        list(settings.algos),
        _env_configs(spec),
        itertools.product(*(spec.space[k]["choice"] for k in keys)),
        spec.seeds,
    ):
        points.append(TrialPoint(config, env, seed, tuple(sorted(zip(keys, values)))))
    return points


def _n_trials(spec: SweepSpec, settings: TrialSettings) -> int:
    return int(spec.num_samples or 0) if spec.search == "optuna" else len(trial_points(spec, settings))


def _check_points(spec: SweepSpec, settings: TrialSettings) -> None:
    """Run each distinct trial's arguments through the trainer's parser and config resolution (no env built)."""
    from dualarm_env.learning.config import parse_args, resolve_config

    points: list[TrialPoint]
    if spec.search == "grid":
        points = list({p.group: p for p in trial_points(spec, settings)}.values())
    else:  # each config x env preset at the low and at the high end of every searched range
        ends = []
        for end in (0, -1):
            hp = {k: _domain_end(s, end) for k, s in spec.space.items()}
            ends.append(tuple(sorted(hp.items())))
        points = [
            TrialPoint(c, e, spec.seeds[0], hp) for c in settings.algos for e in _env_configs(spec) for hp in ends
        ]
    for p in points:
        argv = settings.trainer_argv(p, run_dir=str(Path(settings.out) / "runs"))
        try:
            cfg = resolve_config(parse_args(argv), "validation")
        except SystemExit as exc:  # argparse's usage errors
            raise ConfigError(f"trial {p.key}: dualarm-train rejects {shlex.join(argv)}") from exc
        except ConfigError as exc:
            raise ConfigError(f"trial {p.key}: {exc}") from None
        if spec.eval_freq > cfg["n_timesteps"]:
            raise ConfigError(
                f"trial {p.key}: eval_freq={spec.eval_freq} > its {cfg['n_timesteps']} timesteps: every trial needs "
                "at least one evaluation (its results are the last one)"
            )


def _domain_end(spec: dict[str, Any], end: int) -> str:
    ((kind, args),) = spec.items()
    if kind == "choice":
        return args[end]
    value = args[end] - (1 if end == -1 and kind.endswith("randint") else 0)
    return json.dumps(value)


# ---------------------------------------------------------------------------------------------
# Worker side: one trial = the trainer in a child process, watched, reported, resumable
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialPaths:
    out: Path
    key: str

    @property
    def run(self) -> Path:
        return self.out / "runs" / self.key

    @property
    def record(self) -> Path:
        return self.out / "trials" / f"{self.key}.json"

    @property
    def log(self) -> Path:
        return self.out / "trials" / f"{self.key}.log"

    @property
    def lock(self) -> Path:
        return self.out / "trials" / f"{self.key}.lock"

    @property
    def benchmark(self) -> Path:
        return self.out / "benchmark" / self.key


def read_record(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_record(path: Path, record: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(record, indent=1, sort_keys=True) + "\n")


def _now() -> str:
    return _dt.datetime.now().isoformat(timespec="seconds")


def _trial(config: dict, settings: TrialSettings) -> None:
    """Ray Tune's trial function: train (or resume, or skip if finished), benchmark, report."""
    from ray import tune

    point = TrialPoint.from_tune(config)
    paths = TrialPaths(Path(settings.out), point.key)
    paths.record.parent.mkdir(parents=True, exist_ok=True)
    with _trial_lock(paths.lock) as lock_fd:  # a previous attempt's trainer may still be saving
        record = dict(read_record(paths.record), **point.record())
        report = _Reporter(paths, point, tune.report)
        if not (record.get("trained") and (paths.run / "model.zip").is_file()):
            record["attempts"] = record.get("attempts", 0) + 1
            argv = _resume_or_fresh(settings, point, paths)
            _run_child(record, paths, "train", argv, lock_fd, report)
            record.update(trained=True, benchmarked=False)
        report.rows()
        if settings.benchmark_episodes and not record.get("benchmarked"):
            argv = ["--policies", str(paths.run), "--episodes", str(settings.benchmark_episodes)]
            argv += ["--workers", str(max(1, int(settings.cpus_per_trial))), "--out", str(paths.benchmark)]
            _run_child(record, paths, "benchmark", [*argv, "--no-plots"], lock_fd, report)
            record["benchmarked"] = True
        if record.get("state") != "done":
            record.update(state="done", finished=_now())
            _write_record(paths.record, record)
        report.final()


def _wait_for_trainers(out: Path, timeout: float = 300.0) -> None:
    """After Ctrl-C: wait until the trainers of stopped trials have saved and exited (their locks free)."""
    import fcntl

    busy = [
        p for p in sorted((out / "trials").glob("*.lock")) if read_record(p.with_suffix(".json")).get("state") != "done"
    ]
    deadline, said = time.time() + timeout, False
    for path in busy:
        with open(path, "a+") as f:
            while True:
                try:
                    fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    fcntl.flock(f.fileno(), fcntl.LOCK_UN)
                    break
                except BlockingIOError:
                    if time.time() > deadline:
                        print(f"warning: {path.stem}'s trainer is still running after {timeout:.0f} s", file=sys.stderr)
                        break
                    if not said:
                        print("Waiting for the stopped trials' trainers to save ...", flush=True)
                        said = True
                    time.sleep(0.5)


@contextlib.contextmanager
def _trial_lock(path: Path) -> Iterator[int]:
    """An exclusive lock on a trial, held by the trial and passed to its trainer, so that a retry
    waits until the trainer of a dead worker has saved and exited (flock: released when both are gone)."""
    import fcntl

    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield f.fileno()
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _resume_or_fresh(settings: TrialSettings, point: TrialPoint, paths: TrialPaths) -> list[str]:
    """``--resume`` if the run folder holds a model or checkpoint, else a fresh run (a model-less folder removed)."""
    run = paths.run
    has_model = (run / "model.zip").is_file() or any((run / "checkpoints").glob("*_steps.zip"))
    if (run / "config.yaml").is_file() and has_model:
        return ["--resume", str(run), "--no-progress"]
    if run.exists():
        shutil.rmtree(run)  # stopped before its first save: nothing to continue
    return settings.trainer_argv(point)


def _run_child(record: dict, paths: TrialPaths, kind: str, argv: list[str], lock_fd: int, report: _Reporter) -> None:
    """Run ``dualarm-train``/``dualarm-benchmark`` in a child process until it exits; raise if it failed."""
    record.update(
        state="running",
        host=socket.gethostname(),
        worker_pid=os.getpid(),
        started=_now(),
        step=kind,
        log=str(paths.log),
    )
    with open(paths.log, "ab") as log:
        log.write(f"\n=== {_now()} {kind}, attempt {record.get('attempts')} on {record['host']}: {argv}\n".encode())
        log.flush()
        proc = subprocess.Popen(
            [sys.executable, "-c", _SUPERVISOR, str(os.getpid()), sys.executable, "-c", _CHILD, kind, *argv],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=paths.out,
            pass_fds=(lock_fd,),
            start_new_session=True,  # raylet kills the worker's process group: not this one
        )
    record["supervisor_pid"] = proc.pid  # the trainer (benchmark) is its child
    _write_record(paths.record, record)
    t0 = time.time()
    try:
        while proc.poll() is None:
            report.rows()
            time.sleep(POLL_S)
    except BaseException:  # the trial is being stopped: let the trainer save, as on Ctrl-C
        record["state"] = "stopped"
        _write_record(paths.record, record)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=300)
        except subprocess.TimeoutExpired:
            proc.kill()
        raise
    record["wall_s"] = round(record.get("wall_s", 0.0) + time.time() - t0, 1)
    record["returncode"] = proc.returncode
    if proc.returncode != 0:
        record["state"] = "failed"
        _write_record(paths.record, record)
        raise RuntimeError(f"{PROG}: {kind} of trial {paths.key} exited with {proc.returncode}; see {paths.log}")
    _write_record(paths.record, record)


def _child_main() -> int:
    """A trial's trainer (or benchmark) process: stops as on Ctrl-C if its supervisor is killed."""
    parent = int(os.environ.pop("DUALARM_SWEEP_SUPERVISOR", os.getppid()))
    signal.signal(signal.SIGINT, signal.default_int_handler)  # the supervisor ignores it
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])  # a Ray worker's thread blocks it
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    kind, *argv = sys.argv[1:]
    if kind == "train":
        from dualarm_env.learning.train import cli
    else:
        from dualarm_env.evaluation.benchmark import cli
    return cli(argv)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_S)
    os.kill(os.getpid(), signal.SIGINT)  # the trainer saves model, buffer and statistics, then exits


class _Reporter:
    """Reports each new row of a run's eval/log.csv to Ray Tune (and the benchmark's summary at the end)."""

    def __init__(self, paths: TrialPaths, point: TrialPoint, report: Callable[[dict], None]):
        self.paths, self.point, self.report = paths, point, report
        self.n = 0
        self.last: dict[str, Any] | None = None

    def rows(self) -> None:
        rows = eval_rows(self.paths.run / "eval" / "log.csv")
        for row in rows[self.n :]:
            self.last = dict(_metrics(row), trial_key=self.point.key, group=self.point.group)
            self.report(self.last)
        self.n = max(self.n, len(rows))

    def final(self) -> None:
        bench = _benchmark_row(self.paths.benchmark)
        if bench is not None or self.last is None:
            extra = {f"benchmark_{k}": v for k, v in (bench or {}).items() if _is_num(v)}
            self.report(dict(self.last or {"mean_reward": math.nan, "success_rate": math.nan}, **extra))


def eval_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of an eval/log.csv (a line being written is skipped)."""
    try:
        text = path.read_text()
    except OSError:
        return []
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


def _num(s: Any) -> float:
    try:
        return float(s)
    except (TypeError, ValueError):
        return math.nan


def _metrics(row: dict[str, str]) -> dict[str, float]:
    return {
        "timesteps": int(t) if math.isfinite(t := _num(row.get("timesteps"))) else 0,
        "mean_reward": _num(row.get("mean_reward")),
        "std_reward": _num(row.get("std_reward")),
        "success_rate": _num(row.get("success_rate")),
        "mean_ep_length": _num(row.get("mean_ep_length")),
        "train_time_s": _num(row.get("time_s")),
    }


def _benchmark_row(folder: Path) -> dict[str, Any] | None:
    path = folder / "summary.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    keys = ("episodes", "successes", "success_rate", "return_mean", "time_to_success_mean", "rms_joint_jerk_mean")
    return {k: _num(rows[0].get(k)) for k in keys}


# ---------------------------------------------------------------------------------------------
# Driver: Ray, Ray Tune, progress
# ---------------------------------------------------------------------------------------------
def _connect(address: str | None, num_cpus: int | None) -> bool:
    """Join ``address`` or start a local Ray (127.0.0.1 only); True if this call did (and must shut it down).

    A Ray already initialised in this process (an in-process caller's ``ray.init``) is used as it is.
    Trials print nothing to the driver (``log_to_driver=False``): their output is in trials/<trial>.log.
    """
    if address is None and "ray" not in sys.modules:
        os.environ.setdefault(_LOCAL_ONLY_ENV, "0")  # read when Ray is imported
    import ray

    if ray.is_initialized():
        return False
    quiet: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is not None:
        ray.init(address=address, **quiet)
        return True
    if os.environ.get(_LOCAL_ONLY_ENV) != "0":
        print(f"warning: Ray was imported before {PROG} could make it listen on 127.0.0.1 only", file=sys.stderr)
    ray.init(address="local", num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, **quiet)
    return True


def _trial_dirname(trial: Any) -> str:
    """Ray Tune's folder of a trial: the trial's name and Tune's id."""
    return f"{TrialPoint.from_tune(trial.config).key}_{trial.trial_id}"


def _param_space(spec: SweepSpec, settings: TrialSettings) -> dict[str, Any]:
    from ray import tune

    configs, envs = list(settings.algos), _env_configs(spec)
    if spec.search == "grid":
        one = lambda xs: xs[0] if len(xs) == 1 else tune.grid_search(xs)
        hp = {k: one(s["choice"]) for k, s in spec.space.items()}
        return {"config": one(configs), "env_config": one(envs), "seed": one(spec.seeds), "hp": hp}
    domains = {
        "uniform": tune.uniform,
        "loguniform": tune.loguniform,
        "randint": tune.randint,
        "lograndint": tune.lograndint,
    }
    hp = {}
    for key, s in spec.space.items():
        ((kind, args),) = s.items()
        hp[key] = tune.choice(args) if kind == "choice" else domains[kind](*args)
    many = lambda xs: xs[0] if len(xs) == 1 else tune.choice(xs)
    return {"config": many(configs), "env_config": many(envs), "seed": spec.seeds[0], "hp": hp}


def _tuner(spec: SweepSpec, settings: TrialSettings, out: Path, restore: bool) -> Any:
    from ray import tune

    trainable = tune.with_resources(tune.with_parameters(_trial, settings=settings), {"cpu": spec.cpus_per_trial})
    state = out / "tune"
    if restore and tune.Tuner.can_restore(str(state)):
        print(f"Continuing the sweep in {out} (Ray Tune state {state})", flush=True)
        return tune.Tuner.restore(str(state), trainable, resume_unfinished=True, resume_errored=True)
    search_alg = None
    num_samples = 1
    if spec.search == "optuna":
        import optuna
        from optuna.samplers import TPESampler
        from ray.tune.search.optuna import OptunaSearch

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        search_alg = OptunaSearch(metric=spec.metric, mode="max", sampler=TPESampler(seed=spec.search_seed))
        num_samples = _n_trials(spec, settings)
    total = _n_trials(spec, settings)
    return tune.Tuner(
        trainable,
        param_space=_param_space(spec, settings),
        tune_config=tune.TuneConfig(
            search_alg=search_alg, num_samples=num_samples, trial_dirname_creator=_trial_dirname
        ),
        run_config=tune.RunConfig(
            name=state.name,
            storage_path=str(out),
            failure_config=tune.FailureConfig(max_failures=spec.max_failures),
            callbacks=[_progress_callback(spec.metric, total)],
            verbose=0,
        ),
    )


def progress_line(trials: list[tuple[str, int, dict]], metric: str, total: int) -> str:
    """Counts of trials by state and the best ``metric`` so far; ``trials``: (Tune status, failures, last result)."""
    status = [t[0] for t in trials]
    counts = {s: status.count(s) for s in ("TERMINATED", "RUNNING", "PENDING", "ERROR")}
    retried = sum(1 for st, failures, _ in trials if failures and st != "ERROR")
    line = (
        f"{counts['TERMINATED']} done, {counts['RUNNING']} running, "
        f"{counts['PENDING'] + max(0, total - len(trials))} pending, {counts['ERROR']} failed"
        + (f" ({retried} retried)" if retried else "")
        + f" of {total}"
    )
    scored = [r for _, _, r in trials if _is_num((r or {}).get(metric))]
    if scored:
        r = max(scored, key=lambda r: r[metric])
        line += (
            f"; best {metric} {r[metric]:.4g} ({r.get('trial_key')}: success rate {_g(r.get('success_rate'))} "
            f"at {r.get('timesteps')} steps)"
        )
    return line


def _progress_callback(metric: str, total: int) -> Any:
    """A Ray Tune callback printing :func:`progress_line` when it changes (and once a minute)."""
    from ray import tune

    class Progress(tune.Callback):
        t0: float | None = None
        shown: str | None = None
        shown_at = 0.0

        def on_step_end(self, iteration: int, trials: list, **info: Any) -> None:
            now = time.time()
            self.t0 = self.t0 or now
            line = progress_line([(t.status, t.num_failures, t.last_result) for t in trials], metric, total)
            if line != self.shown or now - self.shown_at > 60:
                print(f"[{PROG} {_dt.timedelta(seconds=int(now - self.t0))}] trials: {line}", flush=True)
                self.shown, self.shown_at = line, now

    return Progress()


def _fit(spec: SweepSpec, settings: TrialSettings, out: Path, opts: argparse.Namespace) -> list[tuple[str, str, bool]]:
    """Run (or continue) the sweep on Ray; per Ray Tune trial: its name, the last line of its error (or ""),
    whether it reported results."""
    started = _connect(opts.address, opts.num_cpus)
    try:
        grid = _tuner(spec, settings, out, restore=opts.resume is not None).fit()
    finally:
        if started:
            import ray

            ray.shutdown()
    return [
        (TrialPoint.from_tune(r.config).key, str(r.error).strip().splitlines()[-1] if r.error else "", bool(r.metrics))
        for r in grid
    ]


def _counts(tune_trials: list[tuple[str, str, bool]], rows: list[dict[str, Any]], expected: int) -> dict[str, Any]:
    """Trials finished (by the sweep's records: Ray Tune marks a trial it stopped on Ctrl-C TERMINATED too),
    failed after their retries, and whether the sweep stopped before all ran."""
    state = {r["key"]: r["state"] for r in rows}
    finished = sum(1 for key, _, _ in tune_trials if state.get(key) == "done")
    errors = [f"{key}: {err}" for key, err, _ in tune_trials if err and state.get(key) != "done"]
    total = max(len(tune_trials), expected)
    return {
        "trials": total,
        "finished": finished,
        "errors": len(errors),
        "error_messages": errors[:10],
        "interrupted": finished + len(errors) < total,
        "unrecorded": sum(
            1 for k, _, reported in tune_trials if reported and state.get(k, "not started") == "not started"
        ),
    }


# ---------------------------------------------------------------------------------------------
# Results: every trial from its run folder, seed statistics per config, the best config
# ---------------------------------------------------------------------------------------------
TRIAL_FIELDS = (
    "key",
    "group",
    "config",
    "env_config",
    "hyperparameters",
    "seed",
    "state",
    "attempts",
    "resumes",
    "timesteps",
    "eval_timesteps",
    "success_rate",
    "mean_reward",
    "std_reward",
    "mean_ep_length",
    "eval_episodes",
    "benchmark_episodes",
    "benchmark_successes",
    "benchmark_success_rate",
    "benchmark_return_mean",
    "benchmark_time_to_success_mean",
    "benchmark_rms_joint_jerk_mean",
    "wall_s",
    "run_dir",
)
#: Per-trial values summarised over seeds: (key, Markdown header).
SEED_STATS = (
    ("success_rate", "success rate"),
    ("mean_reward", "mean reward"),
    ("mean_ep_length", "episode length"),
    ("benchmark_success_rate", "benchmark success rate"),
    ("benchmark_return_mean", "benchmark return"),
    ("benchmark_time_to_success_mean", "benchmark time to success [s]"),
    ("benchmark_rms_joint_jerk_mean", "benchmark RMS joint jerk [rad/s^3]"),
)


def collect(out: Path, expected: list[TrialPoint] | None = None) -> list[dict[str, Any]]:
    """One row per trial from its record and run folder (``expected`` ones never started: state "not started")."""
    out = Path(out)
    records = {r["key"]: r for r in (read_record(p) for p in sorted((out / "trials").glob("*.json"))) if "key" in r}
    for p in expected or []:
        records.setdefault(p.key, dict(p.record(), state="not started"))
    return [_trial_row(out, rec) for _, rec in sorted(records.items())]


def _trial_row(out: Path, rec: dict[str, Any]) -> dict[str, Any]:
    paths = TrialPaths(out, rec["key"])
    row: dict[str, Any] = {k: rec.get(k) for k in ("key", "group", "config", "env_config", "seed", "attempts")}
    state = rec.get("state")
    row.update(state="unfinished" if state in ("running", "stopped") else state, wall_s=rec.get("wall_s"))
    row["run_dir"] = str(paths.run)
    row["hyperparameters"] = json.dumps(rec.get("hyperparameters") or {}, sort_keys=True)
    rows = eval_rows(paths.run / "eval" / "log.csv")
    if rows:
        m = _metrics(rows[-1])
        row.update({k: m[k] for k in ("success_rate", "mean_reward", "std_reward", "mean_ep_length")})
        row["eval_timesteps"] = m["timesteps"]
    if (paths.run / "model.zip").is_file():
        from dualarm_env.learning.loading import zip_timesteps

        with contextlib.suppress(DualArmError):  # a trainer still writing it
            row["timesteps"] = zip_timesteps(paths.run / "model.zip")
    cfg = _run_config(paths.run)
    if cfg:
        row["eval_episodes"] = (cfg.get("eval") or {}).get("episodes")
        row["resumes"] = len(cfg.get("resumes") or [])
    bench = _benchmark_row(paths.benchmark)
    if bench:
        row.update({f"benchmark_{k}": v for k, v in bench.items()})
    return row


def _run_config(run: Path) -> dict[str, Any] | None:
    if not (run / "config.yaml").is_file():
        return None
    cfg = load_yaml(run / "config.yaml", "run config")
    return cfg if isinstance(cfg, dict) else None


def summarize_configs(rows: list[dict[str, Any]], metric: str) -> list[dict[str, Any]]:
    """Per config (trial group): seed statistics of the finished trials, ranked by the mean of ``metric``."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    out = []
    for members in groups.values():
        done = [r for r in members if r["state"] == "done"]
        first = members[0]
        s: dict[str, Any] = {k: first[k] for k in ("group", "config", "env_config", "hyperparameters")}
        s.update(trials=len(members), seeds=len(done), seed_list=" ".join(str(r["seed"]) for r in done))
        s["timesteps"] = mean_std(_vals(done, "timesteps"))[0]
        for key, _ in SEED_STATS:
            s[f"{key}_mean"], s[f"{key}_std"], s[f"{key}_n"] = mean_std(_vals(done, key))
        _pooled(s, done, "success_rate", "eval_episodes", "eval")
        _pooled(s, done, "benchmark_success_rate", "benchmark_episodes", "benchmark")
        out.append(s)
    out.sort(key=lambda s: (s[f"{metric}_mean"] is None, -(s[f"{metric}_mean"] or 0.0), s["group"]))
    for i, s in enumerate(out, 1):
        s["rank"] = i
    return out


def _vals(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if _is_num(r.get(key))]


def _pooled(s: dict[str, Any], done: list[dict[str, Any]], rate: str, episodes: str, prefix: str) -> None:
    """Successes of all seeds over their episodes, with the 95% Wilson interval (None without data)."""
    pairs = [(r[rate], r[episodes]) for r in done if _is_num(r.get(rate)) and _is_num(r.get(episodes))]
    k = sum(round(p * n) for p, n in pairs)
    n = sum(int(n) for _, n in pairs)
    lo, hi = wilson_interval(k, n) if n else (None, None)
    s.update({f"{prefix}_successes": k if n else None, f"{prefix}_episodes": n or None})
    s.update({f"{prefix}_ci_low": lo, f"{prefix}_ci_high": hi})


def summary_fields() -> list[str]:
    fields = ["rank", "group", "config", "env_config", "hyperparameters", "trials", "seeds", "seed_list", "timesteps"]
    for key, _ in SEED_STATS:
        fields += [f"{key}_mean", f"{key}_std", f"{key}_n"]
    for prefix in ("eval", "benchmark"):
        fields += [f"{prefix}_successes", f"{prefix}_episodes", f"{prefix}_ci_low", f"{prefix}_ci_high"]
    return fields


def _g(x: Any) -> str:
    return "-" if not _is_num(x) else f"{x:.4g}"


def _pm(s: dict[str, Any], key: str) -> str:
    m, sd = s[f"{key}_mean"], s[f"{key}_std"]
    return "-" if m is None else _g(m) + ("" if sd is None else f" ± {_g(sd)}")


def _pooled_cell(s: dict[str, Any], prefix: str) -> str:
    if s[f"{prefix}_episodes"] is None:
        return "-"
    return f"{s[f'{prefix}_successes']}/{s[f'{prefix}_episodes']} [{s[f'{prefix}_ci_low']:.2f}, {s[f'{prefix}_ci_high']:.2f}]"


def _hp_cell(text: str) -> str:
    hp = json.loads(text or "{}")
    short = {k: (_g(v) if _is_num(v := parse_yaml(t, k)) else t) for k, t in hp.items()}
    return ", ".join(f"{k}={v}" for k, v in short.items()) or "-"


def _stem(x: Any) -> str:
    return Path(x).stem if x else "-"


def results_markdown(summary: list[dict[str, Any]], rows: list[dict[str, Any]], header: str, best: str) -> str:
    bench = any(s["benchmark_episodes"] for s in summary)
    heads = ["rank", "config", "env preset", "hyperparameters", "seeds", "timesteps"]
    heads += ["success rate", "success, pooled [95% CI]", "mean reward", "episode length"]
    if bench:
        heads += ["benchmark success, pooled [95% CI]", "benchmark success rate", "benchmark return"]
        heads += ["benchmark time to success [s]", "benchmark RMS joint jerk [rad/s^3]"]
    legend = (
        "Per config, over its finished seeds: the final evaluation of each (the last row of its eval/log.csv), "
        "mean ± sample std; pooled: the successes of all seeds' final evaluations over their episodes "
        "[95% Wilson interval]"
        + (
            "; benchmark: dualarm-benchmark of each final model on held-out episodes, the same statistics"
            if bench
            else ""
        )
        + "."
    )
    lines = [header, "", legend, "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for s in summary:
        cells = [str(s["rank"]), _stem(s["config"]), _stem(s["env_config"]), _hp_cell(s["hyperparameters"])]
        cells += [f"{s['seeds']}/{s['trials']}", _g(s["timesteps"])]
        cells += [_pm(s, "success_rate"), _pooled_cell(s, "eval"), _pm(s, "mean_reward"), _pm(s, "mean_ep_length")]
        if bench:
            cells += [_pooled_cell(s, "benchmark"), _pm(s, "benchmark_success_rate"), _pm(s, "benchmark_return_mean")]
            cells += [_pm(s, "benchmark_time_to_success_mean"), _pm(s, "benchmark_rms_joint_jerk_mean")]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", best, "", "Trials:", ""]
    heads = [
        "trial",
        "state",
        "attempts",
        "resumes",
        "timesteps",
        "eval at",
        "success rate",
        "mean reward",
        "run folder",
    ]
    lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [r["key"], str(r["state"]), *(_int_cell(r.get(k)) for k in ("attempts", "resumes", "timesteps"))]
        cells += [_int_cell(r.get("eval_timesteps")), _g(r.get("success_rate")), _g(r.get("mean_reward"))]
        lines.append("| " + " | ".join([*cells, f"`{r['run_dir']}`"]) + " |")
    return "\n".join(lines) + "\n"


def _int_cell(x: Any) -> str:
    return "-" if x is None else str(int(x))


def write_best_config(best: dict[str, Any], rows: list[dict[str, Any]], out: Path, metric: str) -> Path | None:
    """The run config of the best config's first finished seed (its config file, the sweep's overrides and
    searched values, its env preset merged into env_kwargs) as a training config; None if none finished."""
    done = [r for r in rows if r["group"] == best["group"] and r["state"] == "done"]
    cfg = _run_config(Path(done[0]["run_dir"])) if done else None
    if not cfg:
        return None
    from dualarm_env.learning.schema import RESERVED_KEYS

    entry = dict(cfg["hyperparams"], **{k: cfg[k] for k in RESERVED_KEYS if k in cfg})
    path = out / f"{cfg['algo']}_best.yaml"
    head = (
        f"# Best config of sweep {out.name} ({out}) by {metric}: {_pm(best, metric)} over {best['seeds']} seed(s),\n"
        f"# from config {cfg.get('config_file')}, env preset {cfg.get('env_config') or 'none'}, "
        f"searched values {_hp_cell(best['hyperparameters'])}.\n"
        f"# Train it: dualarm-train --algo {cfg['algo']} --config {path} --seed 0 "
        "(n_timesteps is what the sweep trained; --total-timesteps for longer).\n"
    )
    body = yaml.safe_dump({cfg["env_id"]: entry}, sort_keys=False, default_flow_style=None, width=100)
    return atomic_write_text(path, head + body)


def write_results(out: Path, spec: SweepSpec, header: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """results.md (returned as text too), summary.csv, trials.csv and the best config, from :func:`collect`'s rows."""
    summary = summarize_configs(rows, spec.metric)
    best_path = None
    if summary and summary[0]["seeds"]:
        best_path = write_best_config(summary[0], rows, out, spec.metric)
    best_line = f"Best: rank 1, {summary[0]['group']}, written to `{best_path}`." if best_path else "Best: none yet."
    text = results_markdown(summary, rows, header, best_line)
    files = [atomic_write_text(out / "results.md", text)]
    files.append(write_csv(out / "summary.csv", summary, summary_fields()))
    files.append(write_csv(out / "trials.csv", rows, TRIAL_FIELDS))
    if best_path:
        files.append(best_path)
    return {"rows": rows, "summary": summary, "best": best_path, "files": files, "text": text}


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:3]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--sweep", help="sweep file: a shipped name (configs/sweeps/) or a YAML path")
    for f in dataclasses.fields(SweepSpec):
        flag = "--" + f.name.replace("_", "-")
        help_ = f.metadata["help"]
        if f.name in ("space", "hyperparams"):
            ap.add_argument(flag, action="append", metavar="KEY=VALUE", help=help_ + "; repeatable")
        elif f.name in ("cpus_per_trial",):
            ap.add_argument(flag, type=float, help=help_)
        elif "int" in str(f.type) and f.name != "seeds":
            ap.add_argument(flag, type=int, help=help_)
        else:
            ap.add_argument(flag, help=help_)
    ap.add_argument("--out", type=Path, help=f"sweep folder (default: {DEFAULT_OUT}/<name>)")
    ap.add_argument("--name", help="sweep name (default: sweep-YYYYmmdd-HHMMSS)")
    ap.add_argument("--resume", type=Path, help="continue the sweep in this sweep folder")
    ap.add_argument("--address", help="join this Ray cluster (HOST:PORT); default: start Ray on this machine")
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all cores)")
    return ap


def _cli_overrides(ns: argparse.Namespace) -> dict[str, Any]:
    over: dict[str, Any] = {}
    for name in SPEC_FIELDS:
        v = getattr(ns, name)
        if v is None:
            continue
        if name == "space":
            v = dict(_kv(item, "--space") for item in v)
        over[name] = v
    return over


def _kv(item: str, flag: str) -> tuple[str, Any]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{flag} {item!r} is invalid: expected KEY=VALUE")
    return key.strip(), parse_yaml(value, f"{flag} {key.strip()}")


def _spec_and_folder(ns: argparse.Namespace) -> tuple[SweepSpec, Path, dict[str, Any] | None]:
    """The sweep and its folder: from sweep.yaml with --resume, else from the sweep file and flags."""
    if ns.resume is not None:
        given = sorted(k for k, v in vars(ns).items() if v is not None and k not in RESUME_FLAGS)
        if given:
            raise ConfigError(
                f"{', '.join('--' + k.replace('_', '-') for k in given)}: cannot be changed with --resume (sweep.yaml "
                f"fixes them); allowed: {', '.join('--' + k.replace('_', '-') for k in RESUME_FLAGS)}"
            )
        stored = load_yaml(ns.resume / "sweep.yaml", "sweep record")
        if not isinstance(stored, dict) or not isinstance(stored.get("spec"), dict):
            raise ConfigError(f"{ns.resume / 'sweep.yaml'} is not a sweep record written by {PROG}")
        return load_spec(None, stored["spec"]), ns.resume, stored
    spec = load_spec(ns.sweep, _cli_overrides(ns))
    name = ns.name or f"sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    out = ns.out or DEFAULT_OUT / name
    if (out / "sweep.yaml").exists():
        raise ConfigError(f"sweep folder {str(out)!r} exists: continue it with {PROG} --resume {out}, or pick another")
    return spec, out, None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (or continue) a sweep from command-line arguments; return a dict (see the module docstring).

    Keys: ``out``, ``files``, ``rows`` (per trial), ``summary`` (per config), ``best`` (path or None),
    ``counts`` (Ray Tune's trial counts, ``interrupted``), ``wall_time_s``. Raises
    :class:`~dualarm_env.exceptions.ConfigError` for bad input, before Ray starts.
    """
    t0 = time.time()
    argv = sys.argv[1:] if argv is None else list(argv)
    ns = _parser().parse_args(argv)
    spec, out, stored = _spec_and_folder(ns)
    if ns.num_cpus is not None and (ns.address is not None or ns.num_cpus < 1):
        raise ConfigError("--num-cpus: an int >= 1, for the local Ray only (a joined cluster has its own)")
    settings = settings_for(spec, out)
    _check_points(spec, settings)
    ensure_writable(out, "--out")
    command = shlex.join([PROG, *argv])
    if stored is None:
        stored = {"spec": dataclasses.asdict(spec), "command": command, "created": _now(), "versions": versions()}
        atomic_write_text(
            out / "sweep.yaml",
            f"# Written by {PROG}; continue with: {PROG} --resume {shlex.quote(str(out))}\n"
            + yaml.safe_dump(stored, sort_keys=False, default_flow_style=None, width=100),
        )
    tune_trials = _fit(spec, settings, out, ns)
    _wait_for_trainers(out)
    rows = collect(out, trial_points(spec, settings) if spec.search == "grid" else None)
    counts = _counts(tune_trials, rows, _n_trials(spec, settings))
    if counts["unrecorded"]:
        raise DualArmError(
            f"{counts['unrecorded']} trials reported results to Ray Tune, but {out / 'trials'} lacks their records: --out "
            "must be a folder every machine of the cluster sees at the same path (shared storage)"
        )
    wall = time.time() - t0
    where = f"Ray at {ns.address}" if ns.address else f"local Ray, {ns.num_cpus or os.cpu_count()} CPUs"
    header = (
        f"Sweep {out.name} ({out}), {_now()}, commit {git_commit()}, machine: {machine()}; {where}, "
        f"{spec.cpus_per_trial:g} CPU(s) per trial; {counts['finished']} of {counts['trials']} trials finished, "
        f"{counts['errors']} failed{', interrupted' if counts['interrupted'] else ''}; this run {wall:.0f} s; "
        f"ranked by the mean over seeds of the final evaluation's {spec.metric}. Command: `{command}`."
    )
    res = write_results(out, spec, header, rows)
    print(res["text"], flush=True)
    for msg in counts["error_messages"]:
        print(f"failed: {msg}", file=sys.stderr)
    if counts["interrupted"]:
        print(f"Interrupted; continue with: {PROG} --resume {out}", flush=True)
    return dict(res, out=out, counts=counts, wall_time_s=time.time() - t0)


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-sweep`` command: exit 0 done, 1 bad input, 3 a trial failed, 130 interrupted."""
    return run_command(main, argv, interrupted=None, exit_code=_exit_code)


def _exit_code(res: dict) -> int:
    if res["counts"]["interrupted"]:
        return 130
    return 3 if res["counts"]["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(cli())
