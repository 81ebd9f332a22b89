"""The obstacle carry (``DualArmCarryObstacle-v0``): a fixed post stands on the straight path.

What this task changes from the carry task (:class:`~dualarm_env.envs.carry.task.CarryTask`):

* **Scene.** A post: a box of half sizes :data:`POST_HALF` [m] (thin along x, the direction of
  the carry; narrow along y, so it stands between the hands, under the bar's middle), fixed in
  the world (a mocap body, moved between episodes). Its contacts with the robot or the bar count
  as collisions: with ``terminate_on_collision`` (the default) the episode ends there.
* **Start, goal and post** come from a shipped table of :data:`TABLE_SIZE` triples,
  ``dualarm_env/assets/task_poses_obstacle.npz``, built from the ``hard`` preset's holdable poses
  (``python -m dualarm_env.envs.obstacle.task`` rebuilds it): start and goal at least
  :data:`MIN_DX` apart along x, at most :data:`MAX_DY` along y and :data:`MAX_DZ` along z; the post under the middle
  of the straight path, its top :data:`PENETRATION` above the bottom of the bar's middle there,
  so the straight-line carry hits it; clear of the bar at the start and at the goal by
  :data:`CLEARANCE`; and a detour (:func:`detour`: rise to :func:`clear_height` before the
  post, cross it level, descend after it) whose two via poses and their midpoint are holdable,
  and along which the via-point planner (``ViaPointCartesianPolicy``, reference payload 0.4 kg)
  carried the bar without a contact in a check run when the table was built (near the
  workspace's edge the closed chain cannot follow every holdable detour).
* **Observation** (appended last): the centre of the post's top face [m], world frame.

A reset option ``start_pose`` or ``goal_pose`` is refused (the post is placed for the table's pairs).
The default task's distributions of payload, tolerances and rewards are unchanged; its horizon is 500 steps.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.transforms import quat_to_mat
from dualarm_env.envs.carry.checks import pose_from_7
from dualarm_env.envs.carry.layout import ObsField
from dualarm_env.envs.carry.task import CarryTask
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import PoseInterpolator
from dualarm_env.robot import model as M

__all__ = [
    "ObstacleTask",
    "POST_HALF",
    "PENETRATION",
    "CLEARANCE",
    "LIFT_CLEARANCE",
    "MIN_DX",
    "MAX_DY",
    "MAX_DZ",
    "TABLE_SIZE",
    "HORIZON",
    "bar_extent",
    "clear_height",
    "detour",
    "build_table",
    "obstacle_table",
]

POST_HALF = (0.01, 0.04, 0.15)  # [m] half sizes of the post (x, y, z)
PENETRATION = 0.008  # [m] the post's top above the bottom of the bar's middle on the straight path
CLEARANCE = 0.01  # [m] the bar at the start and at the goal stays this far from the post (along x)
LIFT_CLEARANCE = 0.008  # [m] the detour's bar bottom above the post's top
MIN_DX = 0.11  # [m] start and goal centres apart along x at least
MAX_DY = 0.06  # [m] and along y at most
MAX_DZ = 0.04  # [m] and along z at most
TABLE_SIZE = 256
HORIZON = 500  # control steps, the registered TimeLimit
_SLICE_HALF_Y = POST_HALF[1] + 0.02  # [m] the part of the bar over the post, along its length
TABLE_PATH = Path(__file__).resolve().parents[2] / "assets" / "task_poses_obstacle.npz"


def bar_extent(R: np.ndarray) -> np.ndarray:
    """Half extents [m] (x, y, z) in the world of the bar's middle (the part over the post) at orientation ``R``."""
    hx, _, hz = M.OBJECT["half_size"]
    corners = np.array([[sx * hx, sy * _SLICE_HALF_Y, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return np.max(np.abs(corners @ np.asarray(R).T), axis=0)


def clear_height(top: np.ndarray, quats: list[np.ndarray]) -> float:
    """The bar centre's height [m] for a detour over the post whose top centre is ``top``: the bar's
    bottom :data:`LIFT_CLEARANCE` above the top at each of the orientations ``quats``."""
    return float(top[2] + LIFT_CLEARANCE + max(bar_extent(quat_to_mat(q))[2] for q in quats))


def detour(start: np.ndarray, goal: np.ndarray, top: np.ndarray) -> list[np.ndarray]:
    """The via poses (7-vectors: position [m], quaternion) of the detour from the bar pose ``start``
    to ``goal`` over the post with top centre ``top``: on the straight line's vertical plane, just
    before the post and just after it (the bar's middle clear of its faces by :data:`CLEARANCE`),
    both lifted to :func:`clear_height`, so that no segment of the path start-V1-V2-goal meets the post."""
    line = PoseInterpolator(start[:3], start[3:], goal[:3], goal[3:])
    quats = [line(s).quat for s in np.linspace(0.0, 1.0, 9)]
    z = clear_height(top, quats)
    reach = POST_HALF[0] + CLEARANCE + max(bar_extent(quat_to_mat(q))[0] for q in quats)
    dx = goal[0] - start[0]
    out = []
    for x in (top[0] - np.sign(dx) * reach, top[0] + np.sign(dx) * reach):
        v = line(float(np.clip((x - start[0]) / dx, 0.0, 1.0)))
        out.append(np.r_[v.pos[:2], max(z, v.pos[2]), v.quat])
    return out


def _post_for(start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """The post's top centre for a start and goal pose, or None where the triple is not kept (module docstring)."""
    if abs(goal[0] - start[0]) < MIN_DX or abs(goal[1] - start[1]) > MAX_DY or abs(goal[2] - start[2]) > MAX_DZ:
        return None
    mid = PoseInterpolator(start[:3], start[3:], goal[:3], goal[3:])(0.5)
    top = np.r_[mid.pos[:2], mid.pos[2] - bar_extent(quat_to_mat(mid.quat))[2] + PENETRATION]
    for pose in (start, goal):
        ext = bar_extent(quat_to_mat(pose[3:]))
        if abs(pose[0] - top[0]) - ext[0] - POST_HALF[0] < CLEARANCE:
            return None
    return top


def build_table(seed: int = 0, size: int = TABLE_SIZE) -> dict[str, np.ndarray]:
    """``size`` (start, goal, post) triples drawn from the kept pairs of the ``hard`` pose table
    (see the module docstring): every pair is tested, the detours' poses by one batched IK."""
    from dualarm_env.envs.carry.tasks import hold, pose_table

    poses, qs = pose_table("hard")
    d = poses[None, :, :3] - poses[:, None, :3]
    pairs = np.argwhere((np.abs(d[..., 0]) >= MIN_DX) & (np.abs(d[..., 1]) <= MAX_DY))
    kept, tops, via = [], [], []
    for i, j in pairs:
        top = _post_for(poses[i], poses[j])
        if top is None:
            continue
        v1, v2 = detour(poses[i], poses[j], top)
        across = PoseInterpolator(v1[:3], v1[3:], v2[:3], v2[3:])(0.5)
        kept.append((i, j))
        tops.append(top)
        via += [v1, v2, np.r_[across.pos, across.quat]]
    ok = hold(np.array([pose_from_7("via", v) for v in via]))[1].reshape(-1, 3).all(axis=1)
    good = np.flatnonzero(ok)
    ij = np.array(kept)[good]
    cand = {"start": poses[ij[:, 0]], "q_start": qs[ij[:, 0]], "goal": poses[ij[:, 1]], "top": np.array(tops)[good]}
    carried = _carried_by_the_detour(cand)
    print(
        f"{len(pairs)} pairs apart enough, {len(kept)} with a post clear of start and goal, {len(good)} with a "
        f"holdable detour, {len(carried)} carried along it in simulation"
    )
    if len(carried) < size:
        raise RuntimeError(f"only {len(carried)} triples kept, {size} asked")
    pick = np.sort(np.random.default_rng(seed).choice(carried, size=size, replace=False))
    return {k: v[pick] for k, v in cand.items()}


def _carried_by_the_detour(cand: dict[str, np.ndarray]) -> np.ndarray:
    """Indices of the candidate triples the via-point planner carries to the goal without a
    contact, with the default payload mass and no CoM offset: the detour is feasible for the robot,
    not only holdable at its via poses (near the workspace's edge the closed chain cannot follow it)."""
    import gymnasium as gym

    from dualarm_env.envs.carry.scripted import ViaPointCartesianPolicy

    env = gym.make("DualArmCarryObstacle-v0", action_mode="object", disable_env_checker=True)
    task = env.unwrapped.task_impl  # type: ignore[attr-defined]
    policy = ViaPointCartesianPolicy(env)
    ok = []
    try:
        for k in range(len(cand["start"])):
            task.triples = {name: v[k : k + 1] for name, v in cand.items()}
            obs, _ = env.reset(seed=k, options=dict(object_mass=0.4, com_offset=np.zeros(3)))
            start, info = True, {"is_success": False}
            while True:
                action, _ = policy.predict(obs, episode_start=np.array([start]))
                start = False
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
            if info["is_success"] and info["collision_count"] == 0:
                ok.append(k)
    finally:
        env.close()
    return np.array(ok, dtype=int)


@functools.cache
def obstacle_table() -> dict[str, np.ndarray]:
    """The shipped table (``start`` (N, 7), ``q_start`` (N, 12) [rad], ``goal`` (N, 7), ``top`` (N, 3) [m])."""
    with np.load(TABLE_PATH) as f:
        return {k: f[k] for k in ("start", "q_start", "goal", "top")}


class ObstacleTask(CarryTask):
    """Carry the bar to the goal past a post on the straight path (see the module docstring)."""

    horizon = HORIZON

    obs_fields = (ObsField("obstacle_top", 3, "m", -5.0, 5.0, "centre of the post's top face"),)
    collision_bodies = ("obstacle",)

    def __init__(self, env: Any):
        super().__init__(env)
        self.top = np.zeros(3)
        #: the (start, goal, post) table resets draw from; None: the shipped one (:func:`obstacle_table`)
        self.triples: dict[str, np.ndarray] | None = None
        self._goal = np.zeros(3)
        self._mocap = -1

    def edit_scene(self, spec: Any) -> None:
        body = spec.worldbody.add_body(name="obstacle", mocap=True, pos=[0.38, 0.0, -1.0])
        body.add_geom(
            name="obstacle", type=_box(), size=list(POST_HALF), rgba=[0.35, 0.35, 0.4, 1.0], contype=1, conaffinity=1
        )

    def sample_poses(self, rng, T_start=None, q_start=None):
        if T_start is not None:
            raise InvalidInput(
                "DualArmCarryObstacle-v0 takes no start_pose/goal_pose reset option: its table places the post"
            )
        t = self.triples if self.triples is not None else obstacle_table()
        k = int(rng.integers(len(t["start"])))
        self.top = t["top"][k].copy()
        self._goal = t["goal"][k, :3]
        return pose_from_7("start", t["start"][k]), t["q_start"][k].copy(), pose_from_7("goal", t["goal"][k])

    def reset(self) -> None:
        super().reset()
        env = self.env
        if not np.array_equal(env.goal_pose()[0], self._goal):
            raise InvalidInput("DualArmCarryObstacle-v0 takes no goal_pose reset option: its table places the post")
        if self._mocap < 0:
            self._mocap = int(env.model.body("obstacle").mocapid[0])
        env.data.mocap_pos[self._mocap] = self.top - np.array([0.0, 0.0, POST_HALF[2]])

    def observe(self, out: np.ndarray) -> None:
        out[:] = self.top

    def via_points(self, obs_start: np.ndarray, obs_goal: np.ndarray, obs_task: np.ndarray) -> list[np.ndarray]:
        """The detour's via poses for a planner, from what the observation shows: the bar's pose,
        the goal and this task's entries (the post's top): :func:`detour`."""
        return detour(obs_start, obs_goal, obs_task[:3])


def _box():
    import mujoco

    return mujoco.mjtGeom.mjGEOM_BOX


if __name__ == "__main__":
    import io

    from dualarm_env.common.io import atomic_write_bytes

    buf = io.BytesIO()
    np.savez_compressed(buf, **build_table())  # type: ignore[arg-type]
    atomic_write_bytes(TABLE_PATH, buf.getvalue())  # a stopped build leaves the shipped table whole
    print(f"wrote {TABLE_PATH}")
