"""Rotations: the package's one quaternion/matrix convention, and its converters.

Convention (everywhere in the package, observations and files included):

* **Quaternions are (w, x, y, z)**, scalar first: MuJoCo's order (free-joint ``qpos``,
  ``mocap_quat``, ``xquat``, an XML ``quat=``). Products are Hamilton's: ``quat_mul(a, b)``
  rotates by ``b`` first, then by ``a``; the conjugate is the inverse of a unit quaternion.
* **Rotation matrices act on column vectors** and are named ``world_R_body``: ``v_world =
  world_R_body @ v_body``, the columns are the body's axes in the world, ``a_R_c = a_R_b @
  b_R_c``. ``quat_to_mat(q)`` is the ``world_R_body`` of a body whose orientation is ``q``
  (MuJoCo's ``xquat`` -> ``xmat``); flattened, a matrix is MuJoCo's row-major 9-vector.
* **Sign rule: w >= 0.** ``q`` and ``-q`` are one rotation; :func:`mat_to_quat` returns the one
  with ``w >= 0`` (``-q`` where ``w < 0``; at ``w == 0``, a half turn, the sign is the
  algorithm's). ``canonical=False`` returns the converter's raw output instead; a caller needs
  that where the raw quaternion is already part of recorded behaviour: the carry env writes
  ``mju_mat2Quat``'s raw quaternion of its start and goal poses into ``qpos``, the goal mocap
  body and the observation (:func:`dualarm_env.envs.carry.checks.mat2quat`). (Raw and canonical
  agree whenever the rotation is under 120 deg, every shipped task pose included: MuJoCo computes
  w first, positive, whenever the trace is positive.) Functions that take quaternions accept
  either sign; :func:`quat_log` and :func:`quat_error` give the same vector for both.
* **Rotation vectors** are axis * angle [rad], world frame where they relate two orientations:
  :func:`quat_log` (angle in [0, pi]) and :func:`quat_error` (``a * conj(b)``, the rotation
  from ``b`` to ``a``, angle wrapped into (-pi, pi] as ``mju_quat2Vel`` wraps).

Two arithmetics (``backend``): ``"numpy"`` (vectorised; Shepperd's method for matrix ->
quaternion) and ``"mujoco"`` (MuJoCo's ``mju_mat2Quat`` / ``mju_quat2Mat``, one rotation per
call). They are the same convention and agree to rounding (~1e-16), but not bitwise, and shipped
artefacts depend on the bits: the model files (``dualarm_env.robot.model``) and the env's
start/goal quaternions use MuJoCo's, the task pose tables (``dualarm_env.envs.carry.tasks``) and
the planners numpy's. Compiled kernels keep their own copy of the arithmetic they need (the goal
error in :mod:`dualarm_env.envs.carry.measure` is :func:`quat_error`'s, held to it by
``tests/test_transforms.py``).

Inputs are validated (finite, shapes, non-zero quaternions, rotation matrices within ``tol``);
violations raise :class:`~dualarm_env.exceptions.InvalidInput`. Imports numpy, and MuJoCo
only where its backend is asked for.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from dualarm_env.exceptions import InvalidInput

__all__ = [
    "check_quat",
    "canonical_quat",
    "quat_mul",
    "quat_conj",
    "quat_slerp",
    "quat_to_mat",
    "mat_to_quat",
    "quat_log",
    "quat_error",
]

Backend = Literal["numpy", "mujoco"]


def _finite(name: str, x) -> np.ndarray:
    """Float array copy of ``x``; InvalidInput if it is not numeric or not finite."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name} must be numeric; got {x!r} ({e})") from None
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInput(f"{name} must be finite; got {float(a[tuple(bad)])} at index {tuple(int(i) for i in bad)}")
    return a


def _backend(backend) -> None:
    if backend not in ("numpy", "mujoco"):
        raise InvalidInput(f"backend must be 'numpy' or 'mujoco'; got {backend!r}")


