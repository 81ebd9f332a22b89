"""The paper reproduction's shared pieces: the paper's numbers, every check's threshold, the result helpers.

Used by the steps of :mod:`dualarm_env.analysis.paper` and :mod:`dualarm_env.analysis.paper_multibody`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

try:  # object-oriented API: no pyplot, no display or backend switch needed (Agg canvas)
    from matplotlib.figure import Figure
except ImportError as exc:  # matplotlib is in the "test"/"train" extras, not a core dependency
    raise ImportError("dualarm_env.analysis.paper needs matplotlib: pip install 'dualarm-env[test]'") from exc

from dualarm_env.exceptions import InvalidInput

__all__ = [
    "Q_PAPER",
    "SIM_STEPS",
    "SIM_STEPS_QUICK",
    "T06_PAPER",
    "TOLERANCES",
    "TRAJ_TIMES",
    "Figure",
    "check",
    "ee_figure",
    "guanjie_paths",
    "save_figure",
    "step_result",
    "write_csv",
]

# The paper's joint angles [rad] (sections 3.2, 4.2, 4.3) and its printed 0T6 (translation in m).
Q_PAPER = np.array([np.pi / 8, -np.pi / 8, np.pi / 6, -np.pi / 4, np.pi / 5, np.pi / 9])
T06_PAPER = np.array(
    [
        [-0.0963, 0.7134, -0.6941, -0.1283],
        [0.8997, 0.3608, 0.2459, 0.0382],
        [0.4258, -0.6008, -0.6765, 0.3196],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
TRAJ_TIMES = np.round(np.arange(26) * 0.2, 10)  # t = 0:0.2:5 [s]
SIM_STEPS, SIM_STEPS_QUICK = 5000, 1000  # steps of the model timestep (1 ms): 5 s / 1 s

# Thresholds of every check: a value passes if strictly below its threshold, except for a threshold
# of 0, which demands exactly 0.
TOLERANCES = {
    "fk_max_abs_diff": 1e-4,  # [-] / [m]: the paper prints 4 decimals
    "boundary_error": 1e-12,  # [rad], [rad/s], [rad/s^2]
    "file_roundtrip_error": 0.0,  # [s], [rad]: must read back bit-identical
    "base_pose_error": 1e-12,  # [m] / [-]: MuJoCo base frame vs K.LEFT_ARM.world_T_base
    "ee_pos_error": 1e-12,  # [m]: MuJoCo site vs K.fk_world
    "ee_rot_error": 1e-12,  # [-]: site_xmat vs K.fk_world rotation, max abs entry difference
    "ee_vel_error": 1e-12,  # [m/s]: mj_objectVelocity vs J qd (expected ~1e-16)
    "ee_acc_error": 1e-12,  # [m/s^2]: mj_objectAcceleration vs J qdd + dJ/dt qd (expected ~1e-14)
    "jdot_fd_vs_analytic": 1e-8,  # [m/s^2]: dJ/dt qd, central difference vs analytic (~1e-11)
    "servo_joint_error": 1e-3,  # [rad]: max |q_servo - q_spline|
    "servo_ee_pos_error": 1e-3,  # [m]: max |p_servo - p_prescribed|
    "mujoco_warnings": 0,  # count: must be 0
    "carry_grasp_error_pos": 1e-4,  # [m]: hands' relative position drift during the carry (3e-5 measured; 1.2e-4 without the closure feedback)
    "carry_grasp_error_rot": 0.2,  # [deg]: hands' relative rotation drift during the carry (0.07 measured; 0.15 without the feedback)
    "carry_twist_residual": 0.01,  # [m/s]: slave hand velocity vs the master's rigid-body transfer
    "carry_final_pos_error": 0.01,  # [m]: object vs goal at the end of the carry
    "carry_grasp_breaks": 0,  # count: must be 0
}


def check(value, name: str, unit: str) -> dict:
    value = float(value)
    thr = float(TOLERANCES[name])
    op = "==" if thr == 0 else "<"
    ok = value == thr if op == "==" else value < thr
    return {"value": value, "threshold": thr, "comparison": op, "unit": unit, "passed": bool(ok)}


def step_result(checks: dict, files: list[Path], out: Path, **numbers) -> dict:
    res = {"checks": checks, **numbers}
    res["files"] = [str(Path(f).relative_to(out)) for f in files]
    res["passed"] = all(c["passed"] for c in checks.values())
    return res


def write_csv(path: Path, columns: list[str], data) -> Path:
    """CSV with a one-line header of column names carrying their units, full float precision."""
    data = np.asarray(data, float)
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise InvalidInput(f"{path.name}: data shape {data.shape} does not match {len(columns)} columns")
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    return path


def save_figure(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def guanjie_paths(out: Path) -> list[Path]:
    """Paths of the per-joint trajectory files ``trajectory/guanjie1.txt`` ... ``guanjie6.txt``."""
    return [out / "trajectory" / f"guanjie{j + 1}.txt" for j in range(6)]


def ee_figure(t, series: list[tuple[str, np.ndarray, str]], unit: str, title: str, norm_label: str) -> Figure:
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.add_subplot()
    colors = ("tab:red", "tab:green", "tab:blue", "k")
    for label, Y, style in series:
        cols = np.column_stack([Y, np.linalg.norm(Y, axis=1)])
        for c, name, col in zip(cols.T, ("x", "y", "z", norm_label), colors):
            ax.plot(t, c, style, color=col, lw=1.4 if style == "-" else 1.0, label=f"{name} ({label})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(unit)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(ncol=2, fontsize=7)
    return fig
