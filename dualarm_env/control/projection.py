"""The closed-chain (master-slave) constraint as a projection of joint-velocity commands.

Two hands rigidly holding one object must move with the same rigid-body twist (the paper's
eqs. 9-11). With the geometric Jacobians ``J_l``, ``J_r`` (world frame, rows (v, w), the linear
rows at each tool point) and ``r = p_r - p_l`` the vector from the left to the right tool point,
the right hand's twist implied by the left hand's is ``G(r) J_l qd_l`` with

    G(r) = [[I, -[r]x],
            [0,  I   ]]        (v_r = v_l + w_l x r,  w_r = w_l)

so the constraint on the stacked joint rates ``u = (qd_l, qd_r)`` is ``A u = b`` with
``A = [G J_l, -J_r]`` (6 x 12) and ``b = -k e`` a closure feedback on the grasp error ``e`` (the
right hand's pose error against where the grasp puts it; a zero ``k`` gives the pure constraint).

Every function returns the command split as ``u = s * u_ff + u_fb``: the feed-forward part
``u_ff`` is linear in the agent's action, ``u_fb`` is the feedback. :func:`feasible_scale` then
picks the largest ``s`` in [0, 1] that keeps every joint within its rate and position bounds,
so an infeasible command is slowed down as a whole and the constraint still holds: one arm is
never clipped alone.

``DualArmCarry-v0`` runs this arithmetic compiled, in :mod:`dualarm_env.control.kernels` (numpy calls
cost more than their arithmetic at 6x6 size); this module is the readable numpy reference that
the tests hold the kernels to.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "ProjectionInputs",
    "joint_rates",
    "rates_master",
    "rates_object",
    "rates_projected",
    "rates_free",
    "closure_twist",
    "RESIDUAL_LINEAR",
    "RESIDUAL_ANGULAR",
    "PINV_EPS",
    "PINV_LAMBDA_MAX",
    "PROJECTION_DAMPING",
    "twist_transfer",
    "condition_number",
    "damped_pinv",
    "damped_pinv_info",
    "master_slave",
    "object_twist",
    "project_joint_velocities",
    "constraint_residual",
    "residual_scale",
    "feasible_scale",
]


PINV_EPS = 0.02  # singular value below which the pseudo-inverse is damped
PINV_LAMBDA_MAX = 0.05  # damping at a singularity
PROJECTION_DAMPING = 1e-3  # regularisation of A A^T in project_joint_velocities
# Largest relative twist of the hands the feed-forward command may leave near a singularity.
RESIDUAL_LINEAR = 0.002  # [m/s]
RESIDUAL_ANGULAR = 0.02  # [rad/s]


def twist_transfer(r) -> np.ndarray:
    """(6, 6) matrix ``G`` moving a twist's reference point by ``r`` [m] (rows (v, w))."""
    G = np.eye(6)
    G[0, 4], G[0, 5] = r[2], -r[1]
    G[1, 3], G[1, 5] = -r[2], r[0]
    G[2, 3], G[2, 4] = r[1], -r[0]
    return G


def condition_number(J) -> float:
    """``sigma_max / sigma_min`` of ``J`` (``inf`` at a singularity)."""
    S = np.linalg.svd(J, compute_uv=False)
    return float(S[0] / S[-1]) if S[-1] > 0 else float("inf")


def damped_pinv(J, eps: float = PINV_EPS, lam_max: float = PINV_LAMBDA_MAX) -> tuple[np.ndarray, float]:
    """Damped pseudo-inverse of a square or wide Jacobian, and its condition number.

    See :func:`damped_pinv_info`, which also says whether damping was applied.
    """
    J_pinv, cond, _ = damped_pinv_info(J, eps, lam_max)
    return J_pinv, cond


