"""The trainer's envs and models: the envs of a run, a new model, or the newest intact save of a run resumed.

``--resume RUN_DIR`` reloads ``config.yaml`` and the newest intact save (model.zip or a
checkpoint, checked against its manifest: a damaged or incomplete newer one is named, moved to
``checkpoints/unusable/`` and skipped; a save intact but for a damaged replay_buffer.pkl is resumed
without it, with an empty buffer, when no older save is intact with one), its replay buffer and
VecNormalize statistics, and
continues counting timesteps (``reset_num_timesteps=False``) until the config's ``n_timesteps``
(or ``--total-timesteps``), appending to the same monitor, TensorBoard and eval logs (evaluations
logged after the save resumed from are dropped: their steps were not saved). Only the flags in
:data:`~dualarm_env.learning.config.RESUME_FLAGS` may be given with it (the rest is fixed by
config.yaml); the eval and checkpoint settings stay the stored ones unless given again. One
trainer at a time may use a run folder (a lock on ``.lock``).
"""

from __future__ import annotations

import datetime as _dt
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from dualarm_env.exceptions import ConfigError, ModelLoadError
from dualarm_env.learning import loading as L
from dualarm_env.learning import run_folder as RF
from dualarm_env.learning.algos.pink import attach_pink, pink_action_noise
from dualarm_env.learning.config import split_horizon, versions
from dualarm_env.learning.loading import latest_model, load_model, load_vecnormalize
from dualarm_env.learning.saves import REPLAY_BUFFER
from dualarm_env.learning.schema import ALGOS, OFF_POLICY, build_hyperparams
from dualarm_env.learning.signals import STOP_SIGNALS

__all__ = [
    "action_noise",
    "build_envs",
    "close_envs",
    "horizon",
    "load_save",
    "make_env",
    "new_model",
    "newest_save",
    "pink",
    "resumed_model",
    "set_aside",
    "subproc_vec_env",
]


def make_env(
    env_id: str,
    env_kwargs: dict,
    max_episode_steps: int | None = None,
    monitor_file: str | None = None,
    ignore_sigint: bool = False,
) -> Callable[[], gym.Env]:
    """A thunk that builds one Monitor-wrapped env (appending to ``monitor_file`` if it exists).

    The horizon goes only to ``gym.make``'s ``max_episode_steps`` (None: the registered one); an
    old run's ``env_kwargs["max_episode_steps"]`` is read as that horizon. ``ignore_sigint``
    (subprocess workers): the process ignores SIGINT and SIGTERM; stopping is the trainer's job.
    """
    env_kwargs, max_episode_steps = split_horizon(env_kwargs, max_episode_steps)

    def thunk() -> gym.Env:
        if ignore_sigint:
            for sig in STOP_SIGNALS:
                signal.signal(sig, signal.SIG_IGN)
        import dualarm_env  # noqa: F401  (registers the env in subprocess workers)

        env = gym.make(env_id, max_episode_steps=max_episode_steps, **env_kwargs)
        exists = monitor_file is not None and os.path.exists(monitor_file + ".monitor.csv")
        return Monitor(
            env, monitor_file, info_keywords=("is_success",) if monitor_file else (), override_existing=not exists
        )

    return thunk


def subproc_vec_env(fns: list[Callable[[], gym.Env]]) -> SubprocVecEnv:
    """SubprocVecEnv started with SIGINT and SIGTERM blocked: its workers (and a forkserver started now) inherit
    the mask, so a Ctrl-C to the whole process group cannot kill one before its thunk ignores it."""
    mask = getattr(signal, "pthread_sigmask", None)
    old = mask(signal.SIG_BLOCK, STOP_SIGNALS) if mask else None
    try:
        return SubprocVecEnv(fns)
    finally:
        if mask and old is not None:
            mask(signal.SIG_SETMASK, old)


