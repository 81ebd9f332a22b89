"""The trainer's command line and config files: parsing, validation, resolution (no env is built here).

Config file (rl-baselines3-zoo style; ``--config``: a shipped name such as ``sac`` or
``sac_lowpass`` -- see :func:`dualarm_env.common.config.available` -- or a YAML path, relative to the
working directory): a YAML mapping keyed by env id; each entry holds the SB3 algorithm's
constructor arguments (``inspect.signature(SAC.__init__)``, minus ``env``, ``seed``, ``device`` and
``tensorboard_log``, which the trainer sets) plus the reserved keys in :data:`RESERVED_KEYS`.
Top-level keys starting with ``_`` are templates for YAML anchors (``_defaults: &defaults`` ...
``<<: *defaults``), not env ids. ``policy_kwargs`` is a plain mapping; ``activation_fn`` /
``optimizer_class`` are names looked up in :data:`ACTIVATIONS` / :data:`OPTIMIZERS` (never
evaluated). ``learning_rate`` and ``clip_range`` take a number or ``"lin_<start>"`` (linear decay
to 0). Everything is validated before any env is built; unknown keys and bad values raise
:class:`~dualarm_env.exceptions.ConfigError` naming the key and what was expected. CLI flags
override the file: ``--total-timesteps``, ``--n-envs``, ``--vec-env``, ``--hyperparams k=v`` (any
config key, dotted for nesting: ``policy_kwargs.net_arch=[64,64]``) and the env arguments. Env
arguments are merged in this order, later wins: the file's ``env_kwargs``, ``--env-config`` (an
env preset: a shipped name such as ``hard`` or a YAML path), ``--env-kwargs``, ``--env-arg``. For
``DualArmCarry-v0`` they are checked against :class:`dualarm_env.envs.carry.params.EnvParams`.

The horizon is set once: the reserved key ``max_episode_steps`` (null: the registered 250) is
gym.make's ``max_episode_steps`` (the TimeLimit), which the env's elapsed-time observation
follows; an env argument ``max_episode_steps`` is read as that key (a different value is an error).

How long a run trains: :func:`timestep_plan` (SB3 stops only between whole rollouts, so a run
can end past its total) and :func:`check_training_happens` (a SAC/TD3 run that would end before
its first gradient step is refused).

The run folder's own files (its config.yaml, resume, logs, the one-trainer lock) are
:mod:`dualarm_env.learning.run_folder`.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import inspect
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from dualarm_env._version import __version__
from dualarm_env.common.config import available, load_yaml, parse_yaml, resolve
from dualarm_env.envs.carry.params import PARAM_NAMES, EnvParams
from dualarm_env.exceptions import ConfigError, InvalidInput
from dualarm_env.learning.schema import (
    ALGOS,
    EVAL_SEED_OFFSET,
    OFF_POLICY,
    RESERVED_KEYS,
    VEC_ENVS,
    algo_parameters,
    as_int,
    build_hyperparams,
    check_algo,
    load_config,
    validate_config,
)

__all__ = [
    "ALGOS",
    "ENV_EXTRA_ARGS",
    "RESERVED_KEYS",
    "RESUME_FLAGS",
    "Args",
    "TimestepPlan",
    "algo_parameters",
    "build_hyperparams",
    "check_training_happens",
    "effective_env_kwargs",
    "env_arguments",
    "load_config",
    "parse_args",
    "resolve_config",
    "split_horizon",
    "timestep_plan",
    "validate_config",
]

PROG = "dualarm-train"

#: DualArmCarry-v0's constructor arguments besides the EnvParams fields.
ENV_EXTRA_ARGS = ("config", "render_mode", "width", "height", "camera_name")


# ---------------------------------------------------------------------------------------------
# Command line: a documented dataclass, turned into argparse flags
# ---------------------------------------------------------------------------------------------
def _arg(default, help: str, **kw):
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class Args:
    algo: str | None = _arg(
        None,
        "algorithm: sac, td3, ppo, caps (SAC + CAPS smoothness) or sbx_sac (SBX's SAC, JAX, optional) "
        "(taken from config.yaml with --resume)",
    )
    config: str | None = _arg(
        None,
        f"training config: a shipped name ({', '.join(available('train'))}) "
        "or a YAML path (default: the shipped config named after --algo)",
    )
    seed: int = _arg(0, "seed of the model and training envs; the eval env gets seed + 10000")
    env_id: str = _arg("DualArmCarry-v0", "Gymnasium env id (the key looked up in the config file)")
    env_kwargs: str | None = _arg(None, 'env arguments as a YAML/JSON mapping, e.g. \'{"action_mode": "master"}\'')
    env_arg: list[str] = _arg(None, "one env argument KEY=VALUE (YAML-parsed value); repeatable", action="append")
    env_config: str | None = _arg(None, f"env preset: a shipped name ({', '.join(available('env'))}) or a YAML path")
    hyperparams: list[str] = _arg(
        None, "override a config key KEY=VALUE (YAML value, dotted keys nest); repeatable", action="append"
    )
    n_envs: int | None = _arg(None, "number of training envs (overrides the config)")
    vec_env: str | None = _arg(None, "dummy or subproc (overrides the config)", choices=tuple(VEC_ENVS))
    total_timesteps: int | None = _arg(
        None, "total training timesteps (overrides n_timesteps; with --resume: the new total)"
    )
    device: str = _arg("cpu", "torch device: cpu, cuda or auto")
    torch_threads: int = _arg(1, "torch.set_num_threads (1 was fastest for SAC on a 2-core machine)")
    run_dir: str = _arg("runs", "parent folder of run folders")
    run_name: str | None = _arg(None, "run folder name (default {env_id}__{algo}__{seed}__{YYYYmmdd-HHMMSS})")
    resume: str | None = _arg(None, "continue the run in this run folder")
    eval_freq: int = _arg(10_000, "evaluate every N training timesteps (0 disables)")
    eval_episodes: int = _arg(10, "episodes per evaluation")
    checkpoint_freq: int = _arg(
        50_000, "checkpoint the model every N training timesteps (0 disables; the replay buffer is not copied)"
    )
    no_progress: bool = _arg(False, "no progress bar")
    explicit: frozenset = field(default=frozenset(), metadata={"cli": False})  # flags given on the command line


#: What --resume may change; everything else is fixed by the run's config.yaml.
RESUME_FLAGS = (
    "resume",
    "algo",
    "total_timesteps",
    "device",
    "torch_threads",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "no_progress",
)


def _parser(description: str, epilog: str | None) -> tuple[argparse.ArgumentParser, list[dataclasses.Field]]:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
    return parser, fields


def parse_args(
    argv: list[str] | None = None,
    description: str = "Train SAC, TD3 or PPO on DualArmCarry-v0.",
    epilog: str | None = None,
) -> Args:
    """Parse the command line into :class:`Args`; usage errors exit with code 2."""
    parser, fields = _parser(description, epilog)
    ns = vars(parser.parse_args(argv))
    explicit = frozenset(k for k, v in ns.items() if v is not None)
    values: dict[str, Any] = {f.name: f.default if ns[f.name] is None else ns[f.name] for f in fields}
    args = Args(**values, explicit=explicit)
    if args.resume is not None:
        fixed = sorted(explicit - set(RESUME_FLAGS))
        if fixed:
            parser.error(
                f"{', '.join('--' + k.replace('_', '-') for k in fixed)}: cannot be changed with --resume "
                f"(the run's config.yaml fixes them); allowed with --resume: "
                f"{', '.join('--' + k.replace('_', '-') for k in RESUME_FLAGS)}"
            )
    if args.resume is None and args.algo is None:
        parser.error(f"--algo is required (one of {', '.join(ALGOS)}) unless --resume is given")
    for name in ("eval_freq", "eval_episodes", "checkpoint_freq", "torch_threads", "n_envs", "total_timesteps"):
        v = getattr(args, name)
        lo = 1 if name in ("eval_episodes", "torch_threads", "n_envs", "total_timesteps") else 0
        if v is not None and v < lo:
            parser.error(f"--{name.replace('_', '-')}={v} is invalid: expected an int >= {lo}")
    return args


def _parse_kv(item: str, flag: str) -> tuple[str, Any]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{flag} {item!r} is invalid: expected KEY=VALUE")
    return key.strip(), parse_yaml(value, f"{flag} {key.strip()} value {value!r}")


# ---------------------------------------------------------------------------------------------
# Env arguments
# ---------------------------------------------------------------------------------------------
def env_spec(env_id: str):
    """``gymnasium.spec(env_id)``, a ConfigError naming the id when it is not registered."""
    try:
        return gym.spec(env_id)
    except gym.error.Error as exc:
        raise ConfigError(f"env id {env_id!r} is not registered with Gymnasium: {exc}") from exc


def _creator(env_id: str):
    creator = env_spec(env_id).entry_point
    return gym.envs.registration.load_env_creator(creator) if isinstance(creator, str) else creator


def _is_dualarm(env_id: str) -> bool:
    from dualarm_env.envs.carry.env import DualArmCarryEnv

    return isinstance(c := _creator(env_id), type) and issubclass(c, DualArmCarryEnv)  # a suite task too


def _signature_parameters(env_id: str) -> dict[str, inspect.Parameter] | None:
    """Another env's constructor keyword parameters, or None if it takes **kwargs or is unknown."""
    try:
        params = inspect.signature(_creator(env_id)).parameters
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return None
    return {k: p for k, p in params.items() if k != "self"}


