"""The benchmark's statistics and output: summary rows, CSV, Markdown tables, plots, the header's facts.

Used by :mod:`dualarm_env.evaluation.benchmark`; nothing here runs an episode. See that module's docstring
for what the columns and files mean.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.io import atomic_write_bytes, atomic_write_text
from dualarm_env.common.provenance import git_commit, machine

__all__ = [
    "EPISODE_FIELDS",
    "FRONTIER_FIELDS",
    "METRICS",
    "QUANTILE_METRICS",
    "Z95",
    "git_commit",
    "machine",
    "markdown_table",
    "plot_curves",
    "plot_metrics",
    "plot_time_jerk",
    "summarize",
    "summary_fields",
    "time_jerk_row",
    "time_jerk_table",
    "wilson_interval",
    "write_csv",
]

Z95 = 1.959963984540054  # standard normal 97.5% quantile

#: episodes.csv columns, in order.
EPISODE_FIELDS = (
    "policy",
    "seed",
    "success",
    "steps",
    "time_to_success",
    "final_pos_error",
    "final_rot_error",
    "grasp_broken",
    "collided",
    "collision_steps",
    "max_collision_depth",
    "peak_internal_force",
    "mean_internal_force",
    "peak_grasp_force",
    "rms_joint_jerk",
    "jerk_ratio",
    "peak_joint_acceleration",
    "first_step_acceleration",
    "object_ldlj",
    "action_change",
    "caps_smoothness",
    "path_length",
    "path_ratio",
    "joint_energy",
    "return",
)
#: Continuous metrics summarised as mean +- std: (key, Markdown header with unit).
METRICS: tuple[tuple[str, str], ...] = (
    ("time_to_success", "time to success [s]"),
    ("steps", "steps"),
    ("final_pos_error", "final pos error [m]"),
    ("final_rot_error", "final rot error [deg]"),
    ("peak_internal_force", "peak internal force [N]"),
    ("mean_internal_force", "mean internal force [N]"),
    ("peak_grasp_force", "peak grasp force [N]"),
    ("rms_joint_jerk", "RMS joint jerk [rad/s^3]"),
    ("peak_joint_acceleration", "peak joint acc. [rad/s^2]"),
    ("first_step_acceleration", "first-step joint acc. [rad/s^2]"),
    ("object_ldlj", "object LDLJ"),
    ("action_change", "action change"),
    ("caps_smoothness", "CAPS smoothness"),
    ("path_length", "path length [m]"),
    ("path_ratio", "path ratio"),
    ("joint_energy", "joint energy [rad^2/s]"),
    ("return", "return"),
)
#: Skewed metrics summarised as median and 90th percentile: (key, Markdown header). The time to
#: rest is the episode's ``time_to_success`` (success: the bar at rest at the goal), over the
#: successful episodes, as the time to success's mean; the jerk ratio over the episodes where it
#: is defined.
QUANTILE_METRICS: tuple[tuple[str, str], ...] = (
    ("time_to_rest", "time to rest [s] median [p90]"),
    ("jerk_ratio", "jerk ratio median [p90]"),
)
#: Summary keys read from another episode field (the rest read their own).
_SOURCE = {"time_to_rest": "time_to_success"}
#: Summary keys taken over the successful episodes only (the rest: over every episode).
_OVER_SUCCESSES = ("time_to_success", "time_to_rest")


# ---------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for the default z); (0, 1) for n = 0.

    ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = successes / n``.
    """
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes={successes} must be in [0, n={n}]")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact bounds, no rounding residue
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def mean_std(values) -> tuple[float | None, float | None, int]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return None, None, 0
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else None), len(v)


