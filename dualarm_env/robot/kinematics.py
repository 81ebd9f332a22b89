"""Kinematics of the paper's dual-arm robot: standard D-H forward kinematics, geometric
Jacobian, damped-least-squares inverse kinematics and manipulability, in pure numpy.

Source: Z. Zhuang, X. Rao, L. Ge, Y. Yang, "Structure Design and Kinematic Analysis of Dual-arm
Robot", Table 1 (D-H parameters of the left arm) and the Robotics Toolbox listing in section 4.2.

Conventions
-----------
* Standard (distal) D-H: link ``i`` is ``Rot(z, theta_i) Trans(z, d_i) Trans(x, a_i) Rot(x, alpha_i)``;
  ``theta_i`` is the joint angle (no offset), ``d_i`` the offset along the previous z axis [m],
  ``a_i`` the link length along the new x axis [m], ``alpha_i`` the twist about the new x axis [rad].
* Frame 6 is the tool frame: its z axis is joint 6's axis and the 138 mm tool offset ``a_6`` runs
  along x6, so the tool points along x6.
* ``base_T_ee`` is the pose of the tool frame in the arm's base frame {L0} / {R0};
  ``world_T_base`` places the base frame on the torso; the world frame is x forward, y to the
  robot's left, z up.
* Jacobians are geometric, rows (v, w): linear velocity of the tool-frame origin [m/s] then
  angular velocity [rad/s], both expressed in the frame the function names.
* The right (slave) arm is the mirror image of the left (master) arm through the torso's sagittal
  plane (the x-z plane). With ``M = diag(1, -1, 1)``, mirroring negates every twist ``alpha`` and every
  joint angle: ``M @ base_T_ee_left(q) @ M == base_T_ee_right(-q)`` and
  ``world_T_base_right = M @ world_T_base_left @ M``. Both arms are built from the one table below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from dualarm_env.exceptions import IKNotConverged, InvalidInput

__all__ = [
    "DH_TABLE",
    "JOINT_LIMITS",
    "MIRROR",
    "DHArm",
    "IKResult",
    "LEFT_ARM",
    "RIGHT_ARM",
    "BASE_LAYOUT",
    "make_arms",
    "dh_transform",
    "fk",
    "fk_world",
    "jacobian",
    "jacobian_world",
    "ik",
    "manipulability",
    "pose_error",
    "rotation_angle",
    "check_q",
]

# Table 1 of the paper (left arm), standard D-H, converted to metres and radians.
#        d [m]   a [m]   alpha [deg]
DH_TABLE = np.array(
    [
        [0.085, 0.000, -90.0],  # link 1: d1 = 85 mm
        [0.000, 0.000, 90.0],  # link 2
        [0.145, 0.000, -90.0],  # link 3: d3 = 145 mm
        [0.000, 0.000, 90.0],  # link 4
        [0.100, 0.000, -90.0],  # link 5: d5 = 100 mm
        [0.000, 0.138, 0.0],  # link 6: a6 = 138 mm (the paper's "d6=138" in column a)
    ]
)
DH_TABLE.setflags(write=False)

# Joint ranges [rad]. The paper gives none; these are the ranges of a typical small 6R arm
# with roll joints (1, 3, 5) of +-170 deg, pitch joints (2, 4) of +-120 deg and an unlimited-ish
# wrist roll of +-180 deg. Symmetric, so the mirrored arm has the same ranges.
JOINT_LIMITS = np.deg2rad(
    np.array(
        [
            [-170.0, 170.0],
            [-120.0, 120.0],
            [-170.0, 170.0],
            [-120.0, 120.0],
            [-170.0, 170.0],
            [-180.0, 180.0],
        ]
    )
)
JOINT_LIMITS.setflags(write=False)

MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])  # reflection through the x-z (sagittal) plane, homogeneous
MIRROR.setflags(write=False)


@dataclass(frozen=True)
class DHArm:
    """One 6R arm: a D-H table plus where its base frame sits in the world.

    Attributes:
        name: ``"left"`` or ``"right"`` (also the MuJoCo name prefix).
        d: (6,) offsets along z_{i-1} [m].
        a: (6,) link lengths along x_i [m].
        alpha: (6,) twists about x_i [rad].
        q_min, q_max: (6,) joint limits [rad].
        world_T_base: (4, 4) pose of the arm's base frame {L0}/{R0} in the world frame.
    """

    name: str
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    world_T_base: np.ndarray
    _ca: np.ndarray = field(init=False, repr=False, compare=False)
    _sa: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for key in ("d", "a", "alpha", "q_min", "q_max", "world_T_base"):
            arr = np.array(getattr(self, key), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "_ca", np.cos(self.alpha))
        object.__setattr__(self, "_sa", np.sin(self.alpha))

    @property
    def n_joints(self) -> int:
        return 6

    @property
    def reach(self) -> float:
        """Upper bound on the distance from the base origin to the tool point [m]."""
        return float(np.sum(np.abs(self.d)) + np.sum(np.abs(self.a)))


def _base_pose(position, z_axis, x_axis) -> np.ndarray:
    """A (4, 4) pose with the given origin and z axis; x is ``x_axis`` made orthogonal to z."""
    z = np.asarray(z_axis, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_axis, float)
    x = x - z * (x @ z)
    x = x / np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, position
    return T


def make_arms(
    shoulder_y: float, shoulder_z: float, base_z_axis, base_x_axis, shoulder_x: float = 0.0
) -> tuple[DHArm, DHArm]:
    """Build the (left, right) arm pair from :data:`DH_TABLE` for a given torso layout.

    Args:
        shoulder_y: lateral offset of the left base origin from the sagittal plane [m] (> 0).
        shoulder_z: height of both base origins above the world origin [m].
        base_z_axis: direction of the left base frame's z axis (joint 1's axis) in the world.
        base_x_axis: direction (made orthogonal to z) of the left base frame's x axis.
        shoulder_x: forward offset of both base origins [m].

    The right arm is the left arm mirrored through the x-z plane (see module docstring).
    """
    world_T_left = _base_pose([shoulder_x, shoulder_y, shoulder_z], base_z_axis, base_x_axis)
    d, a, alpha = DH_TABLE[:, 0], DH_TABLE[:, 1], np.deg2rad(DH_TABLE[:, 2])
    q_min, q_max = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    left = DHArm("left", d, a, alpha, q_min, q_max, world_T_left)
    # Mirror: alpha -> -alpha, q -> -q (so the limits [lo, hi] -> [-hi, -lo]), base -> M T M.
    right = DHArm("right", d, a, -alpha, -q_max, -q_min, MIRROR @ world_T_left @ MIRROR)
    return left, right


# Torso layout chosen by the workspace analysis (docs/workspace_analysis.py, README "Layout"):
# shoulders 0.08 m either side of the sagittal plane at 0.40 m height, joint 1 pointing forward,
# base x axis up.
BASE_LAYOUT: dict[str, Any] = dict(
    shoulder_y=0.08, shoulder_z=0.40, base_z_axis=(1.0, 0.0, 0.0), base_x_axis=(0.0, 0.0, 1.0)
)
LEFT_ARM, RIGHT_ARM = make_arms(**BASE_LAYOUT)


def check_q(q, name: str = "q") -> np.ndarray:
    """Return ``q`` as a float array of shape (..., 6) or raise :class:`InvalidInput`."""
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} must be numeric joint angles [rad], got {q!r}") from exc
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise InvalidInput(f"{name} must have shape (6,) or (..., 6) [rad], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr)).tolist()
        raise InvalidInput(f"{name} must be finite, got non-finite entries at {bad}: {arr}")
    return arr


def _check_pose(T, name: str) -> np.ndarray:
    arr = np.asarray(T, dtype=float)
    if arr.shape[-2:] != (4, 4):
        raise InvalidInput(f"{name} must be a (4, 4) homogeneous transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite, got {arr}")
    R = arr[..., :3, :3]
    if np.max(np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3))) > 1e-6:
        raise InvalidInput(f"{name}[:3, :3] must be a rotation matrix (orthonormal), got {R}")
    return arr


def dh_transform(theta, d, a, alpha) -> np.ndarray:
    """Standard D-H link transform ``Rot(z, theta) Trans(z, d) Trans(x, a) Rot(x, alpha)``.

    Args broadcast; returns (..., 4, 4). Angles in [rad], lengths in [m].
    """
    theta, d, a, alpha = np.broadcast_arrays(*(np.asarray(v, float) for v in (theta, d, a, alpha)))
    return _dh(theta, d, a, np.cos(alpha), np.sin(alpha))


def _dh(theta, d, a, ca, sa) -> np.ndarray:
    ct, st = np.cos(theta), np.sin(theta)
    T = np.zeros(np.shape(theta) + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def _frames(arm: DHArm, q: np.ndarray) -> np.ndarray:
    """All frames {0}..{6} in the base frame: (..., 7, 4, 4); q already validated."""
    links = _dh(q, arm.d, arm.a, arm._ca, arm._sa)  # (..., 6, 4, 4)
    out = np.empty(q.shape[:-1] + (7, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    for i in range(6):
        out[..., i + 1, :, :] = out[..., i, :, :] @ links[..., i, :, :]
    return out


def fk(arm: DHArm, q, all_frames: bool = False) -> np.ndarray:
    """Forward kinematics in the arm's base frame.

    Args:
        arm: :data:`LEFT_ARM`, :data:`RIGHT_ARM` or any :class:`DHArm`.
        q: joint angles [rad], shape (6,) or (..., 6).
        all_frames: also return the intermediate frames.

    Returns:
        ``base_T_ee`` (..., 4, 4) (translation in [m]); with ``all_frames`` the frames
        {0}..{6} as (..., 7, 4, 4), the last being ``base_T_ee``.
    """
    frames = _frames(arm, check_q(q))
    return frames if all_frames else frames[..., 6, :, :]


def fk_world(arm: DHArm, q) -> np.ndarray:
    """``world_T_ee`` (..., 4, 4): :func:`fk` composed with the arm's base placement."""
    return arm.world_T_base @ fk(arm, q)