def env_arguments(env_id: str) -> set[str] | None:
    """The env's allowed constructor arguments (None: unknown, anything goes).

    DualArmCarry-v0: the :class:`~dualarm_env.envs.carry.params.EnvParams` fields and :data:`ENV_EXTRA_ARGS`;
    another env: its constructor's signature.
    """
    if _is_dualarm(env_id):
        return set(PARAM_NAMES) | set(ENV_EXTRA_ARGS)
    params = _signature_parameters(env_id)
    return None if params is None else set(params)


def effective_env_kwargs(env_id: str, env_kwargs: dict, max_episode_steps: int | None = None) -> dict:
    """Every env parameter's value as the env will see it (YAML-able; for the run record).

    DualArmCarry-v0 and the suite: ``EnvParams.build(config, **env_kwargs).as_dict()`` (defaults <
    preset, the given one or the id's registered one < explicit), with the horizon (``max_episode_steps``, else the registered one) filled in when the
    parameters leave it to the TimeLimit. Another env: its constructor defaults overlaid with env_kwargs.
    """
    if _is_dualarm(env_id):
        kw = {k: v for k, v in env_kwargs.items() if k not in ENV_EXTRA_ARGS}
        try:  # the preset: the given one, else the id's registered one (a task of the suite)
            eff = EnvParams.build(env_kwargs.get("config", env_spec(env_id).kwargs.get("config")), **kw).as_dict()
        except InvalidInput as exc:
            raise ConfigError(f"env arguments {env_kwargs}: {exc}") from exc
        if eff.get("max_episode_steps") is None:
            eff["max_episode_steps"] = max_episode_steps or env_spec(env_id).max_episode_steps
        return eff
    params = _signature_parameters(env_id) or {}
    eff = {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}
    eff.update(env_kwargs)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in eff.items()}