def _median_p90(values) -> tuple[float | None, float | None, int]:
    """(median, 90th percentile (numpy's linear interpolation), count) of the defined values."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return None, None, 0
    return float(np.median(v)), float(np.percentile(v, 90)), len(v)


def summarize(records: list[dict], **extra) -> dict:
    """Summary row of one policy's (or condition's) episode records (see the module docstring)."""
    n = len(records)
    succ = sum(bool(r["success"]) for r in records)
    lo, hi = wilson_interval(succ, n)
    row = dict(
        extra,
        episodes=n,
        successes=succ,
        success_rate=succ / n if n else None,
        ci_low=lo,
        ci_high=hi,
        grasp_breaks=sum(bool(r["grasp_broken"]) for r in records),
        collisions=sum(bool(r.get("collided")) for r in records),
    )
    successes = [r for r in records if r["success"]]
    for key, _ in METRICS:
        src = successes if key in _OVER_SUCCESSES else records
        row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"] = mean_std(r[key] for r in src)
    for key, _ in QUANTILE_METRICS:
        src, field = (successes if key in _OVER_SUCCESSES else records), _SOURCE.get(key, key)
        row[f"{key}_median"], row[f"{key}_p90"], row[f"{key}_n"] = _median_p90(r.get(field) for r in src)
    return row


# ---------------------------------------------------------------------------------------------
# Output: CSV, Markdown, plots
# ---------------------------------------------------------------------------------------------
def _cell(v) -> str:
    """CSV field: empty for undefined, full precision floats."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v)) if math.isfinite(v) else ""
    if isinstance(v, (tuple, list, np.ndarray)):
        return " ".join(_cell(x) for x in v)
    return str(v)


