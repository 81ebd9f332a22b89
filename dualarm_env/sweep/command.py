"""Sweeps of seeds, configs and hyperparameters: many ``dualarm-train`` runs on a Ray cluster, local by default.

Usage (after ``pip install dualarm-env[train,sweep]``; ``python -m dualarm_env.sweep.command`` works the same)::

    dualarm-sweep --configs sac,sac_lowpass --seeds 0-2                  # 2 configs x 3 seeds on this machine
    dualarm-sweep --sweep smoke                                          # the machinery in a minute or two
    dualarm-sweep --configs sac --seeds 0,1 --env-configs default,hard   # x env presets
    dualarm-sweep --configs sac --seeds 0,1 --space 'gamma=[0.98, 0.99]' --space 'tau=[0.005, 0.01]'  # a grid
    dualarm-sweep --sweep sac_search                                     # Optuna search (a shipped sweep file)
    dualarm-sweep --sweep my_sweep.yaml --address 10.0.0.1:6379 --out /shared/sweeps/s1   # on a cluster
    dualarm-sweep --resume out/sweeps/<name>                             # continue an interrupted sweep

Every trial is one ordinary training run: ``dualarm-train --algo A --config C --seed S [--env-config E]
[--hyperparams k=v ...] --run-dir <out>/runs --run-name <trial>``, so each run folder is exactly
what a single run writes (model.zip, config.yaml, eval/log.csv, ...; see :mod:`dualarm_env.learning.train`)
and each can be resumed, benchmarked (``dualarm-benchmark --policies <out>/runs/<trial>``) or
trained further by hand.

What a sweep trains (a sweep file, ``--sweep``: a shipped name from ``configs/sweeps/`` or a YAML
path, read with :func:`dualarm_env.common.config.load_yaml`; the command line overrides it; the keys are
the fields of :class:`SweepSpec`)::

    configs: [sac, sac_lowpass]     # training configs: shipped names or YAML paths
    seeds: 0-4                      # or [0, 1, 2]
    env_configs: [default, hard]    # env presets (optional; none: each config's own env_kwargs)
    search: grid                    # grid (every combination) or optuna (Ray Tune's OptunaSearch)
    space:                          # searched config keys (dotted keys nest, as --hyperparams)
      gamma: [0.98, 0.99]                      # a list: grid values / Optuna's categorical choice
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}   # optuna only: uniform, loguniform,
      batch_size: {randint: [64, 513]}         # randint, lograndint (upper bound excluded, as in Tune)
    num_samples: 16                 # optuna: points to train
    metric: mean_reward             # or success_rate: the final evaluation's, maximised
    hyperparams: [learning_starts=1000]   # fixed for every trial (--hyperparams)
    total_timesteps: 50000          # else each config's n_timesteps
    eval_freq: 10000                # --eval-freq, --eval-episodes, --checkpoint-freq of every trial
    benchmark_episodes: 100         # > 0: dualarm-benchmark of each final model on held-out episodes

A grid trains configs x env presets x space x seeds. A search trains ``num_samples`` points drawn by
Optuna (TPE, seeded with ``search_seed``) from configs x env presets x space, each at one seed
(a search takes one seed; confirm its best with a seed grid: ``dualarm-sweep --configs
<out>/<algo>_best.yaml --seeds 0-4``). A trial is named by what it trains,
``<config>[__<env preset>][__h<hash of its hyperparameters>]__s<seed>``, so the same point is the
same run folder however often it is scheduled. Everything is validated before Ray starts: each
trial's trainer arguments go through the trainer's own parser and config resolution, so a bad key
or value fails at once, naming it.

Where it runs. Without ``--address`` the sweep starts Ray on this machine (``ray.init(address=
"local")``, no dashboard, every socket on 127.0.0.1: Ray's local-only mode,
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``) with ``--num-cpus`` (default: all cores) and runs
``num_cpus / cpus_per_trial`` trials side by side (``--cpus-per-trial``, default 1: one trial per
core; give 2 for configs with two subprocess envs). ``--address HOST:PORT`` joins a running
cluster instead::

    ray start --head --port 6379 --num-cpus 8          # on the head machine
    ray start --address HEAD_IP:6379 --num-cpus 8      # on every other machine
    dualarm-sweep --address HEAD_IP:6379 --out /shared/sweeps/s1 ...   # on the head
    ray stop                                           # afterwards, on every machine

(A one-machine cluster that only listens on 127.0.0.1: ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray
start --head --node-ip-address 127.0.0.1 ...``; ``--address 127.0.0.1:6379``.) Every machine needs
this package installed in the same Python, and ``--out`` must be a folder that every machine sees
at the same path (NFS or similar): the trials write their run folders and records there, the
driver reads them back from there, and Ray Tune keeps its experiment state there
(``storage_path``); nothing is copied between machines. On one machine any local folder works.
Trials print nothing to the driver; each trial's output is in ``trials/<trial>.log``.

Fault tolerance. A trial runs the trainer as a separate process (a new interpreter: the trainer's
Ctrl-C handling needs a main thread, which a Ray trial's thread is not) under a small supervisor in
a session of its own (when Ray stops a worker it kills the worker's children and process group),
and holds a lock on the trial meanwhile. If the trial's Ray worker dies, or Ray kills the
supervisor, the trainer is told within 0.2 s and stops as on Ctrl-C: it saves model.zip, the
replay buffer and the VecNormalize statistics into the run folder and exits. Ray Tune retries the
trial (``--max-failures``, default 2); the retry waits for the lock (the old trainer still saving),
finds the run folder with a model or checkpoint and continues it with ``dualarm-train --resume``
(a run folder stopped before its first save starts afresh). A finished trial is recorded
(``trials/<trial>.json``, state done) and never trained again: run again, it reports its results
and returns. Ctrl-C stops the sweep (Ray Tune saves its state, the running trainers save their
models); ``dualarm-sweep --resume <out>`` continues it with ``Tuner.restore``: finished trials are
kept, unfinished and failed ones continue from their run folders. If the machine itself dies, a
trial continues from its last checkpoint (``checkpoint_freq``) instead. The trainer evaluates
every ``eval_freq`` steps counted from where it (re)started, so a resumed run's last evaluation
may lie before its final step; the tables give both (timesteps, eval at).

Sweep folder (``--out``, default ``out/sweeps/<name>`` in the working directory)::

    sweep.yaml          the sweep as resolved (what --resume reads), command, versions
    runs/<trial>/       each trial's run folder, as dualarm-train writes it
    trials/<trial>.json state, attempts, host, process ids of the trial's Ray worker and supervisor
    trials/<trial>.log  the trainer's (and benchmark's) output, every attempt
    benchmark/<trial>/  dualarm-benchmark of the final model (with benchmark_episodes > 0)
    tune/               Ray Tune's experiment state (Tuner.restore reads it)
    results.md          the results table (also printed), per config and per trial
    summary.csv         per config: mean, std over seeds of the final evaluation (and benchmark)
    trials.csv          per trial: state, attempts, resumes, final evaluation, run folder
    <algo>_best.yaml    the best config as a training config: dualarm-train --algo <algo> --config it

Statistics (per config, over its finished seeds): mean and sample standard deviation (ddof 1,
undefined for one seed) of each seed's final evaluation (the last row of ``eval/log.csv``:
``eval_episodes`` deterministic episodes on the eval env), and the pooled success: all seeds'
final-evaluation successes over their episodes with the 95% Wilson interval
(:func:`dualarm_env.evaluation.report.wilson_interval`); with ``benchmark_episodes``, the same for
each seed's benchmark summary (held-out episodes: success, return, time to success, RMS joint
jerk). Configs are ranked by the mean of ``metric``; the best one's run config (the config file with
the sweep's overrides and its searched values, its env presets merged into ``env_kwargs``) becomes
``<algo>_best.yaml``, which the trainer's loader reads back unchanged.

Progress: a line whenever it changes (and once a minute): trials done, running, pending, failed
(and retried), and the best ``metric`` so far with its trial, steps and success rate.

In-process use: :func:`main` (``argv`` list; returns a dict with the output files, the trial and
config rows, the best config and the trial counts); :func:`cli` is the ``dualarm-sweep`` command
(exit code 0 done, 1 bad input, 3 a trial failed after its retries, 130 interrupted). Ray and
Optuna are imported only when a sweep runs (the ``sweep`` extra); the spec, the trial names and the
results tables work without them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from dualarm_env.common.cli import run_command
from dualarm_env.common.config import load_yaml, parse_yaml
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import versions
from dualarm_env.evaluation.report import git_commit, machine
from dualarm_env.exceptions import ConfigError, DualArmError
from dualarm_env.sweep.driver import fit, trial_counts
from dualarm_env.sweep.results import collect, summarize_configs, write_best_config, write_results
from dualarm_env.sweep.spec import PROG, SEARCHES, SPEC_FIELDS, SweepSpec, load_spec
from dualarm_env.sweep.trials import TrialPoint, check_points, n_trials, settings_for, trial_points
from dualarm_env.sweep.worker import timestamp, wait_for_trainers

# The public names this module held before it was split, re-exported (``x as x``) for callers.
# isort: off
from dualarm_env.sweep.driver import progress_line as progress_line
from dualarm_env.sweep.results import SEED_STATS as SEED_STATS, TRIAL_FIELDS as TRIAL_FIELDS
from dualarm_env.sweep.results import results_markdown as results_markdown, summary_fields as summary_fields
from dualarm_env.sweep.spec import ALGO_NAMES as ALGO_NAMES, DISTRIBUTIONS as DISTRIBUTIONS, METRICS as METRICS
from dualarm_env.sweep.spec import SWEEP_DIR as SWEEP_DIR, SWEEP_OWNED_FLAGS as SWEEP_OWNED_FLAGS
from dualarm_env.sweep.trials import TrialSettings as TrialSettings
from dualarm_env.sweep.worker import POLL_S as POLL_S, WATCH_S as WATCH_S, TrialPaths as TrialPaths
from dualarm_env.sweep.worker import eval_rows as eval_rows, read_record as read_record
# isort: on

__all__ = [
    "DEFAULT_OUT",
    "SEARCHES",
    "SweepSpec",
    "TrialPoint",
    "cli",
    "collect",
    "load_spec",
    "main",
    "summarize_configs",
    "trial_points",
    "write_best_config",
    "write_results",
]


DEFAULT_OUT = Path("out") / "sweeps"  # relative to the working directory (git ignores /out/ in a clone)
#: What ``--resume`` may change; the rest is fixed by sweep.yaml (and Ray Tune's saved state).
RESUME_FLAGS = ("resume", "address", "num_cpus")


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:3]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--sweep", help="sweep file: a shipped name (configs/sweeps/) or a YAML path")
    for f in dataclasses.fields(SweepSpec):
        flag = "--" + f.name.replace("_", "-")
        help_ = f.metadata["help"]
        if f.name in ("space", "hyperparams"):
            ap.add_argument(flag, action="append", metavar="KEY=VALUE", help=help_ + "; repeatable")
        elif f.name in ("cpus_per_trial",):
            ap.add_argument(flag, type=float, help=help_)
        elif "int" in str(f.type) and f.name != "seeds":
            ap.add_argument(flag, type=int, help=help_)
        else:
            ap.add_argument(flag, help=help_)
    ap.add_argument("--out", type=Path, help=f"sweep folder (default: {DEFAULT_OUT}/<name>)")
    ap.add_argument("--name", help="sweep name (default: sweep-YYYYmmdd-HHMMSS)")
    ap.add_argument("--resume", type=Path, help="continue the sweep in this sweep folder")
    ap.add_argument("--address", help="join this Ray cluster (HOST:PORT); default: start Ray on this machine")
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all cores)")
    return ap


def _cli_overrides(ns: argparse.Namespace) -> dict[str, Any]:
    over: dict[str, Any] = {}
    for name in SPEC_FIELDS:
        v = getattr(ns, name)
        if v is None:
            continue
        if name == "space":
            v = dict(_kv(item, "--space") for item in v)
        over[name] = v
    return over


def _kv(item: str, flag: str) -> tuple[str, Any]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{flag} {item!r} is invalid: expected KEY=VALUE")
    return key.strip(), parse_yaml(value, f"{flag} {key.strip()}")


def _spec_and_folder(ns: argparse.Namespace) -> tuple[SweepSpec, Path, dict[str, Any] | None]:
    """The sweep and its folder: from sweep.yaml with --resume, else from the sweep file and flags."""
    if ns.resume is not None:
        given = sorted(k for k, v in vars(ns).items() if v is not None and k not in RESUME_FLAGS)
        if given:
            raise ConfigError(
                f"{', '.join('--' + k.replace('_', '-') for k in given)}: cannot be changed with --resume (sweep.yaml "
                f"fixes them); allowed: {', '.join('--' + k.replace('_', '-') for k in RESUME_FLAGS)}"
            )
        stored = load_yaml(ns.resume / "sweep.yaml", "sweep record")
        if not isinstance(stored, dict) or not isinstance(stored.get("spec"), dict):
            raise ConfigError(f"{ns.resume / 'sweep.yaml'} is not a sweep record written by {PROG}")
        return load_spec(None, stored["spec"]), ns.resume, stored
    spec = load_spec(ns.sweep, _cli_overrides(ns))
    name = ns.name or f"sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    out = ns.out or DEFAULT_OUT / name
    if (out / "sweep.yaml").exists():
        raise ConfigError(f"sweep folder {str(out)!r} exists: continue it with {PROG} --resume {out}, or pick another")
    return spec, out, None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (or continue) a sweep from command-line arguments; return a dict (see the module docstring).

    Keys: ``out``, ``files``, ``rows`` (per trial), ``summary`` (per config), ``best`` (path or None),
    ``counts`` (Ray Tune's trial counts, ``interrupted``), ``wall_time_s``. Raises
    :class:`~dualarm_env.exceptions.ConfigError` for bad input, before Ray starts.
    """
    t0 = time.time()
    argv = sys.argv[1:] if argv is None else list(argv)
    ns = _parser().parse_args(argv)
    spec, out, stored = _spec_and_folder(ns)
    if ns.num_cpus is not None and (ns.address is not None or ns.num_cpus < 1):
        raise ConfigError("--num-cpus: an int >= 1, for the local Ray only (a joined cluster has its own)")
    settings = settings_for(spec, out)
    check_points(spec, settings)
    ensure_writable(out, "--out")
    command = shlex.join([PROG, *argv])
    if stored is None:
        stored = {"spec": dataclasses.asdict(spec), "command": command, "created": timestamp(), "versions": versions()}
        atomic_write_text(
            out / "sweep.yaml",
            f"# Written by {PROG}; continue with: {PROG} --resume {shlex.quote(str(out))}\n"
            + yaml.safe_dump(stored, sort_keys=False, default_flow_style=None, width=100),
        )
    tune_trials = fit(spec, settings, out, ns)
    wait_for_trainers(out)
    rows = collect(out, trial_points(spec, settings) if spec.search == "grid" else None)
    counts = trial_counts(tune_trials, rows, n_trials(spec, settings))
    if counts["unrecorded"]:
        raise DualArmError(
            f"{counts['unrecorded']} trials reported results to Ray Tune, but {out / 'trials'} lacks their records: --out "
            "must be a folder every machine of the cluster sees at the same path (shared storage)"
        )
    wall = time.time() - t0
    where = f"Ray at {ns.address}" if ns.address else f"local Ray, {ns.num_cpus or os.cpu_count()} CPUs"
    header = (
        f"Sweep {out.name} ({out}), {timestamp()}, commit {git_commit()}, machine: {machine()}; {where}, "
        f"{spec.cpus_per_trial:g} CPU(s) per trial; {counts['finished']} of {counts['trials']} trials finished, "
        f"{counts['errors']} failed{', interrupted' if counts['interrupted'] else ''}; this run {wall:.0f} s; "
        f"ranked by the mean over seeds of the final evaluation's {spec.metric}. Command: `{command}`."
    )
    res = write_results(out, spec, header, rows)
    print(res["text"], flush=True)
    for msg in counts["error_messages"]:
        print(f"failed: {msg}", file=sys.stderr)
    if counts["interrupted"]:
        print(f"Interrupted; continue with: {PROG} --resume {out}", flush=True)
    return dict(res, out=out, counts=counts, wall_time_s=time.time() - t0)


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-sweep`` command: exit 0 done, 1 bad input, 3 a trial failed, 130 interrupted."""
    return run_command(main, argv, interrupted=None, exit_code=_exit_code)


def _exit_code(res: dict) -> int:
    if res["counts"]["interrupted"]:
        return 130
    return 3 if res["counts"]["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(cli())
