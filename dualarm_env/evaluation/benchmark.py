"""Benchmark scripted against learned policies on ``DualArmCarry-v0``: success, accuracy, smoothness, forces.

Usage (from any directory, after ``pip install dualarm-env[train]``; ``python -m
dualarm_env.evaluation.benchmark`` and, in a clone, ``python train/benchmark.py`` work the same)::

    dualarm-benchmark                                          # every policy, 100 episodes each -> out/benchmark
    dualarm-benchmark --policies sac_master_lowpass,joint --episodes 20 --task hard
    dualarm-benchmark --policies joint,runs/my_run/model.zip --mass 0.45 --com-offset 0 0.01 0
    dualarm-benchmark --ablation                               # constraint projection on / off
    dualarm-benchmark --payload-sweep                          # held-out payload masses and CoM offsets
    dualarm-benchmark --out results/benchmark                  # in a clone: refresh the committed results

Policies (``--policies``, comma separated; default: all scripted + every shipped one + random):

* ``joint``: :class:`~dualarm_env.envs.carry.scripted.QuinticJointPolicy`, ``master`` mode (``--action-mode
  projected`` plans both arms);
* ``cartesian``: :class:`~dualarm_env.envs.carry.scripted.QuinticCartesianPolicy`, ``object`` mode
  (``--action-mode master`` is the other supported one);
* ``random``: :class:`~dualarm_env.envs.carry.scripted.RandomPolicy`, ``master`` mode (any mode), seeded
  with the episode's seed, so every run of a seed draws the same actions;
* a shipped learned policy: a name from :func:`dualarm_env.learning.loading.shipped_policies` (the
  package's ``assets/policies/<name>/``: ``model.zip`` and the ``config.yaml`` +
  ``vecnormalize.pkl`` that dualarm-train wrote beside it), e.g. ``sac_master_lowpass``;
* your own SB3 model: a path to a ``.zip`` or to a run folder of dualarm-train or
  rl-baselines3-zoo (named after the folder, or after the zip's file name when it is not
  ``model.zip``).

Learned policies are loaded with :func:`dualarm_env.learning.loading.load_policy` (raw observations are
normalised with the run's VecNormalize statistics; a run that says it normalised but has no
statistics is an error) and act deterministically. Their env is built with the training run's
``env_kwargs`` (action mode, speeds, reward weights, ...) except what the benchmark sets for every
policy alike: ``task`` (``--task``) and the payload distribution (``object_mass_range``,
``com_offset_range``: the env defaults, or the fixed ``--mass`` / ``--com-offset``); the time
limit is the run's (``max_episode_steps``). ``--action-mode`` applies to scripted policies (and to
a model zip without a ``config.yaml``); a learned policy keeps its training action mode. The
model's observation and action spaces must match that env's (checked before anything runs).
``return`` is the sum of each policy's own env reward, so it compares only policies trained with
the same reward weights; every other metric is measured the same way for all.

Episodes: ``--episodes`` (100) held-out episodes per policy, ``env.reset(seed=seed_base + i)``,
``i = 0..N-1``, ``--seed-base`` 1_000_000 -- far from the seeds training uses (dualarm-train seeds
its envs with the run seed, its eval env with seed + 10_000). Every policy gets the same seeds,
hence the same start/goal poses and payloads when they share task and payload options. A fixed
payload (``--mass`` and/or ``--com-offset``, and every ``--payload-sweep`` condition) is passed to
``reset(options=...)`` with both entries set (the one not given is drawn from the env's default
range with ``numpy.random.default_rng([seed, 7])``), so the env's own random stream only draws the
start and goal: all fixed-payload runs of a seed share the start and goal poses (drawn from the
task's pose table; the start then differs by how far the arms sag under each payload while the
env settles them at reset), which differ from those of a run with a random payload. Episodes last
until success, a broken grasp or the time limit (the env's ``max_episode_steps``, 250 steps = 5 s).

Per-episode record (``episodes.csv``; an empty field means "undefined", never NaN):

| column | meaning |
|---|---|
| policy, seed | policy name, reset seed |
| success | the success condition held at some step (the env ends the episode there) |
| steps | env steps taken |
| time_to_success | [s] steps until the first success times dt (0.02 s); empty without success |
| final_pos_error | [m] object to goal distance after the last step |
| final_rot_error | [deg] object to goal rotation angle after the last step |
| grasp_broken | a hand's grasp broke (force/torque above the env's limits) |
| collided | some step had a self-collision: ``info["collision_count"] > 0`` |
| collision_steps | steps with ``info["collision_count"] > 0`` |
| max_collision_depth | [m] max over the steps of ``info["collision_depth"]`` (the deepest penetration; 0 without contact) |
| peak_internal_force | [N] max of abs(info["internal_force"]) over the steps (a grasp break: the force that broke it) |
| mean_internal_force | [N] mean of abs(info["internal_force"]) over the steps |
| rms_joint_jerk | [rad/s^3] ``metrics.rms_joint_jerk`` of q, the simulated joint angles of both arms (``data.qpos[:12]`` after reset and every step, not the observation, which the sim-to-real knobs make noisy or late); empty below 4 samples |
| jerk_ratio | ``metrics.jerk_ratio`` of the same q: rms_joint_jerk over that of the rest-to-rest quintic from q[0] to q[-1] sampled at the same steps (``metrics.sampled_quintic``; the same stencil, so a sampled quintic gives 1 exactly; its limit is sqrt(720 mean(dq^2)) / D^3 over the episode's D = steps dt); about (D / T')^(5/2) for a quintic of duration T' then a hold; below 1 when the episode ends (success) before the arms have come to rest, cutting off the deceleration where a quintic's jerk is largest; empty below 4 samples or if q[-1] == q[0] |
| peak_joint_acceleration | [rad/s^2] ``metrics.peak_joint_acceleration`` of qd, the simulated joint velocities (``data.qvel[:12]``, both arms): max over steps k and joints j of abs(qd[k+1, j] - qd[k, j]) / dt |
| first_step_acceleration | [rad/s^2] ``metrics.first_step_acceleration``: max over joints of abs(qd[1] - qd[0]) / dt (reset to first step) |
| object_ldlj | ``metrics.log_dimensionless_jerk`` of the object's path ``obs[OBS["object_pos"]]``; empty if still |
| action_change | :func:`dualarm_env.evaluation.metrics.mean_squared_action_change` of the actions; empty for one step |
| path_length | [m] length of the object's sampled position path |
| path_ratio | path_length / straight-line distance from the start to the goal position |
| joint_energy | [rad^2/s] sum over steps of abs(qd)^2 dt, the same qd |
| return | sum of the rewards |

``OBS`` is :data:`dualarm_env.envs.carry.layout.OBS`, the observation's named slices; the sampled paths
include the reset observation, and jerks are taken at the control rate. The env is made with
``gymnasium.make("DualArmCarry-v0", max_episode_steps=<time limit>, **env_kwargs)``: the time limit
is passed only there (the env's elapsed-time observation follows it).

Output (``--out``, default ``out/benchmark`` relative to the working directory, which git
ignores in a clone; ``--out results/benchmark`` from a clone's root refreshes the committed results):

* ``summary.md`` (also printed): a header line (date, git commit, machine, episodes, task, seeds,
  payload, wall time) and a table per policy: success count, success rate with its 95% Wilson
  interval (:func:`wilson_interval`), grasp-break count, collision count (episodes with
  ``collided``), and mean +- std (sample std, ddof 1) of every continuous metric over all
  episodes where it is defined -- time to success over the successful ones -- then two skewed
  metrics as median [90th percentile] (numpy's linear interpolation): the time to rest (the
  ``time_to_success`` of the successful episodes: success is the bar at rest at the goal) and
  the jerk ratio (a hold or a near-zero displacement inflates it; over the episodes where it is
  defined); ``(n=K)`` marks a metric defined in K episodes when K differs from the episode count;
* ``summary.csv`` (the same numbers, full precision: ``<metric>_mean``, ``_std``, ``_n``;
  ``time_to_rest_median``, ``_p90``, ``_n``; ``jerk_ratio_median``, ``_p90``, ``_n``),
  ``episodes.csv``;
* while the episodes run, ``episodes.partial.csv``: every episode finished so far, rewritten
  (atomically) after each finished chunk and removed once ``episodes.csv`` is written. A run
  that stops early (an error, Ctrl-C: exit code 130) leaves it, and says on stderr how many
  episodes it holds; the tables and plots, written last, are then those of an earlier,
  complete run, if any (the ablation and the payload sweep keep ``ablation_episodes.partial.csv``
  and ``payload_episodes.partial.csv`` the same way);
* ``metrics.png``: bar charts per policy of the success rate (95% CI), final errors, RMS joint
  jerk, object LDLJ, action change and internal force (mean, +- std);
* ``curves_<policy>.png``: the first seed's episode -- master-arm joint angles
  ``obs[OBS["q_left"]]``, velocities ``obs[OBS["qd_left"]]`` and accelerations (finite
  differences of those velocities), and the object's
  displacement from its start, velocity and acceleration (finite differences of its position),
  xyz and norm -- drawn like the paper's Figures 5-7 and 9-11.

``--frontier``, with the benchmark above: the time-jerk trade-off. The scripted planners
``cartesian`` and ``joint`` run with a fixed plan duration T (``duration=T`` [s], the policy names
``cartesian@<T>s``, ``joint@<T>s``, which ``--policies`` also accepts) for every T of
``--frontier-durations`` (default 0.6,0.8,1.0,1.25,1.5,2.0,2.5 s), on the main run's seeds and
payload. Output: ``frontier_episodes.csv`` (the episode columns, plus planner and duration),
``frontier.csv`` and ``time_jerk.md`` (per planner and duration: episodes n, successes, and the
medians over the successful episodes of time_to_success [s], rms_joint_jerk [rad/s^3] and
jerk_ratio; ``time_jerk.md`` also gives them for the main run's policies) and, unless
``--no-plots``, ``time_jerk.png``: left, each main-run policy's successful episodes (time to
success against RMS joint jerk, log scale) with its median marked, and each planner's frontier,
the line through its (median time, median RMS jerk) points labelled with the durations; right, the
same with the jerk ratio, reference lines at 1 (the quintic) and 1.5. A policy below a planner's
line is smoother than that planner at the same speed.

``--ablation``, instead of the benchmark above: every policy with the closed-chain projection on
(``projected`` mode: 12-D both-arm joint rates projected onto the constraint) and off (``free``
mode: the same 12-D command, clipped per joint). ``joint`` plans both arms' quintics as in
``projected`` mode (the policy is built on a ``projected`` env) and the same plan is fed to both
envs; ``random`` draws the same actions in both; learned policies with a 12-D action (trained in
``projected`` or ``free`` mode) run in both modes. Default policies: ``joint``, ``random`` and the
shipped 12-D learned ones. Output: ``ablation.md``/``ablation.csv`` (success, grasp breaks,
peak/mean internal force, final position error, per policy x mode) and ``ablation_episodes.csv``.

``--payload-sweep``, instead of the benchmark above: held-out payloads, with the training ranges
read from the env's defaults (mass U(0.3, 0.5) kg, CoM offset U(-0.02, 0.02)^3 m): a reference
payload inside them (the range's middle mass, CoM offset 0), the masses 0.2, 0.6 and 0.8 kg
(CoM offset 0) and the CoM offsets (0.04, 0, 0) and (0, 0.04, 0) m (middle mass). Output:
``payload.md``/``payload.csv`` (success, grasp breaks, final errors per policy x payload; a column
says whether the payload lies in that policy's training ranges) and ``payload_episodes.csv``.
``--ablation`` and ``--payload-sweep`` may be combined; neither draws plots.

The folder: a run that completes replaces every file its kind of run owns in ``--out``
(:data:`OWNED_FILES`: a main run, with or without ``--frontier`` and plots, owns ``summary.*``,
``episodes*.csv``, ``metrics.png``, ``curves_*.png``, ``frontier*.csv`` and ``time_jerk.*``; an
ablation ``ablation*``; a payload sweep ``payload*``): it removes those it did not write again
(the curves of a policy no longer benchmarked, the plots of an earlier run when this one has
``--no-plots``, an earlier frontier), says so, and ends with ``wrote N files to <folder>``. Every
other file in the folder is left alone, so ``--out results/benchmark`` refreshes the main run's
files and keeps the ablation's and the payload sweep's.

Progress and time: a progress bar over the episodes on stderr; ``drawing N plots ...`` before
the plots (several seconds each) and ``drew N plots in T s`` after them; the tables are written
last, so ``summary.md``'s header and the last line give one wall time, that of the whole run
from reading the options to its last file (loading the policies, every episode, the plots; not
Python's start-up and imports before it).

Errors (:class:`BenchmarkError`, a ValueError; the command exits with ``error: ...``) are raised
before any episode runs: an unknown policy name (listing the valid ones), a model that does not
exist, cannot be loaded, or whose spaces do not match its env (naming both shapes), malformed
options (episodes < 1, a mass <= 0, ...), an action mode a scripted policy does not support.
So is an ``--out`` the results cannot be written to (:class:`~dualarm_env.exceptions.OutputError`):
a path through a regular file, a folder where no file can be created (read-only, immutable,
``/proc``), or a folder standing where one of the run's files goes.

Parallelism: episodes are split into chunks of at most 10 per policy, run by a
``concurrent.futures.ProcessPoolExecutor`` of ``--workers`` processes (default ``os.cpu_count()``;
``spawn`` start method; each worker builds and caches its own env and policy per policy, with
``torch.set_num_threads(1)``), with a tqdm progress bar over completed episodes, redrawn after
each finished chunk (its 100% line once). ``--workers 1`` runs in this process. Results do not
depend on the number of workers. Ctrl-C in a terminal reaches the command and its workers: a
worker running a chunk stops it, one waiting for a chunk ignores the signal and exits with the
pool, so the command reports what had finished (see ``episodes.partial.csv``) without a worker's
traceback.

In-process use: :func:`main` (``argv`` list; returns a dict with the summary rows, the episode
records, the output files and the wall time); :func:`cli` is the ``dualarm-benchmark`` command
(returns the exit code). The code: this module (command line, the three runs),
:mod:`dualarm_env.evaluation.episodes` (policies, envs, episodes, worker processes) and
:mod:`dualarm_env.evaluation.report` (statistics, CSV, Markdown, plots). It never imports the
trainer (:mod:`dualarm_env.learning.train`).
"""

