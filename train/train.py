"""Train SAC, TD3 or PPO (Stable-Baselines3) on ``DualArmCarry-v0``: one file, top to bottom.

Usage (from the repo root; ``python -m train.train`` works the same)::

    python train/train.py --algo sac --config configs/sac.yaml --seed 0
    python train/train.py --algo ppo --config configs/ppo.yaml --env-arg task=hard --n-envs 2
    python train/train.py --algo sac --config configs/sac.yaml --env-kwargs '{"action_mode": "object"}'
    python train/train.py --algo sac --config configs/sac.yaml --hyperparams learning_starts=500
    python train/train.py --resume runs/DualArmCarry-v0__sac__0__20250101-120000 --total-timesteps 400000

Config file (rl-baselines3-zoo style): a YAML mapping keyed by env id; each entry holds the SB3
algorithm's constructor arguments (``inspect.signature(SAC.__init__)``, minus ``env``, ``seed``,
``device`` and ``tensorboard_log``, which the trainer sets) plus the reserved keys in
:data:`RESERVED_KEYS`. Top-level keys starting with ``_`` are templates for YAML anchors
(``_defaults: &defaults`` ... ``<<: *defaults``), not env ids. ``policy_kwargs`` is a plain
mapping; ``activation_fn`` / ``optimizer_class`` are names looked up in :data:`ACTIVATIONS` /
:data:`OPTIMIZERS` (never evaluated). ``learning_rate`` and ``clip_range`` take a number or
``"lin_<start>"`` (linear decay to 0). Everything is validated before any env is built; unknown
keys and bad values raise :class:`ConfigError` naming the key and what was expected. CLI flags
override the file: ``--total-timesteps``, ``--n-envs``, ``--vec-env``, ``--hyperparams k=v``
(any config key, dotted for nesting: ``policy_kwargs.net_arch=[64,64]``) and the env arguments.
Env arguments are merged in this order, later wins: the file's ``env_kwargs``, ``--env-config``
(a YAML preset of env arguments, e.g. ``configs/env/hard.yaml``), ``--env-kwargs``, ``--env-arg``.

Run folder ``{run_dir}/{env_id}__{algo}__{seed}__{YYYYmmdd-HHMMSS}`` (or ``--run-name``)::

    config.yaml          fully resolved config (+ command line, package versions, resume history)
    model.zip            final model (also written on Ctrl-C)
    replay_buffer.pkl    SAC/TD3: final replay buffer
    vecnormalize.pkl     when ``normalize`` is on: VecNormalize statistics
    monitor/             one Monitor CSV per training env (with ``is_success``)
    tb/                  TensorBoard logs
    checkpoints/         every ``--checkpoint-freq`` steps: model, replay buffer (only the newest
                         is kept: they are large), VecNormalize statistics
    eval/                evaluations.npz (EvalCallback: timesteps, results, ep_lengths,
                         successes) and log.csv (timesteps, mean_reward, std_reward,
                         success_rate, mean_ep_length, time_s = wall seconds since this
                         process started), one row per evaluation

Evaluation runs on a separate env seeded ``seed + 10_000`` (VecNormalize statistics synced from
the training env, ``training=False, norm_reward=False``), deterministic actions.

``--resume RUN_DIR`` reloads ``config.yaml``, the newer of ``model.zip`` and the newest checkpoint
(by timesteps), the matching replay buffer and VecNormalize statistics, and continues counting
timesteps (``reset_num_timesteps=False``) until the config's ``n_timesteps`` (or
``--total-timesteps``), appending to the same monitor, TensorBoard and eval logs. Only the flags
in :data:`RESUME_FLAGS` may be given with it (the rest is fixed by config.yaml); the eval and
checkpoint settings stay the stored ones unless given again. A checkpoint's replay buffer holds
one transition fewer than its step count (SB3 calls callbacks before storing the step).

Ctrl-C during training saves ``model.zip`` (+ replay buffer, VecNormalize statistics) into the
run folder, prints where, and exits with code 130; resume from there with ``--resume``.

Torch threads (``--torch-threads``, default 1), measured on the project's 2-core CPU VM: SAC
gradient steps (256x256, batch 256) ran at 36-51/s with 1 thread and 4-26/s with 2 (alternating
repeats, two sessions); a 4000-step ``configs/sac.yaml`` run took 29 s with 1 thread and 293 s
with 2 (and 78 s vs 211 s in an earlier, ``gradient_steps: 8`` version). The network is too small
for intra-op parallelism to pay off, two threads fight MuJoCo and subprocess envs for the two
cores, and the VM's CPU is shared (repeats vary by up to 40 %). For scale: a 2000-step run of
the default SAC config (all of it before ``learning_starts``: random actions, no updates) ran at
290-530 steps/s, steps after ``learning_starts`` at ~80 steps/s with ``train_freq: 8,
gradient_steps: 4`` (~30-40 steps/s with 8 gradient steps per 8 env steps).

In-process use: :func:`main` (``argv`` list, returns the run folder) and :func:`load_policy`
(a trained model + its VecNormalize statistics, for evaluation scripts).
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import datetime as _dt
import inspect
import json
import math
import os
import re
import shlex
import shutil
import signal
import sys
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:  # run as a script from a clone without install
    sys.path.insert(0, str(REPO_ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402
from stable_baselines3 import PPO, SAC, TD3  # noqa: E402
from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise  # noqa: E402
from stable_baselines3.common.utils import LinearSchedule, set_random_seed  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize  # noqa: E402

import dualarm_env  # noqa: E402,F401  (registers DualArmCarry-v0)

__all__ = [
    "Args", "main", "load_policy", "LoadedPolicy", "load_config", "validate_config",
    "build_hyperparams", "ConfigError", "ModelLoadError", "TrainError", "ALGOS",
]

# ---------------------------------------------------------------------------------------------
# Tables: algorithms, names allowed in YAML for torch classes, reserved config keys
# ---------------------------------------------------------------------------------------------
ALGOS: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "td3": TD3, "ppo": PPO}
OFF_POLICY = ("sac", "td3")

ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU, "gelu": torch.nn.GELU,
    "leaky_relu": torch.nn.LeakyReLU, "silu": torch.nn.SiLU, "selu": torch.nn.SELU,
}
OPTIMIZERS: dict[str, type[torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam, "adamw": torch.optim.AdamW, "rmsprop": torch.optim.RMSprop,
}
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
VEC_ENVS = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}

#: Config keys that are not algorithm arguments, with their defaults.
RESERVED_KEYS: dict[str, Any] = {
    "n_timesteps": 1_000_000,  # total training timesteps (--total-timesteps overrides)
    "n_envs": 1,  # number of training envs (--n-envs overrides)
    "vec_env": "dummy",  # "dummy" (in-process) or "subproc" (one process per env)
    "env_kwargs": {},  # keyword arguments of gym.make(env_id, ...): the env's constructor arguments
    "normalize": False,  # VecNormalize: false, true, or a mapping of VecNormalize kwargs
    "policy": "MlpPolicy",  # SB3 policy alias
    # TimeLimit length for gym.make(max_episode_steps=...); null keeps the registered one. When
    # set, it is also passed to the env constructor if that takes a `max_episode_steps` argument
    # (DualArmCarry-v0 uses it for its elapsed-time observation) and env_kwargs does not set it.
    "max_episode_steps": None,
    "noise_type": None,  # SAC/TD3 exploration noise: null, "normal" or "ornstein-uhlenbeck"
    "noise_std": 0.1,  # its standard deviation, in units of the [-1, 1] action box
}
# Constructor parameters the trainer sets itself, and why a config may not.
TRAINER_OWNED = {
    "env": "the trainer builds the env (set env_kwargs instead)",
    "seed": "set with --seed",
    "device": "set with --device",
    "tensorboard_log": "the trainer logs to <run>/tb",
    "_init_setup_model": "internal to SB3",
    "action_noise": "use noise_type and noise_std",
    "replay_buffer_class": "classes cannot be named in YAML",
    "rollout_buffer_class": "classes cannot be named in YAML",
}
VECNORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs_keys")
EVAL_SEED_OFFSET = 10_000


class TrainError(ValueError):
    """Base class of the trainer's errors (bad config, unloadable model)."""