def env_changes(stored: dict, now: dict) -> list[str]:
    """Env parameters whose effective value differs between a run's record and now."""
    keys = (set(stored) | set(now)) - set(ENV_EXTRA_ARGS)
    return sorted(k for k in keys if stored.get(k) != now.get(k))


def split_horizon(env_kwargs: dict, max_episode_steps: int | None) -> tuple[dict, int | None]:
    """``env_kwargs`` without ``max_episode_steps``, and the one horizon (gym.make's ``max_episode_steps``)."""
    kw = dict(env_kwargs)
    value = kw.pop("max_episode_steps", None)
    if value is None:
        return kw, max_episode_steps
    value = as_int("env argument max_episode_steps", value, 1)
    if max_episode_steps is not None and value != max_episode_steps:
        raise ConfigError(
            f"env argument max_episode_steps={value} contradicts max_episode_steps={max_episode_steps}: the horizon "
            "is set once, by the config key max_episode_steps (gym.make's TimeLimit; the env's elapsed-time "
            "observation follows it)"
        )
    return kw, value


def _merge_env_kwargs(args: Args, from_file: dict, file_label: str) -> tuple[dict, dict[str, str]]:
    """The file's env_kwargs < --env-config < --env-kwargs < --env-arg; and where each key's value came from."""
    env_kwargs, origins = dict(from_file), dict.fromkeys(from_file, f"{file_label} env_kwargs")

    def update(values: dict, label: str) -> None:
        env_kwargs.update(values)
        origins.update(dict.fromkeys(values, label))

    if args.env_config:
        try:
            preset_path = resolve(args.env_config, "env")
        except ConfigError as exc:
            raise ConfigError(f"--env-config: {exc}") from None
        preset = load_yaml(preset_path, "--env-config") or {}
        if not isinstance(preset, dict):
            raise ConfigError(f"--env-config {args.env_config!r} must be a mapping of env argument: value")
        update(preset, f"--env-config {str(preset_path)!r}")
    if args.env_kwargs:
        extra = parse_yaml(args.env_kwargs, "--env-kwargs")
        if not isinstance(extra, dict):
            raise ConfigError(
                f'--env-kwargs {args.env_kwargs!r} is invalid: expected a mapping, e.g. \'{{"action_mode": "master"}}\''
            )
        update(extra, "--env-kwargs")
    update(dict(_parse_kv(item, "--env-arg") for item in (args.env_arg or [])), "--env-arg")
    return env_kwargs, origins