# Over 800 lines for now: the command and its three studies (main table, constraint ablation,
# payload sweep) with the output-folder bookkeeping; the studies are to move out, as the
# episodes and the report already did.

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.envs.carry.params import ACTION_MODES
from dualarm_env.evaluation.episodes import (
    ENV_ID,
    SCRIPTED,
    BenchmarkError,
    env_defaults,
    make_env,
    payload_options,
    resolve_policies,
    run_episode,
    run_jobs,
    safe_name,
)
from dualarm_env.evaluation.report import (
    EPISODE_FIELDS,
    FRONTIER_FIELDS,
    METRICS,
    git_commit,
    machine,
    markdown_table,
    plot_curves,
    plot_metrics,
    plot_time_jerk,
    summarize,
    summary_fields,
    time_jerk_row,
    time_jerk_table,
    wilson_interval,
    write_csv,
)
from dualarm_env.evaluation.task_choice import add_task_argument, bench_env_id, task_kwargs
from dualarm_env.exceptions import OutputError
from dualarm_env.learning import loading as learned

__all__ = [
    "DEFAULT_OUT",
    "ENV_ID",
    "EPISODE_FIELDS",
    "METRICS",
    "SCRIPTED",
    "SEED_BASE",
    "BenchmarkError",
    "cli",
    "env_defaults",
    "git_commit",
    "machine",
    "main",
    "make_env",
    "payload_options",
    "run_episode",
    "summarize",
    "wilson_interval",
]

