"""The benchmark's statistics and output: summary rows, CSV, Markdown tables, plots, the header's facts.

Used by :mod:`dualarm_env.benchmark`; nothing here runs an episode. See that module's docstring
for what the columns and files mean.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_write_bytes, atomic_write_text
from .provenance import git_commit, machine

__all__ = [
    "EPISODE_FIELDS",
    "METRICS",
    "Z95",
    "git_commit",
    "machine",
    "markdown_table",
    "plot_curves",
    "plot_metrics",
    "summarize",
    "summary_fields",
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
    "peak_internal_force",
    "mean_internal_force",
    "rms_joint_jerk",
    "object_ldlj",
    "action_change",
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
    ("rms_joint_jerk", "RMS joint jerk [rad/s^3]"),
    ("object_ldlj", "object LDLJ"),
    ("action_change", "action change"),
    ("path_length", "path length [m]"),
    ("path_ratio", "path ratio"),
    ("joint_energy", "joint energy [rad^2/s]"),
    ("return", "return"),
)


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


def _mean_std(values) -> tuple[float | None, float | None, int]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return None, None, 0
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else None), len(v)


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
    )
    for key, _ in METRICS:
        src = [r for r in records if r["success"]] if key == "time_to_success" else records
        row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"] = _mean_std(r[key] for r in src)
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


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _pm(row: dict, key: str, n_ref: int | None = None) -> str:
    m, s, n = row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"]
    if m is None:
        return "-"
    text = _num(m) + ("" if s is None else f" ± {_num(s)}")
    return text + (f" (n={n})" if n_ref is not None and n != n_ref else "")


def _rate(row: dict) -> str:
    if row["success_rate"] is None:
        return "-"
    return f"{row['success_rate']:.4g} [{row['ci_low']:.4g}, {row['ci_high']:.4g}]"


def markdown_table(rows: list[dict], lead: list[tuple[str, str]], metrics=METRICS) -> str:
    """Markdown table: ``lead`` columns (key, header), success, CI, grasp breaks, metrics (mean ± std)."""
    heads = [h for _, h in lead] + ["success", "success rate [95% CI]", "grasp breaks"] + [h for _, h in metrics]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [_cell(r[k]) for k, _ in lead] + [f"{r['successes']}/{r['episodes']}", _rate(r), str(r["grasp_breaks"])]
        cells += [_pm(r, k, r["episodes"]) for k, _ in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_fields(lead: list[str], metrics=METRICS) -> list[str]:
    out = lead + ["episodes", "successes", "success_rate", "ci_low", "ci_high", "grasp_breaks"]
    for k, _ in metrics:
        out += [f"{k}_mean", f"{k}_std", f"{k}_n"]
    return out


def _figure(**kw):
    from matplotlib.figure import Figure  # object-oriented API: no pyplot, no display needed

    return Figure(**kw)


def _save(fig, path: Path) -> Path:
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
    fig = _figure(figsize=(16, 7.5))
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
    return _save(fig, path)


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
    fig = _figure(figsize=(13, 10.5))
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
    return _save(fig, path)
