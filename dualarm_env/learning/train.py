"""Train SAC, TD3, PPO (Stable-Baselines3), CAPS (SAC with a smoothness-regularised actor) or SBX's SAC on ``DualArmCarry-v0``.

Developer notes (``dualarm-train --help`` shows :data:`HELP_DESCRIPTION` and :data:`HELP_EPILOG`
instead). Over 600 lines for now: the signal handling and the atomic, manifest-checked saves that
make a run folder always resumable live here next to the loop they guard; they are the next thing
to move into a module of their own.

Usage (from any directory, after ``pip install dualarm-env[train]``; ``python -m
dualarm_env.learning.train`` and, in a clone, ``python train/train.py`` work the same)::

    dualarm-train --algo sac --seed 0                          # the shipped config "sac"
    dualarm-train --algo sac --config sac_lowpass --seed 0     # another shipped config
    dualarm-train --algo sac --config my_sac.yaml              # a file (relative to the working directory)
    dualarm-train --algo caps --config caps_residual           # CAPS (dualarm_env.learning.algos.caps): no config named "caps"
    dualarm-train --algo sbx_sac --config sac_lowpass          # SBX's SAC, JAX (dualarm_env.learning.algos.sbx; extra [sbx])
    dualarm-train --algo ppo --env-config hard --n-envs 2      # a shipped env preset
    dualarm-train --algo sac --env-kwargs '{"action_mode": "object"}' --env-arg pos_weight=2
    dualarm-train --algo sac --hyperparams learning_starts=500
    dualarm-train --resume runs/DualArmCarry-v0__sac__0__20250101-120000 --total-timesteps 400000

Config files, env arguments and their precedence: :mod:`dualarm_env.learning.config`.

Run folder ``{run_dir}/{env_id}__{algo}__{seed}__{YYYYmmdd-HHMMSS}`` (or ``--run-name``)::

    config.yaml          fully resolved config (+ command line, package versions, resume history);
                         a shipped config is recorded by its name, a user file as given
    model.zip            the last save (end of training, or Ctrl-C), with vecnormalize.pkl (when
    vecnormalize.pkl     ``normalize`` is on); model.json is its manifest
    replay_buffer.pkl    (SAC/TD3) the newest save's replay buffer: one file per run folder,
                         rewritten (atomically) by every save and listed by the newest save's
                         manifests only. SB3 pickles the whole buffer, all ``buffer_size`` rows,
                         filled or not, so it has its full size from the first save on
    checkpoints/         every save, as model_<N>_steps.zip, model_vecnormalize_<N>_steps.pkl and
                         the manifest model_<N>_steps.json: every ``--checkpoint-freq`` steps, and
                         the last save (no replay buffer: the newest is replay_buffer.pkl)
    monitor/             one Monitor CSV per training env (with ``is_success``)
    tb/                  TensorBoard logs
    eval/                evaluations.npz (EvalCallback: timesteps, results, ep_lengths,
                         successes) and log.csv (timesteps, mean_reward, std_reward,
                         success_rate, mean_ep_length, time_s = wall seconds since this
                         process started), one row per evaluation

Length. SB3 stops only between whole rollouts (:func:`~dualarm_env.learning.config.timestep_plan`):
a run ends at the first rollout end at or past its total (``train_freq: 8``, 1500 asked: 1504),
and the trainer says so at the start and the end. A SAC/TD3 run that would end at or before
``learning_starts`` (no gradient step) is refused before a run folder is made
(:func:`~dualarm_env.learning.config.check_training_happens`). At the start the trainer prints what
the run folder will hold (:func:`replay_buffer_file_bytes`, :func:`model_file_bytes`), at the end
what it holds.

Saves. Every file is written atomically (a temporary file in the same folder, then
``os.replace``) and each save's manifest, listing its files with their sizes and SHA-256, is
written last (:func:`dualarm_env.learning.loading.write_save`): a save cut short (``kill -9``, a full
disk) has no manifest and is never taken for a complete one. The last save is first written as a
checkpoint and then copied to the run folder, so an intact save of that moment exists throughout.
A save is made only where the model, its replay buffer and its counters agree: SB3's off-policy
loop counts a step and runs the callbacks *before* it stores the step's transition, so a save
made inside a step (SB3's CheckpointCallback; or Ctrl-C raising ``KeyboardInterrupt`` there, an
evaluation included) holds one transition fewer per env than its timestep count. SAC and TD3
therefore save at the start of a rollout (the previous rollout's gradient steps done) and at the
end of training: a checkpoint lands on the first rollout boundary at or after each multiple of
``--checkpoint-freq`` (at most ``train_freq`` steps later). PPO, whose rollout buffer is not
saved, saves at any step. Evaluations run at multiples of ``--eval-freq`` timesteps, also after a
resume.

Ctrl-C (SIGINT) or SIGTERM during training stops the trainer: an evaluation in progress is
abandoned (not logged), the run is saved at the next consistent point, the trainer prints where
and exits with 130 (SIGTERM: 143); resume from there with ``--resume``. Further signals are
reported and never interrupt the save. Before training starts (envs built, a model loaded) a
signal ends the trainer at once (exit 130; a new run folder is removed). The handlers are
installed whatever the trainer inherited: Python leaves SIGINT ignored in a process started with
it ignored (a background job of a non-interactive shell), and the trainer must still stop on it.
Subprocess env workers ignore both signals (the trainer closes them after saving). After
``kill -9`` the run folder resumes from its last complete save.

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
evaluation: :func:`dualarm_env.learning.loading.load_policy` (re-exported here).
"""

