"""The sweep's spec: :class:`SweepSpec` (the keys of a sweep file), its validation and :func:`load_spec`.

Defaults < sweep file < command line; see :mod:`dualarm_env.sweep.command` for what each key means.
Standard library and the package's config loader only: no Ray, no trainer.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shlex
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dualarm_env.common.config import CONFIG_DIR, load_yaml
from dualarm_env.exceptions import ConfigError

__all__ = [
    "ALGO_NAMES",
    "DISTRIBUTIONS",
    "METRICS",
    "PROG",
    "SEARCHES",
    "SPEC_FIELDS",
    "SWEEP_DIR",
    "SWEEP_OWNED_FLAGS",
    "SweepSpec",
    "is_num",
    "load_spec",
]

PROG = "dualarm-sweep"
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
        numbers = isinstance(args, list) and len(args) == 2 and all(is_num(a) for a in args)
        if not numbers or not args[0] < args[1]:
            raise ConfigError(f"{what}: {kind} expects [low, high] with low < high, got {args!r}")
        if kind in ("randint", "lograndint") and not all(isinstance(a, int) for a in args):
            raise ConfigError(f"{what}: {kind} expects two ints, got {args!r}")
        if kind.startswith("log") and args[0] <= 0:
            raise ConfigError(f"{what}: {kind} expects low > 0, got {args!r}")
        out[str(key)] = {kind: list(args)}
    return out


def is_num(x: Any) -> bool:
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
