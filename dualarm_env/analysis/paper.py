"""Reproduction of the paper's kinematics results (sections 3-5), step by step.

(Over 600 lines on purpose: the four steps read top to bottom in the paper's order, each with
its figures and checks next to it; split apart, the reproduction would no longer read as one.)

Paper: Z. Zhuang, X. Rao, L. Ge, Y. Yang, "Structure Design and Kinematic Analysis of Dual-arm
Robot". Run as ``dualarm-paper [--out DIR] [--quick]`` (or ``python -m dualarm_env.analysis.paper``) or
call :func:`run`. Every step writes PNG plots and CSV data into ``DIR`` and returns a dict of measured numbers, each check
with its threshold and ``passed``; :func:`run` collects them into ``DIR/summary.json`` and a short
report ``DIR/summary.md``. The command exits with status 1 if any check fails.

Step 1 -- forward kinematics (sections 3.2 and 4.2)
    ``K.fk(K.LEFT_ARM, q)`` in the left arm's base frame {L0} at
    q = [pi/8, -pi/8, pi/6, -pi/4, pi/5, pi/9] next to the paper's printed 0T6 (4 decimals).
    Check: largest absolute difference < 1e-4 (the paper rounds to 5e-5).
    Files: ``step1_fk.csv`` (both matrices), ``step1_fk_pose.png`` (the arm's D-H frames).

Step 2 -- joint trajectory (section 4.3, Figures 5-7)
    ``[q, qd, qdd] = jtraj(q1, q2, t)`` with t = 0:0.2:5 s (26 samples), q1 = 0 and q2 the angles
    of step 1, via :func:`dualarm_env.planning.trajectory.quintic`. The angles are also written as the
    per-joint ADAMS test-data files ``trajectory/guanjie1.txt`` ... ``guanjie6.txt`` (time
    column + that joint's angle). Checks: boundary conditions of the quintic, and the files read
    back bit-identical.
    Files: ``step2_trajectory.csv``, ``fig5_joint_angles.png``, ``fig6_joint_velocities.png``,
    ``fig7_joint_accelerations.png``, ``trajectory/guanjie{1..6}.txt``.

Step 3 -- multibody simulation (section 5, the ADAMS step, Figures 9-11)
    The six guanjie files are read back into an :class:`AkimaJointDriver` (the ADAMS
    ``AKISPL(time, 0, Spline_j, 0)`` motions) that drives the LEFT arm of ``dualarm.xml`` for 5 s
    in 5000 steps of 1 ms (``--quick``: the first 1 s, 1000 steps; same checks). The right arm is
    held at q = 0 in both runs. Two runs:

    a. prescribed motion (as ADAMS motions): at every sample qpos/qvel/qacc of the left arm are
       set from the spline (q, qd, qdd); ``mj_forward`` computes the kinematics, ``qacc`` is then
       overwritten by the spline's qdd and ``mj_rnePostConstraint`` propagates it to the body
       accelerations; ``mj_objectVelocity`` / ``mj_objectAcceleration`` (world-aligned, site
       centred) give the site's linear velocity and acceleration. MuJoCo's acceleration is the
       *proper* acceleration (it includes -gravity, like an accelerometer: at rest it reads
       +9.81 m/s^2 up), so gravity is added back. These are checked against the D-H model,
       independently of MuJoCo: position against ``K.fk_world``, velocity against ``J(q) qd``
       (``K.jacobian_world``) and acceleration against ``J(q) qdd + dJ/dt qd``, with dJ/dt
       computed analytically from the D-H frames (:func:`dh_jacobian_dot`, itself cross-checked
       against a central difference of ``K.jacobian_world`` along qd). Expected agreement is
       rounding level (~1e-15 m, m/s, m/s^2); the thresholds are 1e-12. The central difference
       (step 1e-6 s along qd, error ~ eps |J| / h) agrees with the analytic dJ/dt qd to ~1e-11.
       The Akima spline is only C1 (qdd jumps at every 0.2 s knot), so the end-effector
       acceleration is a saw-tooth with jumps at the knots, not the smooth quintic's curve.
    b. servo-tracked: the left arm's position actuators follow the spline with velocity
       feed-forward, ``ctrl = q(t) + (kv / kp) qd(t)`` (kp, kv read from ``actuator_gainprm`` /
       ``actuator_biasprm``; with MuJoCo's position actuator force ``kp (ctrl - q) - kv qdot``
       this is the PD law ``kp (q(t) - q) + kv (qd(t) - qdot)``), ``ctrl`` set from the spline at
       the start of each step, then ``mj_step`` with gravity on (the arm bodies have gravcomp).
       Reported: joint tracking error [rad] and end-effector position error [m] against run a;
       no MuJoCo warning may be raised.

    The paper plots "the centre of mass of the left arm grasp"; we use the D-H tool frame {6}
    origin, i.e. the site ``left/ee``.
    Files: ``step3_prescribed.csv``, ``step3_servo.csv``, ``fig9_ee_displacement.png``,
    ``fig10_ee_velocity.png``, ``fig11_ee_acceleration.png`` (both runs on the same axes).

Steps are plain functions ``step_name(out_dir, quick) -> dict`` listed in :data:`STEPS`, run in
order by :func:`run`; a later step can be appended to the list.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

try:  # object-oriented API: no pyplot, no display or backend switch needed (Agg canvas)
    from matplotlib.figure import Figure
except ImportError as exc:  # matplotlib is in the "test"/"train" extras, not a core dependency
    raise ImportError("dualarm_env.analysis.paper needs matplotlib: pip install 'dualarm-env[test]'") from exc

from dualarm_env.common.transforms import quat_to_mat
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import (
    AkimaJointDriver,
    quintic,
    read_trajectory_file,
    write_trajectory_file,
)
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = [
    "Q_PAPER",
    "T06_PAPER",
    "TOLERANCES",
    "STEPS",
    "dh_jacobian_dot",
    "step1_fk",
    "step2_trajectory",
    "step3_multibody",
    "run",
    "main",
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


def _check(value, name: str, unit: str) -> dict:
    value = float(value)
    thr = float(TOLERANCES[name])
    op = "==" if thr == 0 else "<"
    ok = value == thr if op == "==" else value < thr
    return {"value": value, "threshold": thr, "comparison": op, "unit": unit, "passed": bool(ok)}


def _step_result(checks: dict, files: list[Path], out: Path, **numbers) -> dict:
    res = {"checks": checks, **numbers}
    res["files"] = [str(Path(f).relative_to(out)) for f in files]
    res["passed"] = all(c["passed"] for c in checks.values())
    return res


def _write_csv(path: Path, columns: list[str], data) -> Path:
    """CSV with a one-line header of column names carrying their units, full float precision."""
    data = np.asarray(data, float)
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise InvalidInput(f"{path.name}: data shape {data.shape} does not match {len(columns)} columns")
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    return path


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


# ----------------------------------------------------------------------------------------------
# Step 1: forward kinematics against the paper's 0T6
# ----------------------------------------------------------------------------------------------


def step1_fk(out: Path, quick: bool = False) -> dict:
    """``K.fk(K.LEFT_ARM, Q_PAPER)`` (base frame {L0}) next to the paper's 0T6."""
    T = K.fk(K.LEFT_ARM, Q_PAPER)
    diff = np.abs(T - T06_PAPER)
    rows = [(i, j, T[i, j], T06_PAPER[i, j], diff[i, j]) for i in range(4) for j in range(4)]
    csv = _write_csv(out / "step1_fk.csv", ["row", "col", "computed", "paper", "abs_diff"], rows)

    # Figure: the arm's D-H frame origins {0}..{6} at Q_PAPER (base frame), tool axes, paper's p.
    frames = K.fk(K.LEFT_ARM, Q_PAPER, all_frames=True)
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    o = frames[:, :3, 3]
    ax.plot(o[:, 0], o[:, 1], o[:, 2], "o-", color="0.3", label="D-H frame origins {0}..{6}")
    for k, (c, lab) in enumerate(zip("rgb", ("n (x6)", "o (y6)", "a (z6)"))):
        ax.quiver(*o[-1], *(0.06 * T[:3, k]), color=c, label=f"tool axis {lab}")
    ax.scatter(*T06_PAPER[:3, 3], s=80, facecolors="none", edgecolors="m", label="paper's p")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"Left arm at the paper's angles (base frame {{L0}})\nmax |0T6 - paper| = {diff.max():.2e}")
    ax.legend(loc="upper left", fontsize=7)
    png = _save(fig, out / "step1_fk_pose.png")

    return _step_result(
        {"fk_max_abs_diff": _check(diff.max(), "fk_max_abs_diff", "-")},
        [csv, png],
        out,
        q=Q_PAPER.tolist(),
        T06_computed=np.round(T, 12).tolist(),
        T06_paper=T06_PAPER.tolist(),
        max_abs_diff=float(diff.max()),
    )