from __future__ import annotations

import contextlib
import copy
import csv
import datetime as _dt
import io
import os
import pickle
import shlex
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback, ProgressBarCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.exceptions import ConfigError, DualArmError, ModelLoadError, OutputError
from dualarm_env.learning import loading as L
from dualarm_env.learning import run_folder as RF
from dualarm_env.learning.algos.pink import attach_pink, pink_action_noise
from dualarm_env.learning.config import (
    PROG,
    Args,
    TimestepPlan,
    check_training_happens,
    parse_args,
    resolve_config,
    split_horizon,
    timestep_plan,
    versions,
)
from dualarm_env.learning.loading import LoadedPolicy, latest_model, load_model, load_policy, load_vecnormalize
from dualarm_env.learning.schema import ALGOS, OFF_POLICY, build_hyperparams, load_config, validate_config

__all__ = [
    "ALGOS",
    "Args",
    "ConfigError",
    "LoadedPolicy",
    "ModelLoadError",
    "OutputError",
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
    "model_file_bytes",
    "replay_buffer_file_bytes",
    "save_checkpoint",
    "save_run",
    "validate_config",
]

#: The trainer's errors (ConfigError, ModelLoadError, ...): the package's base class, kept under its old name.
TrainError = DualArmError
#: What stops the trainer (after saving): Ctrl-C and ``kill``'s default.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The run folder's one replay buffer file, rewritten by every save (SAC/TD3).
REPLAY_BUFFER = "replay_buffer.pkl"

#: ``dualarm-train --help``: for users, plain text (the module docstring is for developers).
HELP_DESCRIPTION = (
    "Train SAC, TD3, PPO, CAPS (SAC with a smoothness-regularised actor) or SBX's SAC (JAX) on "
    "DualArmCarry-v0, from a shipped config or your own YAML file."
)
HELP_EPILOG = """\
examples:
  dualarm-train --algo sac --seed 0                       the shipped config "sac"
  dualarm-train --algo sac --config sac_lowpass           another shipped config
  dualarm-train --algo sac --config my_sac.yaml           a config file (path relative to here)
  dualarm-train --algo caps --config caps_residual        CAPS
  dualarm-train --algo sbx_sac --config sac_lowpass       SBX's SAC (pip install "dualarm-env[sbx]")
  dualarm-train --algo ppo --env-config hard --n-envs 2   a shipped env preset
  dualarm-train --algo sac --env-arg pos_weight=2 --hyperparams learning_starts=500
  dualarm-train --resume runs/DualArmCarry-v0__sac__0__20250101-120000 --total-timesteps 400000

settings: the config file < --env-config < --env-kwargs < --env-arg, --hyperparams and the other
flags (later wins). Everything is checked before any env is built.

run folder: RUN_DIR/ENV_ID__ALGO__SEED__DATE-TIME (or --run-name), holding
  config.yaml          the resolved config (resume with --resume RUN_FOLDER)
  model.zip            the last save (end of training, or Ctrl-C), with vecnormalize.pkl
  replay_buffer.pkl    SAC/TD3: the newest save's replay buffer, one file per run folder; it holds
                       all buffer_size rows, filled or not, so it is full size from the first save
  checkpoints/         the model every --checkpoint-freq timesteps, and the last one
  eval/ monitor/ tb/   evaluation log, episode logs, TensorBoard logs
The trainer prints at the start how big the run folder will get, and at the end how big it is.

length: SB3 stops only after whole rollouts (SAC/TD3: train_freq steps of every env; PPO: n_steps
steps of every env), so a run can end a little past --total-timesteps; the trainer says where and
why. A SAC/TD3 run that would end before learning_starts is refused: it would make no gradient step.

stopping: Ctrl-C or SIGTERM saves the run at the next consistent point and exits with 130 (SIGTERM:
143); continue it with --resume. After kill -9 a run resumes from its last complete save.
"""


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


