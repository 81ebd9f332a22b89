"""A training run's folder (no SB3 here): made once (:func:`new_run_folder`), its config.yaml
written atomically (:func:`write_run_config`) and read back by ``--resume`` (:func:`resume_config`:
re-validated, errors name the file and key), its evaluation and Monitor logs brought back to the
save resumed from (:func:`trim_eval_logs`, :func:`repair_monitors`), one trainer at a time
(:func:`exclusive`), temporaries of a run cut short removed (:func:`remove_temporaries`).
"""

from __future__ import annotations

import contextlib
import io
import os
import shlex
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dualarm_env.common.config import load_yaml
from dualarm_env.common.io import atomic_write_bytes, atomic_write_text
from dualarm_env.exceptions import ConfigError, OutputError
from dualarm_env.learning.config import PROG, Args, effective_env_kwargs, env_changes, env_spec, split_horizon
from dualarm_env.learning.schema import RESERVED_KEYS, as_int, build_hyperparams, check_algo, validate_config

__all__ = [
    "new_run_folder",
    "write_run_config",
    "resume_config",
    "free_name",
    "trim_eval_logs",
    "repair_monitors",
    "exclusive",
    "remove_temporaries",
]


# ---------------------------------------------------------------------------------------------
# The run folder: made once, its config.yaml written atomically, read back by --resume, its logs
# brought back to the save resumed from, one trainer at a time
# ---------------------------------------------------------------------------------------------
def new_run_folder(args: Args, cfg: dict) -> Path:
    """``{run_dir}/{env_id}__{algo}__{seed}__{time}`` (or ``--run-name``), made here; ``_1``, ``_2``... if taken."""
    name = args.run_name or f"{cfg['env_id']}__{cfg['algo']}__{cfg['seed']}__{time.strftime('%Y%m%d-%H%M%S')}"
    for k in range(10_000):
        run_dir = Path(args.run_dir) / (name if k == 0 else f"{name}_{k}")
        try:
            run_dir.mkdir(parents=True)  # not exists()-then-mkdir: two runs started in the same second
            return run_dir
        except FileExistsError:
            if args.run_name:
                raise ConfigError(
                    f"run folder {str(run_dir)!r} already exists: pick another --run-name or --resume it"
                ) from None
    raise ConfigError(f"no free run folder name {name!r}_<k> in {args.run_dir!r}")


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


def write_run_config(cfg: dict, run_dir: Path) -> None:
    """The run's config.yaml, written atomically (a temporary file, then a rename)."""
    head = f"# Resolved by {PROG}; resume with: {PROG} --resume {shlex.quote(str(run_dir))}\n"
    text = yaml.safe_dump(_plain(cfg), sort_keys=False, default_flow_style=None, width=100)
    atomic_write_text(run_dir / "config.yaml", head + text)


def _check_run_record(cfg: dict, path: Path) -> None:
    """The keys of a run's config.yaml that are not a training config's: each named with the file."""
    for key, kind in (("hyperparams", dict), ("env_kwargs", dict), ("eval", dict), ("env_id", str)):
        if not isinstance(cfg.get(key), kind):
            raise ConfigError(f"{path}: {key}={cfg.get(key)!r} is invalid: expected a {kind.__name__}")
    checks: list[tuple[str, Any, int | None]] = [
        ("seed", cfg.get("seed"), None),
        ("eval.seed", cfg["eval"].get("seed"), None),
    ]
    checks += [("eval.freq", cfg["eval"].get("freq"), 0), ("eval.episodes", cfg["eval"].get("episodes"), 1)]
    checks += [(k, cfg[k], lo) for k, lo in (("checkpoint_freq", 0), ("torch_threads", 1)) if k in cfg]
    for key, value, lo in checks:
        try:
            as_int(key, value, lo)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    try:
        env_spec(cfg["env_id"])
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def resume_config(args: Args) -> tuple[dict, Path]:
    """(config, run folder) for ``--resume``: the stored config re-validated, the flags given again applied."""
    assert args.resume is not None
    run_dir = Path(args.resume)
    cfg_path = run_dir / "config.yaml"
    cfg = load_yaml(cfg_path, "run config")
    if not isinstance(cfg, dict) or "algo" not in cfg:
        raise ConfigError(f"{cfg_path} is not a run config written by {PROG}")
    if args.algo is not None and args.algo != cfg["algo"]:
        raise ConfigError(f"--algo {args.algo} does not match the run's algo {cfg['algo']!r} in {cfg_path}")
    try:
        check_algo(cfg["algo"])
    except ConfigError as exc:
        raise ConfigError(f"{cfg_path}: {exc}") from None
    _check_run_record(cfg, cfg_path)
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
    kw, horizon = split_horizon(cfg["env_kwargs"], cfg.get("max_episode_steps"))
    now = effective_env_kwargs(cfg["env_id"], kw, horizon)
    changed = env_changes(cfg.get("env_kwargs_effective", now), now)
    if changed:
        warnings.warn(f"env defaults changed since this run started: {changed}", stacklevel=1)
    return cfg, run_dir


