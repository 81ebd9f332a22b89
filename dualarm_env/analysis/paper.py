"""Reproduction of the paper's kinematics results (sections 3-5), step by step.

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
    :mod:`dualarm_env.analysis.paper_multibody`, which documents its two runs, checks and files.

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

from dualarm_env.analysis.paper_common import (
    Q_PAPER,
    SIM_STEPS,
    SIM_STEPS_QUICK,
    T06_PAPER,
    TOLERANCES,
    TRAJ_TIMES,
    Figure,
    check,
    ee_figure,
    guanjie_paths,
    save_figure,
    step_result,
    write_csv,
)
from dualarm_env.analysis.paper_multibody import dh_jacobian_dot, step3_multibody
from dualarm_env.common.transforms import quat_to_mat
from dualarm_env.planning.trajectory import quintic, read_trajectory_file, write_trajectory_file
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = [
    "Q_PAPER",
    "SIM_STEPS",
    "SIM_STEPS_QUICK",
    "TRAJ_TIMES",
    "guanjie_paths",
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

# ----------------------------------------------------------------------------------------------
# Step 1: forward kinematics against the paper's 0T6
# ----------------------------------------------------------------------------------------------


def step1_fk(out: Path, quick: bool = False) -> dict:
    """``K.fk(K.LEFT_ARM, Q_PAPER)`` (base frame {L0}) next to the paper's 0T6."""
    T = K.fk(K.LEFT_ARM, Q_PAPER)
    diff = np.abs(T - T06_PAPER)
    rows = [(i, j, T[i, j], T06_PAPER[i, j], diff[i, j]) for i in range(4) for j in range(4)]
    csv = write_csv(out / "step1_fk.csv", ["row", "col", "computed", "paper", "abs_diff"], rows)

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
    png = save_figure(fig, out / "step1_fk_pose.png")

    return step_result(
        {"fk_max_abs_diff": check(diff.max(), "fk_max_abs_diff", "-")},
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
    csv = write_csv(out / "step2_trajectory.csv", cols, np.column_stack([t, q, qd, qdd]))
    pngs = [
        save_figure(_joint_figure(t, q, "angle [rad]", "Fig. 5: joint angles (quintic, jtraj)"),
              out / "fig5_joint_angles.png"),
        save_figure(_joint_figure(t, qd, "angular velocity [rad/s]", "Fig. 6: joint angular velocities"),
              out / "fig6_joint_velocities.png"),
        save_figure(_joint_figure(t, qdd, "angular acceleration [rad/s^2]", "Fig. 7: joint angular accelerations"),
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
    return step_result(
        {
            "boundary_error": check(boundary, "boundary_error", "rad, rad/s, rad/s^2"),
            "file_roundtrip_error": check(roundtrip, "file_roundtrip_error", "s, rad"),
        },
        [csv, *pngs, *paths],
        out,
        n_samples=int(t.size),
        duration_s=float(t[-1]),
        max_abs_qd_rad_s=np.abs(qd).max(axis=0).tolist(),
        max_abs_qdd_rad_s2=np.abs(qdd).max(axis=0).tolist(),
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
        files.append(save_figure(ee_figure(t, series, unit, title, "norm"), out / fname))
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
    files.append(save_figure(fig, out / "fig_carry_grasp.png"))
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
    files = [write_csv(out / "step4_carry.csv", cols, data)]
    files += _carry_figures(out, t, R, obj_p, obj_v, l_p, l_v, r_p, r_v, acc)
    final_err = float(np.linalg.norm(obj_p[-1] - goal[:3, 3]))
    checks = {
        "carry_grasp_error_pos": check(R[:, 19].max(), "carry_grasp_error_pos", "m"),
        "carry_grasp_error_rot": check(R[:, 20].max(), "carry_grasp_error_rot", "deg"),
        "carry_twist_residual": check(R[:, 22].max(), "carry_twist_residual", "m/s"),
        "carry_final_pos_error": check(final_err, "carry_final_pos_error", "m"),
        "carry_grasp_breaks": check(broken, "carry_grasp_breaks", "count"),
    }
    return step_result(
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