def _subproc(fns: list[Callable[[], gym.Env]]) -> SubprocVecEnv:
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
        env = _subproc(fns) if subproc else DummyVecEnv(fns)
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


# ---------------------------------------------------------------------------------------------
# Signals: a stop request, acted on where a save is consistent; never an exception inside a save
# ---------------------------------------------------------------------------------------------
def _say(message: str) -> None:
    """To stderr, past Python's buffered streams (a print in a signal handler can hit a reentrant write)."""
    os.write(2, f"\n{PROG}: {message}\n".encode())


class _Signals:
    """SIGINT and SIGTERM during one :func:`main` call.

    Until training starts (``deferred`` False) a signal raises KeyboardInterrupt at once. From
    then on it is a stop request (``received``), acted on at the next consistent point
    (:class:`_Saver`); never an exception in the middle of a step or a save. At the end the
    previous handlers come back (``restore``, in-process use), or, in the ``dualarm-train``
    process, both signals are ignored for the rest of its exit: a late one must not turn a saved
    run's exit code into a traceback.
    """

    def __init__(self, restore: bool = True) -> None:
        self.received: int | None = None
        self.deferred = self.saving = self.saved = False
        self.restore = restore
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        try:
            for sig in STOP_SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not the main thread: the signals stay as they are
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler if self.restore else signal.SIG_IGN)

    @property
    def exit_code(self) -> int:
        return 128 + int(self.received or signal.SIGINT)

    def _handle(self, signum: int, frame: object) -> None:
        name, first = signal.Signals(signum).name, self.received is None
        self.received = self.received or signum
        if not self.deferred:
            self.deferred = True  # a further signal must not interrupt the cleanup
            raise KeyboardInterrupt
        if first:
            _say(
                f"{name}: stopping at the next consistent point to save the run; further signals will not interrupt it"
            )
        elif self.saving:
            _say(f"{name} again during the save: the save continues, then exit {self.exit_code}")
        elif self.saved:
            _say(f"{name} again: the run is saved, exit {self.exit_code}")
        else:
            _say(f"{name} again: stopping, then saving (exit {self.exit_code})")

    @contextlib.contextmanager
    def save(self) -> Iterator[None]:
        self.saving = True
        try:
            yield
        finally:
            self.saving = False


# ---------------------------------------------------------------------------------------------
# Callbacks
# ---------------------------------------------------------------------------------------------
class _Stop(Exception):
    """Raised at a consistent point once a stop was requested; caught around ``model.learn``."""


class _EvalAbandoned(Exception):
    """Raised inside an evaluation once a stop was requested; caught by :class:`_Evaluation`."""


class EvalLogCallback(BaseCallback):
    """After each evaluation: a row in ``eval/log.csv`` (the file rewritten atomically), and evaluations.npz
    (which SB3 writes to a scratch file, :class:`_Evaluation`) renamed over the old one."""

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
        text = self.path.read_bytes().decode() if self.path.exists() else ""
        text = text[: text.rfind("\n") + 1]  # a row cut short (by an older version) is dropped
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.FIELDS)
        if not text:
            w.writeheader()
        w.writerow(row)
        atomic_write_text(self.path, text + buf.getvalue())
        if ev.log_path is not None and os.path.exists(ev.log_path + ".npz"):
            with open(ev.log_path + ".npz", "rb") as f:
                os.fsync(f.fileno())
            os.replace(ev.log_path + ".npz", self.path.with_name("evaluations.npz"))
        return True


