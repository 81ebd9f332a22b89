"""Train SAC, TD3, PPO (Stable-Baselines3), CAPS (SAC with a smoothness-regularised actor) or SBX's SAC on ``DualArmCarry-v0``.

Developer notes (``dualarm-train --help`` shows :data:`HELP_DESCRIPTION` and :data:`HELP_EPILOG`
instead). This module is the command and its loop; what the loop relies on lives beside it.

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
the run folder will hold (:func:`~dualarm_env.learning.folder_size.replay_buffer_file_bytes`,
:func:`~dualarm_env.learning.folder_size.model_file_bytes`), at the end what it holds.

Saves (every file atomic, a manifest written last, made only at consistent points):
:mod:`dualarm_env.learning.callbacks`. Ctrl-C (SIGINT) or SIGTERM saves the run at the next
consistent point and exits with 130 (SIGTERM: 143): :mod:`dualarm_env.learning.signals`.
``--resume RUN_DIR`` continues from the newest intact save: :mod:`dualarm_env.learning.models`,
which also builds the envs and new models. How big the run folder gets:
:mod:`dualarm_env.learning.folder_size`.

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
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList, ProgressBarCallback
from stable_baselines3.common.vec_env import VecEnv

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import ensure_writable
from dualarm_env.exceptions import ConfigError, DualArmError, ModelLoadError, OutputError
from dualarm_env.learning import run_folder as RF
from dualarm_env.learning.callbacks import Stop, make_callbacks, save_checkpoint, save_run
from dualarm_env.learning.config import (
    PROG,
    Args,
    check_training_happens,
    parse_args,
    resolve_config,
    timestep_plan,
)
from dualarm_env.learning.folder_size import (
    folder_report,
    listing,
    model_file_bytes,
    replay_buffer_file_bytes,
    size_forecast,
)
from dualarm_env.learning.loading import LoadedPolicy, latest_model, load_model, load_policy
from dualarm_env.learning.models import build_envs, close_envs, make_env, new_model, resumed_model
from dualarm_env.learning.saves import REPLAY_BUFFER
from dualarm_env.learning.schema import ALGOS, build_hyperparams, load_config, validate_config
from dualarm_env.learning.signals import STOP_SIGNALS, Signals

__all__ = [
    "ALGOS",
    "Args",
    "ConfigError",
    "LoadedPolicy",
    "ModelLoadError",
    "OutputError",
    "REPLAY_BUFFER",
    "STOP_SIGNALS",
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
    with Signals(restore=restore_signals) as signals:
        try:
            return _main(args, command, signals)
        except KeyboardInterrupt:
            if signals.received is None:
                raise
            print(
                f"\nStopped by {signal.Signals(signals.received).name} before training: nothing new saved", flush=True
            )
            raise SystemExit(signals.exit_code) from None


def _main(args: Args, command: str, signals: Signals) -> Path:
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


def _run(args: Args, cfg: dict, run_dir: Path, command: str, signals: Signals) -> Path:
    model, env, eval_env = resumed_model(cfg, run_dir, command) if args.resume else new_model(cfg, run_dir)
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
        close_envs(env, eval_env)
    if signals.received is not None:
        print(
            f"\nInterrupted at {model.num_timesteps} timesteps; saved {', '.join(p.name for p in saved)} "
            f"to {run_dir} (continue with --resume {run_dir})",
            flush=True,
        )
        raise SystemExit(signals.exit_code)
    print(folder_report(run_dir))
    print(f"Run saved to {run_dir}: {listing(run_dir)}", flush=True)
    return run_dir


def _learn(args: Args, cfg: dict, run_dir: Path, model: BaseAlgorithm, eval_env: VecEnv, signals: Signals) -> None:
    callbacks = make_callbacks(cfg, run_dir, eval_env, signals)
    if not args.no_progress:  # ours, not learn(progress_bar=True)'s: closed after a stop too
        callbacks.append(ProgressBarCallback())
    t0, n0 = time.time(), model.num_timesteps
    plan = timestep_plan(cfg, n0)
    if plan.end is None:
        to = f"{plan.asked} timesteps (or a little more: whole rollouts of {plan.rollout_text})"
    else:
        to = f"{plan.end} timesteps" + (f" ({plan.why(plan.end)})" if plan.end != plan.asked else "")
    print(f"Training from {n0} to {to} (Ctrl-C: save and exit)", flush=True)
    print(size_forecast(cfg, run_dir, model, plan), flush=True)
    signals.deferred = True
    try:
        model.learn(
            cfg["n_timesteps"] - n0,
            callback=CallbackList(callbacks),
            tb_log_name="run",
            reset_num_timesteps=not args.resume,
        )
    except Stop:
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
    SIGINT and SIGTERM once :func:`main` is done (see :class:`~dualarm_env.learning.signals.Signals`).
    """
    return run_command(lambda a: _command(a, restore_signals=a is not None), argv)


if __name__ == "__main__":
    raise SystemExit(cli())
