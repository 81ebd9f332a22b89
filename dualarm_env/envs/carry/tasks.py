"""Task presets of ``DualArmCarry-v0``: where the bar starts and where it must go.

A preset describes a distribution of bar poses: centre position uniform in a box of half ranges
``pos_half_range`` [m] around ``center`` [m], orientation a tilt about a uniformly random axis by
an angle uniform in [0, ``max_tilt_deg``] [deg]. A pose counts as holdable when both arms reach
their grasp frames by IK seeded from the ``home`` keyframe (so every pose lies on the home pose's
IK branch and joint-space paths between poses stay continuous), every joint keeps 0.05 rad from
its limits, and both hands' manipulability |det J| is at least 2e-4.

Sampling with IK at every reset costs tens of milliseconds and can fail, so each preset ships a
table of :data:`TABLE_SIZE` holdable poses, drawn from its distribution by rejection with a fixed
seed, with both arms' joint angles: ``dualarm_env/assets/task_poses_<preset>.npz``, written by
``python -m dualarm_env.envs.carry.tasks`` (which also prints the acceptance rate). Resets draw the start and
the goal uniformly from that table (start != goal, at least ``min_goal_distance`` [m] apart).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.transforms import mat_to_quat
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M

__all__ = [
    "TASK_PRESETS",
    "TABLE_SIZE",
    "JOINT_MARGIN",
    "MIN_MANIPULABILITY",
    "draw_poses",
    "random_tilts",
    "hold",
    "build_pose_table",
    "pose_table",
    "table_path",
]

TASK_PRESETS: dict[str, dict[str, Any]] = {
    "default": dict(
        center=M.HOME_OBJECT_POS,
        pos_half_range=(0.04, 0.05, 0.04),
        max_tilt_deg=10.0,
        min_goal_distance=0.02,
    ),
    "hard": dict(
        center=M.HOME_OBJECT_POS,
        pos_half_range=(0.08, 0.10, 0.08),
        max_tilt_deg=25.0,
        min_goal_distance=0.02,
    ),
}
TABLE_SIZE = 2048
JOINT_MARGIN = 0.05  # [rad]
MIN_MANIPULABILITY = 2e-4  # |det J|; the home pose has ~1.3e-3
_SEED = 20261213


def table_path(preset: str) -> Path:
    return M.ASSETS_DIR / f"task_poses_{preset}.npz"


def draw_poses(preset: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) world poses of the bar drawn from ``preset``'s distribution (not yet checked)."""
    t = TASK_PRESETS[preset]
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = np.asarray(t["center"]) + rng.uniform(-1, 1, (n, 3)) * np.asarray(t["pos_half_range"])
    T[:, :3, :3] = random_tilts(n, math.radians(t["max_tilt_deg"]), rng)
    return T


def random_tilts(n: int, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3, 3) rotations about uniform random axes by angles uniform in [0, max_angle] [rad]."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, max_angle, n)
    # Rodrigues: R = I + sin(a) [k]x + (1 - cos(a)) [k]x^2
    kx = np.zeros((n, 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    kx -= np.swapaxes(kx, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def hold(world_T_obj: np.ndarray, q_seed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles holding bar poses, and which are holdable (see module docstring).

    Args:
        world_T_obj: (N, 4, 4) or (4, 4) bar poses in the world.
        q_seed: (12,) IK seed for both arms [rad]; default the home keyframe's.

    Returns:
        ``(q (N, 12), ok (N,))`` (or (12,), bool for one pose); ``q`` is finite even where not ok.
    """
    T = np.asarray(world_T_obj, float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    seed = np.concatenate(M.home_configuration()) if q_seed is None else np.asarray(q_seed, float)
    q = np.empty((len(T), 12))
    ok = np.ones(len(T), bool)
    for k, arm in enumerate((K.LEFT_ARM, K.RIGHT_ARM)):
        target = np.linalg.inv(arm.world_T_base) @ T @ M.object_T_hand(arm.name)
        res = K.ik(arm, target, seed[6 * k : 6 * k + 6], restarts=0, max_iter=100, pos_tol=1e-9, rot_tol=1e-7)
        qa = np.atleast_2d(res.q)
        q[:, 6 * k : 6 * k + 6] = qa
        ok &= np.atleast_1d(res.converged)
        ok &= np.all((qa > arm.q_min + JOINT_MARGIN) & (qa < arm.q_max - JOINT_MARGIN), axis=1)
        ok &= np.atleast_1d(K.manipulability(arm, qa)) >= MIN_MANIPULABILITY
    return (q[0], bool(ok[0])) if single else (q, ok)  # type: ignore[return-value]


def build_pose_table(preset: str, size: int = TABLE_SIZE, seed: int = _SEED) -> dict[str, np.ndarray]:
    """Rejection-sample ``size`` holdable poses of ``preset``: dict of ``pose`` (size, 7) [m, quat
    (w, x, y, z)], ``q`` (size, 12) [rad], and ``acceptance`` (the fraction of draws kept)."""
    rng = np.random.default_rng(seed)
    poses: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    drawn = 0
    while sum(len(p) for p in poses) < size:
        T = draw_poses(preset, 4 * size, rng)
        q, ok = hold(T)
        drawn += len(T)
        poses.append(np.concatenate([T[ok, :3, 3], mat_to_quat(T[ok, :3, :3])], axis=1))
        qs.append(q[ok])
    pose = np.concatenate(poses)[:size]
    q = np.concatenate(qs)[:size]
    kept = sum(len(p) for p in poses)
    return dict(pose=pose, q=q, acceptance=np.array(kept / drawn))


@functools.cache
def pose_table(preset: str) -> tuple[np.ndarray, np.ndarray]:
    """The shipped table of ``preset``: ``(pose (N, 7), q (N, 12))``, read-only."""
    with np.load(table_path(preset)) as data:
        pose, q = data["pose"].copy(), data["q"].copy()
    pose.setflags(write=False)
    q.setflags(write=False)
    return pose, q


def main() -> None:
    for preset in TASK_PRESETS:
        table = build_pose_table(preset)
        path = table_path(preset)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, **table)  # type: ignore[arg-type]
        tmp.replace(path)
        print(f"wrote {path}: {len(table['pose'])} poses, acceptance {float(table['acceptance']):.3f}")


if __name__ == "__main__":
    main()