def check_quat(name: str, q, batched: bool = True, normalise: bool = True) -> np.ndarray:
    """Quaternion(s) (w, x, y, z) of shape (..., 4) (or (4,) if not ``batched``) as a float copy,
    divided by their norms if ``normalise``; InvalidInput (naming ``name``) otherwise."""
    q = _finite(name, q)
    if q.ndim == 0 or q.shape[-1] != 4 or (not batched and q.ndim != 1):
        raise InvalidInput(f"{name} must have shape {'(..., 4)' if batched else '(4,)'}; got shape {q.shape}")
    if normalise:
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
        if np.any(norm < 1e-12):
            raise InvalidInput(f"{name} must be a non-zero quaternion; got {q.tolist()}")
        q = q / norm
    return q


def _w_nonneg(q: np.ndarray) -> np.ndarray:
    return np.where(q[..., :1] < 0, -q, q)


def canonical_quat(q) -> np.ndarray:
    """The sign rule: quaternion(s) ``q`` (..., 4) with ``w >= 0``, i.e. ``-q`` where ``w < 0``
    (``w == 0`` kept as given); not normalised."""
    return _w_nonneg(check_quat("q", q, normalise=False))


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a * b of quaternions (w, x, y, z), shapes (..., 4) broadcast together.

    Rotation-wise, a * b applies b first, then a. Inputs are not normalised.
    """
    a, b = check_quat("a", a, normalise=False), check_quat("b", b, normalise=False)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q) -> np.ndarray:
    """Conjugate (w, -x, -y, -z) of quaternion(s) of shape (..., 4); the inverse for unit quaternions."""
    q = check_quat("q", q, normalise=False)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_slerp(q0, q1, s) -> np.ndarray:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1) along the shortest path.

    Args:
        q0, q1: quaternions (w, x, y, z), shape (4,); normalised here. If their dot product is
            negative, q1 is replaced by -q1 (same rotation) so the path is the short one.
        s: interpolation parameter, scalar or 1-D array; values outside [0, 1] extrapolate.

    Returns:
        Unit quaternion(s), shape (4,) for scalar s, else (len(s), 4). Nearly identical inputs
        (4-D angle < 1e-9 rad) fall back to normalised linear interpolation.
    """
    q0 = check_quat("q0", q0, batched=False)
    q1 = check_quat("q1", q1, batched=False)
    s_arr = _finite("s", s)
    if s_arr.ndim > 1:
        raise InvalidInput(f"s must be a scalar or 1-D; got shape {s_arr.shape}")
    if np.dot(q0, q1) < 0:
        q1 = -q1
    # Angle between q0 and q1 on the 4-D unit sphere; atan2 form is accurate for tiny angles.
    omega = 2.0 * np.arctan2(np.linalg.norm(q1 - q0), np.linalg.norm(q1 + q0))
    s_col = np.atleast_1d(s_arr)[:, None]  # (N, 1)
    if omega < 1e-9:
        out = (1 - s_col) * q0 + s_col * q1
        out /= np.linalg.norm(out, axis=-1, keepdims=True)
    else:
        # weights first, so s = 0 / s = 1 return q0 / q1 exactly
        out = np.sin((1 - s_col) * omega) / np.sin(omega) * q0 + np.sin(s_col * omega) / np.sin(omega) * q1
    return out[0] if s_arr.ndim == 0 else out


def quat_to_mat(q, *, normalise: bool = True, backend: Backend = "numpy") -> np.ndarray:
    """``world_R_body`` of quaternion(s) (w, x, y, z), shape (..., 4) -> (..., 3, 3).

    ``normalise``: divide q by its norm first (``False``: q is used as given, for a caller that
    has normalised it its own way). ``backend="mujoco"``: MuJoCo's ``mju_quat2Mat``.
    """
    _backend(backend)
    q = check_quat("q", q, normalise=normalise)
    if backend == "mujoco":
        import mujoco

        flat = np.ascontiguousarray(q).reshape(-1, 4)
        R = np.empty((len(flat), 9))
        for i in range(len(flat)):
            mujoco.mju_quat2Mat(R[i], flat[i])
        return R.reshape(q.shape[:-1] + (3, 3))
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )  # fmt: skip
    return R.reshape(R.shape[:-1] + (3, 3))


