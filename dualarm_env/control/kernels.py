"""Compiled per-step kernels of the action projection (the carry task's measurements are in
:mod:`dualarm_env.envs.carry.measure`, compiled the same way with :func:`jit`).

At 6x6 size a numpy call costs more than its arithmetic, and ``env.step`` is called millions of
times, so the step's numerics run here as numba-compiled loops (``cache=True``: compiled once per
machine, into ``__pycache__``). Each kernel computes exactly what the numpy reference of the same
quantity computes (:mod:`dualarm_env.control.projection` for the projection; the env's public
``grasp_wrenches``, ``internal_force``, ``grasp_error`` for the measurements); the tests hold the
two to 1e-9. Without numba these functions run as plain Python: correct, but slow.

(Two functions over 80 lines on purpose: compiled loops, fenced by the complete
numpy reference in :mod:`dualarm_env.control.projection` and the tests that hold the two together.)

Conventions: Jacobians are world frame, rows (v, w), linear rows at the tool point; rotation
matrices are row-major 3x3; quaternions are (w, x, y, z), MuJoCo's order.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from dualarm_env.control import projection as P

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the package importable
    HAVE_NUMBA = False


def jit(f):
    """``numba.njit``, caching compiled code on disk where numba finds a writable cache
    directory (next to this file, else the user's cache; ``NUMBA_CACHE_DIR`` overrides both)."""
    if not HAVE_NUMBA:  # pragma: no cover
        return f
    try:
        return numba.njit(cache=True, nogil=True)(f)
    except RuntimeError:  # no writable cache location: compile in every process instead
        return numba.njit(nogil=True)(f)


__all__ = [
    "KERNEL_MASTER",
    "KERNEL_OBJECT",
    "KERNEL_PROJECTED",
    "KERNEL_FREE",
    "RateInputs",
    "rate_inputs",
    "project",
    "projection_parameters",
    "HAVE_NUMBA",
    "jacobi_svd",
    "joint_rates",
    "advance_reference",
    "clip_action",
    "jit",
]

# The branches of joint_rates, one per action mode; the registry
# (:data:`dualarm_env.control.modes.ACTION_MODES`) maps each mode's name to its branch. Never
# renumber one: numba's on-disk cache does not see a changed constant, only a changed file.
KERNEL_MASTER = 0
KERNEL_OBJECT = 1
KERNEL_PROJECTED = 2
KERNEL_FREE = 3

# joint_rates' parameter vector ``prm``, by name (see projection_parameters).
PRM_MAX_JOINT_SPEED = 0
PRM_MAX_OBJECT_SPEED = 1
PRM_MAX_OBJECT_ANGULAR_SPEED = 2
PRM_CLOSURE_GAIN = 3
PRM_INV_DT = 4
PRM_PINV_EPS = 5
PRM_PINV_LAMBDA_MAX = 6
PRM_RESIDUAL_LINEAR = 7
PRM_RESIDUAL_ANGULAR = 8
PRM_PROJECTION_DAMPING = 9
PRM_SIZE = 10


def projection_parameters(
    max_joint_speed: float, max_object_speed: float, max_object_angular_speed: float, closure_gain: float, dt: float
) -> np.ndarray:
    """The ``prm`` vector of :func:`joint_rates`; the constants are :mod:`dualarm_env.control.projection`'s."""
    prm = np.empty(PRM_SIZE)
    prm[PRM_MAX_JOINT_SPEED] = max_joint_speed
    prm[PRM_MAX_OBJECT_SPEED] = max_object_speed
    prm[PRM_MAX_OBJECT_ANGULAR_SPEED] = max_object_angular_speed
    prm[PRM_CLOSURE_GAIN] = closure_gain
    prm[PRM_INV_DT] = 1.0 / dt
    prm[PRM_PINV_EPS] = P.PINV_EPS
    prm[PRM_PINV_LAMBDA_MAX] = P.PINV_LAMBDA_MAX
    prm[PRM_RESIDUAL_LINEAR] = P.RESIDUAL_LINEAR
    prm[PRM_RESIDUAL_ANGULAR] = P.RESIDUAL_ANGULAR
    prm[PRM_PROJECTION_DAMPING] = P.PROJECTION_DAMPING
    return prm


class RateInputs(NamedTuple):
    """What :func:`joint_rates` reads besides the action, by name (a numba-typed NamedTuple).

    The env builds one at construction from its own buffers (views into the scratch MuJoCo data
    and its Jacobian array, which ``_ref_kinematics`` rewrites in place each step), so a step
    passes it without allocating; :func:`rate_inputs` builds one from a
    :class:`~dualarm_env.control.projection.ProjectionInputs`. Frames and units: the module docstring.
    """

    mode: int  # the kernel branch, KERNEL_* (the registry's ActionMode.kernel_id)
    J_l: np.ndarray  # (6, 6) left tool Jacobian at q_ref
    J_r: np.ndarray  # (6, 6) right tool Jacobian at q_ref
    GJ_l: np.ndarray  # (6, 6) the left chain's Jacobian at the right tool point, G(r) J_l (unused in free mode)
    p_l: np.ndarray  # (3,) left tool point at q_ref [m]
    R_l: np.ndarray  # (3, 3) left tool orientation at q_ref
    p_r: np.ndarray  # (3,) right tool point at q_ref [m]
    R_r: np.ndarray  # (3, 3)
    l_R_r: np.ndarray  # (3, 3) right grasp frame in the left one
    l_p_r: np.ndarray  # (3,) [m]
    l_p_obj: np.ndarray  # (3,) object origin in the left grasp frame [m]
    q_ref: np.ndarray  # (12,) joint reference [rad]
    q_lo: np.ndarray  # (12,) joint lower limits [rad]
    q_hi: np.ndarray  # (12,) joint upper limits [rad]
    prm: np.ndarray  # (PRM_SIZE,) projection_parameters, named PRM_*


def rate_inputs(inp: P.ProjectionInputs) -> RateInputs:
    """The :class:`RateInputs` of a :class:`~dualarm_env.control.projection.ProjectionInputs` (contiguous copies)."""
    from dualarm_env.control.modes import ACTION_MODES  # the registry imports this module

    c = np.ascontiguousarray
    prm = projection_parameters(
        inp.max_joint_speed, inp.max_object_speed, inp.max_object_angular_speed, inp.closure_gain, inp.dt
    )
    arrays = {name: c(getattr(inp, name)) for name in RateInputs._fields[1:-1]}
    return RateInputs(mode=ACTION_MODES[inp.mode].kernel_id, prm=prm, **arrays)


def project(inp: P.ProjectionInputs) -> tuple[np.ndarray, float, float, float]:
    """:func:`joint_rates` on a :class:`~dualarm_env.control.projection.ProjectionInputs`:
    ``(qd (12,) [rad/s], scale, cond_left, cond_right)``, what the env's step computes."""
    qd = np.empty(12)
    scale, cond_l, cond_r = joint_rates(rate_inputs(inp), np.ascontiguousarray(inp.action, dtype=float), qd)
    return qd, scale, cond_l, cond_r


@jit
def jacobi_svd(A, W, S, V):
    """One-sided Jacobi SVD of a square ``A`` (n, n): ``A V = W`` with orthogonal columns.

    Writes ``V`` (orthogonal), ``W = A V`` (column j has norm ``S[j]``, not normalised) and the
    singular values ``S`` (unsorted). Returns the number of sweeps. One-sided Jacobi (Hestenes)
    orthogonalises the columns pair by pair until every pair's cosine is below 1e-15; for a 6x6
    Jacobian that takes 5-7 sweeps, with small singular values accurate to ~1e-16 sigma_max.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            W[i, j] = A[i, j]
            V[i, j] = 1.0 if i == j else 0.0
    sweeps = 0
    for sweeps in range(1, 41):  # noqa: B007 (returned: the sweeps used)
        worst = 0.0
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for k in range(n):
                    alpha += W[k, p] * W[k, p]
                    beta += W[k, q] * W[k, q]
                    gamma += W[k, p] * W[k, q]
                if gamma == 0.0:
                    continue
                cos = abs(gamma) / math.sqrt(alpha * beta)
                if cos <= 1e-15:
                    continue
                if cos > worst:
                    worst = cos
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for k in range(n):
                    wp = W[k, p]
                    wq = W[k, q]
                    W[k, p] = c * wp - s * wq
                    W[k, q] = s * wp + c * wq
                    vp = V[k, p]
                    vq = V[k, q]
                    V[k, p] = c * vp - s * vq
                    V[k, q] = s * vp + c * vq
        if worst <= 1e-15:
            break
    for j in range(n):
        acc = 0.0
        for k in range(n):
            acc += W[k, j] * W[k, j]
        S[j] = math.sqrt(acc)
    return sweeps


@jit
def _damping(S, eps, lam_max):
    """(lam^2, sigma_min, sigma_max) of the singular-value filter (projection.damped_pinv_info)."""
    smin = S[0]
    smax = S[0]
    for j in range(1, S.shape[0]):
        if S[j] < smin:
            smin = S[j]
        if S[j] > smax:
            smax = S[j]
    lam2 = (1.0 - (smin / eps) ** 2) * lam_max * lam_max if smin < eps else 0.0
    return lam2, smin, smax


@jit
def _cond(smin, smax):
    return smax / smin if smin > 0.0 else np.inf


@jit
def _pinv_apply(W, S, V, lam2, y, out, off):
    """``out[off:off+6] = J^+ y`` with the filtered inverse ``sum_j v_j s_j/(s_j^2+lam2) u_j^T``.

    With ``W = J V`` (columns ``s_j u_j``) that is ``V diag(1/(s^2 + lam2)) W^T y``: no
    normalisation, so an exactly singular column contributes 0 when ``lam2 > 0``.
    """
    n = S.shape[0]
    c = np.empty(n)
    for j in range(n):
        acc = 0.0
        for k in range(n):
            acc += W[k, j] * y[k]
        c[j] = acc / (S[j] * S[j] + lam2)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += V[i, j] * c[j]
        out[off + i] = acc


@jit
def _closure_twist(p_l, R_l, p_r, R_r, l_R_r, l_p_r, gain, out):
    """``out = gain * e``: the right hand's pose error [m, rad] (world) against where the grasp
    puts it, ``p_des = p_l + R_l l_p_r``, ``R_des = R_l l_R_r``; rotation as the rotation vector of
    ``R_des R_r^T`` (exact below pi; the closure error is a fraction of a degree)."""
    for i in range(3):
        acc = p_l[i] - p_r[i]
        for k in range(3):
            acc += R_l[i, k] * l_p_r[k]
        out[i] = gain * acc
    Rd = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += R_l[i, k] * l_R_r[k, j]
            Rd[i, j] = acc
    M = np.empty((3, 3))  # R_des R_r^T
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Rd[i, k] * R_r[j, k]
            M[i, j] = acc
    vx = 0.5 * (M[2, 1] - M[1, 2])
    vy = 0.5 * (M[0, 2] - M[2, 0])
    vz = 0.5 * (M[1, 0] - M[0, 1])
    sin = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos = 0.5 * (M[0, 0] + M[1, 1] + M[2, 2] - 1.0)
    k = gain * math.atan2(sin, cos) / sin if sin > 1e-300 else gain
    out[3] = k * vx
    out[4] = k * vy
    out[5] = k * vz


@jit
def _transfer(twist, r, out):
    """``out = G(r) twist``: v + w x r, w (the twist's reference point moved by ``r``)."""
    vx, vy, vz, wx, wy, wz = twist[0], twist[1], twist[2], twist[3], twist[4], twist[5]
    out[0] = vx + wy * r[2] - wz * r[1]
    out[1] = vy + wz * r[0] - wx * r[2]
    out[2] = vz + wx * r[1] - wy * r[0]
    out[3] = wx
    out[4] = wy
    out[5] = wz


@jit
def _cholesky_solve(M, b, out):
    """Solve ``M out = b`` for a symmetric positive-definite (n, n) ``M`` (in place on a copy)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    y = np.empty(n)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


@jit
def joint_rates(x, a, qd):
    """Both arms' joint rates ``qd`` (12,) [rad/s] from the action ``a``: the projection.

    ``x``: the :class:`RateInputs` (the mode's branch ``x.mode``, the Jacobians, poses and limits
    at the joint reference, the parameters ``x.prm``). Returns ``(scale, cond_left, cond_right)``. Same arithmetic as
    :func:`dualarm_env.control.projection.master_slave` / ``object_twist`` /
    ``project_joint_velocities``, then ``residual_scale`` (only when damping was applied) and
    ``feasible_scale``.
    """
    mode, prm, q_ref, q_lo, q_hi = x.mode, x.prm, x.q_ref, x.q_lo, x.q_hi
    J_l, J_r, GJ_l = x.J_l, x.J_r, x.GJ_l
    p_l, R_l, p_r, R_r, l_R_r, l_p_r, l_p_obj = x.p_l, x.R_l, x.p_r, x.R_r, x.l_R_r, x.l_p_r, x.l_p_obj
    v, v_obj, w_obj = prm[PRM_MAX_JOINT_SPEED], prm[PRM_MAX_OBJECT_SPEED], prm[PRM_MAX_OBJECT_ANGULAR_SPEED]
    gain, inv_dt = prm[PRM_CLOSURE_GAIN], prm[PRM_INV_DT]
    eps, lam_max, delta = prm[PRM_PINV_EPS], prm[PRM_PINV_LAMBDA_MAX], prm[PRM_PROJECTION_DAMPING]
    res_lin, res_ang = prm[PRM_RESIDUAL_LINEAR], prm[PRM_RESIDUAL_ANGULAR]
    lo = np.empty(12)
    hi = np.empty(12)
    for i in range(12):
        lo[i] = min(max((q_lo[i] - q_ref[i]) * inv_dt, -v), v)
        hi[i] = min(max((q_hi[i] - q_ref[i]) * inv_dt, -v), v)
    Wl = np.empty((6, 6))
    Vl = np.empty((6, 6))
    Sl = np.empty(6)
    Wr = np.empty((6, 6))
    Vr = np.empty((6, 6))
    Sr = np.empty(6)
    jacobi_svd(J_l, Wl, Sl, Vl)
    jacobi_svd(J_r, Wr, Sr, Vr)
    lam2_l, smin_l, smax_l = _damping(Sl, eps, lam_max)
    lam2_r, smin_r, smax_r = _damping(Sr, eps, lam_max)
    cond_l = _cond(smin_l, smax_l)
    cond_r = _cond(smin_r, smax_r)
    if mode == KERNEL_FREE:  # free: per-joint clip, no projection
        for i in range(12):
            qd[i] = min(max(v * a[i], lo[i]), hi[i])
        return 1.0, cond_l, cond_r

    fb = np.empty(6)
    _closure_twist(p_l, R_l, p_r, R_r, l_R_r, l_p_r, gain, fb)
    u_ff = np.zeros(12)
    u_fb = np.zeros(12)
    damped = False
    y = np.empty(6)
    if mode == KERNEL_MASTER:  # master: J_r qd_r = G(r) J_l qd_l + k e
        for i in range(6):
            u_ff[i] = v * a[i]
        for i in range(6):
            acc = 0.0
            for j in range(6):
                acc += GJ_l[i, j] * u_ff[j]
            y[i] = acc
        _pinv_apply(Wr, Sr, Vr, lam2_r, y, u_ff, 6)
        _pinv_apply(Wr, Sr, Vr, lam2_r, fb, u_fb, 6)
        damped = lam2_r > 0.0
    elif mode == KERNEL_OBJECT:  # object twist: each hand J qd = G(r_hand) twist, right + k e
        twist = np.empty(6)
        for i in range(3):
            twist[i] = v_obj * a[i]
            twist[3 + i] = w_obj * a[3 + i]
        p_o = np.empty(3)
        r = np.empty(3)
        for i in range(3):
            acc = p_l[i]
            for k in range(3):
                acc += R_l[i, k] * l_p_obj[k]
            p_o[i] = acc
        for i in range(3):
            r[i] = p_l[i] - p_o[i]
        _transfer(twist, r, y)
        _pinv_apply(Wl, Sl, Vl, lam2_l, y, u_ff, 0)
        for i in range(3):
            r[i] = p_r[i] - p_o[i]
        _transfer(twist, r, y)
        _pinv_apply(Wr, Sr, Vr, lam2_r, y, u_ff, 6)
        _pinv_apply(Wr, Sr, Vr, lam2_r, fb, u_fb, 6)
        damped = lam2_l > 0.0 or lam2_r > 0.0
    elif mode == KERNEL_PROJECTED:  # u* = u - A^T (A A^T + d^2 I)^-1 (A u - b), A = [G J_l, -J_r], b = -k e
        A = np.empty((6, 12))
        for i in range(6):
            for j in range(6):
                A[i, j] = GJ_l[i, j]
                A[i, 6 + j] = -J_r[i, j]
        AAt = np.empty((6, 6))
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for k in range(12):
                    acc += A[i, k] * A[j, k]
                AAt[i, j] = acc + (delta * delta if i == j else 0.0)
        u = np.empty(12)
        for i in range(12):
            u[i] = v * a[i]
        Au = np.empty(6)
        for i in range(6):
            acc = 0.0
            for k in range(12):
                acc += A[i, k] * u[k]
            Au[i] = acc
        z = np.empty(6)
        _cholesky_solve(AAt, Au, z)
        zb = np.empty(6)
        _cholesky_solve(AAt, fb, zb)
        for k in range(12):
            acc = 0.0
            acc_b = 0.0
            for i in range(6):
                acc += A[i, k] * z[i]
                acc_b += A[i, k] * zb[i]
            u_ff[k] = u[k] - acc
            u_fb[k] = -acc_b

    # Near a singularity the damped inverse cannot follow exactly: bound the relative twist of
    # the hands the feed-forward part leaves (projection.constraint_residual / residual_scale).
    s = 1.0
    if damped:
        lin = 0.0
        ang = 0.0
        for i in range(6):
            acc = 0.0
            for j in range(6):
                acc += GJ_l[i, j] * u_ff[j] - J_r[i, j] * u_ff[6 + j]
            if i < 3:
                lin += acc * acc
            else:
                ang += acc * acc
        lin = math.sqrt(lin)
        ang = math.sqrt(ang)
        if lin > res_lin:
            s = res_lin / lin
        if ang > res_ang:
            s = min(s, res_ang / ang)

    # feasible_scale: the largest s keeping lo <= s u_ff + clip(u_fb) <= hi
    for i in range(12):
        b = min(max(u_fb[i], lo[i]), hi[i])
        u_fb[i] = b
        f = u_ff[i]
        if f > 1e-12:
            ratio = (hi[i] - b) / f
        elif f < -1e-12:
            ratio = (lo[i] - b) / f
        else:
            continue
        if ratio < s:
            s = ratio
    s = max(s, 0.0)
    for i in range(12):
        qd[i] = s * u_ff[i] + u_fb[i]
    return s, cond_l, cond_r


@jit
def advance_reference(q_ref, qd, dt, ff, ctrl_lo, ctrl_hi, ctrl):
    """``q_ref += qd dt``; servo targets ``ctrl = clip(q_ref + ff qd)`` (velocity feed-forward)."""
    for i in range(q_ref.shape[0]):
        q_ref[i] += qd[i] * dt
        ctrl[i] = min(max(q_ref[i] + ff[i] * qd[i], ctrl_lo[i]), ctrl_hi[i])


@jit
def clip_action(a, out):
    """``out = clip(a, -1, 1)``; returns whether every entry of ``a`` is finite."""
    finite = True
    for i in range(a.shape[0]):
        x = a[i]
        if not math.isfinite(x):
            finite = False
        out[i] = min(max(x, -1.0), 1.0)
    return finite
