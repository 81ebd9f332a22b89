"""What a training config may hold: the algorithms, reserved keys, per-value checks, validation, loading.

A config file (rl-baselines3-zoo style) is a YAML mapping keyed by env id; each entry holds the
SB3 algorithm's constructor arguments plus the reserved keys in :data:`RESERVED_KEYS` (see
:mod:`dualarm_env.learning.config` for the whole format). :func:`load_config` reads one entry (a
shipped config's name or a YAML path), :func:`validate_config` checks it -- unknown keys and bad
values raise :class:`~dualarm_env.exceptions.ConfigError` naming the key and what was expected --
and :func:`build_hyperparams` turns it into SB3 constructor arguments. No env is built here.
"""

from __future__ import annotations

import copy
import inspect
import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, ClassVar

import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from dualarm_env.common.config import load_yaml, parse_yaml, resolve
from dualarm_env.exceptions import ConfigError
from dualarm_env.learning.algos.caps import CAPSSAC
from dualarm_env.learning.algos.sbx import flax_activation, sbx_sac

__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "EVAL_SEED_OFFSET",
    "NOISE_TYPES",
    "OFF_POLICY",
    "OPTIMIZERS",
    "SAC_FAMILY",
    "RESERVED_KEYS",
    "TRAINER_OWNED",
    "VECNORMALIZE_KEYS",
    "VEC_ENVS",
    "algo_parameters",
    "as_int",
    "build_hyperparams",
    "check_algo",
    "load_config",
    "validate_config",
]


# ---------------------------------------------------------------------------------------------
# Tables: algorithms, names allowed in YAML for torch classes, reserved config keys
# ---------------------------------------------------------------------------------------------
class _Algos(Mapping[str, type[BaseAlgorithm]]):
    """The trainer's algorithms by name; ``sbx_sac`` (optional, JAX) is imported when first looked up."""

    _sb3: ClassVar[dict[str, type[BaseAlgorithm]]] = {"sac": SAC, "td3": TD3, "ppo": PPO, "caps": CAPSSAC}
    _names = ("sac", "td3", "ppo", "caps", "sbx_sac")

    def __getitem__(self, name: str) -> type[BaseAlgorithm]:
        if name == "sbx_sac":
            return sbx_sac()
        return self._sb3[name]

    def __contains__(self, name: object) -> bool:  # without importing the optional backend
        return name in self._names

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


#: ``caps``: SAC with the CAPS smoothness terms in the actor's loss (:mod:`dualarm_env.learning.algos.caps`);
#: ``sbx_sac``: SBX's SAC, JAX (:mod:`dualarm_env.learning.algos.sbx`, optional).
ALGOS: Mapping[str, type[BaseAlgorithm]] = _Algos()
OFF_POLICY = ("sac", "td3", "caps", "sbx_sac")
#: The algorithms that learn SAC's entropy coefficient (``ent_coef: auto``).
SAC_FAMILY = ("sac", "caps", "sbx_sac")

ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "relu": torch.nn.ReLU,
    "tanh": torch.nn.Tanh,
    "elu": torch.nn.ELU,
    "gelu": torch.nn.GELU,
    "leaky_relu": torch.nn.LeakyReLU,
    "silu": torch.nn.SiLU,
    "selu": torch.nn.SELU,
}
OPTIMIZERS: dict[str, type[torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam,
    "adamw": torch.optim.AdamW,
    "rmsprop": torch.optim.RMSprop,
}
#: ``pink``: 1/f noise (:mod:`dualarm_env.learning.algos.pink`): TD3's additive noise, or SAC's and CAPS's own sampling.
NOISE_TYPES = ("normal", "ornstein-uhlenbeck", "pink")
VEC_ENVS = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}

