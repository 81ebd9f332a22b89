"""The trainer's callbacks: evaluations logged atomically, checkpoints and stops at consistent points, the saves.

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
"""

from __future__ import annotations

import csv
import io
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from dualarm_env.common.io import atomic_write_text
from dualarm_env.learning import loading as L
from dualarm_env.learning import run_folder as RF
from dualarm_env.learning.saves import REPLAY_BUFFER
from dualarm_env.learning.schema import OFF_POLICY
from dualarm_env.learning.signals import Signals, say

__all__ = [
    "EvalAbandoned",
    "EvalLogCallback",
    "Evaluation",
    "Saver",
    "Stop",
    "make_callbacks",
    "preload_evaluations",
    "save_checkpoint",
    "save_run",
]


class Stop(Exception):
    """Raised at a consistent point once a stop was requested; caught around ``model.learn``."""


class EvalAbandoned(Exception):
    """Raised inside an evaluation once a stop was requested; caught by :class:`Evaluation`."""


class EvalLogCallback(BaseCallback):
    """After each evaluation: a row in ``eval/log.csv`` (the file rewritten atomically), and evaluations.npz
    (which SB3 writes to a scratch file, :class:`Evaluation`) renamed over the old one."""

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


class Evaluation(EvalCallback):
    """EvalCallback at multiples of its frequency in timesteps (also after a resume), abandoned on a stop request.

    An evaluation running when a stop is requested is abandoned (not logged); the training step it
    ran in is stored as usual and the stop happens at the next consistent point.
    """

    def __init__(self, eval_env: VecEnv, signals: Signals, **kwargs: Any):
        super().__init__(eval_env, **kwargs)
        self.signals = signals
        if self.log_path is not None:  # SB3 writes in place; EvalLogCallback renames this over evaluations.npz
            self.log_path = os.path.join(os.path.dirname(self.log_path), ".evaluations.partial")

    def _init_callback(self) -> None:
        super()._init_callback()
        self.n_calls = self.model.num_timesteps // self.model.n_envs

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        if self.signals.received is not None:
            raise EvalAbandoned
        super()._log_success_callback(locals_, globals_)

    def _on_step(self) -> bool:
        try:
            return super()._on_step()
        except EvalAbandoned:
            say(f"the evaluation at {self.num_timesteps} timesteps was abandoned (not logged)")
            return True


class Saver(BaseCallback):
    """Checkpoints and stop requests, acted on only where the model, its replay buffer and its counters agree.

    Off-policy, SB3 counts a step and calls ``on_step`` before it stores the step's transition, so
    SAC/TD3 save at the start of each rollout and at the end of training (``every_step`` False);
    PPO, whose rollout buffer is not saved, at any step.
    """

    def __init__(self, run_dir: Path, freq: int, signals: Signals, every_step: bool):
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
            raise Stop

    def _on_rollout_start(self) -> None:
        if not self.every_step:
            self._consistent_point()

    def _on_step(self) -> bool:
        if self.every_step:
            self._consistent_point()
        return True

    def _on_training_end(self) -> None:
        self._consistent_point(may_stop=False)


def preload_evaluations(ev: EvalCallback, npz: Path, n_episodes: int) -> None:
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


def make_callbacks(cfg: dict, run_dir: Path, eval_env: VecEnv, signals: Signals) -> list[BaseCallback]:
    n_envs = cfg["n_envs"]
    callbacks: list[BaseCallback] = []
    if cfg["eval"]["freq"] > 0:
        (run_dir / "eval").mkdir(exist_ok=True)
        ev = Evaluation(
            eval_env,
            signals,
            n_eval_episodes=cfg["eval"]["episodes"],
            eval_freq=max(cfg["eval"]["freq"] // n_envs, 1),
            log_path=str(run_dir / "eval"),
            deterministic=True,
            verbose=1,
            callback_after_eval=EvalLogCallback(run_dir / "eval" / "log.csv"),
        )
        preload_evaluations(ev, run_dir / "eval" / "evaluations.npz", cfg["eval"]["episodes"])
        callbacks.append(ev)
    every_step = cfg["algo"] not in OFF_POLICY
    callbacks.append(Saver(run_dir, cfg["checkpoint_freq"], signals, every_step))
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