# ----------------------------------------------------------------------------------------------
# Step 2: quintic joint trajectory (jtraj) and the guanjie*.txt files
# ----------------------------------------------------------------------------------------------


def guanjie_paths(out: Path) -> list[Path]:
    """Paths of the per-joint trajectory files ``trajectory/guanjie1.txt`` ... ``guanjie6.txt``."""
    return [out / "trajectory" / f"guanjie{j + 1}.txt" for j in range(6)]


def _joint_figure(t, Y, ylabel: str, title: str, marker="o-") -> Figure:
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.add_subplot()
    for j in range(Y.shape[1]):
        ax.plot(t, Y[:, j], marker, ms=3, label=f"joint {j + 1}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    return fig


def step2_trajectory(out: Path, quick: bool = False) -> dict:
    """``quintic(0, Q_PAPER, 0:0.2:5)`` (= jtraj), Figures 5-7, and the guanjie files."""
    t = TRAJ_TIMES
    q0 = np.zeros(6)
    q, qd, qdd = quintic(q0, Q_PAPER, t)

    cols = (
        ["time[s]"]
        + [f"q{j + 1}[rad]" for j in range(6)]
        + [f"qd{j + 1}[rad/s]" for j in range(6)]
        + [f"qdd{j + 1}[rad/s^2]" for j in range(6)]
    )
    csv = _write_csv(out / "step2_trajectory.csv", cols, np.column_stack([t, q, qd, qdd]))
    pngs = [
        _save(_joint_figure(t, q, "angle [rad]", "Fig. 5: joint angles (quintic, jtraj)"),
              out / "fig5_joint_angles.png"),
        _save(_joint_figure(t, qd, "angular velocity [rad/s]", "Fig. 6: joint angular velocities"),
              out / "fig6_joint_velocities.png"),
        _save(_joint_figure(t, qdd, "angular acceleration [rad/s^2]", "Fig. 7: joint angular accelerations"),
              out / "fig7_joint_accelerations.png"),
    ]  # fmt: skip

    paths = guanjie_paths(out)
    paths[0].parent.mkdir(parents=True, exist_ok=True)
    for j, p in enumerate(paths):
        header = f"Joint {j + 1} of the left arm: quintic (jtraj) from 0 to {float(Q_PAPER[j])!r} rad"
        write_trajectory_file(p, t, q[:, [j]], header=header)
    roundtrip = 0.0
    for j, p in enumerate(paths):
        t_back, q_back = read_trajectory_file(p)
        roundtrip = max(roundtrip, float(np.max(np.abs(t_back - t))), float(np.max(np.abs(q_back[:, 0] - q[:, j]))))

    boundary = max(
        np.abs(q[0] - q0).max(),
        np.abs(q[-1] - Q_PAPER).max(),
        np.abs(qd[[0, -1]]).max(),
        np.abs(qdd[[0, -1]]).max(),
    )
    return _step_result(
        {
            "boundary_error": _check(boundary, "boundary_error", "rad, rad/s, rad/s^2"),
            "file_roundtrip_error": _check(roundtrip, "file_roundtrip_error", "s, rad"),
        },
        [csv, *pngs, *paths],
        out,
        n_samples=int(t.size),
        duration_s=float(t[-1]),
        max_abs_qd_rad_s=np.abs(qd).max(axis=0).tolist(),
        max_abs_qdd_rad_s2=np.abs(qdd).max(axis=0).tolist(),
    )


# ----------------------------------------------------------------------------------------------
# Step 3: multibody simulation of the left arm driven by the Akima splines (the ADAMS step)
# ----------------------------------------------------------------------------------------------


def dh_jacobian_dot(arm: K.DHArm, q, qd) -> np.ndarray:
    """Time derivative dJ/dt (..., 6, 6) of ``K.jacobian_world(arm, q)`` along joint rates qd.

    Analytic, from the D-H frames in the world: with joint axes z_i and origins o_i (frames
    {0}..{5}) and tool point p, the angular velocity of frame {i} is w_i = sum_{j<i} z_j qd_j, so
    dz_i/dt = w_i x z_i, do_i/dt = sum_{j<i} qd_j z_j x (o_i - o_j) and
    dp/dt = sum_j qd_j z_j x (p - o_j); column i of J is (z_i x (p - o_i), z_i), hence of dJ/dt
    (dz_i/dt x (p - o_i) + z_i x (dp/dt - do_i/dt), dz_i/dt). q [rad], qd [rad/s], (..., 6).
    """
    q, qd = K.check_q(q, "q"), K.check_q(qd, "qd")
    W = arm.world_T_base @ K.fk(arm, q, all_frames=True)  # (..., 7, 4, 4)
    z, o, p = W[..., :6, :3, 2], W[..., :6, :3, 3], W[..., 6, :3, 3]
    zq = z * qd[..., :, None]  # (..., 6, 3): z_j qd_j
    w = np.cumsum(zq, axis=-2) - zq  # w_i = sum_{j<i} z_j qd_j
    zdot = np.cross(w, z)
    # do_i/dt = sum_{j<i} qd_j z_j x (o_i - o_j) = w_i x o_i - sum_{j<i} qd_j z_j x o_j
    zxo = np.cross(zq, o)
    odot = np.cross(w, o) - (np.cumsum(zxo, axis=-2) - zxo)
    pdot = np.sum(np.cross(zq, p[..., None, :] - o), axis=-2)
    Jd = np.empty(q.shape[:-1] + (6, 6))
    Jd[..., :3, :] = np.swapaxes(np.cross(zdot, p[..., None, :] - o) + np.cross(z, pdot[..., None, :] - odot), -1, -2)
    Jd[..., 3:, :] = np.swapaxes(zdot, -1, -2)
    return Jd


class _ArmModel:
    """The robot model with the left arm's indices resolved by name (nothing hard-coded)."""

    def __init__(self):
        self.m = mujoco.MjModel.from_xml_path(str(M.ROBOT_PATH))
        m = self.m
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"left/joint{j + 1}") for j in range(6)]
        acts = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"left/joint{j + 1}") for j in range(6)]
        if min(ids) < 0 or min(acts) < 0:
            raise InvalidInput(f"{M.ROBOT_PATH} lacks the joints/actuators left/joint1..6")
        self.qadr = m.jnt_qposadr[ids]
        self.vadr = m.jnt_dofadr[ids]
        self.act = np.array(acts)
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left/ee")
        self.base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left/base")
        if self.site < 0 or self.base < 0:
            raise InvalidInput(f"{M.ROBOT_PATH} lacks the site left/ee or the body left/base")
        self.kp = m.actuator_gainprm[self.act, 0].copy()  # force = kp ctrl + biasprm . (1, q, qdot)
        self.kv = -m.actuator_biasprm[self.act, 2].copy()
        if not np.allclose(m.actuator_biasprm[self.act, 1], -self.kp):
            raise InvalidInput("left arm actuators are not position servos (biasprm[1] != -kp)")

    def sample(self, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Site position [m], rotation (3, 3), linear velocity [m/s] and acceleration [m/s^2].

        Needs ``mj_forward`` (or the position and velocity stages) and ``mj_rnePostConstraint``
        with the wanted ``d.qacc``. The acceleration returned is the true (kinematic) one:
        MuJoCo's cacc carries -gravity, which is added back here.
        """
        res = np.zeros(6)
        mujoco.mj_objectVelocity(self.m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, res, 0)
        v = res[3:].copy()
        mujoco.mj_objectAcceleration(self.m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, res, 0)
        gravity_on = not self.m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
        a = res[3:] + (self.m.opt.gravity if gravity_on else 0.0)
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy(), v, a


def _warnings(d) -> int:
    return int(sum(d.warning[i].number for i in range(len(d.warning))))


def _prescribed_run(arm: _ArmModel, Q, QD, QDD) -> dict:
    """Run a: kinematics of the prescribed motion (ADAMS motions). Other joints held at 0."""
    m = arm.m
    d = mujoco.MjData(m)
    n = len(Q)
    P, R, V, A = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[arm.qadr], d.qvel[arm.vadr] = Q[k], QD[k]
        mujoco.mj_forward(m, d)  # positions, velocities (cdof_dot) ... and a dynamics qacc
        d.qacc[:] = 0.0
        d.qacc[arm.vadr] = QDD[k]  # prescribed: replace the dynamics by the spline's qdd
        mujoco.mj_rnePostConstraint(m, d)  # cacc from this qacc
        P[k], R[k], V[k], A[k] = arm.sample(d)
    base_T = np.eye(4)
    base_T[:3, :3], base_T[:3, 3] = d.xmat[arm.base].reshape(3, 3), d.xpos[arm.base]
    return dict(pos=P, rot=R, vel=V, acc=A, warnings=_warnings(d), world_T_base=base_T)


def _servo_run(arm: _ArmModel, driver: AkimaJointDriver, times) -> dict:
    """Run b: position servos with velocity feed-forward follow the splines; physics, gravity on."""
    m = arm.m
    d = mujoco.MjData(m)
    q0, qd0, _ = driver(times[0])
    d.qpos[arm.qadr], d.qvel[arm.vadr] = q0, qd0
    d.time = times[0]
    Qr, QDr, _ = driver(times)
    n = len(times)
    Qs, P, V, A = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        d.ctrl[arm.act] = Qr[k] + arm.kv / arm.kp * QDr[k]  # right arm: ctrl = 0
        mujoco.mj_forward(m, d)  # state k: recompute what mj_step will use (sample at t_k)
        mujoco.mj_rnePostConstraint(m, d)
        Qs[k] = d.qpos[arm.qadr]
        P[k], _, V[k], A[k] = arm.sample(d)
        if k < n - 1:
            mujoco.mj_step(m, d)
    other = np.setdiff1d(np.arange(m.nq), arm.qadr)
    return dict(q=Qs, pos=P, vel=V, acc=A, warnings=_warnings(d),
                other_joints_max_abs=float(np.abs(d.qpos[other]).max()) if other.size else 0.0)  # fmt: skip


def _ee_figure(t, series: list[tuple[str, np.ndarray, str]], unit: str, title: str, norm_label: str) -> Figure:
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


def _step3_files(out: Path, times, qs, pre: dict, srv: dict, dh, joint_err, ee_err) -> list[Path]:
    """Step 3's CSV data of both runs and Figures 9-11 (both runs on the same axes)."""
    Q, QD, QDD = qs
    p_dh, v_dh, a_dh = dh
    # CSV data of both runs.
    xyz = ("x", "y", "z")
    pva = [f"{c}[m]" for c in xyz] + [f"v{c}[m/s]" for c in xyz] + [f"a{c}[m/s^2]" for c in xyz]
    csv_pre = _write_csv(
        out / "step3_prescribed.csv",
        ["time[s]"] + [f"q{j + 1}[rad]" for j in range(6)] + [f"qd{j + 1}[rad/s]" for j in range(6)]
        + [f"qdd{j + 1}[rad/s^2]" for j in range(6)] + pva + [f"dh_{c}" for c in pva],
        np.column_stack([times, Q, QD, QDD, pre["pos"], pre["vel"], pre["acc"], p_dh, v_dh, a_dh]),
    )  # fmt: skip
    csv_srv = _write_csv(
        out / "step3_servo.csv",
        ["time[s]"] + [f"q{j + 1}[rad]" for j in range(6)] + [f"e{j + 1}[rad]" for j in range(6)]
        + pva + ["ee_pos_error[m]"],
        np.column_stack([times, srv["q"], joint_err, srv["pos"], srv["vel"], srv["acc"], ee_err]),
    )  # fmt: skip

    # Figures 9-11: both runs on the same axes.
    runs = lambda key, rel=False: [  # noqa: E731
        ("prescribed", pre[key] - (pre[key][0] if rel else 0), "-"),
        ("servo", srv[key] - (srv[key][0] if rel else 0), "--"),
    ]
    note = "left/ee = D-H tool frame {6} origin (paper: centre of mass of the left arm grasp)"
    pngs = [
        _save(_ee_figure(times, runs("pos", rel=True), "displacement from start [m]",
                         f"Fig. 9: end-effector displacement\n{note}", "|d|"), out / "fig9_ee_displacement.png"),
        _save(_ee_figure(times, runs("vel"), "velocity [m/s]",
                         f"Fig. 10: end-effector velocity\n{note}", "|v|"), out / "fig10_ee_velocity.png"),
        _save(_ee_figure(times, runs("acc"), "acceleration [m/s^2]",
                         f"Fig. 11: end-effector acceleration\n{note}", "|a|"), out / "fig11_ee_acceleration.png"),
    ]  # fmt: skip

    return [csv_pre, csv_srv, *pngs]


def step3_multibody(out: Path, quick: bool = False) -> dict:
    """Drive the left arm of dualarm.xml from the guanjie files, prescribed and servo-tracked."""
    driver = AkimaJointDriver.from_files(guanjie_paths(out))
    arm = _ArmModel()
    dt = float(arm.m.opt.timestep)
    n_steps = SIM_STEPS_QUICK if quick else SIM_STEPS
    lo, hi = driver.t_range
    # k * dt, clipped so rounding never asks the spline for a time past its last knot.
    times = np.minimum(lo + np.arange(n_steps + 1) * dt, hi)
    Q, QD, QDD = driver(times)

    t_wall = time.perf_counter()
    pre = _prescribed_run(arm, Q, QD, QDD)
    t_pre = time.perf_counter() - t_wall

    # Independent reference: the D-H model (no MuJoCo).
    T_dh = K.fk_world(K.LEFT_ARM, Q)
    J = K.jacobian_world(K.LEFT_ARM, Q)[..., :3, :]
    Jd = dh_jacobian_dot(K.LEFT_ARM, Q, QD)[..., :3, :]
    p_dh = T_dh[:, :3, 3]
    v_dh = np.einsum("nij,nj->ni", J, QD)
    a_dh = np.einsum("nij,nj->ni", J, QDD) + np.einsum("nij,nj->ni", Jd, QD)
    h = 1e-6  # [s]: central difference of J along qd, error ~ eps |J| / h + h^2 (third derivative)
    Jd_fd = (K.jacobian_world(K.LEFT_ARM, Q + h * QD) - K.jacobian_world(K.LEFT_ARM, Q - h * QD))[..., :3, :] / (2 * h)
    jdot_fd_err = np.abs(np.einsum("nij,nj->ni", Jd_fd - Jd, QD)).max()

    base_err = np.abs(pre["world_T_base"] - K.LEFT_ARM.world_T_base).max()
    pos_err = np.abs(pre["pos"] - p_dh).max()
    rot_err = np.abs(pre["rot"] - T_dh[:, :3, :3]).max()
    vel_err = np.abs(pre["vel"] - v_dh).max()
    acc_err = np.abs(pre["acc"] - a_dh).max()

    t_wall = time.perf_counter()
    srv = _servo_run(arm, driver, times)
    t_srv = time.perf_counter() - t_wall
    joint_err = srv["q"] - Q
    ee_err = np.linalg.norm(srv["pos"] - pre["pos"], axis=1)

    files = _step3_files(out, times, (Q, QD, QDD), pre, srv, (p_dh, v_dh, a_dh), joint_err, ee_err)

    warnings = pre["warnings"] + srv["warnings"]
    return _step_result(
        {
            "base_pose_error": _check(base_err, "base_pose_error", "m"),
            "ee_pos_error": _check(pos_err, "ee_pos_error", "m"),
            "ee_rot_error": _check(rot_err, "ee_rot_error", "-"),
            "ee_vel_error": _check(vel_err, "ee_vel_error", "m/s"),
            "ee_acc_error": _check(acc_err, "ee_acc_error", "m/s^2"),
            "jdot_fd_vs_analytic": _check(jdot_fd_err, "jdot_fd_vs_analytic", "m/s^2"),
            "servo_joint_error": _check(np.abs(joint_err).max(), "servo_joint_error", "rad"),
            "servo_ee_pos_error": _check(ee_err.max(), "servo_ee_pos_error", "m"),
            "mujoco_warnings": _check(warnings, "mujoco_warnings", "count"),
        },
        files,
        out,
        quick=bool(quick),
        n_steps=int(n_steps),
        timestep_s=dt,
        duration_s=float(times[-1] - times[0]),
        right_arm="held at q = 0 (prescribed: qpos = qvel = qacc = 0; servo: ctrl = 0)",
        servo_law="ctrl = q(t) + (kv/kp) qd(t), set from the spline at the start of each step",
        kp=arm.kp.tolist(),
        kv=arm.kv.tolist(),
        servo_joint_error_max_per_joint_rad=np.abs(joint_err).max(axis=0).tolist(),
        servo_ee_vel_error_max_m_s=float(np.linalg.norm(srv["vel"] - pre["vel"], axis=1).max()),
        servo_ee_acc_error_max_m_s2=float(np.linalg.norm(srv["acc"] - pre["acc"], axis=1).max()),
        servo_other_joints_max_abs_rad=srv["other_joints_max_abs"],
        ee_displacement_max_m=float(np.linalg.norm(pre["pos"] - pre["pos"][0], axis=1).max()),
        ee_speed_max_m_s=float(np.linalg.norm(pre["vel"], axis=1).max()),
        ee_acc_max_m_s2=float(np.linalg.norm(pre["acc"], axis=1).max()),
        wall_time_prescribed_s=t_pre,
        wall_time_servo_s=t_srv,
    )


# ----------------------------------------------------------------------------------------------
# Step 4: the dual-arm carry (master along the quintic, slave by the closed-chain constraint)
# ----------------------------------------------------------------------------------------------

CARRY_SEED = 0  # env seed of the carry's start and goal poses (from the default task table)


def _site_velocity(m, d, site: int) -> np.ndarray:
    """World-frame (v, w) of a site (mj_objectVelocity returns (w, v))."""
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
    return np.concatenate([vel[3:], vel[:3]])


def _carry_figures(out: Path, t, R, obj_p, obj_v, l_p, l_v, r_p, r_v, acc) -> list[Path]:
    """Step 4's displacement, velocity and acceleration figures, and the grasp figure."""
    files = []
    curves = {  # label, line style, (displacement, velocity, acceleration)
        "object": ("-", (obj_p - obj_p[0], obj_v, acc["object"])),
        "left hand": ("--", (l_p - l_p[0], l_v, acc["left"])),
        "right hand": (":", (r_p - r_p[0], r_v, acc["right"])),
    }
    for idx, (fname, unit, title) in enumerate(
        (
            ("fig_carry_displacement.png", "displacement [m]", "Carry: displacement from start"),
            ("fig_carry_velocity.png", "velocity [m/s]", "Carry: velocity"),
            ("fig_carry_acceleration.png", "acceleration [m/s^2]", "Carry: acceleration"),
        )
    ):
        series = [(label, ys[idx], style) for label, (style, ys) in curves.items()]
        files.append(_save(_ee_figure(t, series, unit, title, "norm"), out / fname))
    fig = Figure(figsize=(7.5, 4.6))
    ax1 = fig.add_subplot(2, 1, 1)
    ax1.plot(t, 1e3 * R[:, 19], label="position [mm]")
    ax1.plot(t, R[:, 20], label="rotation [deg]")
    ax1.set_ylabel("grasp error")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2 = fig.add_subplot(2, 1, 2)
    ax2.plot(t, R[:, 21], label="internal force [N]")
    ax2.plot(t, 1e3 * R[:, 22], label="twist residual [mm/s]")
    ax2.set_xlabel("time [s]")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    files.append(_save(fig, out / "fig_carry_grasp.png"))
    return files


def _carry_row(env, time: float, sites: tuple[int, int], obj: tuple[int, int]) -> np.ndarray:
    """One control step of the carry: time [s]; the bar's position and velocity; each hand's; the
    grasp error [m, deg], the internal force [N] and the velocity-constraint residual [m/s]."""
    m, d, (sl, sr), (qa, va) = env.model, env.data, sites, obj
    V_l, V_r = _site_velocity(m, d, sl), _site_velocity(m, d, sr)
    residual = np.linalg.norm(V_r[:3] - (V_l[:3] + np.cross(V_l[3:], d.site_xpos[sr] - d.site_xpos[sl])))
    gp, gr = env.grasp_error()
    extra = [gp, np.degrees(gr), env.internal_force(), residual]
    return np.concatenate(
        [[time], d.qpos[qa : qa + 3], d.qvel[va : va + 3], d.site_xpos[sl], V_l[:3], d.site_xpos[sr], V_r[:3], extra]
    )


def step4_carry(out: Path, quick: bool = False) -> dict:
    """Both arms carry the bar in ``DualArmCarry-v0``: the master follows a quintic, the slave
    follows through the env's master-slave projection (the paper's eqs. 9-11).

    The master's quintic runs over 5 s (250 control steps at 50 Hz; ``--quick``: 2 s) from its
    start configuration to the IK solution of the goal pose, tracked with feed-forward velocity
    plus feedback (``QuinticJointPolicy``'s law, duration fixed to the paper's 5 s). Recorded at
    the control rate: the object's and both hands' displacement, velocity and acceleration
    (acceleration by central differences of MuJoCo's velocities), the grasp error, the internal
    force and the velocity-constraint residual ``|v_r - (v_l + w_l x r)|`` measured by MuJoCo.
    """
    from dualarm_env.envs.carry.env import DualArmCarryEnv
    from dualarm_env.envs.carry.layout import OBS

    env = DualArmCarryEnv(
        action_mode="master", terminate_on_success=False, object_mass_range=(0.4, 0.4), com_offset_range=0.0
    )
    obs, _ = env.reset(seed=CARRY_SEED)
    m = env.model
    duration = 2.0 if quick else 5.0
    n = int(round(duration / env.dt))
    t = np.arange(n + 1) * env.dt
    goal = np.eye(4)
    goal[:3, :3] = quat_to_mat(env.goal_pose()[1])
    goal[:3, 3] = env.goal_pose()[0]
    target = np.linalg.inv(K.LEFT_ARM.world_T_base) @ goal @ M.object_T_hand("left")
    q0 = obs[OBS["q_left"]].astype(float)
    q_goal = K.ik(K.LEFT_ARM, target, q0, restarts=0).q
    Q, QD, _ = quintic(q0, q_goal, t)
    sites = m.site("left/ee").id, m.site("right/ee").id
    obj = int(m.joint("object").qposadr[0]), int(m.joint("object").dofadr[0])
    rows, broken = [], 0
    for k in range(n + 1):
        if k > 0:
            q = obs[OBS["q_left"]].astype(float)
            action = (QD[k] + 5.0 * (Q[k] - q)) / env.params.max_joint_speed
            obs, _, _, _, info = env.step(np.clip(action, -1, 1))
            broken += info["grasp_broken"]
        rows.append(_carry_row(env, t[k], sites, obj))
    R = np.array(rows)
    obj_p, obj_v, l_p, l_v, r_p, r_v = (R[:, i : i + 3] for i in (1, 4, 7, 10, 13, 16))
    acc = {name: np.gradient(v, env.dt, axis=0) for name, v in (("object", obj_v), ("left", l_v), ("right", r_v))}
    data = np.column_stack([R, acc["object"], acc["left"], acc["right"]])
    cols = (
        ["time[s]", "obj_x[m]", "obj_y[m]", "obj_z[m]", "obj_vx[m/s]", "obj_vy[m/s]", "obj_vz[m/s]"]
        + [f"{h}_{c}" for h in ("left", "right") for c in ("x[m]", "y[m]", "z[m]", "vx[m/s]", "vy[m/s]", "vz[m/s]")]
        + ["grasp_error_pos[m]", "grasp_error_rot[deg]", "internal_force[N]", "twist_residual[m/s]"]
        + [f"{h}_a{c}[m/s^2]" for h in ("obj", "left", "right") for c in "xyz"]
    )
    files = [_write_csv(out / "step4_carry.csv", cols, data)]
    files += _carry_figures(out, t, R, obj_p, obj_v, l_p, l_v, r_p, r_v, acc)
    final_err = float(np.linalg.norm(obj_p[-1] - goal[:3, 3]))
    checks = {
        "carry_grasp_error_pos": _check(R[:, 19].max(), "carry_grasp_error_pos", "m"),
        "carry_grasp_error_rot": _check(R[:, 20].max(), "carry_grasp_error_rot", "deg"),
        "carry_twist_residual": _check(R[:, 22].max(), "carry_twist_residual", "m/s"),
        "carry_final_pos_error": _check(final_err, "carry_final_pos_error", "m"),
        "carry_grasp_breaks": _check(broken, "carry_grasp_breaks", "count"),
    }
    return _step_result(
        checks,
        files,
        out,
        duration_s=duration,
        peak_internal_force_N=float(np.abs(R[:, 21]).max()),
        object_path_m=float(np.sum(np.linalg.norm(np.diff(obj_p, axis=0), axis=1))),
    )


# ----------------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------------

# Steps in order; each is ``fn(out_dir: Path, quick: bool) -> dict`` with a ``passed`` entry.
STEPS = [step1_fk, step2_trajectory, step3_multibody, step4_carry]


def _markdown(summary: dict) -> str:
    lines = [
        "# Paper reproduction: Zhuang et al., dual-arm robot kinematics",
        "",
        f"Overall: **{'PASSED' if summary['passed'] else 'FAILED'}**"
        f" (quick={summary['quick']}, MuJoCo {summary['mujoco_version']}, {summary['wall_time_s']:.1f} s)",
        "",
        "| step | check | value | required | unit | result |",
        "|---|---|---|---|---|---|",
    ]
    for name in summary["steps"]:
        for cname, c in summary[name]["checks"].items():
            lines.append(
                f"| {name} | {cname} | {c['value']:.3g} | {c['comparison']} {c['threshold']:.3g} | {c['unit']} | "
                f"{'pass' if c['passed'] else 'FAIL'} |"
            )
    lines += ["", "End-effector = site `left/ee` (D-H tool frame {6} origin); the paper plots the "
              "centre of mass of the left arm grasp.", ""]  # fmt: skip
    return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def run(out_dir, quick: bool = False) -> dict:
    """Run every step of :data:`STEPS`, write ``summary.json`` and ``summary.md`` into ``out_dir``.

    Returns the summary: one dict per step (measured numbers, ``checks``, ``files``, ``passed``),
    plus ``passed`` (all steps passed), ``steps`` (their names), ``quick`` and timing.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary: dict = {"quick": bool(quick), "mujoco_version": mujoco.__version__, "steps": []}
    for step in STEPS:
        ts = time.perf_counter()
        res = step(out, quick)
        res["wall_time_s"] = time.perf_counter() - ts
        summary[step.__name__] = res
        summary["steps"].append(step.__name__)
    summary["passed"] = all(summary[name]["passed"] for name in summary["steps"])
    summary["wall_time_s"] = time.perf_counter() - t0
    summary = _jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    report = _markdown(summary)
    (out / "summary.md").write_text(report, encoding="utf-8")
    print(report)
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="dualarm-paper", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", default="out/paper", help="output folder for plots, CSV data and the summary (default: out/paper)"
    )
    parser.add_argument("--quick", action="store_true", help=f"step 3: {SIM_STEPS_QUICK} steps instead of {SIM_STEPS}")
    args = parser.parse_args(argv)
    return 0 if run(args.out, quick=args.quick)["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
