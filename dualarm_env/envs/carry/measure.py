"""Compiled per-step measurements of ``DualArmCarry-v0``: the observation and the values the
reward and the end conditions read, in one pass over MuJoCo's state (:func:`observe`).

Compiled with :func:`dualarm_env.control.kernels.jit`; the env's public ``grasp_wrenches``,
``internal_force`` and ``grasp_error`` are the numpy reference, held to these to 1e-9 by the
tests. The observation and measurement slots are named in :mod:`dualarm_env.envs.carry.layout`.
Quaternions are (w, x, y, z), MuJoCo's order (the convention of :mod:`dualarm_env.common.transforms`,
whose :func:`~dualarm_env.common.transforms.quat_error` the compiled goal error copies).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from dualarm_env.control.kernels import jit
from dualarm_env.envs.carry.layout import (
    MEAS_ACTION_RATE,
    MEAS_DP,
    MEAS_DR,
    MEAS_F_INT,
    MEAS_FORCE_L,
    MEAS_FORCE_R,
    MEAS_GRASP_POS,
    MEAS_GRASP_ROT,
    MEAS_JERK_SQ,
    MEAS_OBSERVED,
    MEAS_POS_ERR,
    MEAS_ROT_ERR,
    MEAS_SIZE,
    MEAS_TORQUE_L,
    MEAS_TORQUE_R,
    OBS_COMMAND,
    OBS_ELAPSED,
    OBS_MEAS,
    OBS_OBJECT,
    OBS_Q,
    OBS_QD,
)

__all__ = ["ObserveBuffers", "observe", "quat_error_into", "MEAS_SIZE"]


class ObserveBuffers(NamedTuple):
    """What :func:`observe` reads and writes besides the step's own values, by name (a
    numba-typed NamedTuple). The env builds it once from its buffers (views into MuJoCo's data
    and arrays it rewrites in place), so a step passes it without allocating."""

    p_l: np.ndarray  # (3,) measured left tool point [m] (a view of site_xpos)
    R_l: np.ndarray  # (3, 3) measured left tool orientation
    p_r: np.ndarray  # (3,) measured right tool point [m]
    R_r: np.ndarray  # (3, 3)
    rel0_R: np.ndarray  # (3, 3) the hands' relative rotation at reset, R_l^T R_r
    rel0_p: np.ndarray  # (3,) the right tool point in the left tool frame at reset [m]
    qpos: np.ndarray  # MuJoCo's qpos
    qvel: np.ndarray  # MuJoCo's qvel
    obj: int  # the object's qpos address
    goal_pos: np.ndarray  # (3,) [m]
    goal_quat: np.ndarray  # (4,) (w, x, y, z)
    q_hist: np.ndarray  # (4, 12) ring buffer of joint angles [rad]
    jerk_coef: np.ndarray  # (4, 4) third-difference weights over dt^3, per newest slot
    warnings: np.ndarray  # MuJoCo's warning counters
    lo: np.ndarray  # float64 observation lower bounds
    hi: np.ndarray  # float64 observation upper bounds
    buf: np.ndarray  # float64 observation (its goal entries are written at reset)
    meas: np.ndarray  # (MEAS_SIZE,) the measurements, named MEAS_* in layout


@jit
def _norm3(x, i):
    return math.sqrt(x[i] * x[i] + x[i + 1] * x[i + 1] + x[i + 2] * x[i + 2])


@jit
def quat_error_into(a, i, b, j, out, k):
    """``out[k:k + 3]`` = :func:`dualarm_env.common.transforms.quat_error` of the quaternions
    ``a[i:i + 4]`` and ``b[j:j + 4]``: the rotation vector of ``a * conj(b)``, wrapped as
    ``mju_quat2Vel`` wraps. Its arithmetic, compiled (``tests/test_transforms.py`` holds the two together)."""
    aw, ax, ay, az = a[i], a[i + 1], a[i + 2], a[i + 3]
    bw, bx, by, bz = b[j], b[j + 1], b[j + 2], b[j + 3]
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-15:
        out[k] = out[k + 1] = out[k + 2] = 0.0
    else:
        angle = 2.0 * math.atan2(s, w)
        if angle > math.pi:
            angle -= 2.0 * math.pi
        c = angle / s
        out[k] = c * x
        out[k + 1] = c * y
        out[k + 2] = c * z


@jit
def observe(x, f, both_ok, frac, command, action, prev_action, slot, obs):
    """Measurements and the observation after a step.

    ``x``: the :class:`ObserveBuffers`. ``f`` (12,): the two welds' forces on the hands (MuJoCo's
    ``efc_force`` rows: force, torque of the left, then the right; the object gets their
    negatives); ``both_ok``: both grasps hold (else the grasp error reads 0); ``frac``: elapsed
    fraction; ``command``: the (smoothed) action the step applied, observed; ``action``,
    ``prev_action``: the agent's, for the action change. This step's joint angles go into row
    ``slot`` of ``x.q_hist``; ``x.jerk_coef[slot]`` weights its rows into the third difference.
    Writes ``x.meas`` (named ``MEAS_*`` in :mod:`dualarm_env.envs.carry.layout`), the float64
    observation ``x.buf`` (its goal entries are left as they are) and ``obs`` = ``x.buf`` clipped
    to ``[x.lo, x.hi]`` as float32. Returns ``(qpos and qvel are finite, total warning count)``.
    """
    p_l, R_l, p_r, R_r, rel0_R, rel0_p = x.p_l, x.R_l, x.p_r, x.R_r, x.rel0_R, x.rel0_p
    qpos, qvel, obj, goal_pos, goal_quat = x.qpos, x.qvel, x.obj, x.goal_pos, x.goal_quat
    q_hist, jerk_coef, warnings, lo, hi, buf, meas = x.q_hist, x.jerk_coef, x.warnings, x.lo, x.hi, x.buf, x.meas
    # goal error: position, and the rotation vector of goal * conj(q_obj) (mju_quat2Vel's wrap)
    for i in range(3):
        meas[MEAS_DP + i] = goal_pos[i] - qpos[obj + i]
    quat_error_into(goal_quat, 0, qpos, obj + 3, meas, MEAS_DR)
    meas[MEAS_FORCE_L] = _norm3(f, 0)
    meas[MEAS_FORCE_R] = _norm3(f, 6)
    meas[MEAS_TORQUE_L] = _norm3(f, 3)
    meas[MEAS_TORQUE_R] = _norm3(f, 9)
    # internal force 0.5 (w_r - w_l) . u / |u| with w = -f on the object, u from left to right
    u = np.empty(3)
    for i in range(3):
        u[i] = p_r[i] - p_l[i]
    dist = _norm3(u, 0)
    acc = 0.0
    for i in range(3):
        acc += (f[i] - f[6 + i]) * u[i]
    meas[MEAS_F_INT] = 0.5 * acc / dist if dist > 0.0 else 0.0
    if both_ok:  # grasp error: R_l^T (p_r - p_l) and R_l^T R_r against their values at reset
        e = 0.0
        for j in range(3):
            acc = -rel0_p[j]
            for i in range(3):
                acc += R_l[i, j] * u[i]
            e += acc * acc
        meas[MEAS_GRASP_POS] = math.sqrt(e)
        tr = 0.0  # trace(rel0_R^T R_l^T R_r)
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += R_l[k, i] * R_r[k, j]
                tr += rel0_R[i, j] * acc
        meas[MEAS_GRASP_ROT] = math.acos(min(1.0, max(-1.0, 0.5 * (tr - 1.0))))
    else:
        meas[MEAS_GRASP_POS] = 0.0
        meas[MEAS_GRASP_ROT] = 0.0
    meas[MEAS_POS_ERR] = _norm3(meas, MEAS_DP)
    meas[MEAS_ROT_ERR] = _norm3(meas, MEAS_DR)
    # observation (the table in DualArmCarryEnv's docstring)
    finite = True
    for i in range(12):
        buf[OBS_Q + i] = qpos[i]
        buf[OBS_QD + i] = qvel[i]
    for i in range(7):
        buf[OBS_OBJECT + i] = qpos[obj + i]
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            finite = False
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            finite = False
    for i in range(MEAS_OBSERVED):
        buf[OBS_MEAS + i] = meas[i]
    buf[OBS_ELAPSED] = frac
    for i in range(command.shape[0]):
        buf[OBS_COMMAND + i] = command[i]
    for i in range(buf.shape[0]):
        obs[i] = min(max(buf[i], lo[i]), hi[i])
    # smoothness: joint jerk by third differences of the history, and the action change
    for i in range(12):
        q_hist[slot, i] = qpos[i]
    jsq = 0.0
    for i in range(12):
        acc = 0.0
        for j in range(4):
            acc += jerk_coef[slot, j] * q_hist[j, i]
        jsq += acc * acc
    meas[MEAS_JERK_SQ] = jsq
    dsq = 0.0
    for i in range(action.shape[0]):
        d = action[i] - prev_action[i]
        dsq += d * d
    meas[MEAS_ACTION_RATE] = dsq
    n_warn = 0
    for i in range(warnings.shape[0]):
        n_warn += warnings[i]
    return finite, n_warn