def damped_pinv_info(J, eps: float = PINV_EPS, lam_max: float = PINV_LAMBDA_MAX) -> tuple[np.ndarray, float, bool]:
    """``(J_pinv, cond, damped)``: the damped pseudo-inverse, ``sigma_max / sigma_min`` and
    whether ``sigma_min < eps`` (else ``J_pinv`` is the exact inverse).

    Singular-value filtering (Maciejewski and Klein): each singular value ``sigma`` is inverted as
    ``sigma / (sigma^2 + lam^2)`` with ``lam^2 = (1 - (sigma_min / eps)^2) lam_max^2`` when
    ``sigma_min < eps`` and 0 otherwise, so far from singularities this is the exact inverse.

    Returns ``(J_pinv, cond)``, ``cond = sigma_max / sigma_min`` (``inf`` at a singularity).
    """
    U, S, Vt = np.linalg.svd(J)
    smin = S[-1]
    lam2 = (1.0 - (smin / eps) ** 2) * lam_max**2 if smin < eps else 0.0
    inv = S / (S * S + lam2)
    cond = S[0] / smin if smin > 0 else np.inf
    return (Vt.T * inv) @ U.T, float(cond), bool(lam2 > 0.0)


def master_slave(qd_l, J_l, J_r_pinv, r, fb_twist) -> tuple[np.ndarray, np.ndarray]:
    """Slave rates from the master's (the paper's velocity constraint, with feedback).

    Args:
        qd_l: (6,) master joint rates [rad/s].
        J_l: (6, 6) master Jacobian (world); J_r_pinv: (6, 6) damped inverse of the slave's.
        r: (3,) left-to-right tool point vector [m].
        fb_twist: (6,) closure feedback twist for the slave [m/s, rad/s].

    Returns ``(u_ff, u_fb)``, each (12,): ``u_ff = (qd_l, J_r^+ G J_l qd_l)``,
    ``u_fb = (0, J_r^+ fb_twist)``.
    """
    u_ff = np.empty(12)
    u_ff[:6] = qd_l
    u_ff[6:] = J_r_pinv @ (twist_transfer(r) @ (J_l @ qd_l))
    u_fb = np.zeros(12)
    u_fb[6:] = J_r_pinv @ fb_twist
    return u_ff, u_fb


def object_twist(twist, J_l_pinv, J_r_pinv, r_l, r_r, fb_twist) -> tuple[np.ndarray, np.ndarray]:
    """Both arms' rates for an object twist (cooperative task space).

    Args:
        twist: (6,) object twist (v of the object origin [m/s], w [rad/s]), world frame.
        J_l_pinv, J_r_pinv: (6, 6) damped inverses of the two Jacobians.
        r_l, r_r: (3,) vectors from the object origin to the left / right tool point [m].
        fb_twist: (6,) closure feedback twist for the right hand.
    """
    u_ff = np.empty(12)
    u_ff[:6] = J_l_pinv @ (twist_transfer(r_l) @ twist)
    u_ff[6:] = J_r_pinv @ (twist_transfer(r_r) @ twist)
    u_fb = np.zeros(12)
    u_fb[6:] = J_r_pinv @ fb_twist
    return u_ff, u_fb


def project_joint_velocities(
    u, J_l, J_r, r, fb_twist, damping: float = PROJECTION_DAMPING
) -> tuple[np.ndarray, np.ndarray]:
    """Closest constraint-satisfying rates to ``u`` (12,) in the Euclidean joint-rate metric.

    Minimises ``|u* - u|^2`` subject to ``A u* = b`` (``A = [G J_l, -J_r]``, ``b = -fb_twist``),
    i.e. ``u* = u - A^T (A A^T + damping^2 I)^-1 (A u - b)``: each joint rate [rad/s] counts
    alike, both arms alike. Returns ``(u_ff, u_fb)`` with ``u_ff = P u`` (the null-space
    projection) and ``u_fb = A^T (A A^T + damping^2 I)^-1 b``.
    """
    A = np.empty((6, 12))
    A[:, :6] = twist_transfer(r) @ J_l
    A[:, 6:] = -J_r
    AAt = A @ A.T
    AAt[np.diag_indices(6)] += damping**2
    W = np.linalg.solve(AAt, A)  # (6, 12) = (A A^T)^-1 A
    u_ff = u - A.T @ (W @ u)
    u_fb = -(W.T @ fb_twist)
    return u_ff, u_fb