class ConfigError(TrainError):
    """A config key or value is invalid; the message names it and what is expected."""


class ModelLoadError(TrainError):
    """A model, replay buffer or VecNormalize file is missing or cannot be loaded."""


# ---------------------------------------------------------------------------------------------
# Command line: a documented dataclass, turned into argparse flags
# ---------------------------------------------------------------------------------------------
def _arg(default, help: str, **kw):
    return field(default=default, metadata=dict(help=help, **kw))


@dataclass
class Args:
    algo: str | None = _arg(None, "algorithm: sac, td3 or ppo (taken from config.yaml with --resume)")
    config: str | None = _arg(None, "hyperparameter YAML keyed by env id (default configs/<algo>.yaml)")
    seed: int = _arg(0, "seed of the model and training envs; the eval env gets seed + 10000")
    env_id: str = _arg("DualArmCarry-v0", "Gymnasium env id (the key looked up in the config file)")
    env_kwargs: str | None = _arg(None, 'env arguments as a YAML/JSON mapping, e.g. \'{"action_mode": "master"}\'')
    env_arg: list[str] = _arg(None, "one env argument KEY=VALUE (YAML-parsed value); repeatable", action="append")
    env_config: str | None = _arg(None, "YAML preset of env arguments (e.g. configs/env/hard.yaml)")
    hyperparams: list[str] = _arg(None, "override a config key KEY=VALUE (YAML value, dotted keys nest); repeatable", action="append")
    n_envs: int | None = _arg(None, "number of training envs (overrides the config)")
    vec_env: str | None = _arg(None, "dummy or subproc (overrides the config)", choices=tuple(VEC_ENVS))
    total_timesteps: int | None = _arg(None, "total training timesteps (overrides n_timesteps; with --resume: the new total)")
    device: str = _arg("cpu", "torch device: cpu, cuda or auto")
    torch_threads: int = _arg(1, "torch.set_num_threads (1 measured fastest for SAC on 2 cores, see module doc)")
    run_dir: str = _arg("runs", "parent folder of run folders")
    run_name: str | None = _arg(None, "run folder name (default {env_id}__{algo}__{seed}__{YYYYmmdd-HHMMSS})")
    resume: str | None = _arg(None, "continue the run in this run folder")
    eval_freq: int = _arg(10_000, "evaluate every N training timesteps (0 disables)")
    eval_episodes: int = _arg(10, "episodes per evaluation")
    checkpoint_freq: int = _arg(50_000, "checkpoint every N training timesteps (0 disables)")
    no_progress: bool = _arg(False, "no progress bar")
    explicit: frozenset = field(default=frozenset(), metadata=dict(cli=False))  # flags given on the command line


#: What --resume may change; everything else is fixed by the run's config.yaml.
RESUME_FLAGS = ("resume", "algo", "total_timesteps", "device", "torch_threads", "eval_freq", "eval_episodes",
                "checkpoint_freq", "no_progress")


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(
        prog="train/train.py", description=__doc__.split("\n")[0],
    )
    fields = [f for f in dataclasses.fields(Args) if f.metadata.get("cli", True)]
    for f in fields:
        kw = dict(f.metadata)
        kw["help"] += f" (default: {f.default})" if f.default is not None and f.default is not False else ""
        flag = "--" + f.name.replace("_", "-")
        if f.type in (bool, "bool"):
            parser.add_argument(flag, action="store_true", default=None, help=kw["help"])
            continue
        if kw.get("action") != "append":
            kw["type"] = int if "int" in str(f.type) else str
        parser.add_argument(flag, default=None, metavar=f.name.upper(), **kw)
    ns = vars(parser.parse_args(argv))
    explicit = frozenset(k for k, v in ns.items() if v is not None)
    args = Args(**{f.name: f.default if ns[f.name] is None else ns[f.name] for f in fields}, explicit=explicit)
    if args.resume is not None:
        fixed = sorted(explicit - set(RESUME_FLAGS))
        if fixed:
            parser.error(f"{', '.join('--' + k.replace('_', '-') for k in fixed)}: cannot be changed with --resume "
                         f"(the run's config.yaml fixes them); allowed with --resume: "
                         f"{', '.join('--' + k.replace('_', '-') for k in RESUME_FLAGS)}")
    if args.resume is None and args.algo is None:
        parser.error("--algo is required (one of sac, td3, ppo) unless --resume is given")
    for name in ("eval_freq", "eval_episodes", "checkpoint_freq", "torch_threads", "n_envs", "total_timesteps"):
        v = getattr(args, name)
        lo = 1 if name in ("eval_episodes", "torch_threads", "n_envs", "total_timesteps") else 0
        if v is not None and v < lo:
            parser.error(f"--{name.replace('_', '-')}={v} is invalid: expected an int >= {lo}")
    return args


# ---------------------------------------------------------------------------------------------
# YAML: PyYAML's SafeLoader, but `3e-4` is a float (YAML 1.2), not the string "3e-4"
# ---------------------------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    pass


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+][0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def _yaml_load(text: str, what: str):
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} is not valid YAML: {exc}") from exc


def _read_yaml_file(path: str | Path, what: str):
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {str(path)!r} does not exist")
    return _yaml_load(path.read_text(), f"{what} {str(path)!r}")


