"""Benchmark scripted against learned policies on ``DualArmCarry-v0``: success, accuracy, smoothness, forces.

Usage (from any directory, after ``pip install dualarm-env[train]``; ``python -m
dualarm_env.evaluation.benchmark`` and, in a clone, ``python train/benchmark.py`` work the same)::

    dualarm-benchmark                                          # joint, cartesian, shipped, random; 100 each -> out/benchmark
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
| action_change | :func:`dualarm_env.common.metrics.mean_squared_action_change` of the actions; empty for one step |
| caps_smoothness | :func:`dualarm_env.common.metrics.caps_smoothness`: the CAPS paper's FFT score (Mysore et al. 2021) of the actions the env received, mean over dimensions; lower is smoother; comparable within one action mode; empty below 4 steps |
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

``--frontier`` (with the main run), ``--ablation`` and ``--payload-sweep`` (instead of it): the
studies in :mod:`dualarm_env.evaluation.studies`, which documents their runs and files. The
output folder (which files a run replaces, the partial episode files):
:mod:`dualarm_env.evaluation.bench_output`.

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
(returns the exit code). The code: this module (command line, the main run),
:mod:`dualarm_env.evaluation.studies` (frontier, ablation, payload sweep),
:mod:`dualarm_env.evaluation.bench_output` (the output folder),
:mod:`dualarm_env.evaluation.episodes` (policies, envs, episodes, worker processes) and
:mod:`dualarm_env.evaluation.report` (statistics, CSV, Markdown, plots). It never imports the
trainer (:mod:`dualarm_env.learning.train`).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.envs.carry.params import ACTION_MODES
from dualarm_env.evaluation.bench_output import (
    WALL_TIME_COVERS,
    check_outputs,
    finish,
    fixed_payload,
    output_names,
    results_header,
    run_kept,
    run_kinds,
)
from dualarm_env.evaluation.episodes import (
    ENV_ID,
    SCRIPTED,
    BenchmarkError,
    env_defaults,
    make_env,
    payload_options,
    resolve_policies,
    run_episode,
    safe_name,
)
from dualarm_env.evaluation.report import (
    EPISODE_FIELDS,
    METRICS,
    git_commit,
    machine,
    markdown_table,
    plot_curves,
    plot_metrics,
    plot_time_jerk,
    summarize,
    summary_fields,
    wilson_interval,
    write_csv,
)
from dualarm_env.evaluation.studies import (
    FRONTIER_DURATIONS,
    ablation_specs,
    com_offset_ignored_note,
    frontier_specs,
    run_ablation,
    run_frontier,
    run_payload_sweep,
    write_frontier,
)
from dualarm_env.evaluation.task_choice import add_task_argument, task_kwargs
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


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
DESCRIPTION = """\
Benchmark scripted against learned policies on DualArmCarry-v0 (or a task of the suite, --task): success, accuracy, smoothness
and internal forces, on the same held-out episodes for every policy."""
#: The end of --help: plain text for users (the module docstring is the developer's reference).
EPILOG = f"""\
examples:
  {PROG}                      joint, cartesian, the shipped learned policies and random,
                                         100 episodes each, into out/benchmark
  {PROG} --policies sac_master_lowpass,joint --episodes 20 --task hard
  {PROG} --policies joint,runs/my_run/model.zip --mass 0.45 --com-offset 0 0.01 0
  {PROG} --ablation           the constraint projection on and off
  {PROG} --payload-sweep      held-out payload masses and centre-of-mass offsets
  {PROG} --frontier           also the planners at fixed durations: the time-jerk trade-off
  {PROG} --out results/benchmark   in a clone: refresh the committed results

policies: joint (quintic in joint space), cartesian (quintic on the bar's pose), via
(Cartesian quintics replanned when the goal changes, through a task's via points), ruckig
(Ruckig's jerk-limited online trajectory of the bar's pose), toppra (TOPP-RA along the
via-point path; ruckig and toppra need the [planners] extra), random, a shipped learned
policy by name, a planner with a fixed or scaled duration (cartesian@1.2s, cartesian@x0.8),
or your own SB3 model: a .zip or a run folder of dualarm-train or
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
        help="comma-separated: joint, cartesian, via, ruckig, toppra, random, shipped learned policies ("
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
        help="action mode of the scripted policies (default: joint master, cartesian object, via object, ruckig object, toppra master, random master)",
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
    frontier_jobs: list[dict],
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
    frontier_rows = run_frontier(frontier_jobs, seeds, opts, out, result) if opts.frontier else None
    if not opts.no_plots:
        _draw_plots(specs, rows, traces, frontier_rows, out, result)
    result["wall_time_s"] = time.time() - t0
    _write_summary(rows, seeds, opts, out, result, com_warning)
    if frontier_rows is not None:
        write_frontier(frontier_rows, seeds, opts, out, result)


def _run_benchmark(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> tuple[list[dict], dict]:
    """Every policy on every seed (episodes.csv); returns (summary rows, {policy key: trace})."""
    for s in specs:
        s["payload"] = fixed_payload(opts)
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
        ab_specs = ablation_specs(specs, explicit=opts.policies is not None, notes=notes)
    com_warning = None
    if opts.com_offset is not None and any(c != 0 for c in opts.com_offset):
        com_warning = com_offset_ignored_note(tuple(opts.com_offset))
        if com_warning:
            notes.append("warning: " + com_warning)
    for n in notes:
        print(n, flush=True)
    frontier_jobs = frontier_specs(opts, base_kwargs) if opts.frontier else []
    out = ensure_writable(opts.out, "--out")  # before any episode: a bad folder fails now
    check_outputs(out, output_names(opts, specs))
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
        run_ablation(ab_specs, seeds, opts, out, result)
    if opts.payload_sweep:
        run_payload_sweep(specs, seeds, opts, out, result)
    if not (opts.ablation or opts.payload_sweep):
        _run_main(specs, frontier_jobs, seeds, opts, out, result, com_warning, t0)
    else:
        result["wall_time_s"] = time.time() - t0
    finish(out, run_kinds(opts), result)
    return result


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-benchmark`` command: :func:`main`, bad input reported as ``error: ...`` (exit code 1)."""
    return run_command(main, argv)  # Ctrl-C: what had finished is on disk (see run_kept), and said so


if __name__ == "__main__":
    raise SystemExit(cli())
