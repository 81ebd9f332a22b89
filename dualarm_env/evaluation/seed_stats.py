"""Aggregate benchmark episodes over training seeds: IQM, stratified bootstrap CIs, probability of improvement.

Follows Agarwal et al., "Deep Reinforcement Learning at the Edge of the Statistical Precipice"
(NeurIPS 2021, arXiv:2108.13264) and its ``rliable`` package.

Usage::

    dualarm-seeds out/benchmark/episodes.csv --out out/seeds                 # group by the _s<seed> suffix
    dualarm-seeds a/episodes.csv b/episodes.csv --out out/seeds --min-seeds 5 --exclude random
    dualarm-seeds episodes.csv --out out/seeds --group lowpass=run_a,run_b,run_c --reps 5000 --seed 1

**Runs and configs.** A policy in ``episodes.csv`` (:mod:`dualarm_env.evaluation.benchmark`) is one *run*.
Runs named ``<config>_s<seed>`` (:data:`SEED_SUFFIX`, e.g. ``residual_50k_s3``) are grouped into
config ``residual_50k``; ``--group NAME=P1,P2,...`` groups the listed policies instead. Any other
policy (the scripted ``joint``, ``cartesian``, ``random``; a name without a seed suffix) is a
*single-run* config: ``n_seeds`` 1, marked in every output, its CI a bootstrap over episodes
(rliable's ``task_bootstrap``), since a bootstrap over one run has zero width; such configs are
exempt from ``--min-seeds`` (which guards configs of training seeds). ``--exclude`` drops policies
or configs by name.

**Score matrices.** Per config and metric, ``S[n, m]`` is the score of run ``n`` on held-out
episode seed ``m`` (rliable's "task"); every run of every config must have the same episode seeds
(else :class:`~dualarm_env.exceptions.InvalidInput` naming the runs and seeds that differ).

* ``success``: 1 if the episode succeeded, else 0 (a collision or a broken grasp ends the episode
  unsuccessfully, so ``success`` alone is read). Higher is better.
* ``time_to_rest`` [s]: ``time_to_success``; a failed episode scores ``--time-limit`` (5.0 s, the
  benchmark's 250 steps x 0.02 s), not ``steps * dt``, which rewards early failure. A success with
  an empty ``time_to_success`` scores ``steps * --dt``; a success slower than ``--time-limit`` is
  an error (the limit given is not the benchmark's). Lower is better.
* ``jerk_ratio``: the column as written (lower is better). Undefined (empty) entries are missing:
  a task column with any missing entry is dropped *for that config* (its IQM uses the remaining
  columns; the outputs give the count); probability of improvement uses the tasks both configs
  kept. Without the column in every input file the metric is skipped, with a note.

**Aggregates.** With ``s`` the flattened ``S`` (all runs and tasks) of size ``N``:

* IQM = mean of ``s`` with ``floor(0.25 N)`` values cut at each end
  (``scipy.stats.trim_mean(s, 0.25)``, rliable's ``metrics.aggregate_iqm``);
* 95% CI: stratified bootstrap, percentile method: each of ``--reps`` (2000) replicates resamples
  the runs with replacement independently within each task column, ``S*[n, m] = S[i_nm, m]`` with
  ``i_nm`` uniform in ``0..n_runs-1``; the CI is the 2.5 and 97.5 percentiles of the replicates'
  statistic (single-run configs also resample the task columns);
* probability of improvement of X over Y:
  ``P(X > Y) = (1/M) sum_m [P(X_m > Y_m) + 0.5 P(X_m = Y_m)]`` over runs of X and runs of Y on
  task ``m`` (the Mann-Whitney U statistic over ``n_x n_y``); for lower-is-better metrics the
  scores are negated first, so ``P(X > Y)`` always means "X is better"; its CI resamples the runs
  of X and of Y independently, each stratified by task;
* success is aggregated by the mean instead (the success rate over runs and episodes, with the
  same stratified-bootstrap CI): on 0/1 scores the IQM is about ``clip((p - 0.25) / 0.5, 0, 1)``
  for a success fraction ``p`` (1 for any config above 75%, 0 below 25%), which says little;
* for reading: per run its success rate (mean) or its median time / jerk ratio; per config the
  mean of the per-run success rates, or the median of the per-run medians, with their min and max.

**Backends.** With ``rliable`` importable (``pip install dualarm-env[stats]``) IQM is
``rliable.metrics.aggregate_iqm`` and the CIs ``rliable.library.get_interval_estimates``. Its
replicates draw from NumPy's *global* random state (``np.random.choice``; its ``random_state``
argument does not reach them), so each estimate runs with the global state seeded from
``(--seed, metric, config)`` and restored afterwards. The probability of improvement is
:func:`probability_of_improvement`, a vectorised form of ``rliable.metrics.probability_of_improvement``
(equal up to rounding; rliable's loops over tasks with scipy, about 50 ms per replicate of 100
tasks). Without rliable (or if it fails to import: rliable 1.2 with arch 7.2 fails on pandas 3),
:func:`stratified_bootstrap` does the same with a ``RandomState`` seeded alike, drawing the same
indices in the same order: the same CIs as rliable's. ``seeds.md`` names the backend used.

Outputs in ``--out``: ``seeds.md`` (tables), ``seeds.csv`` (a row per config and metric),
``improvement.csv`` (a row per pair and metric) and ``seeds.png`` (interval estimates per metric),
all written atomically. Bad input exits with code 2 and ``error: ...``.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_bytes, atomic_write_text, ensure_writable
from dualarm_env.evaluation.seed_data import (
    METRICS,
    SEED_SUFFIX,
    Config,
    Metric,
    Records,
    Scores,
    check_seeds,
    group_policies,
    read_episodes,
    score_matrix,
)
from dualarm_env.evaluation.stats import (
    Estimate,
    backend_name,
    derived_seed,
    interval_estimate,
    iqm,
    iqm_function,
    probability_of_improvement,
    stratified_bootstrap,
)
from dualarm_env.exceptions import InvalidInput, OutputError

__all__ = [
    "SEED_SUFFIX",
    "METRICS",
    "Metric",
    "Config",
    "Estimate",
    "ConfigResult",
    "Improvement",
    "Report",
    "read_episodes",
    "group_policies",
    "check_seeds",
    "score_matrix",
    "iqm",
    "probability_of_improvement",
    "stratified_bootstrap",
    "interval_estimate",
    "analyse",
    "render_markdown",
    "main",
    "cli",
]

OUTPUT_FILES = ("seeds.md", "seeds.csv", "improvement.csv", "seeds.png")


@dataclass(frozen=True)
class ConfigResult:
    """One config's aggregates on one metric."""

    config: Config
    metric: Metric
    n_tasks: int
    dropped_tasks: int
    iqm: Estimate
    per_run: tuple[float, ...]  # success rate, or median time / jerk ratio, per run
    summary: float  # mean of the per-run success rates, or median of the per-run medians
    ci_over: str  # "runs" (stratified by task) or "episodes" (single run)