SEED_BASE = 1_000_000
DEFAULT_OUT = Path("out") / "benchmark"  # relative to the working directory (git ignores /out/ in a clone)
PROG = "dualarm-benchmark"
FRONTIER_DURATIONS = "0.6,0.8,1.0,1.25,1.5,2.0,2.5"  # [s]
FRONTIER_PLANNERS = ("cartesian", "joint")
#: What the one wall time a run reports (summary.md's header, the last line) covers.
WALL_TIME_COVERS = "from reading the options to the last file"
#: The files each kind of run owns in --out (glob patterns). A run that completes replaces all of
#: its kind's: those it did not write again (a policy no longer benchmarked, the plots of an
#: earlier run when this one has --no-plots, an earlier --frontier) are removed. Nothing else in
#: the folder is touched: a main run keeps an ablation's files, and the other way round.
OWNED_FILES: dict[str, tuple[str, ...]] = {
    "main": (
        "summary.md",
        "summary.csv",
        "episodes.csv",
        "episodes.partial.csv",
        "metrics.png",
        "curves_*.png",
        "frontier.csv",
        "frontier_episodes.csv",
        "frontier_episodes.partial.csv",
        "time_jerk.md",
        "time_jerk.png",
    ),
    "ablation": ("ablation.md", "ablation.csv", "ablation_episodes.csv", "ablation_episodes.partial.csv"),
    "payload": ("payload.md", "payload.csv", "payload_episodes.csv", "payload_episodes.partial.csv"),
}


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
DESCRIPTION = """\
Benchmark scripted against learned policies on DualArmCarry-v0: success, accuracy, smoothness
and internal forces, on the same held-out episodes for every policy."""
#: The end of --help: plain text for users (the module docstring is the developer's reference).
EPILOG = f"""\
examples:
  {PROG}                      every policy, 100 episodes each, into out/benchmark
  {PROG} --policies sac_master_lowpass,joint --episodes 20 --task hard
  {PROG} --policies joint,runs/my_run/model.zip --mass 0.45 --com-offset 0 0.01 0
  {PROG} --ablation           the constraint projection on and off
  {PROG} --payload-sweep      held-out payload masses and centre-of-mass offsets
  {PROG} --frontier           also the planners at fixed durations: the time-jerk trade-off
  {PROG} --out results/benchmark   in a clone: refresh the committed results

policies: joint (quintic in joint space), cartesian (quintic on the bar's pose), random, a
shipped learned policy by name, a planner with a fixed or scaled duration (cartesian@1.2s,
cartesian@x0.8), or your own SB3 model: a .zip or a run folder of dualarm-train or
rl-baselines3-zoo. Every policy gets the same episodes: episode i is seeded with
{SEED_BASE} + i (--seed-base).

output: summary.md (also printed) and summary.csv, one row per policy: successes, success
rate with its 95% Wilson interval, grasp breaks, collisions, the mean and std of each metric,
the median and 90th percentile of the time to rest (successful episodes) and of the jerk
ratio; episodes.csv, one row per episode; metrics.png and curves_<policy>.png. A run replaces
the files an earlier run of the same kind left in the folder (main run: summary, episodes,
metrics, curves, frontier and time_jerk files; --ablation: ablation*; --payload-sweep:
payload*) and leaves every other file alone. Ctrl-C stops the run (exit code 130) and keeps
the episodes finished so far in episodes.partial.csv.
"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG, description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--policies",
        default=None,
        help="comma-separated: joint, cartesian, via, ruckig, random, shipped learned policies ("
        + (", ".join(learned.shipped_policies()) or "none installed")
        + "), or paths to SB3 model zips / run folders (default: joint, cartesian, the shipped ones, random)",
    )
    ap.add_argument("--episodes", type=int, default=100, help="episodes per policy (default: 100)")
    ap.add_argument(
        "--seed-base", type=int, default=SEED_BASE, help=f"episode i uses seed SEED_BASE + i (default: {SEED_BASE})"
    )
    ap.add_argument(
        "--action-mode",
        default=None,
        choices=ACTION_MODES,
        help="action mode of the scripted policies (default: joint master, cartesian object, random master)",
    )
    add_task_argument(ap)
    ap.add_argument("--mass", type=float, default=None, help="fixed payload mass [kg] for every episode")
    ap.add_argument(
        "--com-offset",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="fixed payload centre-of-mass offset [m] for every episode",
    )
    ap.add_argument(
        "--ablation", action="store_true", help="constraint ablation: projection on (projected) vs off (free)"
    )
    ap.add_argument("--payload-sweep", action="store_true", help="held-out payload masses and CoM offsets")
    ap.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        help=f"output folder (default: {DEFAULT_OUT}, relative to the working directory; "
        "git ignores it in a clone); a run replaces the files an earlier run of its kind left there. "
        "From a clone's root, --out results/benchmark refreshes the committed results",
    )
    ap.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the number of CPUs; 1 = in-process)"
    )
    ap.add_argument(
        "--frontier",
        action="store_true",
        help="also run the cartesian and joint planners at fixed durations: time_jerk.png/.md, frontier.csv",
    )
    ap.add_argument(
        "--frontier-durations",
        default=FRONTIER_DURATIONS,
        help=f"comma-separated plan durations [s] for --frontier (default: {FRONTIER_DURATIONS})",
    )
    ap.add_argument("--no-plots", action="store_true", help="skip metrics.png, curves_*.png and time_jerk.png")
    return ap


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and check the command line; BenchmarkError for a malformed option."""
    opts = _parser().parse_args(argv)
    if opts.episodes < 1:
        raise BenchmarkError(f"--episodes={opts.episodes} is invalid: expected an int >= 1")
    if opts.seed_base < 0:
        raise BenchmarkError(f"--seed-base={opts.seed_base} is invalid: expected an int >= 0")
    if opts.workers is None:
        opts.workers = os.cpu_count() or 1
    if opts.workers < 1:
        raise BenchmarkError(f"--workers={opts.workers} is invalid: expected an int >= 1")
    if opts.mass is not None and not (math.isfinite(opts.mass) and opts.mass > 0):
        raise BenchmarkError(f"--mass={opts.mass} is invalid: expected a finite number > 0 [kg]")
    if opts.com_offset is not None and not all(math.isfinite(c) for c in opts.com_offset):
        raise BenchmarkError(f"--com-offset={opts.com_offset} is invalid: expected 3 finite numbers [m]")
    if opts.payload_sweep and (opts.mass is not None or opts.com_offset is not None):
        raise BenchmarkError("--mass/--com-offset cannot be combined with --payload-sweep (it sets the payloads)")
    if opts.ablation and opts.action_mode:
        raise BenchmarkError("--action-mode cannot be combined with --ablation (it runs projected and free)")
    if opts.frontier and (opts.ablation or opts.payload_sweep):
        raise BenchmarkError("--frontier goes with the main run, not with --ablation or --payload-sweep")
    opts.frontier_durations = _durations(opts.frontier_durations)
    return opts


