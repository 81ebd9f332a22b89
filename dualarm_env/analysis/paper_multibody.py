"""Step 3 of the paper reproduction: the multibody simulation of the left arm driven by the Akima splines.

Run by :func:`dualarm_env.analysis.paper.run` after steps 1 and 2 (it reads step 2's guanjie files).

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
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np

from dualarm_env.analysis.paper_common import (
    SIM_STEPS,
    SIM_STEPS_QUICK,
    check,
    ee_figure,
    guanjie_paths,
    save_figure,
    step_result,
    write_csv,
)
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import AkimaJointDriver
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = ["dh_jacobian_dot", "step3_multibody"]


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


def _step3_files(out: Path, times, qs, pre: dict, srv: dict, dh, joint_err, ee_err) -> list[Path]:
    """Step 3's CSV data of both runs and Figures 9-11 (both runs on the same axes)."""
    Q, QD, QDD = qs
    p_dh, v_dh, a_dh = dh
    # CSV data of both runs.
    xyz = ("x", "y", "z")
    pva = [f"{c}[m]" for c in xyz] + [f"v{c}[m/s]" for c in xyz] + [f"a{c}[m/s^2]" for c in xyz]
    csv_pre = write_csv(
        out / "step3_prescribed.csv",
        ["time[s]"] + [f"q{j + 1}[rad]" for j in range(6)] + [f"qd{j + 1}[rad/s]" for j in range(6)]
        + [f"qdd{j + 1}[rad/s^2]" for j in range(6)] + pva + [f"dh_{c}" for c in pva],
        np.column_stack([times, Q, QD, QDD, pre["pos"], pre["vel"], pre["acc"], p_dh, v_dh, a_dh]),
    )  # fmt: skip
    csv_srv = write_csv(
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
        save_figure(ee_figure(times, runs("pos", rel=True), "displacement from start [m]",
                         f"Fig. 9: end-effector displacement\n{note}", "|d|"), out / "fig9_ee_displacement.png"),
        save_figure(ee_figure(times, runs("vel"), "velocity [m/s]",
                         f"Fig. 10: end-effector velocity\n{note}", "|v|"), out / "fig10_ee_velocity.png"),
        save_figure(ee_figure(times, runs("acc"), "acceleration [m/s^2]",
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
    return step_result(
        {
            "base_pose_error": check(base_err, "base_pose_error", "m"),
            "ee_pos_error": check(pos_err, "ee_pos_error", "m"),
            "ee_rot_error": check(rot_err, "ee_rot_error", "-"),
            "ee_vel_error": check(vel_err, "ee_vel_error", "m/s"),
            "ee_acc_error": check(acc_err, "ee_acc_error", "m/s^2"),
            "jdot_fd_vs_analytic": check(jdot_fd_err, "jdot_fd_vs_analytic", "m/s^2"),
            "servo_joint_error": check(np.abs(joint_err).max(), "servo_joint_error", "rad"),
            "servo_ee_pos_error": check(ee_err.max(), "servo_ee_pos_error", "m"),
            "mujoco_warnings": check(warnings, "mujoco_warnings", "count"),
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