def _parse_kv(item: str, flag: str) -> tuple[str, Any]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{flag} {item!r} is invalid: expected KEY=VALUE")
    return key.strip(), _yaml_load(value, f"{flag} {key.strip()} value {value!r}")


# ---------------------------------------------------------------------------------------------
# Config validation (no env is built here)
# ---------------------------------------------------------------------------------------------
def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _as_int(key, x, lo=None, extra=()):
    if isinstance(x, float) and x.is_integer():
        x = int(x)
    if not (isinstance(x, int) and not isinstance(x, bool)) or (x not in extra and lo is not None and x < lo):
        expected = f"an int >= {lo}" if lo is not None else "an int"
        expected += "".join(f" or {e}" for e in extra)
        raise ConfigError(f"{key}={x!r} is invalid: expected {expected}")
    return x


def _as_num(key, x, lo=None, hi=None, lo_open=False):
    ok = _is_num(x) and (lo is None or (x > lo if lo_open else x >= lo)) and (hi is None or x <= hi)
    if not ok:
        rng = []
        if lo is not None:
            rng.append(f"{'>' if lo_open else '>='} {lo}")
        if hi is not None:
            rng.append(f"<= {hi}")
        raise ConfigError(f"{key}={x!r} is invalid: expected a finite number {' and '.join(rng)}".rstrip())
    return float(x)


def _as_schedule(key, x):
    """A positive number, or "lin_<start>": a linear decay from start to 0 over training."""
    if isinstance(x, str) and x.startswith("lin_"):
        start = _yaml_load(x[4:], key)
        if _is_num(start) and start > 0:
            return x
        raise ConfigError(f"{key}={x!r} is invalid: expected lin_<number > 0>")
    if isinstance(x, str):
        raise ConfigError(f"{key}={x!r} is invalid: expected a number > 0 or 'lin_<number>'")
    _as_num(key, x, 0, lo_open=True)
    return x


def _as_net_arch(key, x):
    def layers(k, v):
        if not isinstance(v, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in v):
            raise ConfigError(f"{k}={v!r} is invalid: expected a list of layer sizes (ints > 0)")

    if isinstance(x, dict):
        bad = sorted(set(x) - {"pi", "vf", "qf"})
        if bad:
            raise ConfigError(f"{key} has unknown key(s) {bad}; allowed keys: ['pi', 'qf', 'vf']")
        for k, v in x.items():
            layers(f"{key}.{k}", v)
    else:
        layers(key, x)
    return x


def _check_policy_kwargs(x):
    if x is None:
        return {}
    if not isinstance(x, dict):
        raise ConfigError(f"policy_kwargs={x!r} is invalid: expected a mapping, e.g. {{net_arch: [256, 256], activation_fn: relu}}")
    if "net_arch" in x:
        _as_net_arch("policy_kwargs.net_arch", x["net_arch"])
    for key, table in (("activation_fn", ACTIVATIONS), ("optimizer_class", OPTIMIZERS)):
        if key in x and x[key] not in table:
            raise ConfigError(f"policy_kwargs.{key}={x[key]!r} is unknown: expected one of {sorted(table)}")
    if "optimizer_kwargs" in x and not isinstance(x["optimizer_kwargs"], dict):
        raise ConfigError(f"policy_kwargs.optimizer_kwargs={x['optimizer_kwargs']!r} is invalid: expected a mapping")
    return x


def _check_train_freq(x):
    if isinstance(x, list) and len(x) == 2:
        _as_int("train_freq[0]", x[0], 1)
        if x[1] not in ("step", "episode"):
            raise ConfigError(f"train_freq[1]={x[1]!r} is invalid: expected 'step' or 'episode'")
        return x
    try:
        return _as_int("train_freq", x, 1)
    except ConfigError:
        raise ConfigError(f"train_freq={x!r} is invalid: expected an int >= 1 or [int, 'step'|'episode']") from None


def _check_ent_coef(algo):
    def check(x):
        if algo == "sac" and isinstance(x, str):
            if x == "auto" or (x.startswith("auto_") and _is_num(_yaml_load(x[5:], "ent_coef")) and _yaml_load(x[5:], "ent_coef") > 0):
                return x
            raise ConfigError(f"ent_coef={x!r} is invalid: expected a number >= 0, 'auto' or 'auto_<initial value>'")
        return _as_num("ent_coef", x, 0)
    return check


def _mapping(key):
    def check(x):
        if x is None:
            return {}
        if not isinstance(x, dict):
            raise ConfigError(f"{key}={x!r} is invalid: expected a mapping")
        return x
    return check


def _value_checks(algo: str) -> dict[str, Callable[[Any], Any]]:
    """Per-key checks; each returns the (possibly normalized) value or raises ConfigError."""
    unit = lambda k: lambda x: _as_num(k, x, 0, 1, lo_open=True)  # noqa: E731
    return {
        "learning_rate": lambda x: _as_schedule("learning_rate", x),
        "buffer_size": lambda x: _as_int("buffer_size", x, 1),
        "learning_starts": lambda x: _as_int("learning_starts", x, 0),
        "batch_size": lambda x: _as_int("batch_size", x, 1),
        "tau": unit("tau"),
        "gamma": unit("gamma"),
        "gae_lambda": lambda x: _as_num("gae_lambda", x, 0, 1),
        "train_freq": _check_train_freq,
        "gradient_steps": lambda x: _as_int("gradient_steps", x, 1, extra=(-1,)),
        "n_steps": lambda x: _as_int("n_steps", x, 1),
        "n_epochs": lambda x: _as_int("n_epochs", x, 1),
        "clip_range": lambda x: _as_schedule("clip_range", x),
        "clip_range_vf": lambda x: None if x is None else _as_schedule("clip_range_vf", x),
        "ent_coef": _check_ent_coef(algo),
        "target_entropy": lambda x: x if x == "auto" else _as_num("target_entropy", x),
        "vf_coef": lambda x: _as_num("vf_coef", x, 0),
        "max_grad_norm": lambda x: _as_num("max_grad_norm", x, 0, lo_open=True),
        "target_kl": lambda x: None if x is None else _as_num("target_kl", x, 0, lo_open=True),
        "policy_delay": lambda x: _as_int("policy_delay", x, 1),
        "target_policy_noise": lambda x: _as_num("target_policy_noise", x, 0),
        "target_noise_clip": lambda x: _as_num("target_noise_clip", x, 0),
        "target_update_interval": lambda x: _as_int("target_update_interval", x, 1),
        "sde_sample_freq": lambda x: _as_int("sde_sample_freq", x, -1),
        "stats_window_size": lambda x: _as_int("stats_window_size", x, 1),
        "verbose": lambda x: _as_int("verbose", x, 0),
        "policy_kwargs": _check_policy_kwargs,
        "replay_buffer_kwargs": _mapping("replay_buffer_kwargs"),
        "rollout_buffer_kwargs": _mapping("rollout_buffer_kwargs"),
        # reserved keys
        "n_timesteps": lambda x: _as_int("n_timesteps", x, 1),
        "n_envs": lambda x: _as_int("n_envs", x, 1),
        "max_episode_steps": lambda x: None if x is None else _as_int("max_episode_steps", x, 1),
        "noise_std": lambda x: _as_num("noise_std", x, 0),
    }