def _durations(text: str) -> list[float]:
    """``--frontier-durations``: distinct finite numbers > 0 [s], in the given order."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) and v > 0 for v in values) or len(set(values)) != len(values):
        raise BenchmarkError(
            f"--frontier-durations={text!r} is invalid: expected distinct comma-separated numbers > 0 [s]"
        )
    return values


def _fixed_payload(opts) -> dict | None:
    if opts.mass is None and opts.com_offset is None:
        return None
    return {"mass": opts.mass, "com_offset": opts.com_offset}


def results_header(opts, seeds, extra: str = "", payload: str | None = None, per: str = "policy") -> str:
    date = _dt.datetime.now().isoformat(timespec="seconds")
    if payload is not None:
        pass
    elif opts.mass is not None or opts.com_offset is not None:
        payload = (
            f"fixed payload mass {opts.mass if opts.mass is not None else 'random'} kg, CoM offset "
            f"{list(opts.com_offset) if opts.com_offset is not None else 'random'} m"
        )
    else:
        d = task_kwargs(opts)
        payload = (
            f"random payload (mass U{tuple(d['object_mass_range'])} kg, CoM offset U(+-{d['com_offset_range']})^3 m)"
        )
    env_id = bench_env_id(opts)
    task = "" if env_id != ENV_ID else f", task {opts.task!r}"
    return (
        f"{env_id} benchmark, {date}, commit {git_commit()}, machine: {machine()}; {len(seeds)} episodes per "
        f"{per}{task}, seeds {seeds[0]}..{seeds[-1]} (seed base {opts.seed_base}), "
        f"{payload}{extra}."
    )


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------
def _policy_names(opts, notes: list[str]) -> list[str]:
    if opts.policies is not None:
        return opts.policies.split(",")
    shipped = learned.shipped_policies()
    if not shipped:
        notes.append(
            f"note: no shipped learned policies in {learned.POLICY_DIR} (no <name>/model.zip): "
            "benchmarking the scripted policies only"
        )
    return ["joint", "cartesian", *shipped, "random"]


def _run_main(
    specs: list[dict],
    frontier_specs: list[dict],
    seeds: list[int],
    opts,
    out: Path,
    result: dict,
    com_warning: str | None,
    t0: float,
) -> None:
    """The main run (and ``--frontier``): every episode, then the plots, then the tables.

    The tables come last so that their header's wall time, ``result["wall_time_s"]``, is the
    whole run's (the one the last line prints too).
    """
    rows, traces = _run_benchmark(specs, seeds, opts, out, result)
    frontier_rows = _run_frontier(frontier_specs, seeds, opts, out, result) if opts.frontier else None
    if not opts.no_plots:
        _draw_plots(specs, rows, traces, frontier_rows, out, result)
    result["wall_time_s"] = time.time() - t0
    _write_summary(rows, seeds, opts, out, result, com_warning)
    if frontier_rows is not None:
        _write_frontier(frontier_rows, seeds, opts, out, result)


def _run_benchmark(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> tuple[list[dict], dict]:
    """Every policy on every seed (episodes.csv); returns (summary rows, {policy key: trace})."""
    for s in specs:
        s["payload"] = _fixed_payload(opts)
    records, traces, episodes_csv = run_kept(
        specs, seeds, opts.workers, out, "episodes", EPISODE_FIELDS, trace=not opts.no_plots
    )
    rows = [
        summarize(
            [r for r in records if r["policy"] == s["name"]],
            policy=s["name"],
            action_mode=s["env_kwargs"]["action_mode"],
        )
        for s in specs
    ]
    result.update(summary=rows, episodes=records)
    result["files"].append(episodes_csv)
    return rows, traces


SUMMARY_LEAD = [("policy", "policy"), ("action_mode", "action mode")]


def _write_summary(rows: list[dict], seeds: list[int], opts, out: Path, result: dict, com_warning: str | None) -> None:
    """summary.md (printed) and summary.csv; the header gives the run's wall time."""
    wall = f"; wall time {result['wall_time_s']:.1f} s with {opts.workers} worker(s), {WALL_TIME_COVERS}"
    text = "\n".join(
        [
            results_header(opts, seeds, wall),
            "",
            *([f"**Warning**: {com_warning}", ""] if com_warning else []),
            markdown_table(rows, SUMMARY_LEAD),
            "",
        ]
    )
    print(text)
    result["files"].append(atomic_write_text(out / "summary.md", text))
    result["files"].append(write_csv(out / "summary.csv", rows, summary_fields([k for k, _ in SUMMARY_LEAD])))


