"""``dualarm-suite``: the benchmark on every task of the suite, and one table of tasks x policies.

For each task (``--tasks``, default every id of :data:`dualarm_env.envs.suite.TASK_SUITE`) it runs
``dualarm-benchmark --task <id>`` with the same policies, episodes and seeds into
``<out>/<id>/`` (summary.md/csv, episodes.csv: a task's folder is complete once its line is
printed, so Ctrl-C keeps the tasks already done), then writes ``<out>/suite.md`` and
``suite.csv``: per task and policy the successes with their 95% Wilson interval, the median time
to rest [s] over the successful episodes and jerk ratio over every episode where it is defined
(the benchmark's definitions), grasp
breaks, collisions, and the largest peak grasp force over the task's grip force limit. A learned
policy whose spaces do not fit a task (the tasks with observation entries of their own) is left
out of that task and listed under the table.

The jerk ratio's minimum-jerk bound is the direct move from the start to where the episode ends
(:func:`dualarm_env.common.metrics.jerk_ratio`); on the tasks whose goal moves or steps through
waypoints the best possible ratio is therefore above 1, and ratios compare policies within a task only.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from typing import Any

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import git_commit, machine
from dualarm_env.envs.carry.params import EnvParams
from dualarm_env.envs.suite import TASK_SUITE
from dualarm_env.evaluation import benchmark
from dualarm_env.evaluation.benchmark import SEED_BASE
from dualarm_env.evaluation.episodes import BenchmarkError, resolve_policies
from dualarm_env.evaluation.report import write_csv
from dualarm_env.evaluation.task_choice import task_kwargs

__all__ = ["DEFAULT_POLICIES", "SUITE_FIELDS", "suite_rows", "main", "cli"]

DEFAULT_POLICIES = "cartesian,via,ruckig,toppra,joint,sac_master_lowpass,sac_residual_smooth2_b09"
SUITE_FIELDS = (
    "task",
    "policy",
    "episodes",
    "successes",
    "success_rate",
    "ci_low",
    "ci_high",
    "time_to_rest_median",
    "jerk_ratio_median",
    "grasp_breaks",
    "collisions",
    "peak_grasp_force_max",
    "grip_force_limit",
    "peak_grasp_force_over_limit",
)

PROG = "dualarm-suite"
EXAMPLES = f"""examples:
  {PROG}                                   every task, the scripted baselines and two shipped learned policies, 100 episodes, into out/suite
  {PROG} --tasks DualArmCarryHeavy-v0,DualArmCarryWaypoints-v0 --episodes 20
  {PROG} --policies cartesian,runs/my_run   only these: a planner and your SB3 run folder (its spaces must fit each task)
  {PROG} --out results/suite              in a clone: refresh the committed results
"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Run the benchmark on every task of the suite with the same policies and seeds, "
        "and write one table of tasks x policies (suite.md, suite.csv).",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--tasks",
        default=",".join(TASK_SUITE),
        help="comma-separated registered ids (default: all: " + ", ".join(TASK_SUITE) + ")",
    )
    ap.add_argument(
        "--policies",
        default=DEFAULT_POLICIES,
        help=f"comma-separated, any name dualarm-benchmark takes (default: {DEFAULT_POLICIES})",
    )
    ap.add_argument("--episodes", type=int, default=100, help="episodes per task and policy (default: 100)")
    ap.add_argument(
        "--seed-base", type=int, default=SEED_BASE, help=f"episode i uses seed SEED_BASE + i (default: {SEED_BASE})"
    )
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: the number of CPUs)")
    ap.add_argument(
        "--out", default="out/suite", help="output folder (default: out/suite, relative to the working directory)"
    )
    return ap


def _tasks(text: str) -> list[str]:
    tasks = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in TASK_SUITE]
    if not tasks or unknown:
        raise BenchmarkError(
            f"--tasks {text!r}: unknown task(s) {unknown or '(none given)'}; the suite has {', '.join(TASK_SUITE)}"
        )
    return tasks


def _fitting(task: str, names: list[str], skipped: list[str]) -> list[str]:
    """The policies that can run on ``task``: a learned policy whose observation or action space does
    not fit the task's env (a task with observation entries of its own) is left out and noted."""
    opts = argparse.Namespace(task=task, action_mode=None)
    kw = task_kwargs(opts)
    kept = []
    for name in (n.strip() for n in names):
        try:
            resolve_policies([name], opts, kw)
        except BenchmarkError as exc:
            if "space has shape" not in str(exc) and "statistics have shape" not in str(exc):
                raise
            why = str(exc)
            skipped.append(f"{name} on {task}: {why[why.find('the model') :] if 'the model' in why else why}")
            continue
        kept.append(name)
    return kept