def mat_to_quat(R, tol: float = 1e-6, *, canonical: bool = True, backend: Backend = "numpy") -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z) of ``world_R_body`` matrix/matrices R, (..., 3, 3) -> (..., 4).

    R must be a rotation within ``tol`` (max |R^T R - I| <= tol and det R > 0), else InvalidInput.
    ``canonical``: the sign rule w >= 0 (module docstring); ``False`` returns the backend's raw
    quaternion. ``backend="numpy"``: Shepperd's method -- the quaternion is computed from the row
    belonging to its largest component, so it is accurate for every rotation (180 deg included);
    ``"mujoco"``: MuJoCo's ``mju_mat2Quat`` (the same case split, its own arithmetic).
    """
    _backend(backend)
    R = _finite("R", R)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise InvalidInput(f"R must have shape (..., 3, 3); got shape {R.shape}")
    ortho_err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    if np.any(ortho_err > tol) or np.any(np.linalg.det(R) <= 0):
        raise InvalidInput(
            f"R must be a rotation matrix (orthonormal within {tol}, det > 0); "
            f"got max |R^T R - I| = {ortho_err.max():.3g}, det = {np.linalg.det(R).min():.3g}"
        )
    if backend == "mujoco":
        import mujoco

        flat = np.ascontiguousarray(R).reshape(-1, 9)
        q = np.zeros((len(flat), 4))
        for i in range(len(flat)):
            mujoco.mju_mat2Quat(q[i], flat[i])
        q = q.reshape(R.shape[:-2] + (4,))
    else:
        m = lambda i, j: R[..., i, j]
        tr = m(0, 0) + m(1, 1) + m(2, 2)
        # Row k is proportional to (w, x, y, z) with factor 4 * q_k; the largest q_k is best conditioned.
        rows = np.stack(
            [
                np.stack([1 + tr, m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)], -1),
                np.stack([m(2, 1) - m(1, 2), 1 + 2 * m(0, 0) - tr, m(0, 1) + m(1, 0), m(0, 2) + m(2, 0)], -1),
                np.stack([m(0, 2) - m(2, 0), m(0, 1) + m(1, 0), 1 + 2 * m(1, 1) - tr, m(1, 2) + m(2, 1)], -1),
                np.stack([m(1, 0) - m(0, 1), m(0, 2) + m(2, 0), m(1, 2) + m(2, 1), 1 + 2 * m(2, 2) - tr], -1),
            ],
            axis=-2,
        )  # (..., 4, 4)
        k = np.argmax(np.stack([tr, m(0, 0), m(1, 1), m(2, 2)], -1), axis=-1)
        q = np.take_along_axis(rows, k[..., None, None], axis=-2)[..., 0, :]
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return _w_nonneg(q) if canonical else q


def quat_log(q) -> np.ndarray:
    """Rotation vector axis * angle [rad], angle in [0, pi], of quaternion(s) (..., 4) -> (..., 3).

    q is normalised and taken with w >= 0 (q and -q are the same rotation).
    """
    q = _w_nonneg(check_quat("q", q))
    w, v = q[..., 0], q[..., 1:]
    vn = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(vn, w)
    # angle / |v| -> 2 / w for small |v| (w ~ 1 there, so no division by zero).
    factor = np.where(vn > 1e-12, angle / np.where(vn > 1e-12, vn, 1.0), 2.0 / w)
    return v * factor[..., None]


def quat_error(a, b) -> np.ndarray:
    """Rotation vector [rad] (..., 3) of ``a * conj(b)``: the world-frame rotation from orientation
    ``b`` to orientation ``a``, both (..., 4), broadcast together.

    Unit inputs are assumed (not normalised here: the carry env feeds the bar's ``qpos``
    quaternion as MuJoCo integrates it). The angle ``2 atan2(|v|, w)`` is wrapped into (-pi, pi]
    as ``mju_quat2Vel`` wraps it, so either sign of ``a`` or ``b`` gives the same vector (below a
    half turn); ``|v| < 1e-15`` gives exactly 0. This is the arithmetic, operation for operation,
    of the goal error compiled in :func:`dualarm_env.envs.carry.measure.quat_error_into`.
    """
    a, b = check_quat("a", a, normalise=False), check_quat("b", b, normalise=False)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    s = np.sqrt(x * x + y * y + z * z)
    small = s < 1e-15
    angle = 2.0 * np.arctan2(s, w)
    angle = np.where(angle > np.pi, angle - 2.0 * np.pi, angle)
    k = angle / np.where(small, 1.0, s)
    return np.where(small[..., None], 0.0, np.stack([k * x, k * y, k * z], axis=-1))