def free_name(path: Path) -> Path:
    k = 1
    while path.exists():
        path = path.with_name(f"{path.stem.split('~')[0]}~{k}{path.suffix}")
        k += 1
    return path


def trim_eval_logs(run_dir: Path, start: int) -> None:
    """On resume, drop the evaluations logged after the save resumed from: their training steps were not saved."""
    npz, log, dropped = run_dir / "eval" / "evaluations.npz", run_dir / "eval" / "log.csv", 0
    if npz.exists():
        try:
            old = dict(np.load(npz))
            keep = old["timesteps"] <= start
        except Exception as exc:  # noqa: BLE001  (damaged outside the trainer: kept aside, not overwritten)
            aside = free_name(npz.with_name("evaluations.unreadable.npz"))
            os.replace(npz, aside)
            print(f"warning: {npz} is unreadable ({type(exc).__name__}: {exc}); moved to {aside.name}", file=sys.stderr)
        else:
            if not keep.all():
                dropped = int((~keep).sum())
                buf = io.BytesIO()
                np.savez(buf, **{k: v[keep] for k, v in old.items() if len(v) == len(keep)})
                atomic_write_bytes(npz, buf.getvalue())
    if log.exists():
        text = log.read_bytes().decode()
        lines = text[: text.rfind("\n") + 1].splitlines(keepends=True)
        kept = [
            s for i, s in enumerate(lines) if i == 0 or (s.split(",")[0].isdigit() and int(s.split(",")[0]) <= start)
        ]
        if kept != lines:
            atomic_write_text(log, "".join(kept))
    if dropped:
        print(f"Dropped {dropped} evaluation(s) logged after {start} timesteps (those steps were not saved)")


def repair_monitors(run_dir: Path) -> None:
    """A monitor CSV row cut short (the trainer killed while writing it) is dropped before the file is appended to."""
    for p in (run_dir / "monitor").glob("*.monitor.csv"):
        data = p.read_bytes()
        if data and not data.endswith(b"\n"):
            atomic_write_bytes(p, data[: data.rfind(b"\n") + 1])


@contextlib.contextmanager
def exclusive(run_dir: Path) -> Iterator[None]:
    """One trainer per run folder: an exclusive lock on ``.lock`` (POSIX), held while it runs."""
    try:
        import fcntl
    except ImportError:  # Windows: no lock
        yield
        return
    with open(run_dir / ".lock", "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            pid = f.read().strip() or "?"
            raise OutputError(f"run folder {str(run_dir)!r} is in use by another {PROG} (pid {pid})") from None
        f.truncate(0)
        f.write(f"{os.getpid()}\n")
        f.flush()
        yield


def remove_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files of atomic writes that were cut short (``.<name>.<random>.tmp``)."""
    gone = [p for p in Path(folder).glob(".*.tmp") if p.is_file()]
    for p in gone:
        p.unlink(missing_ok=True)
    return gone