def algo_parameters(algo: str) -> dict[str, inspect.Parameter]:
    """The SB3 algorithm's constructor parameters a config may set."""
    params = inspect.signature(ALGOS[algo].__init__).parameters
    return {k: p for k, p in params.items() if k not in ("self", "policy") and k not in TRAINER_OWNED}


def _check_algo(algo) -> str:
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}: expected one of {sorted(ALGOS)}")
    return algo


def validate_config(algo: str, entry: dict, source: str = "config") -> dict:
    """Check one env entry of a config file; return it with reserved defaults filled in.

    The result has the reserved keys (:data:`RESERVED_KEYS`) at top level and the algorithm's
    arguments under ``"hyperparams"``. Raises :class:`ConfigError` for an unknown algo, unknown
    key (listing the allowed ones) or bad value (naming what was expected).
    """
    _check_algo(algo)
    if not isinstance(entry, dict):
        raise ConfigError(f"{source} must be a mapping of hyperparameter: value, got {type(entry).__name__}")
    entry = copy.deepcopy(entry)
    params = algo_parameters(algo)
    owned = sorted(k for k in entry if k in TRAINER_OWNED)
    if owned:
        raise ConfigError(f"{source}: key(s) {owned} cannot be set in a config: "
                          + "; ".join(f"{k}: {TRAINER_OWNED[k]}" for k in owned))
    unknown = sorted(str(k) for k in entry if k not in params and k not in RESERVED_KEYS)
    if unknown:
        raise ConfigError(
            f"{source}: unknown key(s) {unknown} for {algo}; allowed keys: reserved "
            f"{sorted(RESERVED_KEYS)} and {ALGOS[algo].__name__} arguments {sorted(params)}"
        )
    checks = _value_checks(algo)
    out = copy.deepcopy(RESERVED_KEYS)
    hyper: dict[str, Any] = {}
    for key, value in entry.items():
        try:
            if key in checks:
                value = checks[key](value)
            elif key in params:
                value = _check_by_default_type(key, value, params[key].default)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
        (out if key in RESERVED_KEYS else hyper)[key] = value
    # reserved keys without a simple check
    if out["vec_env"] not in VEC_ENVS:
        raise ConfigError(f"vec_env={out['vec_env']!r} is invalid: expected one of {sorted(VEC_ENVS)}")
    out["env_kwargs"] = _mapping("env_kwargs")(out["env_kwargs"])
    bad = [k for k in out["env_kwargs"] if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"env_kwargs keys must be argument names (strings), got {bad}")
    gamma = hyper.get("gamma", params["gamma"].default if "gamma" in params else None)
    out["normalize"] = _check_normalize(out["normalize"], gamma)
    aliases = ALGOS[algo].policy_aliases
    if out["policy"] not in aliases:
        raise ConfigError(f"policy={out['policy']!r} is invalid: expected one of {sorted(aliases)}")
    if out["noise_type"] is not None:
        if algo not in OFF_POLICY:
            raise ConfigError(f"noise_type is for SAC/TD3 only, not {algo}")
        if out["noise_type"] not in NOISE_TYPES:
            raise ConfigError(f"noise_type={out['noise_type']!r} is invalid: expected null or one of {list(NOISE_TYPES)}")
    if algo == "ppo" and "batch_size" in hyper and "n_steps" in hyper and hyper["batch_size"] > hyper["n_steps"] * out["n_envs"]:
        raise ConfigError(f"batch_size={hyper['batch_size']} is invalid: expected <= n_steps * n_envs = {hyper['n_steps'] * out['n_envs']}")
    out["hyperparams"] = hyper
    return out


def _check_by_default_type(key, value, default):
    """Fallback check for arguments without an explicit rule: the type of the default."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key}={value!r} is invalid: expected true or false")
    elif isinstance(default, int):
        return _as_int(key, value)
    elif isinstance(default, float):
        return _as_num(key, value)
    return value


def _check_normalize(x, gamma):
    if x is False or x is None:
        return False
    if x is True:
        x = {}
    if not isinstance(x, dict):
        raise ConfigError(f"normalize={x!r} is invalid: expected true, false or a mapping of VecNormalize arguments")
    bad = sorted(set(x) - set(VECNORMALIZE_KEYS))
    if bad:
        raise ConfigError(f"normalize has unknown key(s) {bad}; allowed keys: {sorted(VECNORMALIZE_KEYS)}")
    x = dict(x)
    if gamma is not None:
        x.setdefault("gamma", gamma)  # discount of the reward normalization = the algorithm's
    for k in ("norm_obs", "norm_reward"):
        if k in x and not isinstance(x[k], bool):
            raise ConfigError(f"normalize.{k}={x[k]!r} is invalid: expected true or false")
    for k in ("clip_obs", "clip_reward", "epsilon"):
        if k in x:
            _as_num(f"normalize.{k}", x[k], 0, lo_open=True)
    if "gamma" in x:
        _as_num("normalize.gamma", x["gamma"], 0, 1, lo_open=True)
    return x


def load_config(path: str | Path, algo: str, env_id: str = "DualArmCarry-v0", overrides: dict | None = None) -> dict:
    """Read the entry for ``env_id`` from a config file, apply ``overrides``, validate it.

    Returns :func:`validate_config`'s result. Raises :class:`ConfigError` when the file is
    missing, not YAML, has no entry for ``env_id`` (listing the ids present) or the entry is bad.
    """
    _check_algo(algo)
    data = _read_yaml_file(path, "config file")
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must be a mapping keyed by env id, got {type(data).__name__}")
    ids = [k for k in data if not str(k).startswith("_")]
    if env_id not in ids:
        raise ConfigError(f"env id {env_id!r} is not in config file {str(path)!r}; env ids present: {ids}")
    entry = data[env_id] or {}
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: entry {env_id!r} must be a mapping of hyperparameter: value")
    entry = copy.deepcopy(entry)
    for key, value in (overrides or {}).items():
        _set_dotted(entry, key, value)
    return validate_config(algo, entry, source=f"{path} [{env_id}]")


def _set_dotted(d: dict, key: str, value):
    parts = key.split(".")
    for p in parts[:-1]:
        if not isinstance(d.get(p), dict):
            d[p] = {}
        d = d[p]
    d[parts[-1]] = value


def build_hyperparams(algo: str, hyperparams: dict) -> dict:
    """Turn validated YAML hyperparameters into SB3 constructor kwargs (classes, schedules, tuples)."""
    kw = copy.deepcopy(hyperparams)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        v = kw.get(key)
        if isinstance(v, str) and v.startswith("lin_"):
            kw[key] = LinearSchedule(float(_yaml_load(v[4:], key)), 0.0, 1.0)
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
    pk = kw.get("policy_kwargs")
    if pk:
        if "activation_fn" in pk:
            pk["activation_fn"] = ACTIVATIONS[pk["activation_fn"]]
        if "optimizer_class" in pk:
            pk["optimizer_class"] = OPTIMIZERS[pk["optimizer_class"]]
    elif "policy_kwargs" in kw:
        kw["policy_kwargs"] = None
    return kw


def _env_parameters(env_id: str) -> dict[str, inspect.Parameter] | None:
    """The env constructor's keyword parameters, or None if it takes **kwargs or is unknown."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        raise ConfigError(f"env id {env_id!r} is not registered with Gymnasium: {exc}") from exc
    creator = spec.entry_point
    if isinstance(creator, str):
        creator = gym.envs.registration.load_env_creator(creator)
    try:
        params = inspect.signature(creator).parameters
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return None
    return {k: p for k, p in params.items() if k != "self"}