def _blame(exc: Exception, origins: dict[str, str]) -> str:
    """An env-argument error prefixed with where the offending key's value came from."""
    m = re.search(r"\b(\w+)=", str(exc))
    return f"{origins[m.group(1)]}: {exc}" if m and m.group(1) in origins else str(exc)


# ---------------------------------------------------------------------------------------------
# Resolve: config file + CLI -> one dict, written to config.yaml
# ---------------------------------------------------------------------------------------------
def versions() -> dict[str, str]:
    import mujoco
    import stable_baselines3

    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "dualarm_env": __version__,
    }


def _as_given(arg: str, path: Path) -> str:
    """How a run records a config: a shipped config by its name, a user file as given."""
    return str(arg) if Path(arg) == path else path.stem


def resolve_config(args: Args, command: str) -> dict:
    """Everything a run needs, validated, as plain YAML-able data (no env is built).

    Errors name where the bad value came from: the config file and key, ``--hyperparams KEY``,
    ``--env-config FILE``, ``--env-kwargs`` or ``--env-arg``.
    """
    algo = check_algo(args.algo)
    config_arg = args.config or algo
    try:
        config_path = resolve(config_arg, "train")
    except ConfigError as exc:
        raise ConfigError(f"--config: {exc}") from None
    overrides = dict(_parse_kv(item, "--hyperparams") for item in (args.hyperparams or []))
    origins = {k: f"--hyperparams {k}" for k in overrides}
    for key, value, flag in (
        ("n_timesteps", args.total_timesteps, "--total-timesteps"),
        ("n_envs", args.n_envs, "--n-envs"),
        ("vec_env", args.vec_env, "--vec-env"),
    ):
        if value is not None:
            overrides[key], origins[key] = value, flag
    cfg = load_config(config_path, algo, args.env_id, overrides, origins=origins)
    env_kwargs, env_origins = _merge_env_kwargs(args, cfg["env_kwargs"], f"{config_path} [{args.env_id}]")
    try:
        env_kwargs, cfg["max_episode_steps"] = split_horizon(env_kwargs, cfg["max_episode_steps"])
        allowed = env_arguments(args.env_id)
        unknown = sorted(set(env_kwargs) - allowed) if allowed is not None else []
        if unknown:
            given = "; ".join(f"{k} by {env_origins[k]}" for k in unknown)
            raise ConfigError(
                f"unknown env argument(s) {unknown} for {args.env_id} ({given}); allowed: {sorted(allowed or ())}"
            )
        effective = effective_env_kwargs(args.env_id, env_kwargs, cfg["max_episode_steps"])
    except ConfigError as exc:
        raise ConfigError(_blame(exc, env_origins)) from None
    build_hyperparams(algo, cfg["hyperparams"])  # fails here, before any env, if it cannot convert
    hyper = cfg.pop("hyperparams")
    return {
        "algo": algo,
        "env_id": args.env_id,
        "seed": args.seed,
        "config_file": _as_given(config_arg, config_path),
        **{k: cfg[k] for k in RESERVED_KEYS if k != "env_kwargs"},
        "env_kwargs": env_kwargs,
        "env_config": args.env_config,
        "env_kwargs_effective": effective,
        "hyperparams": hyper,
        "eval": {
            "freq": args.eval_freq,
            "episodes": args.eval_episodes,
            "seed": args.seed + EVAL_SEED_OFFSET,
            "deterministic": True,
        },
        "checkpoint_freq": args.checkpoint_freq,
        "device": args.device,
        "torch_threads": args.torch_threads,
        "command": command,
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "versions": versions(),
        "resumes": [],
    }