def _draw_plots(
    specs: list[dict], rows: list[dict], traces: dict, frontier_rows: list[dict] | None, out: Path, result: dict
) -> None:
    """metrics.png, curves_<policy>.png and (--frontier) time_jerk.png; announced, then timed."""
    jobs: list[tuple[str, Any]] = [("metrics.png", lambda path: plot_metrics(rows, path))]
    for s in specs:
        if s["key"] in traces:
            name, trace = s["name"], traces[s["key"]]
            jobs.append((f"curves_{safe_name(name)}.png", lambda path, n=name, t=trace: plot_curves(n, t, path)))
    if frontier_rows is not None:
        main_records = result["episodes"] or []
        jobs.append(("time_jerk.png", lambda path: plot_time_jerk(main_records, frontier_rows, path)))
    print(f"drawing {len(jobs)} plots ({', '.join(name for name, _ in jobs)}) ...", flush=True)
    t = time.time()
    for name, draw in jobs:
        result["files"].append(draw(out / name))
    print(f"drew {len(jobs)} plots in {time.time() - t:.1f} s", flush=True)


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark from command-line arguments; return a dict (see the module docstring).

    Keys: ``out`` (folder), ``files`` (written paths), ``removed`` (paths of an earlier run's files
    this run removed), ``summary`` (per-policy rows, also ``summary.csv``), ``episodes`` (records),
    ``ablation`` / ``payload`` / ``frontier`` (rows or None), ``notes`` (printed notes),
    ``wall_time_s``. Raises :class:`BenchmarkError` for bad input.
    """
    t0 = time.time()
    opts = parse_args(sys.argv[1:] if argv is None else list(argv))
    base_kwargs = task_kwargs(opts)
    seeds = [opts.seed_base + i for i in range(opts.episodes)]
    notes: list[str] = []
    specs = resolve_policies(_policy_names(opts, notes), opts, base_kwargs)
    if opts.ablation:
        ab_specs = _ablation_specs(specs, explicit=opts.policies is not None, notes=notes)
    com_warning = None
    if opts.com_offset is not None and any(c != 0 for c in opts.com_offset):
        com_warning = com_offset_ignored_note(tuple(opts.com_offset))
        if com_warning:
            notes.append("warning: " + com_warning)
    for n in notes:
        print(n, flush=True)
    frontier_specs = _frontier_specs(opts, base_kwargs) if opts.frontier else []
    out = ensure_writable(opts.out, "--out")  # before any episode: a bad folder fails now
    check_outputs(out, _output_names(opts, specs))
    result: dict[str, Any] = {
        "out": out,
        "files": [],
        "removed": [],
        "summary": None,
        "episodes": None,
        "ablation": None,
        "payload": None,
        "frontier": None,
        "notes": notes,
    }
    if opts.ablation:
        _run_ablation(ab_specs, seeds, opts, out, result)
    if opts.payload_sweep:
        _run_payload_sweep(specs, seeds, opts, out, result)
    if not (opts.ablation or opts.payload_sweep):
        _run_main(specs, frontier_specs, seeds, opts, out, result, com_warning, t0)
    else:
        result["wall_time_s"] = time.time() - t0
    _finish(out, _run_kinds(opts), result)
    return result


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-benchmark`` command: :func:`main`, bad input reported as ``error: ...`` (exit code 1)."""
    return run_command(main, argv)  # Ctrl-C: what had finished is on disk (see run_kept), and said so


