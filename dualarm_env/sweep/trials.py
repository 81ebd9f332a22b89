"""A sweep's trials: :class:`TrialPoint` (what one trains, its name), :class:`TrialSettings` (what all
share, the trainer command), the grid's points and their validation through the trainer's own parser.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dualarm_env.common.config import resolve
from dualarm_env.exceptions import ConfigError
from dualarm_env.sweep.spec import SweepSpec

__all__ = [
    "TrialPoint",
    "TrialSettings",
    "check_points",
    "n_trials",
    "settings_for",
    "trial_env_configs",
    "trial_points",
]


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


def trial_env_configs(spec: SweepSpec) -> list[str | None]:
    return [_as_given(e, "env") for e in spec.env_configs] or [None]


def trial_points(spec: SweepSpec, settings: TrialSettings) -> list[TrialPoint]:
    """A grid's trials (configs x env presets x space x seeds), in order; a search's are drawn as it runs."""
    if spec.search != "grid":
        raise ConfigError("a search's trials are drawn by Optuna while it runs")
    keys = list(spec.space)
    points = []
    for config, env, values, seed in itertools.product(
        list(settings.algos),
        trial_env_configs(spec),
        itertools.product(*(spec.space[k]["choice"] for k in keys)),
        spec.seeds,
    ):
        points.append(TrialPoint(config, env, seed, tuple(sorted(zip(keys, values)))))
    return points


def n_trials(spec: SweepSpec, settings: TrialSettings) -> int:
    return int(spec.num_samples or 0) if spec.search == "optuna" else len(trial_points(spec, settings))


def check_points(spec: SweepSpec, settings: TrialSettings) -> None:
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
            TrialPoint(c, e, spec.seeds[0], hp) for c in settings.algos for e in trial_env_configs(spec) for hp in ends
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