@dataclass(frozen=True)
class Improvement:
    """P(x improves on y) on one metric, over the tasks both configs kept."""

    metric: Metric
    x: str
    y: str
    n_tasks: int
    estimate: Estimate


@dataclass
class Report:
    """Everything :func:`analyse` found, in input order."""

    configs: list[Config]
    results: list[ConfigResult]
    improvements: list[Improvement]
    notes: list[str]
    backend: str
    reps: int
    seed: int


# ---------------------------------------------------------------------------------------------
# The analysis
# ---------------------------------------------------------------------------------------------
def _config_result(
    config: Config, metric: Metric, matrix: Scores, n_seeds: int, reps: int, seed: int, backend: str
) -> ConfigResult:
    per_run = np.mean(matrix, axis=1) if metric.higher_is_better else np.median(matrix, axis=1)
    summary = float(np.mean(per_run) if metric.higher_is_better else np.median(per_run))
    single = len(config.runs) == 1
    func = iqm_function(backend) if metric.aggregate == "IQM" else (lambda x: float(np.mean(x)))
    est = interval_estimate([matrix], func, reps, derived_seed(seed, metric.name, config.name), single, backend)
    return ConfigResult(
        config,
        metric,
        matrix.shape[1],
        n_seeds - matrix.shape[1],
        est,
        tuple(float(v) for v in per_run),
        summary,
        "episodes" if single else "runs",
    )