def constraint_residual(u, J_l, J_r, r) -> np.ndarray:
    """Relative twist ``G(r) J_l qd_l - J_r qd_r`` (6,) [m/s, rad/s] of rates ``u`` (12,).

    Zero when the two hands move as one rigid body; the damped inverse leaves a residual near
    a singularity of the slave, which :func:`residual_scale` bounds.
    """
    return twist_transfer(r) @ (J_l @ u[:6]) - J_r @ u[6:]


def residual_scale(residual_ff, max_linear: float, max_angular: float) -> float:
    """Largest ``s`` in [0, 1] with ``|s * residual_ff|`` within the linear [m/s] and angular
    [rad/s] bounds: near a singularity the whole command slows down instead of tearing the grasp.
    """
    lin = float(np.linalg.norm(residual_ff[:3]))
    ang = float(np.linalg.norm(residual_ff[3:]))
    s = 1.0
    if lin > max_linear:
        s = max_linear / lin
    if ang > max_angular:
        s = min(s, max_angular / ang)
    return s


def feasible_scale(u_ff, u_fb, lo, hi, s_max: float = 1.0) -> tuple[float, np.ndarray]:
    """Largest ``s`` in [0, s_max] with ``lo <= s u_ff + u_fb <= hi`` elementwise; and the command.

    ``lo``/``hi`` (12,) are the per-joint rate bounds [rad/s] that combine the speed limit and
    the distance to the joint limits (``lo <= 0 <= hi``). If the feedback alone violates a bound
    it is clipped to it first, so the returned command always lies within the bounds.
    """
    # The feedback is a small correction; if it alone leaves the box it is clipped.
    u_fb = np.clip(u_fb, lo, hi)
    s = float(s_max)
    up = u_ff > 1e-12
    dn = u_ff < -1e-12
    if up.any():
        s = min(s, float(np.min((hi[up] - u_fb[up]) / u_ff[up])))
    if dn.any():
        s = min(s, float(np.min((lo[dn] - u_fb[dn]) / u_ff[dn])))
    s = max(s, 0.0)
    return s, s * u_ff + u_fb


@dataclass(frozen=True)
class ProjectionInputs:
    """Everything one step's projection reads, at the joint reference ``q_ref``.

    Built by ``DualArmCarryEnv.projection_inputs(action)``; consumed by :func:`joint_rates`
    (this module's numpy pipeline) and by :func:`dualarm_env.control.kernels.project` (the compiled one
    the env runs), so the two can be compared on the same input.
    """

    mode: str  # a name in the registry, dualarm_env.control.modes.ACTION_MODES
    action: np.ndarray  # (6,) or (12,) the command in [-1, 1]
    q_ref: np.ndarray  # (12,) joint reference [rad]
    q_lo: np.ndarray  # (12,) joint lower limits [rad]
    q_hi: np.ndarray  # (12,) joint upper limits [rad]
    J_l: np.ndarray  # (6, 6) left tool Jacobian at q_ref (world, rows (v, w))
    J_r: np.ndarray  # (6, 6) right tool Jacobian at q_ref
    GJ_l: np.ndarray  # (6, 6) the left chain's Jacobian at the right tool point (the kernel's G(r) J_l)
    p_l: np.ndarray  # (3,) left tool point at q_ref [m]
    R_l: np.ndarray  # (3, 3) left tool orientation
    p_r: np.ndarray  # (3,) right tool point [m]
    R_r: np.ndarray  # (3, 3)
    l_R_r: np.ndarray  # (3, 3) right grasp frame in the left one (the grasp)
    l_p_r: np.ndarray  # (3,) [m]
    l_p_obj: np.ndarray  # (3,) object origin in the left grasp frame [m]
    dt: float  # control period [s]
    max_joint_speed: float  # [rad/s] at action 1
    max_object_speed: float  # [m/s] at action 1, "object" mode
    max_object_angular_speed: float  # [rad/s] at action 1, "object" mode
    closure_gain: float  # k [1/s]