#: Config keys that are not algorithm arguments, with their defaults.
RESERVED_KEYS: dict[str, Any] = {
    "n_timesteps": 1_000_000,  # total training timesteps (--total-timesteps overrides)
    "n_envs": 1,  # number of training envs (--n-envs overrides)
    "vec_env": "dummy",  # "dummy" (in-process) or "subproc" (one process per env)
    "env_kwargs": {},  # keyword arguments of gym.make(env_id, ...): the env's constructor arguments
    "normalize": False,  # VecNormalize: false, true, or a mapping of VecNormalize kwargs
    "policy": "MlpPolicy",  # SB3 policy alias
    # The horizon: gym.make(max_episode_steps=...), the TimeLimit; null keeps the registered one.
    # DualArmCarry-v0's elapsed-time observation follows it.
    "max_episode_steps": None,
    # SAC/TD3 (and CAPS) exploration noise: null, "normal", "ornstein-uhlenbeck" (added to the actions) or
    # "pink" (TD3: added; SAC, CAPS: their own Gaussian sampled with 1/f noise, dualarm_env.learning.algos.pink)
    "noise_type": None,
    "noise_std": 0.1,  # the added noise's standard deviation, in units of the [-1, 1] action box (not SAC's pink)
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


# ---------------------------------------------------------------------------------------------
# Value checks
# ---------------------------------------------------------------------------------------------
def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def as_int(key, x, lo=None, extra=()):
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
        start = parse_yaml(x[4:], key)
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
        raise ConfigError(
            f"policy_kwargs={x!r} is invalid: expected a mapping, e.g. {{net_arch: [256, 256], activation_fn: relu}}"
        )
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
        as_int("train_freq[0]", x[0], 1)
        if x[1] not in ("step", "episode"):
            raise ConfigError(f"train_freq[1]={x[1]!r} is invalid: expected 'step' or 'episode'")
        return x
    try:
        return as_int("train_freq", x, 1)
    except ConfigError:
        raise ConfigError(f"train_freq={x!r} is invalid: expected an int >= 1 or [int, 'step'|'episode']") from None


def _check_ent_coef(algo):
    learned = algo in SAC_FAMILY  # SAC, CAPS and SBX's SAC learn it ("auto"); TD3 and PPO take a number

    def check(x):
        if learned and isinstance(x, str):
            if x == "auto" or (
                x.startswith("auto_") and _is_num(parse_yaml(x[5:], "ent_coef")) and parse_yaml(x[5:], "ent_coef") > 0
            ):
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

    def unit(k):
        return lambda x: _as_num(k, x, 0, 1, lo_open=True)

    def ints(k, lo, **kw):
        return lambda x: as_int(k, x, lo, **kw)

    def opt(check):
        return lambda x: None if x is None else check(x)

    return {
        "learning_rate": lambda x: _as_schedule("learning_rate", x),
        **{
            k: ints(k, 1)
            for k in (
                "buffer_size",
                "batch_size",
                "n_steps",
                "n_epochs",
                "policy_delay",
                "target_update_interval",
                "stats_window_size",
                "n_timesteps",
                "n_envs",
            )
        },
        "learning_starts": ints("learning_starts", 0),
        "verbose": ints("verbose", 0),
        "sde_sample_freq": ints("sde_sample_freq", -1),
        "gradient_steps": ints("gradient_steps", 1, extra=(-1,)),
        "tau": unit("tau"),
        "gamma": unit("gamma"),
        "gae_lambda": lambda x: _as_num("gae_lambda", x, 0, 1),
        "train_freq": _check_train_freq,
        "clip_range": lambda x: _as_schedule("clip_range", x),
        "clip_range_vf": opt(lambda x: _as_schedule("clip_range_vf", x)),
        "ent_coef": _check_ent_coef(algo),
        "target_entropy": lambda x: x if x == "auto" else _as_num("target_entropy", x),
        "vf_coef": lambda x: _as_num("vf_coef", x, 0),
        "max_grad_norm": lambda x: _as_num("max_grad_norm", x, 0, lo_open=True),
        "target_kl": opt(lambda x: _as_num("target_kl", x, 0, lo_open=True)),
        "target_policy_noise": lambda x: _as_num("target_policy_noise", x, 0),
        "target_noise_clip": lambda x: _as_num("target_noise_clip", x, 0),
        "policy_kwargs": _check_policy_kwargs,
        "replay_buffer_kwargs": _mapping("replay_buffer_kwargs"),
        "rollout_buffer_kwargs": _mapping("rollout_buffer_kwargs"),
        "max_episode_steps": opt(ints("max_episode_steps", 1)),
        "noise_std": lambda x: _as_num("noise_std", x, 0),
        "caps_temporal": lambda x: _as_num("caps_temporal", x, 0),
        "caps_spatial": lambda x: _as_num("caps_spatial", x, 0),
        "caps_sigma": lambda x: _as_num("caps_sigma", x, 0, lo_open=True),
    }


def _check_by_default_type(key, value, default):
    """Fallback check for arguments without an explicit rule: the type of the default."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key}={value!r} is invalid: expected true or false")
    elif isinstance(default, int):
        return as_int(key, value)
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


# ---------------------------------------------------------------------------------------------
# Config validation and loading
# ---------------------------------------------------------------------------------------------
def algo_parameters(algo: str) -> dict[str, inspect.Parameter]:
    """The SB3 algorithm's constructor parameters a config may set."""
    params = inspect.signature(ALGOS[algo].__init__).parameters
    return {k: p for k, p in params.items() if k not in ("self", "policy") and k not in TRAINER_OWNED}


def check_algo(algo) -> str:
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}: expected one of {sorted(ALGOS)}")
    return algo