def _improvement(
    metric: Metric,
    x: tuple[str, Scores, list[int]],
    y: tuple[str, Scores, list[int]],
    reps: int,
    seed: int,
    backend: str,
) -> Improvement | None:
    common = sorted(set(x[2]) & set(y[2]))
    if not common:
        return None
    sx = x[1][:, [x[2].index(t) for t in common]]
    sy = y[1][:, [y[2].index(t) for t in common]]
    sign = 1.0 if metric.higher_is_better else -1.0
    est = interval_estimate(
        [sign * sx, sign * sy],
        probability_of_improvement,
        reps,
        derived_seed(seed, metric.name, x[0], y[0]),
        False,
        backend,
    )
    return Improvement(metric, x[0], y[0], len(common), est)


def analyse(
    records: Records,
    configs: Sequence[Config],
    metrics: Sequence[Metric] = METRICS,
    reps: int = 2000,
    seed: int = 0,
    min_seeds: int = 1,
    backend: str = "auto",
) -> Report:
    """IQM with CI per config and metric, and P(X improves on Y) for every pair of configs."""
    if reps < 1:
        raise InvalidInput(f"--reps must be at least 1, got {reps}")
    if seed < 0:
        raise InvalidInput(f"--seed must be non-negative, got {seed}")
    seeds = check_seeds(records, configs, min_seeds)
    report = Report(list(configs), [], [], [], backend_name(backend), reps, seed)
    for metric in metrics:
        mats = []
        for c in configs:
            matrix, tasks = score_matrix(records, c, metric, seeds)
            if matrix.shape[1] < len(seeds):
                report.notes.append(
                    f"{metric.name}: config {c.name!r} has {len(seeds) - matrix.shape[1]} of {len(seeds)} episodes "
                    "undefined in some run; those episodes are dropped for it"
                )
            if not tasks:
                report.notes.append(f"{metric.name}: config {c.name!r} has no episode defined in every run; skipped")
                continue
            report.results.append(_config_result(c, metric, matrix, len(seeds), reps, seed, backend))
            mats.append((c.name, matrix, tasks))
        for i, x in enumerate(mats):
            for y in mats[i + 1 :]:
                imp = _improvement(metric, x, y, reps, seed, backend)
                if imp is None:
                    report.notes.append(f"{metric.name}: {x[0]!r} and {y[0]!r} share no defined episode; no P(X > Y)")
                else:
                    report.improvements.append(imp)
    return report


