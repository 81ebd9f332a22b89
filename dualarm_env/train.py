"""Train SAC, TD3 or PPO (Stable-Baselines3) on ``DualArmCarry-v0``.

Usage (from any directory, after ``pip install dualarm-env[train]``; ``python -m
dualarm_env.train`` and, in a clone, ``python train/train.py`` work the same)::

    dualarm-train --algo sac --seed 0                          # the shipped config "sac"
    dualarm-train --algo sac --config sac_lowpass --seed 0     # another shipped config
    dualarm-train --algo sac --config my_sac.yaml              # a file (relative to the working directory)
    dualarm-train --algo ppo --env-config hard --n-envs 2      # a shipped env preset
    dualarm-train --algo sac --env-kwargs '{"action_mode": "object"}' --env-arg pos_weight=2
    dualarm-train --algo sac --hyperparams learning_starts=500
    dualarm-train --resume runs/DualArmCarry-v0__sac__0__20250101-120000 --total-timesteps 400000

Config files, env arguments and their precedence: :mod:`dualarm_env.train_config`.

Run folder ``{run_dir}/{env_id}__{algo}__{seed}__{YYYYmmdd-HHMMSS}`` (or ``--run-name``)::

    config.yaml          fully resolved config (+ command line, package versions, resume history);
                         a shipped config is recorded by its name, a user file as given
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

Envs are made with ``gymnasium.make(env_id, max_episode_steps=<horizon>, **env_kwargs)``: the
horizon (config key ``max_episode_steps``, null: the registered 250) is passed only there, and
the env's elapsed-time observation follows it. Evaluation runs on a separate env seeded
``seed + 10_000`` (VecNormalize statistics synced from the training env, ``training=False,
norm_reward=False``), deterministic actions.

``--resume RUN_DIR`` reloads ``config.yaml``, the newer of ``model.zip`` and the newest checkpoint
(by timesteps), the matching replay buffer and VecNormalize statistics, and continues counting
timesteps (``reset_num_timesteps=False``) until the config's ``n_timesteps`` (or
``--total-timesteps``), appending to the same monitor, TensorBoard and eval logs. Only the flags
in :data:`~dualarm_env.train_config.RESUME_FLAGS` may be given with it (the rest is fixed by
config.yaml); the eval and checkpoint settings stay the stored ones unless given again. A
checkpoint's replay buffer holds one transition fewer than its step count (SB3 calls callbacks
before storing the step).

Ctrl-C during training saves ``model.zip`` (+ replay buffer, VecNormalize statistics) into the
run folder, prints where, and exits with code 130; resume from there with ``--resume``.

Torch threads (``--torch-threads``, default 1), measured on the project's 2-core CPU VM: SAC
gradient steps (256x256, batch 256) ran at 36-51/s with 1 thread and 4-26/s with 2 (alternating
repeats, two sessions); a 4000-step ``sac`` config run took 29 s with 1 thread and 293 s with 2
(and 78 s vs 211 s in an earlier, ``gradient_steps: 8`` version). The network is too small for
intra-op parallelism to pay off, two threads fight MuJoCo and subprocess envs for the two cores,
and the VM's CPU is shared (repeats vary by up to 40 %). For scale: a 2000-step run of the
default SAC config (all of it before ``learning_starts``: random actions, no updates) ran at
290-530 steps/s, steps after ``learning_starts`` at ~80 steps/s with ``train_freq: 8,
gradient_steps: 4`` (~30-40 steps/s with 8 gradient steps per 8 env steps).

In-process use: :func:`main` (``argv`` list, returns the run folder); :func:`cli` (the
``dualarm-train`` console script: returns the exit code). Loading a trained policy for
evaluation: :func:`dualarm_env.learned.load_policy` (re-exported here).
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
import re
import shlex
import shutil
import signal
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from .config import load_yaml
from .exceptions import ConfigError, DualArmError, ModelLoadError
from .io import atomic_write_text
from .learned import LoadedPolicy, companions, latest_model, load_model, load_policy, load_vecnormalize, zip_timesteps
from .train_config import Args, effective_env_kwargs, env_changes, parse_args, resolve_config, split_horizon, versions
from .train_schema import ALGOS, OFF_POLICY, RESERVED_KEYS, build_hyperparams, load_config, validate_config

__all__ = [
    "ALGOS",
    "Args",
    "ConfigError",
    "LoadedPolicy",
    "ModelLoadError",
    "TrainError",
    "build_envs",
    "build_hyperparams",
    "cli",
    "latest_model",
    "load_config",
    "load_model",
    "load_policy",
    "main",
    "make_env",
    "validate_config",
]

#: The trainer's errors (ConfigError, ModelLoadError, ...): the package's base class, kept under its old name.
TrainError = DualArmError
PROG = "dualarm-train"


# ---------------------------------------------------------------------------------------------
# Envs (CleanRL-style thunk)
# ---------------------------------------------------------------------------------------------
def make_env(
    env_id: str,
    env_kwargs: dict,
    max_episode_steps: int | None = None,
    monitor_file: str | None = None,
    ignore_sigint: bool = False,
) -> Callable[[], gym.Env]:
    """A thunk that builds one Monitor-wrapped env (appending to ``monitor_file`` if it exists).

    The horizon goes only to ``gym.make``'s ``max_episode_steps`` (None: the registered one); an
    old run's ``env_kwargs["max_episode_steps"]`` is read as that horizon.
    """
    env_kwargs, max_episode_steps = split_horizon(env_kwargs, max_episode_steps)

    def thunk() -> gym.Env:
        if ignore_sigint:  # subprocess workers: Ctrl-C is the parent's to handle
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        import dualarm_env  # noqa: F401  (registers the env in subprocess workers)

        env = gym.make(env_id, max_episode_steps=max_episode_steps, **env_kwargs)
        exists = monitor_file is not None and os.path.exists(monitor_file + ".monitor.csv")
        return Monitor(
            env, monitor_file, info_keywords=("is_success",) if monitor_file else (), override_existing=not exists
        )

    return thunk


def build_envs(cfg: dict, run_dir: Path, seed: int, vecnormalize_path: Path | None = None) -> tuple[VecEnv, VecEnv]:
    """Training VecEnv (Monitor CSVs in run_dir/monitor) and a 1-env eval VecEnv seeded seed + 10000."""
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    subproc = cfg["vec_env"] == "subproc"
    env_id, kw, horizon = cfg["env_id"], cfg["env_kwargs"], cfg["max_episode_steps"]
    fns = [make_env(env_id, kw, horizon, str(run_dir / "monitor" / str(i)), subproc) for i in range(cfg["n_envs"])]
    env: Any
    eval_env: Any
    try:
        env = SubprocVecEnv(fns) if subproc else DummyVecEnv(fns)
        eval_env = DummyVecEnv([make_env(env_id, kw, horizon)])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"cannot build {env_id} with env_kwargs {kw}: {exc}") from exc
    env.seed(seed)
    env.action_space.seed(seed)
    eval_env.seed(cfg["eval"]["seed"])
    if cfg["normalize"]:
        if vecnormalize_path is not None:
            env = load_vecnormalize(vecnormalize_path, env)
            env.training = True
            eval_env = load_vecnormalize(vecnormalize_path, eval_env)
        else:
            env = VecNormalize(env, **cfg["normalize"])
            eval_env = VecNormalize(eval_env, **cfg["normalize"])
        eval_env.training, eval_env.norm_reward = False, False
    return env, eval_env


def _close(*envs: VecEnv) -> None:
    for e in envs:
        try:
            e.close()
        except Exception:  # noqa: BLE001, S110  (workers may already be gone after Ctrl-C)
            pass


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
        row = {
            "timesteps": self.num_timesteps,
            "mean_reward": f"{np.mean(rewards):.4f}",
            "std_reward": f"{np.std(rewards):.4f}",
            "success_rate": f"{np.mean(succ):.4f}" if succ else "",
            "mean_ep_length": f"{np.mean(lengths):.1f}",
            "time_s": f"{time.time() - self.t0:.1f}",
        }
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


def _callbacks(cfg: dict, run_dir: Path, eval_env: VecEnv) -> list[BaseCallback]:
    n_envs = cfg["n_envs"]
    callbacks: list[BaseCallback] = []
    if cfg["eval"]["freq"] > 0:
        (run_dir / "eval").mkdir(exist_ok=True)
        ev = EvalCallback(
            eval_env,
            n_eval_episodes=cfg["eval"]["episodes"],
            eval_freq=max(cfg["eval"]["freq"] // n_envs, 1),
            log_path=str(run_dir / "eval"),
            deterministic=True,
            verbose=1,
            callback_after_eval=EvalLogCallback(run_dir / "eval" / "log.csv"),
        )
        _preload_evaluations(ev, run_dir / "eval" / "evaluations.npz", cfg["eval"]["episodes"])
        callbacks.append(ev)
    if cfg["checkpoint_freq"] > 0:
        callbacks.append(
            KeepLatestReplayCheckpoint(
                max(cfg["checkpoint_freq"] // n_envs, 1),
                str(run_dir / "checkpoints"),
                name_prefix="model",
                save_replay_buffer=True,
                save_vecnormalize=True,
            )
        )
    return callbacks


# ---------------------------------------------------------------------------------------------
# Models and run files
# ---------------------------------------------------------------------------------------------
def _action_noise(cfg: dict, env: VecEnv):
    if cfg["noise_type"] is None:
        return None
    n = int(np.prod(env.action_space.shape or (1,)))
    cls = NormalActionNoise if cfg["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n), sigma=cfg["noise_std"] * np.ones(n))


def save_run(model: Any, run_dir: Path) -> list[Path]:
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
    """config.yaml, written atomically (a temporary file, then a rename)."""
    head = f"# Resolved by {PROG}; resume with: {PROG} --resume {shlex.quote(str(run_dir))}\n"
    text = yaml.safe_dump(_plain(cfg), sort_keys=False, default_flow_style=None, width=100)
    atomic_write_text(run_dir / "config.yaml", head + text)


def _listing(run_dir: Path) -> str:
    order = ["model.zip", "config.yaml"]
    names = sorted(
        (p.name + ("/" if p.is_dir() else "") for p in run_dir.iterdir()),
        key=lambda n: (order.index(n) if n in order else len(order), n),
    )
    return ", ".join(names)


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------
def _resume_config(args: Args) -> tuple[dict, Path, Path]:
    """(config, run folder, model to resume from) for ``--resume``; the stored config re-validated."""
    assert args.resume is not None
    run_dir = Path(args.resume)
    cfg_path = run_dir / "config.yaml"
    cfg = load_yaml(cfg_path, "run config")
    if not isinstance(cfg, dict) or "algo" not in cfg:
        raise ConfigError(f"{cfg_path} is not a run config written by {PROG}")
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
    kw, horizon = split_horizon(cfg["env_kwargs"], cfg.get("max_episode_steps"))
    now = effective_env_kwargs(cfg["env_id"], kw, horizon)
    changed = env_changes(cfg.get("env_kwargs_effective", now), now)
    if changed:
        warnings.warn(f"env defaults changed since this run started: {changed}", stacklevel=1)
    return cfg, run_dir, resume_from


def _new_run_folder(args: Args, cfg: dict) -> Path:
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
    return run_dir


def main(argv: list[str] | None = None) -> Path:
    """Train (or resume) from command-line arguments; return the run folder.

    Raises :class:`~dualarm_env.exceptions.ConfigError` / :class:`~dualarm_env.exceptions.ModelLoadError`
    (both ValueError) for bad input, and ``SystemExit(130)`` after saving when interrupted with Ctrl-C.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv, description=__doc__.split("\n")[0], epilog="\n\n".join(__doc__.split("\n\n")[1:3]))
    command = shlex.join([PROG, *argv])
    resume_from = None
    if args.resume:
        cfg, run_dir, resume_from = _resume_config(args)
    else:
        cfg = resolve_config(args, command)
        run_dir = _new_run_folder(args, cfg)
    cfg["run_dir"] = str(run_dir)
    torch.set_num_threads(cfg["torch_threads"])
    try:
        return _run(args, cfg, run_dir, resume_from, command)
    except Exception:
        made = (run_dir / "model.zip").exists() or any((run_dir / "checkpoints").glob("*"))
        if resume_from is None and not made:
            shutil.rmtree(run_dir, ignore_errors=True)  # setup failed: leave no half-made run folder
        raise