def closure_twist(inp: ProjectionInputs) -> np.ndarray:
    """``k e`` (6,): the right hand's pose error against where the grasp puts it, times the gain.

    Position: ``p_l + R_l l_p_r - p_r``; rotation: the rotation vector of ``R_l l_R_r R_r^T``
    (through MuJoCo's ``mju_mat2Quat`` and ``mju_quat2Vel``).
    """
    q, rv = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q, (inp.R_l @ inp.l_R_r @ inp.R_r.T).ravel())
    mujoco.mju_quat2Vel(rv, q, 1.0)
    return inp.closure_gain * np.concatenate([inp.p_l + inp.R_l @ inp.l_p_r - inp.p_r, rv])


# Each mode's reference: ``(u_ff (12,), u_fb (12,), damped)`` of the command ``s u_ff + u_fb``
# from the action ``a`` (float array); the mode's ActionMode.reference in the registry.
def rates_master(inp: ProjectionInputs, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Master rates ``v a``, the slave's through the damped inverse (:func:`master_slave`)."""
    J_r_pinv, _, damped = damped_pinv_info(inp.J_r)
    u_ff, u_fb = master_slave(inp.max_joint_speed * a, inp.J_l, J_r_pinv, inp.p_r - inp.p_l, closure_twist(inp))
    return u_ff, u_fb, damped


def rates_object(inp: ProjectionInputs, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """The object twist ``(max_object_speed a[:3], max_object_angular_speed a[3:])`` (:func:`object_twist`)."""
    J_l_pinv, _, damped_l = damped_pinv_info(inp.J_l)
    J_r_pinv, _, damped_r = damped_pinv_info(inp.J_r)
    twist = np.concatenate([inp.max_object_speed * a[:3], inp.max_object_angular_speed * a[3:]])
    p_o = inp.p_l + inp.R_l @ inp.l_p_obj
    u_ff, u_fb = object_twist(twist, J_l_pinv, J_r_pinv, inp.p_l - p_o, inp.p_r - p_o, closure_twist(inp))
    return u_ff, u_fb, damped_r or damped_l


def rates_projected(inp: ProjectionInputs, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Both arms' rates ``v a`` projected onto the constraint (:func:`project_joint_velocities`; no inverse, never damped)."""
    r = inp.p_r - inp.p_l
    u_ff, u_fb = project_joint_velocities(inp.max_joint_speed * a, inp.J_l, inp.J_r, r, closure_twist(inp))
    return u_ff, u_fb, False


def rates_free(inp: ProjectionInputs, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Both arms' rates ``v a`` unconstrained: all feedback-like, so :func:`feasible_scale` clips them per joint."""
    return np.zeros(12), inp.max_joint_speed * a, False


def joint_rates(inp: ProjectionInputs) -> tuple[np.ndarray, float, float, float, bool]:
    """The whole projection of one step, in numpy: ``(qd (12,) [rad/s], scale, cond_l, cond_r, damped)``.

    Per-joint rate bounds from the speed limit and the distance to the joint limits; the mode's
    feed-forward and feedback parts (its registered reference, ``rates_<mode>``); near a
    singularity (damped inverse) the residual bound; then the largest feasible scale. The twist
    transfer is ``twist_transfer(r) @ J_l`` here, not the kernel's point Jacobian ``GJ_l``, and
    the SVDs are numpy's.
    """
    from dualarm_env.control.modes import ACTION_MODES  # the registry imports this module

    mode = ACTION_MODES.get(inp.mode)
    if mode is None:
        names = list(ACTION_MODES)
        raise ValueError(f"mode {inp.mode!r} is invalid: expected {', '.join(names[:-1])} or {names[-1]}")
    v = inp.max_joint_speed
    lo = np.clip((inp.q_lo - inp.q_ref) / inp.dt, -v, v)
    hi = np.clip((inp.q_hi - inp.q_ref) / inp.dt, -v, v)
    cond_l, cond_r = condition_number(inp.J_l), condition_number(inp.J_r)
    u_ff, u_fb, damped = mode.reference(inp, np.asarray(inp.action, dtype=float))
    s_max = 1.0
    if damped:
        r = inp.p_r - inp.p_l
        s_max = residual_scale(constraint_residual(u_ff, inp.J_l, inp.J_r, r), RESIDUAL_LINEAR, RESIDUAL_ANGULAR)
    s, qd = feasible_scale(u_ff, u_fb, lo, hi, s_max)
    return qd, s, cond_l, cond_r, damped