class _Evaluation(EvalCallback):
    """EvalCallback at multiples of its frequency in timesteps (also after a resume), abandoned on a stop request.

    An evaluation running when a stop is requested is abandoned (not logged); the training step it
    ran in is stored as usual and the stop happens at the next consistent point.
    """

    def __init__(self, eval_env: VecEnv, signals: _Signals, **kwargs: Any):
        super().__init__(eval_env, **kwargs)
        self.signals = signals
        if self.log_path is not None:  # SB3 writes in place; EvalLogCallback renames this over evaluations.npz
            self.log_path = os.path.join(os.path.dirname(self.log_path), ".evaluations.partial")

    def _init_callback(self) -> None:
        super()._init_callback()
        self.n_calls = self.model.num_timesteps // self.model.n_envs

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        if self.signals.received is not None:
            raise _EvalAbandoned
        super()._log_success_callback(locals_, globals_)

    def _on_step(self) -> bool:
        try:
            return super()._on_step()
        except _EvalAbandoned:
            _say(f"the evaluation at {self.num_timesteps} timesteps was abandoned (not logged)")
            return True


class _Saver(BaseCallback):
    """Checkpoints and stop requests, acted on only where the model, its replay buffer and its counters agree.

    Off-policy, SB3 counts a step and calls ``on_step`` before it stores the step's transition, so
    SAC/TD3 save at the start of each rollout and at the end of training (``every_step`` False);
    PPO, whose rollout buffer is not saved, at any step.
    """

    def __init__(self, run_dir: Path, freq: int, signals: _Signals, every_step: bool):
        super().__init__()
        self.run_dir, self.freq, self.signals, self.every_step = run_dir, freq, signals, every_step
        self.next_due: int | None = None

    def _due_after(self, n: int) -> int | None:
        return (n // self.freq + 1) * self.freq if self.freq > 0 else None

    def _init_callback(self) -> None:
        self.next_due = self._due_after(self.model.num_timesteps)

    def _consistent_point(self, may_stop: bool = True) -> None:
        if self.next_due is not None and self.model.num_timesteps >= self.next_due:
            with self.signals.save():
                save_checkpoint(self.model, self.run_dir)
            self.next_due = self._due_after(self.model.num_timesteps)
        if may_stop and self.signals.received is not None:
            raise _Stop

    def _on_rollout_start(self) -> None:
        if not self.every_step:
            self._consistent_point()

    def _on_step(self) -> bool:
        if self.every_step:
            self._consistent_point()
        return True

    def _on_training_end(self) -> None:
        self._consistent_point(may_stop=False)


def _preload_evaluations(ev: EvalCallback, npz: Path, n_episodes: int) -> None:
    """On resume, keep the earlier evaluations in evaluations.npz (EvalCallback rewrites it)."""
    if not npz.exists():
        return
    old = np.load(npz)  # readable: trim_eval_logs moved an unreadable one aside
    results = old["results"]
    if results.ndim == 2 and results.shape[1] == n_episodes:
        ev.evaluations_timesteps = old["timesteps"].tolist()
        ev.evaluations_results = results.tolist()
        ev.evaluations_length = old["ep_lengths"].tolist()
        if "successes" in old and len(old["successes"]) == len(results):
            ev.evaluations_successes = old["successes"].tolist()
    else:  # a different --eval-episodes: keep the old file beside the new one
        os.replace(npz, RF.free_name(npz.with_name(f"evaluations.before_{int(old['timesteps'][-1])}.npz")))


def _callbacks(cfg: dict, run_dir: Path, eval_env: VecEnv, signals: _Signals) -> list[BaseCallback]:
    n_envs = cfg["n_envs"]
    callbacks: list[BaseCallback] = []
    if cfg["eval"]["freq"] > 0:
        (run_dir / "eval").mkdir(exist_ok=True)
        ev = _Evaluation(
            eval_env,
            signals,
            n_eval_episodes=cfg["eval"]["episodes"],
            eval_freq=max(cfg["eval"]["freq"] // n_envs, 1),
            log_path=str(run_dir / "eval"),
            deterministic=True,
            verbose=1,
            callback_after_eval=EvalLogCallback(run_dir / "eval" / "log.csv"),
        )
        _preload_evaluations(ev, run_dir / "eval" / "evaluations.npz", cfg["eval"]["episodes"])
        callbacks.append(ev)
    every_step = cfg["algo"] not in OFF_POLICY
    callbacks.append(_Saver(run_dir, cfg["checkpoint_freq"], signals, every_step))
    return callbacks


# ---------------------------------------------------------------------------------------------
# Saves
# ---------------------------------------------------------------------------------------------
def save_checkpoint(model: BaseAlgorithm, run_dir: Path) -> Path:
    """The save of this moment as ``checkpoints/model_<N>_steps.*`` (N = num_timesteps), unless it is there intact.

    Saves are made only at consistent points, and a resume sets newer saves aside, so an intact
    save of the same N holds this state. The replay buffer goes to the run folder's one
    ``replay_buffer.pkl`` (:func:`dualarm_env.learning.loading.write_save`); once this save is complete no
    other save lists it (:func:`dualarm_env.learning.loading.prune_replay_buffers`).
    """
    path = run_dir / "checkpoints" / f"model_{model.num_timesteps}_steps.zip"
    path.parent.mkdir(exist_ok=True)
    if L.save_problem(path, strict=True) is not None:
        L.write_save(model, path, replay_buffer=run_dir / REPLAY_BUFFER)
        L.prune_replay_buffers(path)
    return path


def save_run(model: BaseAlgorithm, run_dir: Path) -> list[Path]:
    """The last save: a checkpoint, then copied to the run folder's model.zip, replay_buffer.pkl, vecnormalize.pkl.

    The copy's manifest (model.json) is written last; until then the checkpoint is the intact save
    of this moment. Returns the run folder's files.
    """
    L.copy_save(save_checkpoint(model, run_dir), run_dir / "model.zip")
    data = L.read_manifest(run_dir / "model.zip") or {"files": {}}
    return [run_dir / e["name"] for e in data["files"].values()]


# ---------------------------------------------------------------------------------------------
# How big a run folder gets: the replay buffer file and the model saves
# ---------------------------------------------------------------------------------------------
def replay_buffer_file_bytes(model: BaseAlgorithm) -> int | None:
    """The size [bytes] of the replay buffer file SB3 writes for ``model``; None: it has no replay buffer.

    SB3 pickles the whole buffer object: every allocated row (``buffer_size``), filled or not, of
    observations, next observations, actions, rewards, dones and timeouts. That is the arrays'
    bytes plus the pickle of the rest, measured on a copy of the buffer with empty arrays.
    """
    rb = getattr(model, "replay_buffer", None)
    if rb is None:
        return None
    shell, arrays = copy.copy(rb), 0
    for key, value in vars(rb).items():
        if isinstance(value, np.ndarray):
            arrays += value.nbytes
            setattr(shell, key, value[:0])
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            arrays += sum(v.nbytes for v in value.values())  # DictReplayBuffer: one array per observation key
            setattr(shell, key, {k: v[:0] for k, v in value.items()})
    return arrays + len(pickle.dumps(shell, protocol=pickle.HIGHEST_PROTOCOL))


def _state_bytes_at_first_step(opt: torch.optim.Optimizer) -> int:
    """The bytes an optimiser's saved state grows by at its first step (Adam: two moments and a step count per
    parameter), measured on a copy of it (and of its parameters) stepped once with zero gradients."""
    twin = copy.deepcopy(opt)
    for group in twin.param_groups:
        for p in group["params"]:
            p.grad = torch.zeros_like(p)
    twin.step()
    sizes = []
    for o in (twin, opt):
        buf = io.BytesIO()
        torch.save(o.state_dict(), buf)
        sizes.append(len(buf.getvalue()))
    return sizes[0] - sizes[1]


def model_file_bytes(model: BaseAlgorithm) -> int:
    """The size [bytes] of a model zip of ``model`` once it has trained.

    A save to memory now, plus the state its torch optimisers allocate at their first step (SB3's
    zip is not compressed), which a model that has not trained yet does not hold: a SAC checkpoint
    from before ``learning_starts`` is about half the size of the later ones.
    """
    buf = io.BytesIO()
    model.save(buf)
    size = len(buf.getvalue())
    for name in model._get_torch_save_params()[0]:  # noqa: SLF001  (the state dicts SB3 saves)
        opt = recursive_getattr(model, name)
        if isinstance(opt, torch.optim.Optimizer) and not opt.state:
            size += _state_bytes_at_first_step(opt)
    return size


def _size(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def _folder_bytes(folder: Path, skip: tuple[str, ...] = ()) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and p.name not in skip)


def _checkpoints_ahead(cfg: dict, plan: TimestepPlan) -> int:
    """The checkpoints a session will write: at the first consistent point at or after each
    multiple of checkpoint_freq (:class:`_Saver`), and the last save."""
    end, freq = plan.end if plan.end is not None else plan.asked, cfg["checkpoint_freq"]
    step = (plan.rollout if cfg["algo"] in OFF_POLICY else None) or cfg["n_envs"]
    due = range((plan.start // freq + 1) * freq, end + 1, freq) if freq > 0 else range(0)
    return len({plan.start + -(-(d - plan.start) // step) * step for d in due} | {end})


def _size_forecast(cfg: dict, run_dir: Path, model: BaseAlgorithm, plan: TimestepPlan) -> str:
    """What the run folder will hold when the session ends (what is there now, the buffer, the model saves)."""
    buffer, each, saves = replay_buffer_file_bytes(model), model_file_bytes(model), _checkpoints_ahead(cfg, plan) + 1
    total = _folder_bytes(run_dir, skip=("model.zip", REPLAY_BUFFER)) + saves * each + (buffer or 0)
    parts = [f"{saves} model saves (checkpoints/, model.zip) of about {_size(each)}"]
    if buffer is not None:
        rb: Any = getattr(model, "replay_buffer", None)
        rows, end = rb.buffer_size * rb.n_envs, plan.end if plan.end is not None else plan.asked
        text = f"{REPLAY_BUFFER} {_size(buffer)} (all buffer_size={rows} rows from the first save on"
        if rows > end and not cfg.get("resumes"):
            text += (
                f"; this run fills {end}: --hyperparams buffer_size={end} would make it {_size(buffer * end / rows)}"
            )
        parts.insert(0, text + ")")
    return f"Run folder: about {_size(total)} when done: " + ", ".join(parts)


def _folder_report(run_dir: Path) -> str:
    """The run folder's size now, and its largest entries."""
    sizes = {
        p.name + ("/" if p.is_dir() else ""): _folder_bytes(p) if p.is_dir() else p.stat().st_size
        for p in run_dir.iterdir()
    }
    largest = sorted(sizes.items(), key=lambda kv: -kv[1])[:3]
    return f"Run folder size: {_size(sum(sizes.values()))} (" + ", ".join(f"{n} {_size(b)}" for n, b in largest) + ")"


def _listing(run_dir: Path) -> str:
    order = ["model.zip", "config.yaml"]
    names = sorted(
        (p.name + ("/" if p.is_dir() else "") for p in run_dir.iterdir() if not p.name.startswith(".")),
        key=lambda n: (order.index(n) if n in order else len(order), n),
    )
    return ", ".join(names)


# ---------------------------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------------------------
def _horizon(cfg: dict) -> int:
    """The episode horizon [steps]: the config's, else the registered TimeLimit's."""
    steps = split_horizon(cfg["env_kwargs"], cfg["max_episode_steps"])[1]
    return int(steps or gym.spec(cfg["env_id"]).max_episode_steps or 1)


def _action_noise(cfg: dict, env: VecEnv):
    """Additive action noise (TD3, or SAC with normal/OU noise); SAC's pink noise is its sampling, :func:`_pink`."""
    if cfg["noise_type"] is None or (cfg["noise_type"] == "pink" and cfg["algo"] != "td3"):
        return None
    n = int(np.prod(env.action_space.shape or (1,)))
    if cfg["noise_type"] == "pink":
        return pink_action_noise(n, cfg["noise_std"], _horizon(cfg), cfg["seed"])
    cls = NormalActionNoise if cfg["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n), sigma=cfg["noise_std"] * np.ones(n))


def _pink(cfg: dict, model: BaseAlgorithm, seed: int) -> None:
    """SAC and CAPS with ``noise_type: pink``: pink noise in the actions the actor collects (dualarm_env.learning.algos.pink)."""
    if cfg["noise_type"] == "pink" and cfg["algo"] != "td3":
        attach_pink(model, cfg["n_envs"], _horizon(cfg), seed)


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
    _pink(cfg, model, seed)
    return model, env, eval_env


def _load_save(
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


def _newest_save(cfg: dict, run_dir: Path) -> tuple[BaseAlgorithm, Path, Path | None]:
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
                model, vn_path = _load_save(cfg, chosen, run_dir, buffer_problem)
            except ModelLoadError as exc:
                if buffer_problem is None:
                    skipped.append((chosen, str(exc)))
                continue
            if not strict:  # a run from before manifests: from now on, a save without one is incomplete
                L.adopt_save(chosen)
            _set_aside(newer, chosen, run_dir)
            return model, chosen, vn_path
    raise ModelLoadError(
        f"no intact save to resume in {str(run_dir)!r}: " + "; ".join(f"{str(p)!r}: {why}" for p, why in skipped)
    )


def _set_aside(skipped: list[tuple[Path, str]], chosen: Path, run_dir: Path) -> None:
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


def _resumed_model(cfg: dict, run_dir: Path, command: str) -> tuple[BaseAlgorithm, VecEnv, VecEnv]:
    """The newest intact save of the run on fresh envs, with its replay buffer and statistics."""
    for folder in (run_dir, run_dir / "checkpoints", run_dir / "eval"):
        RF.remove_temporaries(folder)
    model, path, vn_path = _newest_save(cfg, run_dir)
    start = model.num_timesteps
    env, eval_env = build_envs(cfg, run_dir, cfg["seed"] + start, vn_path)
    try:
        model.set_env(env)
    except (AssertionError, ValueError) as exc:
        _close(env, eval_env)
        raise ModelLoadError(f"the save {str(path)!r} does not fit the run's env: {exc}") from exc
    _pink(cfg, model, cfg["seed"] + start)  # a save does not carry its exploration distribution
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


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> Path:
    """Train (or resume) from command-line arguments; return the run folder.

    Raises :class:`~dualarm_env.exceptions.ConfigError` / :class:`~dualarm_env.exceptions.ModelLoadError`
    (both ValueError) for bad input, :class:`~dualarm_env.exceptions.OutputError` for a run folder
    that cannot be written, and ``SystemExit(130)`` (SIGTERM: 143) after saving when interrupted.
    """
    return _command(argv, restore_signals=True)


def _command(argv: list[str] | None, restore_signals: bool) -> Path:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv, description=HELP_DESCRIPTION, epilog=HELP_EPILOG)
    command = shlex.join([PROG, *argv])
    with _Signals(restore=restore_signals) as signals:
        try:
            return _main(args, command, signals)
        except KeyboardInterrupt:
            if signals.received is None:
                raise
            print(
                f"\nStopped by {signal.Signals(signals.received).name} before training: nothing new saved", flush=True
            )
            raise SystemExit(signals.exit_code) from None


def _main(args: Args, command: str, signals: _Signals) -> Path:
    if args.resume:
        cfg, run_dir = RF.resume_config(args)
        check_training_happens(cfg, _total_from(args, cfg, str(run_dir / "config.yaml")), resume=True)
        for sub in ("", "checkpoints", "eval", "monitor", "tb"):
            if sub == "" or (run_dir / sub).is_dir():
                ensure_writable(run_dir / sub, "run folder")
    else:
        cfg = resolve_config(args, command)
        check_training_happens(cfg, _total_from(args, cfg, f"the config {cfg['config_file']!r}"))
        ensure_writable(args.run_dir, "--run-dir")
        run_dir = RF.new_run_folder(args, cfg)
    cfg["run_dir"] = str(run_dir)
    torch.set_num_threads(cfg["torch_threads"])
    try:
        with RF.exclusive(run_dir):
            return _run(args, cfg, run_dir, command, signals)
    except BaseException:
        made = (run_dir / "model.zip").exists() or any((run_dir / "checkpoints").glob("*"))
        if not args.resume and not made:
            shutil.rmtree(run_dir, ignore_errors=True)  # setup failed: leave no half-made run folder
        raise


def _total_from(args: Args, cfg: dict, source: str) -> str:
    """The run's total as it was given, for a message: ``--total-timesteps 1500``, ``n_timesteps: 1500 in ...``."""
    if "total_timesteps" in args.explicit:
        return f"--total-timesteps {cfg['n_timesteps']}"
    if any(h.partition("=")[0].strip() == "n_timesteps" for h in args.hyperparams or []):
        return f"--hyperparams n_timesteps={cfg['n_timesteps']}"
    return f"n_timesteps: {cfg['n_timesteps']} in {source}"


def _run(args: Args, cfg: dict, run_dir: Path, command: str, signals: _Signals) -> Path:
    model, env, eval_env = _resumed_model(cfg, run_dir, command) if args.resume else _new_model(cfg, run_dir)
    try:
        RF.write_run_config(cfg, run_dir)
        if cfg["n_timesteps"] <= model.num_timesteps:
            print(f"Nothing to do: the run is at {model.num_timesteps} >= {cfg['n_timesteps']} timesteps")
        else:
            _learn(args, cfg, run_dir, model, eval_env, signals)
        signals.deferred = True
        with signals.save():
            saved = save_run(model, run_dir)
        signals.saved = True
    finally:
        with contextlib.suppress(
            Exception
        ):  # TensorBoard's writer thread is a daemon: flush it, or lose the last events
            model.logger.close()
        _close(env, eval_env)
    if signals.received is not None:
        print(
            f"\nInterrupted at {model.num_timesteps} timesteps; saved {', '.join(p.name for p in saved)} "
            f"to {run_dir} (continue with --resume {run_dir})",
            flush=True,
        )
        raise SystemExit(signals.exit_code)
    print(_folder_report(run_dir))
    print(f"Run saved to {run_dir}: {_listing(run_dir)}", flush=True)
    return run_dir


def _learn(args: Args, cfg: dict, run_dir: Path, model: BaseAlgorithm, eval_env: VecEnv, signals: _Signals) -> None:
    callbacks = _callbacks(cfg, run_dir, eval_env, signals)
    if not args.no_progress:  # ours, not learn(progress_bar=True)'s: closed after a stop too
        callbacks.append(ProgressBarCallback())
    t0, n0 = time.time(), model.num_timesteps
    plan = timestep_plan(cfg, n0)
    if plan.end is None:
        to = f"{plan.asked} timesteps (or a little more: whole rollouts of {plan.rollout_text})"
    else:
        to = f"{plan.end} timesteps" + (f" ({plan.why(plan.end)})" if plan.end != plan.asked else "")
    print(f"Training from {n0} to {to} (Ctrl-C: save and exit)", flush=True)
    print(_size_forecast(cfg, run_dir, model, plan), flush=True)
    signals.deferred = True
    try:
        model.learn(
            cfg["n_timesteps"] - n0,
            callback=CallbackList(callbacks),
            tb_log_name="run",
            reset_num_timesteps=not args.resume,
        )
    except _Stop:
        for cb in callbacks:
            if isinstance(cb, ProgressBarCallback):
                cb.on_training_end()
        return
    dt, n = time.time() - t0, model.num_timesteps
    why = plan.why(n)
    print(
        f"Trained {n - n0} timesteps in {dt:.1f} s ({(n - n0) / max(dt, 1e-9):.1f} steps/s); total {n}"
        + (f", {why}" if why else "")
    )


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-train`` command: :func:`main`, with bad input reported as ``error: ...`` (exit code 1).

    ``argv`` None (the process's own command line): the process is the trainer, and ignores
    SIGINT and SIGTERM once :func:`main` is done (see :class:`_Signals`).
    """
    return run_command(lambda a: _command(a, restore_signals=a is not None), argv)


if __name__ == "__main__":
    raise SystemExit(cli())