def suite_rows(task: str, result: dict) -> list[dict]:
    """The suite table's rows of one task from :func:`dualarm_env.evaluation.benchmark.main`'s result."""
    limit = EnvParams.build(TASK_SUITE[task].config).grip_force_limit
    rows = []
    for s in result["summary"]:
        peaks = [r["peak_grasp_force"] for r in result["episodes"] if r["policy"] == s["policy"]]
        peak = max(peaks) if peaks else None
        rows.append(
            dict(
                task=task,
                policy=s["policy"],
                episodes=s["episodes"],
                successes=s["successes"],
                success_rate=s["success_rate"],
                ci_low=s["ci_low"],
                ci_high=s["ci_high"],
                time_to_rest_median=s.get("time_to_rest_median"),
                jerk_ratio_median=s.get("jerk_ratio_median"),
                grasp_breaks=s["grasp_breaks"],
                collisions=s["collisions"],
                peak_grasp_force_max=peak,
                grip_force_limit=limit,
                peak_grasp_force_over_limit=None if peak is None else peak / limit,
            )
        )
    return rows


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or x == "":
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def suite_markdown(rows: list[dict], header: str) -> str:
    lines = [
        header,
        "",
        "| task | policy | success [95% CI] | time to rest [s] median | jerk ratio median | grasp breaks "
        "| collisions | peak grasp force / limit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['policy']} | {r['successes']}/{r['episodes']} [{r['ci_low']:.2f}, {r['ci_high']:.2f}] "
            f"| {_fmt(r['time_to_rest_median'])} | {_fmt(r['jerk_ratio_median'])} | {r['grasp_breaks']} "
            f"| {r['collisions']} | {_fmt(r['peak_grasp_force_over_limit'], 2)} (of {r['grip_force_limit']:g} N) |"
        )
    lines += [
        "",
        "Time to rest: over the successful episodes; jerk ratio: over every episode where it is defined (the "
        "benchmark's definitions). The jerk ratio's bound is the direct move from the start to where the episode "
        "ends, so on the moving-goal, waypoint and obstacle tasks the best ratio is above 1; compare ratios within "
        "a task. Each task's full benchmark tables are in its folder.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    """Run the suite; returns ``{"out", "rows", "files", "wall_time_s"}``. BenchmarkError on bad input."""
    t0 = time.time()
    opts = _parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    tasks = _tasks(opts.tasks)
    if opts.episodes < 1:
        raise BenchmarkError(f"--episodes must be >= 1, got {opts.episodes}")
    out = ensure_writable(opts.out, "--out")
    rows: list[dict] = []
    skipped: list[str] = []
    for task in tasks:
        names = _fitting(task, opts.policies.split(","), skipped)
        if not names:
            continue
        args = ["--task", task, "--policies", ",".join(names), "--episodes", str(opts.episodes)]
        args += ["--seed-base", str(opts.seed_base), "--out", str(out / task), "--no-plots"]
        if opts.workers is not None:
            args += ["--workers", str(opts.workers)]
        result = benchmark.main(args)
        rows += suite_rows(task, result)
        print(f"{task}: done, in {out / task}", flush=True)
    wall = time.time() - t0
    seeds = f"{opts.seed_base}..{opts.seed_base + opts.episodes - 1}"
    header = (
        f"Task suite, {_dt.datetime.now().isoformat(timespec='seconds')}, commit {git_commit()}, machine: {machine()}; "
        f"{opts.episodes} episodes per task and policy, seeds {seeds}; wall time {wall:.0f} s "
        f"({opts.workers or 'all'} worker(s)); written by `{PROG} {' '.join(argv if argv is not None else sys.argv[1:])}`."
    )
    text = suite_markdown(rows, header) + "".join(f"\nNot run: {n}\n" for n in skipped)
    print(text)
    files = [atomic_write_text(out / "suite.md", text), write_csv(out / "suite.csv", rows, SUITE_FIELDS)]
    print(f"wrote {out / 'suite.md'} and suite.csv", flush=True)
    return {"out": out, "rows": rows, "files": files, "skipped": skipped, "wall_time_s": wall}


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-suite`` command (bad input: ``error: ...``, exit code 1; Ctrl-C: 130, finished tasks kept)."""
    return run_command(main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