def _resumed_model(cfg: dict, run_dir: Path, resume_from: Path, command: str) -> tuple[BaseAlgorithm, VecEnv, VecEnv]:
    """The model of ``resume_from`` on fresh envs, with its replay buffer and statistics."""
    algo, seed = cfg["algo"], cfg["seed"]
    replay_path, vn_path = companions(resume_from)
    if resume_from.name == "model.zip":
        start = zip_timesteps(resume_from)
    else:
        start = int(re.findall(r"_(\d+)_steps", resume_from.name)[-1])
    if cfg["normalize"] and not vn_path.exists():
        raise ModelLoadError(f"run uses normalize but VecNormalize statistics {str(vn_path)!r} are missing")
    env, eval_env = build_envs(cfg, run_dir, seed + start, vn_path if cfg["normalize"] else None)
    try:
        model: Any = load_model(algo, resume_from, env=env, device=cfg["device"], tensorboard_log=str(run_dir / "tb"))
        if algo in OFF_POLICY and replay_path.exists():
            try:
                model.load_replay_buffer(replay_path)
            except Exception as exc:  # noqa: BLE001
                raise ModelLoadError(
                    f"cannot load replay buffer {str(replay_path)!r}: {type(exc).__name__}: {exc}"
                ) from exc
    except ModelLoadError:
        _close(env, eval_env)
        raise
    if algo in OFF_POLICY and not replay_path.exists():
        print(f"warning: no replay buffer {replay_path}; continuing with an empty one", file=sys.stderr)
    set_random_seed(seed + model.num_timesteps)
    cfg["resumes"] = [
        *list(cfg.get("resumes") or []),
        {
            "time": _dt.datetime.now().isoformat(timespec="seconds"),
            "command": command,
            "model": str(resume_from),
            "timesteps": model.num_timesteps,
            "versions": versions(),
        },
    ]
    print(f"Resuming {run_dir} from {resume_from} at {model.num_timesteps} timesteps")
    return model, env, eval_env