def _effective_env_kwargs(env_id: str, env_kwargs: dict) -> dict:
    """Constructor defaults overlaid with env_kwargs (and a `config=` preset, which wins, as the env documents)."""
    params = _env_parameters(env_id) or {}
    eff = {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}
    eff.update(env_kwargs)
    if eff.get("config"):
        preset = _read_yaml_file(eff["config"], "env config")
        if isinstance(preset, dict):
            eff.update(preset)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in eff.items()}


# ---------------------------------------------------------------------------------------------
# Resolve: config file + CLI -> one dict, written to config.yaml
# ---------------------------------------------------------------------------------------------
def _versions() -> dict[str, str]:
    import mujoco
    import stable_baselines3

    return {
        "python": sys.version.split()[0], "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__, "gymnasium": gym.__version__, "mujoco": mujoco.__version__,
        "numpy": np.__version__, "dualarm_env": getattr(dualarm_env, "__version__", "?"),
    }


def resolve_config(args: Args, command: str) -> dict:
    """Everything a run needs, validated, as plain YAML-able data (no env is built)."""
    algo = _check_algo(args.algo)
    config_path = Path(args.config) if args.config else REPO_ROOT / "configs" / f"{algo}.yaml"
    overrides = dict(_parse_kv(item, "--hyperparams") for item in (args.hyperparams or []))
    if args.total_timesteps is not None:
        overrides["n_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        overrides["n_envs"] = args.n_envs
    if args.vec_env is not None:
        overrides["vec_env"] = args.vec_env
    cfg = load_config(config_path, algo, args.env_id, overrides)
    env_kwargs = dict(cfg["env_kwargs"])
    if args.env_config:
        preset = _read_yaml_file(args.env_config, "--env-config")
        if not isinstance(preset, dict):
            raise ConfigError(f"--env-config {args.env_config!r} must be a mapping of env argument: value")
        env_kwargs.update(preset)
    if args.env_kwargs:
        extra = _yaml_load(args.env_kwargs, "--env-kwargs")
        if not isinstance(extra, dict):
            raise ConfigError(f"--env-kwargs {args.env_kwargs!r} is invalid: expected a mapping, e.g. '{{\"action_mode\": \"master\"}}'")
        env_kwargs.update(extra)
    env_kwargs.update(_parse_kv(item, "--env-arg") for item in (args.env_arg or []))
    env_params = _env_parameters(args.env_id)
    if env_params is not None:
        unknown = sorted(set(env_kwargs) - set(env_params))
        if unknown:
            raise ConfigError(f"unknown env argument(s) {unknown} for {args.env_id}; allowed: {sorted(env_params)}")
        if cfg["max_episode_steps"] is not None and "max_episode_steps" in env_params:
            env_kwargs.setdefault("max_episode_steps", cfg["max_episode_steps"])
    build_hyperparams(algo, cfg["hyperparams"])  # fails here, before any env, if it cannot convert
    hyper = cfg.pop("hyperparams")
    return dict(
        algo=algo, env_id=args.env_id, seed=args.seed, config_file=str(config_path.resolve()),
        **{k: cfg[k] for k in RESERVED_KEYS if k != "env_kwargs"},
        env_kwargs=env_kwargs, env_config=args.env_config,
        env_kwargs_effective=_effective_env_kwargs(args.env_id, env_kwargs),
        hyperparams=hyper,
        eval=dict(freq=args.eval_freq, episodes=args.eval_episodes, seed=args.seed + EVAL_SEED_OFFSET, deterministic=True),
        checkpoint_freq=args.checkpoint_freq, device=args.device, torch_threads=args.torch_threads,
        command=command, created=_dt.datetime.now().isoformat(timespec="seconds"), versions=_versions(), resumes=[],
    )


# ---------------------------------------------------------------------------------------------
# Envs (CleanRL-style thunk)
# ---------------------------------------------------------------------------------------------
def make_env(env_id: str, env_kwargs: dict, max_episode_steps: int | None = None,
             monitor_file: str | None = None, ignore_sigint: bool = False) -> Callable[[], gym.Env]:
    """A thunk that builds one Monitor-wrapped env (appending to ``monitor_file`` if it exists)."""

    def thunk() -> gym.Env:
        if ignore_sigint:  # subprocess workers: Ctrl-C is the parent's to handle
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        import dualarm_env  # noqa: F401  (registers the env in subprocess workers)

        # Constructor arguments go through a copy of the spec, so an env argument that is itself
        # called `max_episode_steps` does not collide with gym.make's TimeLimit argument.
        spec = dataclasses.replace(gym.spec(env_id), kwargs={**gym.spec(env_id).kwargs, **env_kwargs})
        env = gym.make(spec, max_episode_steps=max_episode_steps)
        exists = monitor_file is not None and os.path.exists(monitor_file + ".monitor.csv")
        return Monitor(env, monitor_file, info_keywords=("is_success",) if monitor_file else (),
                       override_existing=not exists)

    return thunk


def build_envs(cfg: dict, run_dir: Path, seed: int, vecnormalize_path: Path | None = None) -> tuple[VecEnv, VecEnv]:
    """Training VecEnv (Monitor CSVs in run_dir/monitor) and a 1-env eval VecEnv seeded seed + 10000."""
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    subproc = cfg["vec_env"] == "subproc"
    fns = [
        make_env(cfg["env_id"], cfg["env_kwargs"], cfg["max_episode_steps"], str(run_dir / "monitor" / str(i)), subproc)
        for i in range(cfg["n_envs"])
    ]
    try:
        env = SubprocVecEnv(fns) if subproc else DummyVecEnv(fns)
        eval_env = DummyVecEnv([make_env(cfg["env_id"], cfg["env_kwargs"], cfg["max_episode_steps"])])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"cannot build {cfg['env_id']} with env_kwargs {cfg['env_kwargs']}: {exc}") from exc
    env.seed(seed)
    env.action_space.seed(seed)
    eval_env.seed(cfg["eval"]["seed"])
    if cfg["normalize"]:
        if vecnormalize_path is not None:
            env = _load_vecnormalize(vecnormalize_path, env)
            env.training = True
            eval_env = _load_vecnormalize(vecnormalize_path, eval_env)
        else:
            env = VecNormalize(env, **cfg["normalize"])
            eval_env = VecNormalize(eval_env, **cfg["normalize"])
        eval_env.training, eval_env.norm_reward = False, False
    return env, eval_env