def _jacobian_from_frames(frames: np.ndarray) -> np.ndarray:
    z = frames[..., :6, :3, 2]  # (..., 6, 3) joint axes z_0..z_5
    o = frames[..., :6, :3, 3]  # (..., 6, 3) joint origins
    p = frames[..., 6:7, :3, 3]  # (..., 1, 3) tool point
    J = np.empty(frames.shape[:-3] + (6, 6))
    J[..., :3, :] = np.swapaxes(np.cross(z, p - o), -1, -2)
    J[..., 3:, :] = np.swapaxes(z, -1, -2)
    return J


def jacobian(arm: DHArm, q) -> np.ndarray:
    """Geometric Jacobian of the tool frame in the base frame, rows (v, w): (..., 6, 6).

    ``J @ qd`` gives the tool-point linear velocity [m/s] and the angular velocity [rad/s] of
    frame 6, both expressed in the base frame, for joint rates ``qd`` [rad/s].
    """
    return _jacobian_from_frames(_frames(arm, check_q(q)))


def jacobian_world(arm: DHArm, q) -> np.ndarray:
    """Geometric Jacobian with both row blocks expressed in the world frame: (..., 6, 6)."""
    J = jacobian(arm, q)
    R = arm.world_T_base[:3, :3]
    J[..., :3, :] = R @ J[..., :3, :]
    J[..., 3:, :] = R @ J[..., 3:, :]
    return J