def _new_model(cfg: dict, run_dir: Path) -> tuple[BaseAlgorithm, VecEnv, VecEnv]:
    algo, seed = cfg["algo"], cfg["seed"]
    env, eval_env = build_envs(cfg, run_dir, seed)
    kwargs = build_hyperparams(algo, cfg["hyperparams"])
    noise = _action_noise(cfg, env)
    if noise is not None:
        kwargs["action_noise"] = noise
    try:
        model = ALGOS[algo](
            cfg["policy"], env, seed=seed, device=cfg["device"], tensorboard_log=str(run_dir / "tb"), **kwargs
        )
    except (TypeError, ValueError, AssertionError) as exc:
        _close(env, eval_env)
        raise ConfigError(f"{ALGOS[algo].__name__} rejected the hyperparameters {cfg['hyperparams']}: {exc}") from exc
    return model, env, eval_env


def _run(args: Args, cfg: dict, run_dir: Path, resume_from: Path | None, command: str) -> Path:
    if resume_from is not None:
        model, env, eval_env = _resumed_model(cfg, run_dir, resume_from, command)
    else:
        model, env, eval_env = _new_model(cfg, run_dir)
    _write_config(cfg, run_dir)
    callbacks = _callbacks(cfg, run_dir, eval_env)
    remaining = cfg["n_timesteps"] - model.num_timesteps
    t0, n0 = time.time(), model.num_timesteps
    if remaining <= 0:
        print(f"Nothing to do: the run is at {model.num_timesteps} >= {cfg['n_timesteps']} timesteps")
    else:
        try:
            model.learn(
                remaining,
                callback=CallbackList(callbacks),
                tb_log_name="run",
                reset_num_timesteps=resume_from is None,
                progress_bar=not args.no_progress,
            )
        except KeyboardInterrupt:
            saved = save_run(model, run_dir)
            print(
                f"\nInterrupted at {model.num_timesteps} timesteps; saved {', '.join(p.name for p in saved)} "
                f"to {run_dir} (continue with --resume {run_dir})",
                flush=True,
            )
            _close(env, eval_env)
            raise SystemExit(130) from None
        dt = time.time() - t0
        print(
            f"Trained {model.num_timesteps - n0} timesteps in {dt:.1f} s "
            f"({(model.num_timesteps - n0) / max(dt, 1e-9):.1f} steps/s); total {model.num_timesteps}"
        )
    save_run(model, run_dir)
    _close(env, eval_env)
    print(f"Run saved to {run_dir}: {_listing(run_dir)}", flush=True)
    return run_dir


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-train`` command: :func:`main`, with bad input reported as ``error: ...`` (exit code 1)."""
    try:
        main(argv)
    except DualArmError as exc:  # ConfigError, ModelLoadError, InvalidInput
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except SystemExit as exc:  # --help (0), usage errors (2), Ctrl-C after saving (130)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