def _load_vecnormalize(path: Path, venv: VecEnv) -> VecNormalize:
    try:
        return VecNormalize.load(str(path), venv)
    except Exception as exc:  # noqa: BLE001  (pickle errors come in many types)
        raise ModelLoadError(f"cannot load VecNormalize statistics {str(path)!r}: {type(exc).__name__}: {exc}") from exc


# ---------------------------------------------------------------------------------------------
# Callbacks
# ---------------------------------------------------------------------------------------------
class EvalLogCallback(BaseCallback):
    """Runs after each EvalCallback evaluation: appends a row to ``eval/log.csv``."""

    FIELDS = ("timesteps", "mean_reward", "std_reward", "success_rate", "mean_ep_length", "time_s")

    def __init__(self, path: Path):
        super().__init__()
        self.path = path
        self.t0 = time.time()

    def _on_step(self) -> bool:
        ev: EvalCallback = self.parent  # type: ignore[assignment]
        rewards, lengths = ev.evaluations_results[-1], ev.evaluations_length[-1]
        succ = ev._is_success_buffer  # noqa: SLF001  (this evaluation's successes)
        row = dict(
            timesteps=self.num_timesteps, mean_reward=f"{np.mean(rewards):.4f}", std_reward=f"{np.std(rewards):.4f}",
            success_rate=f"{np.mean(succ):.4f}" if succ else "", mean_ep_length=f"{np.mean(lengths):.1f}",
            time_s=f"{time.time() - self.t0:.1f}",
        )
        new = not self.path.exists()
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.FIELDS)
            if new:
                w.writeheader()
            w.writerow(row)
        return True


class KeepLatestReplayCheckpoint(CheckpointCallback):
    """CheckpointCallback that deletes older replay-buffer checkpoints (each is the whole buffer)."""

    def _on_step(self) -> bool:
        out = super()._on_step()
        if self.save_replay_buffer and self.n_calls % self.save_freq == 0:
            newest = Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
            for p in Path(self.save_path).glob(f"{self.name_prefix}_replay_buffer_*_steps.pkl"):
                if p != newest:
                    p.unlink(missing_ok=True)
        return out


def _preload_evaluations(ev: EvalCallback, npz: Path, n_episodes: int) -> None:
    """On resume, keep the earlier evaluations in evaluations.npz (EvalCallback rewrites it)."""
    if not npz.exists():
        return
    try:
        old = np.load(npz)
        results = old["results"]
    except Exception:  # noqa: BLE001
        return
    if results.ndim == 2 and results.shape[1] == n_episodes:
        ev.evaluations_timesteps = old["timesteps"].tolist()
        ev.evaluations_results = results.tolist()
        ev.evaluations_length = old["ep_lengths"].tolist()
        if "successes" in old and len(old["successes"]) == len(results):
            ev.evaluations_successes = old["successes"].tolist()
    else:  # a different --eval-episodes: keep the old file beside the new one
        npz.rename(npz.with_name(f"evaluations.before_{int(old['timesteps'][-1])}.npz"))