# ---------------------------------------------------------------------------------------------
# Output files: checked before the first episode, episodes kept as they finish
# ---------------------------------------------------------------------------------------------
def _output_names(opts, specs: list[dict]) -> list[str]:
    """The files this run writes into ``--out``."""
    names = []
    if opts.ablation:
        names += ["ablation.md", "ablation.csv", "ablation_episodes.csv", "ablation_episodes.partial.csv"]
    if opts.payload_sweep:
        names += ["payload.md", "payload.csv", "payload_episodes.csv", "payload_episodes.partial.csv"]
    if not (opts.ablation or opts.payload_sweep):
        names += ["summary.md", "summary.csv", "episodes.csv", "episodes.partial.csv"]
        if not opts.no_plots:
            names += ["metrics.png"] + [f"curves_{safe_name(s['name'])}.png" for s in specs]
        if opts.frontier:
            names += ["frontier.csv", "frontier_episodes.csv", "frontier_episodes.partial.csv", "time_jerk.md"]
            names += [] if opts.no_plots else ["time_jerk.png"]
    return names


def _run_kinds(opts) -> list[str]:
    """The kinds of run (:data:`OWNED_FILES` keys) the options ask for."""
    kinds = (["ablation"] if opts.ablation else []) + (["payload"] if opts.payload_sweep else [])
    return kinds or ["main"]


def _stale_files(out: Path, kinds: list[str], written: list[Path]) -> list[Path]:
    """Files in ``out`` that the ``kinds`` of run own and this run did not write (never a folder)."""
    keep = {Path(p).name for p in written}
    found = {path for kind in kinds for pattern in OWNED_FILES[kind] for path in out.glob(pattern)}
    return sorted(path for path in found if path.name not in keep and not path.is_dir())


def _finish(out: Path, kinds: list[str], result: dict) -> None:
    """Remove what an earlier run of these kinds left and this one did not replace; say where it wrote."""
    for path in _stale_files(out, kinds, result["files"]):
        try:
            path.unlink()
        except OSError as exc:
            print(f"warning: cannot remove {path}, left by an earlier run: {exc.strerror or exc}", flush=True)
        else:
            result["removed"].append(path)
    if result["removed"]:
        names = ", ".join(p.name for p in result["removed"])
        print(f"removed {len(result['removed'])} file(s) an earlier run had left in {out}: {names}", flush=True)
    names = ", ".join(Path(p).name for p in result["files"])
    print(
        f"wrote {len(result['files'])} files to {out}: {names}; "
        f"wall time {result['wall_time_s']:.1f} s, {WALL_TIME_COVERS}",
        flush=True,
    )


def check_outputs(out: Path, names: list[str]) -> None:
    """OutputError if a file the run writes cannot be replaced: a folder stands where it goes.

    (Writes are atomic renames, which replace a file or a symbolic link but never a folder; the
    folder itself was checked by :func:`~dualarm_env.common.io.ensure_writable`.)
    """
    for name in names:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            raise OutputError(
                f"--out {str(out)!r} cannot take the results: {str(path)!r} is a folder, "
                f"where the benchmark writes its file {name!r}"
            )