def _check_keys(algo: str, entry: dict, params: dict, where: Callable[[str], str]) -> None:
    owned = sorted(k for k in entry if k in TRAINER_OWNED)
    if owned:
        raise ConfigError(
            f"{where(owned[0])}: key(s) {owned} cannot be set in a config: "
            + "; ".join(f"{k}: {TRAINER_OWNED[k]}" for k in owned)
        )
    unknown = sorted(str(k) for k in entry if k not in params and k not in RESERVED_KEYS)
    if unknown:
        raise ConfigError(
            f"{where(unknown[0])}: unknown key(s) {unknown} for {algo}; allowed keys: reserved "
            f"{sorted(RESERVED_KEYS)} and {ALGOS[algo].__name__} arguments {sorted(params)}"
        )


def _check_reserved(algo: str, out: dict, hyper: dict, params: dict) -> None:
    """Checks of the reserved keys that need more than their own value."""
    if out["vec_env"] not in VEC_ENVS:
        raise ConfigError(f"vec_env={out['vec_env']!r} is invalid: expected one of {sorted(VEC_ENVS)}")
    out["env_kwargs"] = _mapping("env_kwargs")(out["env_kwargs"])
    bad = [k for k in out["env_kwargs"] if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"env_kwargs keys must be argument names (strings), got {bad}")
    gamma = hyper.get("gamma", params["gamma"].default if "gamma" in params else None)
    out["normalize"] = _check_normalize(out["normalize"], gamma)
    if algo == "sbx_sac" and "optimizer_class" in (hyper.get("policy_kwargs") or {}):
        raise ConfigError("policy_kwargs.optimizer_class names a torch optimizer; sbx_sac (JAX) takes optax ones")
    aliases = ALGOS[algo].policy_aliases
    if out["policy"] not in aliases:
        raise ConfigError(f"policy={out['policy']!r} is invalid: expected one of {sorted(aliases)}")
    if out["noise_type"] is not None:
        if algo not in OFF_POLICY:
            raise ConfigError(f"noise_type is for SAC/TD3 only, not {algo}")
        if out["noise_type"] not in NOISE_TYPES:
            raise ConfigError(
                f"noise_type={out['noise_type']!r} is invalid: expected null or one of {list(NOISE_TYPES)}"
            )
        if out["noise_type"] == "pink" and algo == "sbx_sac":
            raise ConfigError("noise_type: pink is for SB3's sac, caps and td3, not sbx_sac (SBX's actor is JAX)")
        if out["noise_type"] == "pink" and hyper.get("use_sde"):
            raise ConfigError("noise_type: pink and use_sde: true both replace SAC's exploration noise: choose one")
    if (
        algo == "ppo"
        and "batch_size" in hyper
        and "n_steps" in hyper
        and hyper["batch_size"] > hyper["n_steps"] * out["n_envs"]
    ):
        raise ConfigError(
            f"batch_size={hyper['batch_size']} is invalid: expected <= n_steps * n_envs = "
            f"{hyper['n_steps'] * out['n_envs']}"
        )