def build_envs(cfg: dict, run_dir: Path, seed: int, vecnormalize_path: Path | None = None) -> tuple[VecEnv, VecEnv]:
    """Training VecEnv (Monitor CSVs in run_dir/monitor) and a 1-env eval VecEnv seeded seed + 10000."""
    (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
    subproc = cfg["vec_env"] == "subproc"
    env_id, kw, horizon = cfg["env_id"], cfg["env_kwargs"], cfg["max_episode_steps"]
    fns = [make_env(env_id, kw, horizon, str(run_dir / "monitor" / str(i)), subproc) for i in range(cfg["n_envs"])]
    env: Any
    eval_env: Any
    try:
        env = subproc_vec_env(fns) if subproc else DummyVecEnv(fns)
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


def close_envs(*envs: VecEnv) -> None:
    """Close envs; a subprocess worker still alive after that (a failed close) is killed, not left to hang the exit."""
    for e in envs:
        try:
            e.close()
        except Exception:  # noqa: BLE001, S110  (a worker may be gone already)
            pass
        for p in getattr(e.unwrapped, "processes", ()):
            if p.is_alive():
                p.kill()
                p.join(5)


def horizon(cfg: dict) -> int:
    """The episode horizon [steps]: the config's, else the registered TimeLimit's."""
    steps = split_horizon(cfg["env_kwargs"], cfg["max_episode_steps"])[1]
    return int(steps or gym.spec(cfg["env_id"]).max_episode_steps or 1)


def action_noise(cfg: dict, env: VecEnv):
    """Additive action noise (TD3, or SAC with normal/OU noise); SAC's pink noise is its sampling, :func:`pink`."""
    if cfg["noise_type"] is None or (cfg["noise_type"] == "pink" and cfg["algo"] != "td3"):
        return None
    n = int(np.prod(env.action_space.shape or (1,)))
    if cfg["noise_type"] == "pink":
        return pink_action_noise(n, cfg["noise_std"], horizon(cfg), cfg["seed"])
    cls = NormalActionNoise if cfg["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n), sigma=cfg["noise_std"] * np.ones(n))


def pink(cfg: dict, model: BaseAlgorithm, seed: int) -> None:
    """SAC and CAPS with ``noise_type: pink``: pink noise in the actions the actor collects (dualarm_env.learning.algos.pink)."""
    if cfg["noise_type"] == "pink" and cfg["algo"] != "td3":
        attach_pink(model, cfg["n_envs"], horizon(cfg), seed)


def new_model(cfg: dict, run_dir: Path) -> tuple[BaseAlgorithm, VecEnv, VecEnv]:
    algo, seed = cfg["algo"], cfg["seed"]
    env, eval_env = build_envs(cfg, run_dir, seed)
    kwargs = build_hyperparams(algo, cfg["hyperparams"])
    noise = action_noise(cfg, env)
    if noise is not None:
        kwargs["action_noise"] = noise
    try:
        model = ALGOS[algo](
            cfg["policy"], env, seed=seed, device=cfg["device"], tensorboard_log=str(run_dir / "tb"), **kwargs
        )
    except (TypeError, ValueError, AssertionError) as exc:
        close_envs(env, eval_env)
        raise ConfigError(f"{ALGOS[algo].__name__} rejected the hyperparameters {cfg['hyperparams']}: {exc}") from exc
    pink(cfg, model, seed)
    return model, env, eval_env


def load_save(
    cfg: dict, path: Path, run_dir: Path, buffer_problem: str | None = None
) -> tuple[BaseAlgorithm, Path | None]:
    """The model of one save with its replay buffer (no env yet), and its statistics file (checked readable).

    ``buffer_problem``: why the save's replay buffer is not to be loaded (the model resumes with an empty one).
    """
    _, vn_path = L.companions(path)
    off_policy = cfg["algo"] in OFF_POLICY
    replay = L.replay_buffer_of(path) if off_policy and buffer_problem is None else None
    if cfg["normalize"]:
        if not vn_path.exists():
            raise ModelLoadError(f"run uses normalize but VecNormalize statistics {str(vn_path)!r} are missing")
        load_vecnormalize(vn_path)
    model: Any = load_model(cfg["algo"], path, device=cfg["device"], tensorboard_log=str(run_dir / "tb"))
    if replay is not None:
        try:
            model.load_replay_buffer(replay)
        except Exception as exc:  # noqa: BLE001
            raise ModelLoadError(f"cannot load replay buffer {str(replay)!r}: {type(exc).__name__}: {exc}") from exc
        rb, n = model.replay_buffer, model.num_timesteps
        if not rb.full and rb.pos * rb.n_envs != n:  # saved inside a step, by an older version
            print(f"note: {replay.name} holds {rb.pos * rb.n_envs} transitions for {n} timesteps", file=sys.stderr)
    elif off_policy:
        why = buffer_problem or f"it lists none (a run folder keeps one, {REPLAY_BUFFER}, with its newest save)"
        print(f"warning: resuming {path} with an empty replay buffer: {why}", file=sys.stderr)
    return model, (vn_path if cfg["normalize"] else None)


def newest_save(cfg: dict, run_dir: Path) -> tuple[BaseAlgorithm, Path, Path | None]:
    """The newest save of the run that is intact and loads; the newer ones are named and set aside.

    The run's one replay buffer is listed by its newest save only. The newest save intact but for
    that buffer (damaged; or a save cut short between its manifest and the buffer's rename) is the
    spare: resumed with an empty buffer unless the next intact save has a buffer of its own.
    """
    saves = L.run_saves(run_dir)
    if not saves:
        latest_model(run_dir)  # raises: no model to resume
    strict, skipped = L.has_manifests(run_dir), list[tuple[Path, str]]()
    spare: int | None = None  # its index in skipped
    for path in [*saves, None]:  # None: no save left but the spare
        problem = None if path is None else L.save_problem(path, strict)
        if path is not None and problem is not None:
            if spare is None and cfg["algo"] in OFF_POLICY and L.save_problem(path, strict, ignore_buffer=True) is None:
                spare = len(skipped)
            skipped.append((path, problem))
            continue
        tries: list[tuple[Path, str | None, list[tuple[Path, str]]]] = [] if path is None else [(path, None, skipped)]
        if spare is not None and (path is None or L.replay_buffer_of(path) is None):
            tries.insert(0, (*skipped[spare], skipped[:spare]))
            spare = None  # tried once
        for chosen, buffer_problem, newer in tries:
            try:
                model, vn_path = load_save(cfg, chosen, run_dir, buffer_problem)
            except ModelLoadError as exc:
                if buffer_problem is None:
                    skipped.append((chosen, str(exc)))
                continue
            if not strict:  # a run from before manifests: from now on, a save without one is incomplete
                L.adopt_save(chosen)
            set_aside(newer, chosen, run_dir)
            return model, chosen, vn_path
    raise ModelLoadError(
        f"no intact save to resume in {str(run_dir)!r}: " + "; ".join(f"{str(p)!r}: {why}" for p, why in skipped)
    )


def set_aside(skipped: list[tuple[Path, str]], chosen: Path, run_dir: Path) -> None:
    """Name the saves newer than ``chosen`` that were skipped; move the checkpoints among them to
    ``checkpoints/unusable/<time>/`` (kept, never again taken for a save; model.zip is replaced by the next save)."""
    if not skipped:
        return
    dest = run_dir / "checkpoints" / "unusable" / time.strftime("%Y%m%d-%H%M%S")
    for path, problem in skipped:
        print(f"warning: skipped the save {path}: {problem}", file=sys.stderr)
        if path.parent.name == "checkpoints":
            dest.mkdir(parents=True, exist_ok=True)
            for p in (path, L.manifest_path(path), *L.companions(path)):  # the zip first: gone from the saves
                if p.exists():
                    os.replace(p, dest / p.name)
    moved = f" (the skipped checkpoints moved to {dest})" if dest.exists() else ""
    print(f"warning: resuming from {chosen}, the newest intact save{moved}", file=sys.stderr)


def resumed_model(cfg: dict, run_dir: Path, command: str) -> tuple[BaseAlgorithm, VecEnv, VecEnv]:
    """The newest intact save of the run on fresh envs, with its replay buffer and statistics."""
    for folder in (run_dir, run_dir / "checkpoints", run_dir / "eval"):
        RF.remove_temporaries(folder)
    model, path, vn_path = newest_save(cfg, run_dir)
    start = model.num_timesteps
    env, eval_env = build_envs(cfg, run_dir, cfg["seed"] + start, vn_path)
    try:
        model.set_env(env)
    except (AssertionError, ValueError) as exc:
        close_envs(env, eval_env)
        raise ModelLoadError(f"the save {str(path)!r} does not fit the run's env: {exc}") from exc
    pink(cfg, model, cfg["seed"] + start)  # a save does not carry its exploration distribution
    RF.trim_eval_logs(run_dir, start)
    RF.repair_monitors(run_dir)
    set_random_seed(cfg["seed"] + start)
    cfg["resumes"] = [
        *list(cfg.get("resumes") or []),
        {
            "time": _dt.datetime.now().isoformat(timespec="seconds"),
            "command": command,
            "model": str(path),
            "timesteps": start,
            "versions": versions(),
        },
    ]
    print(f"Resuming {run_dir} from {path} at {start} timesteps", flush=True)
    return model, env, eval_env