# ---------------------------------------------------------------------------------------------
# Models: build, find, load, save
# ---------------------------------------------------------------------------------------------
def _action_noise(cfg: dict, env: VecEnv):
    if cfg["noise_type"] is None:
        return None
    n = env.action_space.shape[0]
    cls = NormalActionNoise if cfg["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n), sigma=cfg["noise_std"] * np.ones(n))


def _zip_timesteps(path: Path) -> int:
    """num_timesteps stored in an SB3 model zip, without loading the networks."""
    if not path.is_file():
        raise ModelLoadError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as z:
            return int(json.loads(z.read("data"))["num_timesteps"])
    except Exception as exc:  # noqa: BLE001
        raise ModelLoadError(f"model file {str(path)!r} is not a readable SB3 model: {type(exc).__name__}: {exc}") from exc


def _companions(model_path: Path) -> tuple[Path, Path]:
    """(replay buffer, VecNormalize) files saved with a model: model.zip or a checkpoint's."""
    m = re.fullmatch(r"(.*)_(\d+)_steps\.zip", model_path.name)
    if m:
        prefix, steps = m.groups()
        d = model_path.parent
        return d / f"{prefix}_replay_buffer_{steps}_steps.pkl", d / f"{prefix}_vecnormalize_{steps}_steps.pkl"
    return model_path.with_name("replay_buffer.pkl"), model_path.with_name("vecnormalize.pkl")


def latest_model(run_dir: Path) -> Path:
    """model.zip or the newest checkpoint, whichever has more timesteps; ModelLoadError if none."""
    candidates = []
    final = run_dir / "model.zip"
    if final.exists():
        candidates.append((_zip_timesteps(final), 1, final))
    for p in (run_dir / "checkpoints").glob("*_steps.zip"):
        m = re.fullmatch(r".*_(\d+)_steps\.zip", p.name)
        if m:
            candidates.append((int(m.group(1)), 0, p))
    if not candidates:
        raise ModelLoadError(f"no model to resume in {str(run_dir)!r}: expected {str(final)!r} or checkpoints/*_steps.zip")
    return max(candidates)[2]


def load_model(algo: str, path: Path, **kwargs) -> BaseAlgorithm:
    """``ALGO.load`` with a clear ModelLoadError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"model file {str(path)!r} does not exist")
    try:
        return ALGOS[algo].load(str(path), **kwargs)
    except Exception as exc:  # noqa: BLE001  (zipfile, pickle, torch and key errors)
        raise ModelLoadError(f"cannot load {algo} model {str(path)!r}: {type(exc).__name__}: {exc}") from exc


def save_run(model: BaseAlgorithm, run_dir: Path) -> list[Path]:
    """Write model.zip, replay_buffer.pkl (off-policy) and vecnormalize.pkl (if any)."""
    saved = [run_dir / "model.zip"]
    model.save(saved[0])
    if getattr(model, "replay_buffer", None) is not None:
        saved.append(run_dir / "replay_buffer.pkl")
        model.save_replay_buffer(saved[-1])
    vn = model.get_vec_normalize_env()
    if vn is not None:
        saved.append(run_dir / "vecnormalize.pkl")
        vn.save(str(saved[-1]))
    return saved


def _plain(x):
    """YAML-safe copy: str subclasses, numpy scalars, tuples and paths become plain types."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if x is None or isinstance(x, (bool, int, float)):
        return x
    return str(x)


def _write_config(cfg: dict, run_dir: Path) -> None:
    tmp = run_dir / "config.yaml.tmp"
    with tmp.open("w") as f:
        f.write("# Resolved by train/train.py; resume with: python train/train.py --resume " + str(run_dir) + "\n")
        yaml.safe_dump(_plain(cfg), f, sort_keys=False, default_flow_style=None, width=100)
    tmp.replace(run_dir / "config.yaml")


def _listing(run_dir: Path) -> str:
    order = ["model.zip", "config.yaml"]
    names = sorted((p.name + ("/" if p.is_dir() else "") for p in run_dir.iterdir()),
                   key=lambda n: (order.index(n) if n in order else len(order), n))
    return ", ".join(names)


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> Path:
    """Train (or resume) from command-line arguments; return the run folder.

    Raises :class:`ConfigError` / :class:`ModelLoadError` (both ValueError) for bad input, and
    ``SystemExit(130)`` after saving when interrupted with Ctrl-C.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    command = " ".join(shlex.quote(a) for a in ["python", "train/train.py", *argv])
    resume_from = None
    if args.resume:
        run_dir = Path(args.resume)
        cfg_path = run_dir / "config.yaml"
        cfg = _read_yaml_file(cfg_path, "run config")
        if not isinstance(cfg, dict) or "algo" not in cfg:
            raise ConfigError(f"{cfg_path} is not a run config written by train/train.py")
        if args.algo is not None and args.algo != cfg["algo"]:
            raise ConfigError(f"--algo {args.algo} does not match the run's algo {cfg['algo']!r} in {cfg_path}")
        # re-validate what is stored (a hand-edited config.yaml gets the same checks)
        stored = dict(cfg["hyperparams"], **{k: cfg[k] for k in RESERVED_KEYS if k in cfg})
        validate_config(cfg["algo"], stored, source=str(cfg_path))
        build_hyperparams(cfg["algo"], cfg["hyperparams"])
        if args.total_timesteps is not None:
            cfg["n_timesteps"] = args.total_timesteps
        # run settings: the stored ones unless given again
        for flag, key in (("eval_freq", "freq"), ("eval_episodes", "episodes")):
            if flag in args.explicit:
                cfg["eval"][key] = getattr(args, flag)
        for flag in ("checkpoint_freq", "device", "torch_threads"):
            if flag in args.explicit or flag not in cfg:
                cfg[flag] = getattr(args, flag)
        resume_from = latest_model(run_dir)
        now_eff = _effective_env_kwargs(cfg["env_id"], cfg["env_kwargs"])
        if now_eff != cfg.get("env_kwargs_effective", now_eff):
            changed = sorted(k for k in set(now_eff) | set(cfg["env_kwargs_effective"])
                             if now_eff.get(k) != cfg["env_kwargs_effective"].get(k))
            warnings.warn(f"env defaults changed since this run started: {changed}", stacklevel=1)
    else:
        cfg = resolve_config(args, command)
        name = args.run_name or f"{cfg['env_id']}__{cfg['algo']}__{cfg['seed']}__{time.strftime('%Y%m%d-%H%M%S')}"
        run_dir = Path(args.run_dir) / name
        if run_dir.exists():
            if args.run_name:
                raise ConfigError(f"run folder {str(run_dir)!r} already exists: pick another --run-name or --resume it")
            k = 1
            while run_dir.with_name(f"{name}_{k}").exists():
                k += 1
            run_dir = run_dir.with_name(f"{name}_{k}")
        run_dir.mkdir(parents=True)
    cfg["run_dir"] = str(run_dir)
    torch.set_num_threads(cfg["torch_threads"])

    try:
        return _run(args, cfg, run_dir, resume_from, command)
    except Exception:
        if resume_from is None and not (run_dir / "model.zip").exists() and not any((run_dir / "checkpoints").glob("*")):
            shutil.rmtree(run_dir, ignore_errors=True)  # setup failed: leave no half-made run folder
        raise


def _run(args: Args, cfg: dict, run_dir: Path, resume_from: Path | None, command: str) -> Path:
    algo, seed = cfg["algo"], cfg["seed"]
    # --- model and envs
    if resume_from is not None:
        replay_path, vn_path = _companions(resume_from)
        start = _zip_timesteps(resume_from) if resume_from.name == "model.zip" else int(re.findall(r"_(\d+)_steps", resume_from.name)[-1])
        if cfg["normalize"] and not vn_path.exists():
            raise ModelLoadError(f"run uses normalize but VecNormalize statistics {str(vn_path)!r} are missing")
        env, eval_env = build_envs(cfg, run_dir, seed + start, vn_path if cfg["normalize"] else None)
        try:
            model = load_model(algo, resume_from, env=env, device=cfg["device"], tensorboard_log=str(run_dir / "tb"))
            if algo in OFF_POLICY and replay_path.exists():
                try:
                    model.load_replay_buffer(replay_path)
                except Exception as exc:  # noqa: BLE001
                    raise ModelLoadError(f"cannot load replay buffer {str(replay_path)!r}: {type(exc).__name__}: {exc}") from exc
        except ModelLoadError:
            _close(env, eval_env)
            raise
        if algo in OFF_POLICY and not replay_path.exists():
            print(f"warning: no replay buffer {replay_path}; continuing with an empty one", file=sys.stderr)
        set_random_seed(seed + model.num_timesteps)
        cfg["resumes"] = list(cfg.get("resumes") or []) + [dict(
            time=_dt.datetime.now().isoformat(timespec="seconds"), command=command,
            model=str(resume_from), timesteps=model.num_timesteps, versions=_versions(),
        )]
        print(f"Resuming {run_dir} from {resume_from} at {model.num_timesteps} timesteps")
    else:
        env, eval_env = build_envs(cfg, run_dir, seed)
        kwargs = build_hyperparams(algo, cfg["hyperparams"])
        noise = _action_noise(cfg, env)
        if noise is not None:
            kwargs["action_noise"] = noise
        try:
            model = ALGOS[algo](cfg["policy"], env, seed=seed, device=cfg["device"],
                                tensorboard_log=str(run_dir / "tb"), **kwargs)
        except (TypeError, ValueError, AssertionError) as exc:
            env.close()
            raise ConfigError(f"{ALGOS[algo].__name__} rejected the hyperparameters {cfg['hyperparams']}: {exc}") from exc
    _write_config(cfg, run_dir)

    # --- callbacks
    n_envs = cfg["n_envs"]
    callbacks: list[BaseCallback] = []
    if cfg["eval"]["freq"] > 0:
        (run_dir / "eval").mkdir(exist_ok=True)
        ev = EvalCallback(
            eval_env, n_eval_episodes=cfg["eval"]["episodes"], eval_freq=max(cfg["eval"]["freq"] // n_envs, 1),
            log_path=str(run_dir / "eval"), deterministic=True, verbose=1,
            callback_after_eval=EvalLogCallback(run_dir / "eval" / "log.csv"),
        )
        _preload_evaluations(ev, run_dir / "eval" / "evaluations.npz", cfg["eval"]["episodes"])
        callbacks.append(ev)
    if cfg["checkpoint_freq"] > 0:
        callbacks.append(KeepLatestReplayCheckpoint(
            max(cfg["checkpoint_freq"] // n_envs, 1), str(run_dir / "checkpoints"), name_prefix="model",
            save_replay_buffer=True, save_vecnormalize=True,
        ))

    # --- learn
    remaining = cfg["n_timesteps"] - model.num_timesteps
    t0, n0 = time.time(), model.num_timesteps
    if remaining <= 0:
        print(f"Nothing to do: the run is at {model.num_timesteps} >= {cfg['n_timesteps']} timesteps")
    else:
        try:
            model.learn(remaining, callback=CallbackList(callbacks), tb_log_name="run",
                        reset_num_timesteps=resume_from is None, progress_bar=not args.no_progress)
        except KeyboardInterrupt:
            saved = save_run(model, run_dir)
            print(f"\nInterrupted at {model.num_timesteps} timesteps; saved {', '.join(p.name for p in saved)} "
                  f"to {run_dir} (continue with --resume {run_dir})", flush=True)
            _close(env, eval_env)
            raise SystemExit(130) from None
        dt = time.time() - t0
        print(f"Trained {model.num_timesteps - n0} timesteps in {dt:.1f} s "
              f"({(model.num_timesteps - n0) / max(dt, 1e-9):.1f} steps/s); total {model.num_timesteps}")
    save_run(model, run_dir)
    _close(env, eval_env)
    print(f"Run saved to {run_dir}: {_listing(run_dir)}", flush=True)
    return run_dir


def _close(*envs: VecEnv) -> None:
    for e in envs:
        try:
            e.close()
        except Exception:  # noqa: BLE001  (workers may already be gone after Ctrl-C)
            pass


# ---------------------------------------------------------------------------------------------
# Loading a trained policy for evaluation
# ---------------------------------------------------------------------------------------------
@dataclass
class LoadedPolicy:
    """What :func:`load_policy` returns.

    Attributes:
        model: the SB3 algorithm (SAC/TD3/PPO), on CPU.
        obs_rms: the VecNormalize statistics (a VecNormalize with ``training=False``,
            ``norm_reward=False`` and no env attached) or None when the run did not normalize.
        env: when ``load_policy`` got an ``env``: it as a VecEnv (a gym.Env is put in a
            DummyVecEnv), wrapped with the statistics when there are any, ready for
            ``stable_baselines3.common.evaluation.evaluate_policy(p.model, p.env)``; else None.
        config: the run's config.yaml as a dict ({} if not found).
        path: the model file that was loaded.
    """

    model: BaseAlgorithm
    obs_rms: VecNormalize | None
    env: VecEnv | None
    config: dict
    path: Path

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """``model.predict`` on RAW observations (normalized here if the run used VecNormalize)."""
        if self.obs_rms is not None:
            obs = self.obs_rms.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def load_policy(run_dir_or_zip: str | Path, env: gym.Env | VecEnv | None = None, algo: str | None = None,
                device: str = "cpu") -> LoadedPolicy:
    """Load a trained model (+ its VecNormalize statistics) for evaluation.

    ``run_dir_or_zip`` is a run folder (loads its ``model.zip``) or a model zip (``model.zip`` or a
    checkpoint ``checkpoints/model_<N>_steps.zip``, whose matching ``vecnormalize`` file is used).
    The algorithm comes from the run's config.yaml, else ``algo``, else the zip's policy class.
    Returns a :class:`LoadedPolicy` (``.predict(raw_obs)``, ``.model``, ``.env``, ...); raises
    :class:`ModelLoadError` naming the file when it is missing or unreadable.
    """
    p = Path(run_dir_or_zip)
    path = p / "model.zip" if p.is_dir() else p
    config = {}
    for d in (path.parent, path.parent.parent):
        if (d / "config.yaml").is_file():
            config = _read_yaml_file(d / "config.yaml", "run config") or {}
            break
    algo = config.get("algo") or algo or _algo_from_zip(path)
    model = load_model(_check_algo(algo), path, device=device)
    _, vn_path = _companions(path)
    obs_rms = vec = None
    if vn_path.exists():
        import pickle

        try:
            with vn_path.open("rb") as f:
                obs_rms = pickle.load(f)  # what VecNormalize.load does, without attaching an env
        except Exception as exc:  # noqa: BLE001
            raise ModelLoadError(f"cannot load VecNormalize statistics {str(vn_path)!r}: {exc}") from exc
        obs_rms.training, obs_rms.norm_reward = False, False
    if env is not None:
        vec = env if isinstance(env, VecEnv) else DummyVecEnv([lambda: env])
        if obs_rms is not None:
            vec = _load_vecnormalize(vn_path, vec)
            vec.training, vec.norm_reward = False, False
    return LoadedPolicy(model=model, obs_rms=obs_rms, env=vec, config=config, path=path)


def _algo_from_zip(path: Path) -> str:
    _zip_timesteps(path)  # clear error if missing/corrupt
    with zipfile.ZipFile(path) as z:
        module = json.loads(z.read("data")).get("policy_class", {}).get("__module__", "")
    for name in ALGOS:
        if f".{name}." in module:
            return name
    raise ModelLoadError(f"cannot tell the algorithm of {str(path)!r} (policy module {module!r}): pass algo=")


if __name__ == "__main__":
    try:
        main()
    except TrainError as exc:
        sys.exit(f"error: {exc}")