def manipulability(arm: DHArm, q) -> np.ndarray | float:
    """Yoshikawa's manipulability ``sqrt(det(J J^T)) = |det J|`` of the 6x6 Jacobian.

    Units are mixed (m^3 for the linear rows); 0 at a singularity. Shape (...,) or float.
    """
    w = np.abs(np.linalg.det(jacobian(arm, q)))
    return float(w) if np.ndim(w) == 0 else w


def rotation_angle(R) -> np.ndarray | float:
    """Angle [rad] of rotation matrices (..., 3, 3), in [0, pi]."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    ang = np.arccos(np.clip(c, -1.0, 1.0))
    return float(ang) if np.ndim(ang) == 0 else ang


def pose_error(T_target, T) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] ``p_t - p`` and orientation error ``0.5 (n x n_t + o x o_t + a x a_t)``.

    Both (..., 3), expressed in the frame both poses are given in. The orientation error equals
    ``sin(angle) * axis`` of ``R_t R^T`` (Siciliano et al., Robotics, eq. 3.85); it is what the
    damped least-squares IK drives to zero.
    """
    dp = T_target[..., :3, 3] - T[..., :3, 3]
    dr = 0.5 * np.sum(np.cross(T[..., :3, :3], T_target[..., :3, :3], axis=-2), axis=-1)
    return dp, dr


class IKResult(NamedTuple):
    """Outcome of :func:`ik`.

    q: joint angles [rad] (6,) or (N, 6), always finite and within the arm's limits.
    converged: bool (or (N,) bool): position and orientation tolerances met.
    pos_error: remaining position error [m]; rot_error: remaining rotation angle [rad].
    iterations: damped least-squares iterations used in total (all restarts).
    """

    q: np.ndarray
    converged: np.ndarray | bool
    pos_error: np.ndarray | float
    rot_error: np.ndarray | float
    iterations: int