# ---------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------
def _fmt(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def _cell(e: Estimate | None) -> str:
    return "n/a" if e is None else f"{_fmt(e.point)} [{_fmt(e.low)}, {_fmt(e.high)}]"


def render_markdown(report: Report) -> str:
    """``seeds.md``: the IQM table, the per-run summaries, the probability-of-improvement table."""
    by = {(r.config.name, r.metric.name): r for r in report.results}
    metrics = [m for m in METRICS if any(r.metric == m for r in report.results)]
    heads = ["config", "n seeds"] + [f"{m.label} {m.aggregate} [95% CI]" for m in metrics] + ["per-run success rates"]
    lines = [
        "# Aggregates over training seeds",
        "",
        f"IQM and 95% stratified-bootstrap CIs ({report.reps} replicates, seed {report.seed}) after Agarwal et al. 2021; "
        f"computed with {report.backend}. A failed episode's time to rest is the time limit. "
        "Success is aggregated by the mean (the success rate over runs and episodes), since the IQM of 0/1 scores "
        "saturates (1 above 75% successes, 0 below 25%); its CI is the same stratified bootstrap.",
        "",
        "| " + " | ".join(heads) + " |",
        "|" + "---|" * len(heads),
    ]
    for c in report.configs:
        ests = [by[(c.name, m.name)].iqm if (c.name, m.name) in by else None for m in metrics]
        rates = by[(c.name, "success")].per_run if (c.name, "success") in by else ()
        n = f"{len(c.runs)}{' †' if len(c.runs) == 1 else ''}"
        lines.append("| " + " | ".join([c.name, n, *map(_cell, ests), ", ".join(f"{v:.2f}" for v in rates)]) + " |")
    lines += [
        "",
        "† one run (a scripted policy or a name without `_s<seed>`): its CI resamples episodes, not training seeds.",
        "",
    ]
    lines += [
        "## Per-run summaries",
        "",
        "| config | metric | over runs | min | max | per run |",
        "|---|---|---|---|---|---|",
    ]
    for r in report.results:
        what = "mean success rate" if r.metric.higher_is_better else "median of medians"
        per = ", ".join(_fmt(v) for v in r.per_run)
        lines.append(
            f"| {r.config.name} | {r.metric.label} | {_fmt(r.summary)} ({what}) | {_fmt(min(r.per_run))} | {_fmt(max(r.per_run))} | {per} |"
        )
    lines += ["", "## Probability of improvement", ""]
    lines.append(
        "P(X > Y): probability that a run of X does better than a run of Y on a held-out episode (ties count half), "
        "averaged over episodes; better = higher success, lower time to rest, lower jerk ratio. 95% CI over runs."
    )
    pairs = list(dict.fromkeys((i.x, i.y) for i in report.improvements))
    imp = {(i.x, i.y, i.metric.name): i.estimate for i in report.improvements}
    lines += [
        "",
        "| X | Y | " + " | ".join(f"P(X > Y) {m.label}" for m in metrics) + " |",
        "|---|---|" + "---|" * len(metrics),
    ]
    for x, y in pairs:
        lines.append(f"| {x} | {y} | " + " | ".join(_cell(imp.get((x, y, m.name))) for m in metrics) + " |")
    if report.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in report.notes]
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict[str, Any]], fields: Sequence[str]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _results_csv(report: Report) -> str:
    fields = ["config", "n_seeds", "single_run", "runs", "metric", "higher_is_better", "n_tasks", "dropped_tasks"]
    fields += ["iqm", "ci_low", "ci_high", "ci_over", "per_run_summary", "per_run_min", "per_run_max", "per_run"]
    rows = [
        {
            "config": r.config.name,
            "n_seeds": len(r.config.runs),
            "single_run": len(r.config.runs) == 1,
            "runs": ";".join(r.config.runs),
            "metric": r.metric.name,
            "higher_is_better": r.metric.higher_is_better,
            "n_tasks": r.n_tasks,
            "dropped_tasks": r.dropped_tasks,
            "iqm": repr(r.iqm.point),
            "ci_low": repr(r.iqm.low),
            "ci_high": repr(r.iqm.high),
            "ci_over": r.ci_over,
            "per_run_summary": repr(r.summary),
            "per_run_min": repr(min(r.per_run)),
            "per_run_max": repr(max(r.per_run)),
            "per_run": ";".join(repr(v) for v in r.per_run),
        }
        for r in report.results
    ]
    return _csv(rows, fields)


def _improvement_csv(report: Report) -> str:
    fields = ["metric", "x", "y", "n_tasks", "p_improvement", "ci_low", "ci_high"]
    rows = [
        {
            "metric": i.metric.name,
            "x": i.x,
            "y": i.y,
            "n_tasks": i.n_tasks,
            "p_improvement": repr(i.estimate.point),
            "ci_low": repr(i.estimate.low),
            "ci_high": repr(i.estimate.high),
        }
        for i in report.improvements
    ]
    return _csv(rows, fields)