def run_kept(
    specs: list[dict], seeds: list[int], workers: int, out: Path, stem: str, fields, **kw
) -> tuple[list[dict], dict, Path]:
    """:func:`run_jobs`, keeping the finished episodes on disk while it runs.

    After every finished chunk, ``<stem>.partial.csv`` holds every episode finished so far (the
    ``<stem>.csv`` columns); after the run, ``<stem>.csv`` holds them all and the partial file
    is removed. On an error or Ctrl-C the partial file stays, and a note on stderr says how many
    episodes it holds. Returns ``(records, traces, path of <stem>.csv)``.
    """
    partial = out / f"{stem}.partial.csv"
    partial.unlink(missing_ok=True)  # a previous interrupted run's: this run replaces --out's files
    total = len(specs) * len(seeds)

    def keep(records: list[dict]) -> None:
        write_csv(partial, records, fields)

    def on_disk() -> int:  # what the partial file holds (written atomically: the old rows or the new)
        try:
            with partial.open(newline="") as f:
                return max(sum(1 for _ in csv.reader(f)) - 1, 0)
        except OSError:
            return 0

    try:
        records, traces = run_jobs(specs, seeds, workers, on_progress=keep, **kw)
    except BaseException:
        # counted from the file, not from a counter set after each write: a Ctrl-C between the
        # write and the counter's update would report one chunk fewer than the file holds
        kept = on_disk()
        what = f"{kept} of {total} episodes had finished; they are in {partial}" if kept else "no episode had finished"
        print(f"note: the benchmark stopped before its end: {what}", file=sys.stderr, flush=True)
        raise
    path = write_csv(out / f"{stem}.csv", records, fields)
    partial.unlink(missing_ok=True)
    return records, traces, path


# ---------------------------------------------------------------------------------------------
# Frontier: the scripted planners at fixed durations
# ---------------------------------------------------------------------------------------------
def _frontier_specs(opts, base_kwargs: dict) -> list[dict]:
    """``<planner>@<T>s`` for every planner and duration, labelled with both (checked before running)."""
    names = [f"{p}@{d:g}s" for p in FRONTIER_PLANNERS for d in opts.frontier_durations]
    specs = resolve_policies(names, opts, base_kwargs)
    for s in specs:
        s["labels"] = {"planner": s["scripted"], "duration": s["duration"]}
    return specs


def _run_frontier(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> list[dict]:
    """The planners at every duration on the main run's seeds (frontier_episodes.csv); returns their rows."""
    for s in specs:
        s["payload"] = _fixed_payload(opts)
    fields = ("policy", "planner", "duration", *EPISODE_FIELDS[1:])
    records, _, episodes_csv = run_kept(specs, seeds, opts.workers, out, "frontier_episodes", fields, desc="frontier")
    rows = [time_jerk_row([r for r in records if r["policy"] == s["name"]], **s["labels"]) for s in specs]
    result["files"].append(episodes_csv)
    result["frontier"] = rows
    result["frontier_episodes"] = records
    return rows


def _write_frontier(rows: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    """frontier.csv and time_jerk.md (printed): the planners' rows, then the main run's policies'."""
    main_records = result["episodes"] or []
    policies = list(dict.fromkeys(r["policy"] for r in main_records))
    main_rows = [time_jerk_row([r for r in main_records if r["policy"] == p], planner=p) for p in policies]
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                "; time-jerk frontier: the planners at fixed plan durations, medians over the "
                "successful episodes (rows without a duration: the main run's policies)",
            ),
            "",
            time_jerk_table(rows + main_rows),
            "",
        ]
    )
    print(text)
    result["files"].append(write_csv(out / "frontier.csv", rows, FRONTIER_FIELDS))
    result["files"].append(atomic_write_text(out / "time_jerk.md", text))


# ---------------------------------------------------------------------------------------------
# Ablation and payload sweep
# ---------------------------------------------------------------------------------------------
def _ablation_specs(specs: list[dict], explicit: bool, notes: list[str]) -> list[dict]:
    """Each 12-D-capable policy in projected and free mode."""
    out = []
    for s in specs:
        if s["kind"] == "scripted":
            ok = s["scripted"] in ("joint", "random")
        else:
            ok = s["n_act"] == 12
        if not ok:
            why = (
                f"{s['name']!r} commands a {s['n_act']}-D action ({s['env_kwargs']['action_mode']} mode); "
                "the ablation needs a 12-D both-arm joint-rate command (joint, random, or a policy trained "
                "in projected/free mode)"
            )
            if explicit:
                raise BenchmarkError("--ablation: " + why)
            notes.append("note: ablation skips " + why)
            continue
        for mode in ("projected", "free"):
            kw = {**s["env_kwargs"], "action_mode": mode}
            plan = "projected" if s["kind"] == "scripted" and s["scripted"] == "joint" else mode
            out.append(
                dict(s, key=f"{s['name']}/{mode}", env_kwargs=kw, plan_mode=plan, labels=dict(mode=mode), payload=None)
            )
    if not out:
        raise BenchmarkError(
            "--ablation: none of the policies can run with a 12-D action (use joint, random, "
            "or a policy trained in projected/free mode)"
        )
    return out


ABLATION_METRICS = tuple(
    m for m in METRICS if m[0] in ("peak_internal_force", "mean_internal_force", "final_pos_error", "time_to_success")
)