def _dls(arm, targets, q, max_iter, pos_tol, rot_tol, damping):
    """Batched damped least squares from ``q`` (N, 6) towards ``targets`` (N, 4, 4)."""
    eye = np.eye(6)
    active = np.ones(len(q), bool)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (returned: the iterations used)
        frames = _frames(arm, q[active])
        dp, dr = pose_error(targets[active], frames[:, 6])
        err = np.concatenate([dp, dr], axis=-1)  # (n, 6)
        ang = rotation_angle(targets[active, :3, :3] @ np.swapaxes(frames[:, 6, :3, :3], -1, -2))
        done = (np.linalg.norm(dp, axis=-1) < pos_tol) & (ang < rot_tol)
        idx = np.flatnonzero(active)
        active[idx[done]] = False
        if not active.any():
            break
        J = _jacobian_from_frames(frames[~done])
        e = err[~done]
        JT = np.swapaxes(J, -1, -2)
        # Levenberg-Marquardt style damping: large far from the target, ``damping`` near it.
        lam2 = (damping**2 + np.sum(e * e, axis=-1))[:, None, None] * eye
        dq = (JT @ np.linalg.solve(J @ JT + lam2, e[..., None]))[..., 0]
        # Limit the step so one iteration never jumps across the workspace.
        scale = np.minimum(1.0, 0.5 / np.maximum(np.max(np.abs(dq), axis=-1), 1e-12))
        q[idx[~done]] = np.clip(q[idx[~done]] + dq * scale[:, None], arm.q_min, arm.q_max)
    return q, it


def ik(
    arm: DHArm,
    base_T_target,
    q0=None,
    *,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-5,
    max_iter: int = 200,
    damping: float = 1e-4,
    restarts: int = 16,
    seed: int = 0,
    raise_on_failure: bool = False,
) -> IKResult:
    """Damped least-squares inverse kinematics within the joint limits.

    Iterates ``dq = J^T (J J^T + (damping^2 + |e|^2) I)^-1 e`` (step capped at 0.5 rad, then clipped to the
    joint limits) on the pose error ``e`` of :func:`pose_error`. If the start ``q0`` does not
    converge within ``max_iter`` iterations, up to ``restarts`` further starts drawn uniformly
    within the limits (seeded by ``seed``, so results are deterministic) are tried.

    Args:
        arm: the arm.
        base_T_target: target tool pose in the arm's base frame, (4, 4) or a batch (N, 4, 4).
        q0: start configuration [rad], (6,) or (N, 6); default the middle of the limits.
        pos_tol: position tolerance [m]; rot_tol: orientation tolerance [rad].
        raise_on_failure: raise :class:`IKNotConverged` instead of returning ``converged=False``.

    Returns:
        :class:`IKResult`; ``q`` is always finite and within the limits (the best iterate when
        not converged).
    """
    T = _check_pose(base_T_target, "base_T_target")
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    n = len(T)
    if q0 is None:
        q = np.broadcast_to(0.5 * (arm.q_min + arm.q_max), (n, 6)).copy()
    else:
        q = np.broadcast_to(check_q(q0, "q0"), (n, 6)).copy()
        q = np.clip(q, arm.q_min, arm.q_max)
    rng = np.random.default_rng(seed)
    total = 0
    todo = np.arange(n)
    for attempt in range(restarts + 1):
        if attempt > 0:
            q[todo] = rng.uniform(arm.q_min, arm.q_max, size=(len(todo), 6))
        q[todo], it = _dls(arm, T[todo], q[todo], max_iter, pos_tol, rot_tol, damping)
        total += it
        p_err, r_err = _errors(arm, T, q)
        todo = np.flatnonzero(~((p_err < pos_tol) & (r_err < rot_tol)))
        if len(todo) == 0:
            break
    converged = (p_err < pos_tol) & (r_err < rot_tol)
    if single:
        res = IKResult(q[0], bool(converged[0]), float(p_err[0]), float(r_err[0]), total)
    else:
        res = IKResult(q, converged, p_err, r_err, total)
    if raise_on_failure and not np.all(res.converged):
        raise IKNotConverged(
            f"IK for {arm.name} arm did not converge: position error {np.max(p_err):.3g} m "
            f"(tolerance {pos_tol:g}), rotation error {np.max(r_err):.3g} rad (tolerance {rot_tol:g})",
            res.q,
            float(np.max(p_err)),
            float(np.max(r_err)),
        )
    return res


def _errors(arm, T, q):
    E = _frames(arm, q)[:, 6]
    p_err = np.linalg.norm(T[:, :3, 3] - E[:, :3, 3], axis=-1)
    r_err = rotation_angle(T[:, :3, :3] @ np.swapaxes(E[:, :3, :3], -1, -2))
    return p_err, r_err