def plot_intervals(report: Report) -> bytes:
    """``seeds.png``: per metric, each config's IQM (dot) and 95% CI (bar), like rliable's
    ``plot_utils.plot_interval_estimates``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metrics = [m for m in METRICS if any(r.metric == m for r in report.results)]
    names = [c.name for c in report.configs]
    fig = Figure(figsize=(3.2 * len(metrics), 0.5 * len(names) + 1.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(metrics), sharey=True, squeeze=False)[0]
    for ax, m in zip(axes, metrics):
        for r in (r for r in report.results if r.metric == m):
            yy = names.index(r.config.name)
            ax.hlines(yy, r.iqm.low, r.iqm.high, lw=6, alpha=0.5, color=f"C{yy % 10}")
            ax.plot([r.iqm.point], [yy], "|", ms=14, mew=2, color="k")
        ax.set_xlabel(f"{m.label} IQM\n({'higher' if m.higher_is_better else 'lower'} is better)")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(
        range(len(names)), [f"{n} (1 run)" if len(c.runs) == 1 else n for n, c in zip(names, report.configs)]
    )
    axes[0].invert_yaxis()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def _parse_groups(items: Sequence[str]) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for item in items:
        name, sep, runs = item.partition("=")
        members = [r.strip() for r in runs.split(",") if r.strip()]
        if not sep or not name.strip() or not members:
            raise InvalidInput(f"--group {item!r}: expected NAME=POLICY1,POLICY2,...")
        if name.strip() in groups:
            raise InvalidInput(f"--group {name.strip()!r} is given twice")
        groups[name.strip()] = members
    return groups


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dualarm-seeds",
        description="IQM, stratified bootstrap CIs and probability of improvement over training seeds "
        "(Agarwal et al. 2021) from dualarm-benchmark episodes.csv files.",
    )
    p.add_argument("episodes", nargs="+", help="episodes.csv files written by dualarm-benchmark")
    p.add_argument("--out", required=True, help="output folder (seeds.md, seeds.csv, improvement.csv, seeds.png)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replicates (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument(
        "--group",
        action="append",
        default=[],
        metavar="NAME=P1,P2,...",
        help="group policies into a config (repeatable)",
    )
    p.add_argument(
        "--exclude", action="append", default=[], metavar="NAME[,NAME...]", help="drop policies or configs (repeatable)"
    )
    p.add_argument("--min-seeds", type=int, default=1, help="least training seeds per seeded config (default 1)")
    p.add_argument("--time-limit", type=float, default=5.0, help="[s] time to rest of a failed episode (default 5.0)")
    p.add_argument("--dt", type=float, default=0.02, help="[s] control step, for a success without time_to_success")
    return p


def main(argv: Sequence[str] | None = None) -> Report:
    """Parse ``argv``, aggregate, write the four output files; returns the report."""
    opts = _parser().parse_args(argv)
    if not (opts.time_limit > 0 and opts.dt > 0):
        raise InvalidInput(f"--time-limit and --dt must be positive, got {opts.time_limit} and {opts.dt}")
    out = ensure_writable(opts.out, "--out")
    for name in OUTPUT_FILES:
        if (out / name).is_dir():
            raise OutputError(f"--out {str(out)!r} cannot take the results: {str(out / name)!r} is a folder")
    groups = _parse_groups(opts.group)
    exclude = [n.strip() for item in opts.exclude for n in item.split(",") if n.strip()]
    records, metrics, notes = read_episodes(opts.episodes, opts.time_limit, opts.dt)
    configs = group_policies(list(records), groups, exclude)
    report = analyse(records, configs, metrics, opts.reps, opts.seed, opts.min_seeds)
    report.notes[:0] = notes
    try:
        png: bytes | None = plot_intervals(report)
    except ImportError as exc:
        png = None
        report.notes.append(f"seeds.png not written: matplotlib not importable ({exc})")
    atomic_write_text(out / "seeds.md", render_markdown(report))
    atomic_write_text(out / "seeds.csv", _results_csv(report))
    atomic_write_text(out / "improvement.csv", _improvement_csv(report))
    if png is not None:
        atomic_write_bytes(out / "seeds.png", png)
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {out / 'seeds.md'} ({len(configs)} configs)")
    return report


def cli(argv: Sequence[str] | None = None) -> int:
    """The ``dualarm-seeds`` command: :func:`main`, bad input reported as ``error: ...`` (exit code 1, as the other commands)."""
    return run_command(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