def write_csv(path: Path, rows: list[dict], fields: list[str] | tuple[str, ...]) -> Path:
    """One row per record, the ``fields`` columns (see :func:`_cell` for the format); written atomically."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(fields)
    for r in rows:
        w.writerow([_cell(r.get(k)) for k in fields])
    return atomic_write_text(path, buf.getvalue())


def fmt_num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _pm(row: dict, key: str, n_ref: int | None = None) -> str:
    m, s, n = row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"]
    if m is None:
        return "-"
    text = fmt_num(m) + ("" if s is None else f" ± {fmt_num(s)}")
    return text + (f" (n={n})" if n_ref is not None and n != n_ref else "")


def fmt_rate(row: dict) -> str:
    if row["success_rate"] is None:
        return "-"
    return f"{row['success_rate']:.4g} [{row['ci_low']:.4g}, {row['ci_high']:.4g}]"


def _quantiles(row: dict, key: str, n_ref: int | None = None) -> str:
    med, p90, n = row[f"{key}_median"], row[f"{key}_p90"], row[f"{key}_n"]
    if med is None:
        return "-"
    return f"{fmt_num(med)} [{fmt_num(p90)}]" + (f" (n={n})" if n_ref is not None and n != n_ref else "")


def markdown_table(rows: list[dict], lead: list[tuple[str, str]], metrics=METRICS, quantiles=QUANTILE_METRICS) -> str:
    """Markdown table: ``lead`` columns (key, header), success, CI, grasp breaks, collisions,
    ``metrics`` (mean ± std), ``quantiles`` (median [p90])."""
    counts = ["success", "success rate [95% CI]", "grasp breaks", "collisions"]
    heads = [h for _, h in lead] + counts + [h for _, h in metrics] + [h for _, h in quantiles]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [_cell(r[k]) for k, _ in lead] + [f"{r['successes']}/{r['episodes']}", fmt_rate(r)]
        cells += [str(r["grasp_breaks"]), str(r["collisions"])]
        cells += [_pm(r, k, r["episodes"]) for k, _ in metrics]
        cells += [_quantiles(r, k, r["episodes"]) for k, _ in quantiles]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_fields(lead: list[str], metrics=METRICS, quantiles=QUANTILE_METRICS) -> list[str]:
    out = lead + ["episodes", "successes", "success_rate", "ci_low", "ci_high", "grasp_breaks", "collisions"]
    for k, _ in metrics:
        out += [f"{k}_mean", f"{k}_std", f"{k}_n"]
    for k, _ in quantiles:
        out += [f"{k}_median", f"{k}_p90", f"{k}_n"]
    return out


#: frontier.csv columns: planner, plan duration [s], counts, medians over the successful episodes.
FRONTIER_FIELDS = (
    "planner",
    "duration",
    "episodes",
    "successes",
    "time_median",
    "rms_jerk_median",
    "jerk_ratio_median",
)


def time_jerk_row(records: list[dict], **lead) -> dict:
    """``lead``, the episode and success counts, and the medians over the successful episodes of
    time_to_success [s], rms_joint_jerk [rad/s^3] and jerk_ratio (None where none is defined)."""

    def median(key: str) -> float | None:
        v = [r[key] for r in records if r["success"] and r[key] is not None and math.isfinite(r[key])]
        return float(np.median(v)) if v else None

    return dict(
        lead,
        episodes=len(records),
        successes=sum(bool(r["success"]) for r in records),
        time_median=median("time_to_success"),
        rms_jerk_median=median("rms_joint_jerk"),
        jerk_ratio_median=median("jerk_ratio"),
    )


def time_jerk_table(rows: list[dict]) -> str:
    """Markdown table of :func:`time_jerk_row` rows (``-``: no duration, or undefined)."""
    heads = (
        "planner / policy",
        "duration [s]",
        "episodes",
        "successes",
        "median time to success [s]",
        "median RMS joint jerk [rad/s^3]",
        "median jerk ratio",
    )
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [str(r["planner"]), "-" if r.get("duration") is None else f"{r['duration']:g}"]
        cells += [str(r["episodes"]), str(r["successes"])] + [fmt_num(r[k]) for k in FRONTIER_FIELDS[4:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def new_figure(**kw):
    from matplotlib.figure import Figure  # object-oriented API: no pyplot, no display needed

    return Figure(**kw)


def save_figure(fig, path: Path) -> Path:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format=path.suffix.lstrip(".") or "png")
    return atomic_write_bytes(path, buf.getvalue())


_PANELS = (
    ("success_rate", "success rate", 1.0),
    ("final_pos_error", "final position error [mm]", 1e3),
    ("final_rot_error", "final rotation error [deg]", 1.0),
    ("rms_joint_jerk", "RMS joint jerk [rad/s$^3$]", 1.0),
    ("object_ldlj", "object LDLJ (higher = smoother)", 1.0),
    ("action_change", "mean squared action change", 1.0),
    ("peak_internal_force", "peak |internal force| [N]", 1.0),
    ("mean_internal_force", "mean |internal force| [N]", 1.0),
)


def plot_metrics(rows: list[dict], path: Path) -> Path:
    """Bar chart per metric and policy: success rate with its 95% CI, the others mean ± std."""
    fig = new_figure(figsize=(16, 7.5))
    names = [r["policy"] for r in rows]
    x = np.arange(len(rows))
    colors = [f"C{i % 10}" for i in range(len(rows))]
    for k, (key, title, scale) in enumerate(_PANELS):
        ax = fig.add_subplot(2, 4, k + 1)
        if key == "success_rate":
            h = np.array([r["success_rate"] or 0.0 for r in rows])
            err = np.array(
                [
                    [max(hh - r["ci_low"], 0.0) for hh, r in zip(h, rows)],
                    [max(r["ci_high"] - hh, 0.0) for hh, r in zip(h, rows)],
                ]
            )
            ax.set_ylim(0, 1.05)
        else:
            h = np.array([np.nan if r[f"{key}_mean"] is None else r[f"{key}_mean"] * scale for r in rows])
            err = np.array([0.0 if r[f"{key}_std"] is None else r[f"{key}_std"] * scale for r in rows])
            pos = h[np.isfinite(h)]
            wide = len(pos) and pos.min() > 0 and pos.max() / pos.min() > 100
            if key in ("rms_joint_jerk", "action_change") and wide:
                ax.set_yscale("log")
                err = np.minimum(err, 0.999 * np.nan_to_num(h))  # log axis: keep the lower bar above 0
        ax.bar(x, np.nan_to_num(h), yerr=err, color=colors, capsize=4, edgecolor="k", lw=0.6)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("DualArmCarry-v0 benchmark (bars: mean, whiskers: std; success: 95% Wilson CI)", fontsize=11)
    return save_figure(fig, path)


def plot_curves(name: str, tr: dict, path: Path) -> Path:
    """The paper's figure style: master joints (angle, velocity, acceleration) and object (disp., vel., acc.)."""
    t, dt = tr["t"], (tr["t"][1] - tr["t"][0]) if len(tr["t"]) > 1 else 0.02
    q, qd, p = tr["q_master"], tr["qd_master"], tr["p"]
    edge: Any = 2 if len(t) > 2 else 1
    grad: Any = np.gradient
    qdd = grad(qd, dt, axis=0, edge_order=edge) if len(t) > 1 else np.zeros_like(qd)
    disp = p - p[0]
    vel = grad(p, dt, axis=0, edge_order=edge) if len(t) > 1 else np.zeros_like(p)
    acc = grad(vel, dt, axis=0, edge_order=edge) if len(t) > 1 else np.zeros_like(p)
    every = max(1, len(t) // 25)  # markers at about the paper's 26 samples
    fig = new_figure(figsize=(13, 10.5))
    joint_panels = (
        (q, "joint angle [rad]", "Master joint angles"),
        (qd, "joint velocity [rad/s]", "Master joint velocities"),
        (qdd, "joint acceleration [rad/s$^2$]", "Master joint accelerations"),
    )
    obj_panels = (
        (disp, "[m]", "Object displacement", "|d|"),
        (vel, "[m/s]", "Object velocity", "|v|"),
        (acc, "[m/s$^2$]", "Object acceleration", "|a|"),
    )
    for i, (Y, ylabel, title) in enumerate(joint_panels):
        ax = fig.add_subplot(3, 2, 2 * i + 1)
        for j in range(Y.shape[1]):
            ax.plot(t, Y[:, j], "o-", ms=3, markevery=every, lw=1.2, label=f"joint {j + 1}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(ncol=3, fontsize=8)
    for i, (Y, unit, title, norm_label) in enumerate(obj_panels):
        ax = fig.add_subplot(3, 2, 2 * i + 2)
        cols = np.column_stack([Y, np.linalg.norm(Y, axis=1)])
        for c, lab, col in zip(cols.T, ("x", "y", "z", norm_label), ("tab:red", "tab:green", "tab:blue", "k")):
            ax.plot(t, c, "-", color=col, lw=1.4, label=lab)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(ncol=4, fontsize=8)
    outcome = "success" if tr["success"] else ("grasp broken" if tr["grasp_broken"] else "no success")
    fig.suptitle(f"{name}: seed {tr['seed']}, {tr['steps']} steps ({tr['steps'] * dt:.2f} s), {outcome}", fontsize=12)
    return save_figure(fig, path)


def plot_time_jerk(records: list[dict], frontier: list[dict], path: Path) -> Path:
    """Time to success against RMS joint jerk (left) and jerk ratio (right), log y.

    ``records``: the main run's episodes; each policy's successful ones are a scatter, its median
    (time, value) a large marker. ``frontier``: :func:`time_jerk_row` rows with ``planner`` and
    ``duration``; each planner's (median time, median value) points over the durations form a line,
    labelled with the durations [s]. Reference lines at jerk ratio 1 (the quintic) and 1.5.
    """
    fig = new_figure(figsize=(14, 5.8))
    panels = (
        ("rms_joint_jerk", "rms_jerk_median", "RMS joint jerk [rad/s$^3$]"),
        ("jerk_ratio", "jerk_ratio_median", "jerk ratio (RMS jerk / quintic's)"),
    )
    policies = list(dict.fromkeys(r["policy"] for r in records))
    planners = list(dict.fromkeys(r["planner"] for r in frontier))
    for k, (key, med_key, ylabel) in enumerate(panels):
        ax = fig.add_subplot(1, 2, k + 1)
        for i, name in enumerate(policies):
            pts = [
                (r["time_to_success"], r[key])
                for r in records
                if r["policy"] == name and r["success"] and r[key] is not None and r[key] > 0
            ]
            if not pts:
                continue
            t, y = np.array(pts, dtype=float).T
            ax.scatter(t, y, s=14, alpha=0.45, color=f"C{i % 10}", label=f"{name} ({len(t)} successes)")
            ax.scatter([np.median(t)], [np.median(y)], s=120, marker="D", color=f"C{i % 10}", edgecolor="k", zorder=5)
        for j, planner in enumerate(planners):
            rows = [r for r in frontier if r["planner"] == planner and r["time_median"] and r[med_key]]
            rows.sort(key=lambda r: r["duration"])
            if not rows:
                continue
            t = [r["time_median"] for r in rows]
            y = [r[med_key] for r in rows]
            ax.plot(t, y, "s--", color="k" if j == 0 else "0.45", lw=1.4, ms=5, label=f"{planner} frontier")
            for r, tt, yy in zip(rows, t, y):
                ax.annotate(f"{r['duration']:g} s", (tt, yy), textcoords="offset points", xytext=(4, 4), fontsize=7)
        if key == "jerk_ratio":
            ax.axhline(1.0, color="tab:red", lw=0.9, label="1: the quintic")
            ax.axhline(1.5, color="tab:red", lw=0.9, ls=":", label="1.5")
        ax.set_yscale("log")
        ax.set_xlabel("time to success [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(
        "Time-jerk trade-off: successful episodes (diamonds: medians); lines: planners at fixed durations",
        fontsize=11,
    )
    return save_figure(fig, path)