# ---------------------------------------------------------------------------------------------
# How many timesteps a run trains: SB3 checks the total only between whole rollouts
# ---------------------------------------------------------------------------------------------
def _setting(cfg: dict, key: str) -> Any:
    """A hyperparameter of the run: its config's value, else the algorithm's default."""
    if key in cfg["hyperparams"]:
        return cfg["hyperparams"][key]
    return algo_parameters(cfg["algo"])[key].default


@dataclass(frozen=True)
class TimestepPlan:
    """Where SB3 will stop a run, and why that can be past the total asked for.

    SB3's ``learn`` loop checks the total only between rollouts, and a rollout is never cut
    short: SAC/TD3 (CAPS, SBX) collect ``train_freq`` steps of every env, PPO ``n_steps`` steps
    of every env. A run therefore ends at the first rollout end at or past its total.
    """

    asked: int  # the run's total: n_timesteps, or --total-timesteps [timesteps]
    start: int  # timesteps already trained (a resumed save's) [timesteps]
    rollout: int | None  # timesteps per rollout; None: train_freq counts episodes, whose length varies
    rollout_text: str  # what a rollout is, e.g. "train_freq=8 steps x 1 env = 8 timesteps"

    @property
    def end(self) -> int | None:
        """The timesteps at which the run will stop (None: not known in advance)."""
        if self.asked <= self.start:
            return self.start
        if self.rollout is None:
            return None
        return self.start + -(-(self.asked - self.start) // self.rollout) * self.rollout

    def why(self, ran_to: int) -> str:
        """Why a run that ended at ``ran_to`` timesteps did not end at the total asked for ('' if it did)."""
        if ran_to == self.asked:
            return ""
        return (
            f"not the {self.asked} asked: SB3 trains in whole rollouts ({self.rollout_text}) "
            f"and stops after the first that reaches {self.asked}"
        )


def timestep_plan(cfg: dict, start: int = 0) -> TimestepPlan:
    """How a run of ``cfg`` (a resolved config) continued from ``start`` timesteps will end."""
    n_envs, envs = cfg["n_envs"], f"{cfg['n_envs']} env" + ("s" if cfg["n_envs"] > 1 else "")
    if cfg["algo"] in OFF_POLICY:
        freq = _setting(cfg, "train_freq")
        n, unit = (int(freq), "step") if isinstance(freq, (int, float)) else (int(freq[0]), str(freq[1]))
        if unit == "episode":
            return TimestepPlan(cfg["n_timesteps"], start, None, f"train_freq={n} episode(s) x {envs}")
        text = f"train_freq={n} steps x {envs} = {n * n_envs} timesteps"
        return TimestepPlan(cfg["n_timesteps"], start, n * n_envs, text)
    n_steps = int(_setting(cfg, "n_steps"))
    text = f"n_steps={n_steps} x {envs} = {n_steps * n_envs} timesteps"
    return TimestepPlan(cfg["n_timesteps"], start, n_steps * n_envs, text)


def check_training_happens(cfg: dict, total_from: str, resume: bool = False) -> None:
    """ConfigError when a SAC/TD3 (CAPS, SBX) run would end before its first gradient step.

    SB3 takes random actions and makes no update until more than ``learning_starts`` timesteps
    are collected (counted from the run's start, also after a resume); the run ends where
    :func:`timestep_plan` says (or, train_freq in episodes, at its total at the earliest). PPO is
    not checked: it updates after every rollout, its first included, however short the total.
    ``total_from``: the total as it was given (``--total-timesteps 1500``, ``n_timesteps: 1500 in ...``).
    """
    if cfg["algo"] not in OFF_POLICY:
        return
    starts, plan = int(_setting(cfg, "learning_starts")), timestep_plan(cfg)
    end = plan.asked if plan.end is None else plan.end
    if end > starts:
        return
    ends = "" if end == plan.asked else f" (whole rollouts: {plan.rollout_text})"
    lower = (
        "learning_starts is fixed by the run's config.yaml"
        if resume
        else f"or lower learning_starts below {end} with --hyperparams learning_starts=N"
    )
    raise ConfigError(
        f"{total_from} trains nothing: {cfg['algo']} makes no gradient step until more than "
        f"learning_starts={starts} timesteps are collected (random actions until then), and the run ends at "
        f"{end}{ends}. Give --total-timesteps above {starts} ({lower})"
    )