def _run_ablation(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    for s in specs:
        s["payload"] = _fixed_payload(opts)
    fields = ("policy", "mode", *EPISODE_FIELDS[1:], "physics_error")
    records, _, episodes_csv = run_kept(specs, seeds, opts.workers, out, "ablation_episodes", fields, desc="ablation")
    rows = []
    for s in specs:
        recs = [r for r in records if r["policy"] == s["name"] and r["mode"] == s["labels"]["mode"]]
        row = summarize(
            recs,
            policy=s["name"],
            mode=s["labels"]["mode"],
            projection="on" if s["labels"]["mode"] == "projected" else "off",
        )
        row["physics_errors"] = sum(r["physics_error"] is not None for r in recs)
        rows.append(row)
    lead = [("policy", "policy"), ("mode", "action mode"), ("projection", "projection")]
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                "; constraint ablation: the same commands with the closed-chain projection on "
                "(projected) and off (free)",
            ),
            "",
            markdown_table(rows, lead, ABLATION_METRICS),
            "",
            "Physics errors (episodes truncated by a MuJoCo warning): "
            + ", ".join(f"{r['policy']}/{r['mode']} {r['physics_errors']}" for r in rows)
            + ".",
            "",
        ]
    )
    print(text)
    row_fields = summary_fields([k for k, _ in lead], ABLATION_METRICS) + ["physics_errors"]
    result["files"] += [
        episodes_csv,
        atomic_write_text(out / "ablation.md", text),
        write_csv(out / "ablation.csv", rows, row_fields),
    ]
    result["ablation"] = rows
    result["ablation_episodes"] = records


def com_offset_ignored_note(offset=(0.04, 0.0, 0.0)) -> str | None:
    """A warning if the env's ``reset(options=dict(com_offset=...))`` does not move the payload's CoM.

    Checked on the simulator: after the reset the object's CoM (``data.xipos``) must sit at its
    body position plus the rotated offset. (MuJoCo skips ``body_ipos`` for bodies compiled with
    ``body_sameframe`` set, which an env that only writes ``body_ipos`` would miss.)
    """
    import mujoco

    env = make_env({}, 10)
    try:
        env.reset(seed=0, options=dict(object_mass=0.4, com_offset=np.asarray(offset, float)))
        u: Any = env.unwrapped
        m, d = u.model, u.data
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        moved = float(np.linalg.norm(d.xipos[b] - d.xpos[b]))
    finally:
        env.close()
    if abs(moved - float(np.linalg.norm(offset))) < 1e-6:
        return None
    return (
        f"the env ignores the CoM offset: after reset(options=dict(com_offset={list(offset)})) the object's "
        f"centre of mass is {moved:.3g} m from its body origin, not {float(np.linalg.norm(offset)):.3g} m "
        "(dualarm_env sets model.body_ipos, but the object body has body_sameframe set, so MuJoCo never "
        "reads it); the CoM-offset payloads below therefore behave like the reference payload"
    )


def payload_conditions() -> list[dict]:
    """The sweep's payloads; training ranges from the env defaults (see the module docstring)."""
    d = env_defaults()
    lo, hi = (float(v) for v in d["object_mass_range"])
    mid = 0.5 * (lo + hi)
    zero = (0.0, 0.0, 0.0)
    conds = [dict(label="reference", mass=mid, com_offset=zero)]
    conds += [dict(label=f"mass {m:g} kg", mass=m, com_offset=zero) for m in (0.2, 0.6, 0.8)]
    conds += [
        dict(label=f"CoM ({c[0]:g}, {c[1]:g}, {c[2]:g}) m", mass=mid, com_offset=c)
        for c in ((0.04, 0.0, 0.0), (0.0, 0.04, 0.0))
    ]
    return conds


PAYLOAD_METRICS = tuple(
    m for m in METRICS if m[0] in ("final_pos_error", "final_rot_error", "time_to_success", "peak_internal_force")
)


def _run_payload_sweep(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    conds = payload_conditions()
    com_warning = com_offset_ignored_note()
    if com_warning:
        result["notes"].append("warning: " + com_warning)
        print("warning: " + com_warning, flush=True)
    jobs = []
    for s in specs:
        for c in conds:
            jobs.append(
                {
                    **s,
                    "key": f"{s['name']}/{c['label']}",
                    "payload": {"mass": c["mass"], "com_offset": c["com_offset"]},
                    "labels": {"payload": c["label"]},
                }
            )
    fields = ("policy", "payload", *EPISODE_FIELDS[1:])
    records, _, episodes_csv = run_kept(
        jobs, seeds, opts.workers, out, "payload_episodes", fields, desc="payload sweep"
    )
    rows = []
    for j in jobs:
        recs = [r for r in records if r["policy"] == j["name"] and r["payload"] == j["labels"]["payload"]]
        tr = j["train_ranges"]
        mass, com = j["payload"]["mass"], np.asarray(j["payload"]["com_offset"])
        lo, hi = tr["object_mass_range"]
        inside = lo <= mass <= hi and bool(np.all(np.abs(com) <= tr["com_offset_range"]))
        rows.append(
            summarize(
                recs,
                policy=j["name"],
                payload=j["labels"]["payload"],
                mass=mass,
                com_offset=tuple(float(x) for x in com),
                in_training_range=inside,
            )
        )
    lead = [
        ("policy", "policy"),
        ("payload", "payload"),
        ("mass", "mass [kg]"),
        ("com_offset", "CoM offset [m]"),
        ("in_training_range", "in training range"),
    ]
    d = env_defaults()
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                payload=f"payload sweep (training ranges: mass U{tuple(d['object_mass_range'])} kg, "
                f"CoM offset U(+-{d['com_offset_range']})^3 m; every payload gets the same start/goal poses)",
            ),
            "",
            *([f"**Warning**: {com_warning}", ""] if com_warning else []),
            markdown_table(rows, lead, PAYLOAD_METRICS),
            "",
        ]
    )
    print(text)
    result["files"] += [
        episodes_csv,
        atomic_write_text(out / "payload.md", text),
        write_csv(out / "payload.csv", rows, summary_fields([k for k, _ in lead], PAYLOAD_METRICS)),
    ]
    result["payload"] = rows
    result["payload_episodes"] = records


if __name__ == "__main__":
    raise SystemExit(cli())
