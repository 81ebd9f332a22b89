"""Argument checks and pose helpers of :mod:`dualarm_env.envs.carry.env` (split out to keep the env's
file about its pipeline and its specification)."""

from __future__ import annotations

import math
import os

import numpy as np

from dualarm_env.common.transforms import mat_to_quat, quat_to_mat
from dualarm_env.control import kernels
from dualarm_env.envs.carry.params import COM_OFFSET_LIMIT, PAYLOAD_MASS_LIMITS
from dualarm_env.exceptions import InvalidInput

__all__ = [
    "check_action",
    "check_reset_options",
    "validate_render",
    "payload_mass",
    "com_offset",
    "vector",
    "mat2quat",
    "pose_from_7",
    "MAX_RENDER_SIZE",
]


def _finite_number(x) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool) and math.isfinite(x)


MAX_RENDER_SIZE = 8192  # [px] per side: MuJoCo's offscreen buffer beyond that fails in the GL driver


def validate_render(render_mode, width, height, camera_name, camera_id) -> None:
    if render_mode not in (None, "human", "rgb_array", "depth_array"):
        raise InvalidInput(
            f"render_mode={render_mode!r} is invalid: expected None, 'human', 'rgb_array' or 'depth_array'"
        )
    if render_mode == "human" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InvalidInput(
            "render_mode='human' needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set: use "
            "render_mode='rgb_array' (videos: dualarm-video), or run under a virtual display (xvfb-run)"
        )
    for key, value in (("width", width), ("height", height)):
        if not _is_int(value) or not 1 <= value <= MAX_RENDER_SIZE:
            raise InvalidInput(f"{key}={value!r} is invalid: expected an int in [1, {MAX_RENDER_SIZE}] [px]")
    if camera_name is not None and camera_id is not None:
        raise InvalidInput(f"give camera_name or camera_id, not both (got {camera_name!r} and {camera_id!r})")
    if camera_name is not None and not isinstance(camera_name, str):
        raise InvalidInput(f"camera_name={camera_name!r} is invalid: expected a camera name (str)")
    if camera_id is not None and not _is_int(camera_id):
        raise InvalidInput(f"camera_id={camera_id!r} is invalid: expected an int")


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def payload_mass(x) -> float:
    lo, hi = PAYLOAD_MASS_LIMITS
    if not _finite_number(x) or not lo <= x <= hi:
        raise InvalidInput(f"object_mass must be a number in the supported range [{lo}, {hi}] kg, got {x!r}")
    return float(x)


def com_offset(x) -> np.ndarray:
    c = vector("com_offset", x, 3)
    if np.abs(c).max() > COM_OFFSET_LIMIT:
        raise InvalidInput(f"com_offset must be within +-{COM_OFFSET_LIMIT} m per axis, got {c.tolist()}")
    return c


def _positive(name: str, x) -> float:
    if not _finite_number(x) or x <= 0:
        raise InvalidInput(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def vector(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,) or not np.isfinite(a).all():
        raise InvalidInput(f"{name} must be {n} finite numbers, got {x!r}")
    return a


def mat2quat(R) -> np.ndarray:
    """The env's (w, x, y, z) of a rotation matrix: MuJoCo's ``mju_mat2Quat``, raw (no sign rule;
    w > 0 anyway below 120 deg); what ``qpos``, the goal mocap and the observation carry."""
    return mat_to_quat(R, canonical=False, backend="mujoco")


def pose_from_7(name: str, x) -> np.ndarray:
    a = vector(name, x, 7)
    n = np.linalg.norm(a[3:])
    if n < 1e-9:
        raise InvalidInput(f"{name} quaternion (w, x, y, z) must be non-zero, got {a[3:]}")
    T = np.eye(4)
    T[:3, 3] = a[:3]
    T[:3, :3] = quat_to_mat(a[3:] / n, normalise=False, backend="mujoco")
    return T


def check_action(action, n_act: int, mode: str) -> np.ndarray:
    """The action as a new float64 array, clipped to [-1, 1]; ``InvalidInput`` for a complex,
    non-numeric, wrongly shaped (not ``(n_act,)``) or non-finite one."""
    if getattr(action, "dtype", None) is not None and action.dtype.kind == "c":
        raise InvalidInput(f"action must be real, got the complex array {action!r}")
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"action must be numeric, got {action!r}") from exc
    if a.shape != (n_act,):
        raise InvalidInput(f"action must have shape ({n_act},) for action_mode={mode!r}, got shape {a.shape}")
    out = np.empty(n_act)  # a new array: never the caller's
    if not kernels.clip_action(a, out):
        bad = np.flatnonzero(~np.isfinite(a)).tolist()
        raise InvalidInput(f"action has non-finite entries at indices {bad}: {a}")
    return out


RESET_OPTIONS = ("start_pose", "goal_pose", "object_mass", "com_offset")


def check_reset_options(options) -> None:
    """``reset(options=...)``: None or a dict of :data:`RESET_OPTIONS` (their values are checked where used)."""
    if options is not None and not isinstance(options, dict):
        raise InvalidInput(f"reset options must be a dict (or None), got {type(options).__name__}: {options!r}")
    if options is not None:
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise InvalidInput(
                f"unknown reset option(s) {sorted(unknown)}; expected start_pose, goal_pose, object_mass, com_offset"
            )