def validate_config(algo: str, entry: dict, source: str = "config", origins: dict[str, str] | None = None) -> dict:
    """Check one env entry of a config file; return it with reserved defaults filled in.

    The result has the reserved keys (:data:`RESERVED_KEYS`) at top level and the algorithm's
    arguments under ``"hyperparams"``. Raises :class:`ConfigError` for an unknown algo, unknown
    key (listing the allowed ones) or bad value (naming what was expected), prefixed with where
    the key came from: ``origins[key]`` (e.g. ``"--hyperparams gamma"``), else ``source`` (the file).
    """
    check_algo(algo)
    if not isinstance(entry, dict):
        raise ConfigError(f"{source} must be a mapping of hyperparameter: value, got {type(entry).__name__}")
    entry = copy.deepcopy(entry)

    def where(key: str) -> str:
        return (origins or {}).get(key, source)

    params = algo_parameters(algo)
    _check_keys(algo, entry, params, where)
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
            raise ConfigError(f"{where(key)}: {exc}") from None
        (out if key in RESERVED_KEYS else hyper)[key] = value
    try:
        _check_reserved(algo, out, hyper, params)
    except ConfigError as exc:
        given = sorted(set((origins or {}).values()))
        raise ConfigError(f"{source}{' with ' + ', '.join(given) if given else ''}: {exc}") from None
    out["hyperparams"] = hyper
    return out


def load_config(
    name_or_path: str | Path,
    algo: str,
    env_id: str = "DualArmCarry-v0",
    overrides: dict | None = None,
    origins: dict[str, str] | None = None,
) -> dict:
    """Read the entry for ``env_id`` from a training config, apply ``overrides``, validate it.

    ``name_or_path``: a shipped config's name (``"sac"``) or a YAML path. ``overrides``: config keys
    (dotted for nesting) set over the file's; ``origins`` says where each came from (default
    ``"overrides"``), so an error blames the command line, not the file. Returns
    :func:`validate_config`'s result. Raises :class:`ConfigError` when the file is missing, not
    YAML, has no entry for ``env_id`` (listing the ids present) or the entry is bad.
    """
    check_algo(algo)
    path = resolve(name_or_path, "train")
    data = load_yaml(path, "config file")
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must be a mapping keyed by env id, got {type(data).__name__}")
    ids = [k for k in data if not str(k).startswith("_")]
    if env_id not in ids:
        raise ConfigError(f"env id {env_id!r} is not in config file {str(path)!r}; env ids present: {ids}")
    entry = data[env_id] or {}
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: entry {env_id!r} must be a mapping of hyperparameter: value")
    entry = copy.deepcopy(entry)
    source, top = f"{path} [{env_id}]", {}
    for key, value in (overrides or {}).items():
        label = (origins or {}).get(key, f"overrides {key}")
        head = key.split(".")[0]
        top[head] = label if head == key or head not in entry else f"{label} (merged into {source})"
        _set_dotted(entry, key, value)
    return validate_config(algo, entry, source=source, origins=top)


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
            kw[key] = LinearSchedule(float(parse_yaml(v[4:], key)), 0.0, 1.0)
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
    pk = kw.get("policy_kwargs")
    if pk and algo == "sbx_sac":  # validated: no optimizer_class
        if "activation_fn" in pk:
            pk["activation_fn"] = flax_activation(pk["activation_fn"])
    elif pk:
        if "activation_fn" in pk:
            pk["activation_fn"] = ACTIVATIONS[pk["activation_fn"]]
        if "optimizer_class" in pk:
            pk["optimizer_class"] = OPTIMIZERS[pk["optimizer_class"]]
    elif "policy_kwargs" in kw:
        kw["policy_kwargs"] = None
    return kw
