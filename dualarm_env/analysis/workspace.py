"""Workspace analysis: which torso layout and grasp let both arms hold the most object poses.

For every candidate (direction of joint 1's axis at the shoulder, shoulder separation, and how
each hand holds the object) this script measures, with the D-H model of ``dualarm_env.robot.kinematics``:

* ``pos_volume_l``: volume [litre] of object positions in front of the torso (x >= 0.08 m,
  grid of 2.5 cm) at which both arms reach the
  object's two grasp frames with the object level (object frame = world orientation);
* ``full_pose_frac``: over those positions, the fraction of orientations drawn uniformly within
  25 deg of level (12 per position, seeded) that both arms can also hold;
* ``manip_median``: the median over held level poses of min(left, right) manipulability |det J|.

The candidate with the largest ``pos_volume_l * full_pose_frac`` is what
``kinematics.BASE_LAYOUT`` and ``model.GRASP`` use. For that layout, a second pass picks the task
centre (``model.HOME_OBJECT_POS``): over a grid of candidate centres, the fraction of poses of
the default task box (+-4/5/4 cm, tilt <= 10 deg; 150 draws each, seeded) that both arms hold with
a 0.05 rad margin from every joint limit and manipulability >= 2e-4; the centre maximising that
fraction times the median manipulability is chosen.

Run: ``dualarm-workspace [--out DIR]`` (or ``python -m dualarm_env.analysis.workspace``; about 12 minutes on 2
cores; ``--centre-only`` runs the second pass alone for the layout in ``kinematics``); writes
``workspace_analysis.csv``, ``task_centre.csv`` and ``workspace_analysis.png`` to ``--out``
(default ``out/workspace``; the committed ones are in ``results/workspace``).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import time
from pathlib import Path

import numpy as np

from dualarm_env.common.io import atomic_write_bytes, atomic_write_text, ensure_writable
from dualarm_env.envs.carry.tasks import random_tilts
from dualarm_env.robot import kinematics as K

GRID = 0.025  # [m]
N_ORI = 12
MAX_TILT = np.deg2rad(25.0)

# Joint 1's axis at the left shoulder, and a base x axis (joint 1's zero).
BASE_DIRECTIONS = {
    "up": ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
    "outward": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "forward": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}
# Left hand's tool frame axes (x6 = tool direction, z6 = joint 6 axis) in the object frame.
# The object frame: x forward, y from the right hand to the left hand, z up at a level pose.
GRASPS = {
    "inward_z_up": ((0, -1, 0), (0, 0, 1)),
    "inward_z_fwd": ((0, -1, 0), (1, 0, 0)),
    "down_z_fwd": ((0, 0, -1), (1, 0, 0)),
    "down_z_side": ((0, 0, -1), (0, 1, 0)),
    "forward_z_up": ((1, 0, 0), (0, 0, 1)),
    "forward_z_side": ((1, 0, 0), (0, 1, 0)),
}


def grasp_rotation(x6, z6) -> np.ndarray:
    x6, z6 = np.asarray(x6, float), np.asarray(z6, float)
    return np.column_stack([x6, np.cross(z6, x6), z6])


def holdable(left, right, obj_T_l, obj_T_r, world_T_obj):
    """Both arms' IK for a batch of object poses: (ok (N,), min manipulability (N,))."""
    ok = np.ones(len(world_T_obj), bool)
    manip = np.full(len(world_T_obj), np.inf)
    for arm, obj_T_hand in ((left, obj_T_l), (right, obj_T_r)):
        base_T = np.linalg.inv(arm.world_T_base) @ world_T_obj @ obj_T_hand
        # Reject targets beyond the arm's reach before paying for IK.
        far = np.linalg.norm(base_T[:, :3, 3] - [0, 0, arm.d[0]], axis=1) > arm.reach - arm.d[0]
        idx = np.flatnonzero(ok & ~far)
        ok[far] = False
        if len(idx):
            res = K.ik(arm, base_T[idx], None, max_iter=100, restarts=4)
            ok[idx[~res.converged]] = False
            manip[idx] = np.minimum(manip[idx], K.manipulability(arm, res.q))
    return ok, np.where(ok, manip, 0.0)


def evaluate(base_name, shoulder_y, grasp_name, rng):
    z_axis, x_axis = BASE_DIRECTIONS[base_name]
    left, right = K.make_arms(shoulder_y, 0.40, z_axis, x_axis)
    half_width = shoulder_y  # grasp points straight in front of the shoulders
    obj_T_l = np.eye(4)
    obj_T_l[:3, :3] = grasp_rotation(*GRASPS[grasp_name])
    obj_T_l[:3, 3] = (0.0, half_width, 0.0)
    obj_T_r = K.MIRROR @ obj_T_l @ K.MIRROR
    xs = np.arange(0.08, 0.50 + 1e-9, GRID)  # in front of the torso (front face at x = 0.04 m)
    zs = np.arange(0.00, 0.85 + 1e-9, GRID)
    ys = np.arange(-0.30, 0.30 + 1e-9, GRID)
    P = np.array(list(itertools.product(xs, ys, zs)))
    T = np.tile(np.eye(4), (len(P), 1, 1))
    T[:, :3, 3] = P
    ok, manip = holdable(left, right, obj_T_l, obj_T_r, T)
    n_ok = int(ok.sum())
    full = 0.0
    if n_ok:
        Pk = np.repeat(P[ok], N_ORI, axis=0)
        Tt = np.tile(np.eye(4), (len(Pk), 1, 1))
        Tt[:, :3, 3] = Pk
        Tt[:, :3, :3] = random_tilts(len(Pk), MAX_TILT, rng)
        ok_t, _ = holdable(left, right, obj_T_l, obj_T_r, Tt)
        full = float(ok_t.mean())
    return dict(
        base=base_name,
        shoulder_y=shoulder_y,
        grasp=grasp_name,
        pos_volume_l=n_ok * GRID**3 * 1e3,
        full_pose_frac=full,
        score_l=n_ok * GRID**3 * 1e3 * full,
        manip_median=float(np.median(manip[ok])) if n_ok else 0.0,
        centroid=P[ok].mean(axis=0).round(3).tolist() if n_ok else None,
    )


def _write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def layout_pass(out: Path) -> dict:
    """The 18 layout x grasp candidates, then shoulder separations for the best."""
    rng = np.random.default_rng(0)
    rows = []
    t0 = time.time()
    for base_name, grasp_name in itertools.product(BASE_DIRECTIONS, GRASPS):
        rows.append(evaluate(base_name, 0.12, grasp_name, rng))
        print(f"[{time.time() - t0:6.1f}s] {rows[-1]}", flush=True)
    best = max(rows, key=lambda r: r["score_l"])
    for sy in (0.08, 0.16, 0.20):
        rows.append(evaluate(best["base"], sy, best["grasp"], rng))
        print(f"[{time.time() - t0:6.1f}s] {rows[-1]}", flush=True)
    _write_csv(out / "workspace_analysis.csv", rows)
    plot(rows, out / "workspace_analysis.png")
    best = max(rows, key=lambda r: r["score_l"])
    print("best:", best)
    return best


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = [r for r in rows if r["shoulder_y"] == 0.12]
    labels = [f"{r['base']}\n{r['grasp']}" for r in first]
    fig, axes = plt.subplots(3, 1, figsize=(12, 9), sharex=True)
    for ax, key, title in zip(
        axes,
        ("pos_volume_l", "full_pose_frac", "manip_median"),
        ("holdable level positions [litre]", "fraction of tilts <= 25 deg also held", "median min |det J|"),
    ):
        ax.bar(range(len(first)), [r[key] for r in first], color="tab:blue")
        ax.set_ylabel(title, fontsize=8)
    axes[-1].set_xticks(range(len(first)), labels, rotation=90, fontsize=7)
    fig.suptitle("Dual-arm workspace by shoulder direction and grasp (shoulder_y = 0.12 m)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def task_centre_pass(rng, out: Path) -> dict:
    """Fraction of default-task poses holdable around candidate centres, current layout."""
    from dualarm_env.robot import model as M

    left, right = K.LEFT_ARM, K.RIGHT_ARM
    obj_T_l, obj_T_r = M.object_T_hand("left"), M.object_T_hand("right")
    half = np.array([0.04, 0.05, 0.04])
    rows = []
    for cx, cz in itertools.product(np.arange(0.30, 0.401, 0.02), np.arange(0.26, 0.341, 0.02)):
        n = 150
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, :3, 3] = np.array([cx, 0.0, cz]) + rng.uniform(-1, 1, (n, 3)) * half
        T[:, :3, :3] = random_tilts(n, np.deg2rad(10.0), rng)
        ok = np.ones(n, bool)
        manip = np.full(n, np.inf)
        for arm, obj_T_hand in ((left, obj_T_l), (right, obj_T_r)):
            res = K.ik(arm, np.linalg.inv(arm.world_T_base) @ T @ obj_T_hand, None, max_iter=100, restarts=4)
            margin = np.all((res.q > arm.q_min + 0.05) & (res.q < arm.q_max - 0.05), axis=1)
            w = K.manipulability(arm, res.q)
            ok &= res.converged & margin & (w >= 2e-4)
            manip = np.minimum(manip, w)
        rows.append(
            dict(
                cx=round(cx, 3),
                cz=round(cz, 3),
                held_frac=float(ok.mean()),
                manip_median=float(np.median(manip[ok])) if ok.any() else 0.0,
            )
        )
        print(rows[-1], flush=True)
    _write_csv(out / "task_centre.csv", rows)
    # Holdable and away from singularities both matter: maximise their product.
    best = max(rows, key=lambda r: r["held_frac"] * r["manip_median"])
    print("best task centre:", best)
    return best


def cli(argv: list[str] | None = None) -> int:
    """Console entry point ``dualarm-workspace``."""
    ap = argparse.ArgumentParser(prog="dualarm-workspace", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=Path("out/workspace"),
        help="output folder (default: out/workspace; the committed results: results/workspace)",
    )
    ap.add_argument(
        "--centre-only",
        action="store_true",
        help="only the task-centre pass, for the layout in dualarm_env.robot.kinematics",
    )
    args = ap.parse_args(argv)
    ensure_writable(args.out, "--out")
    if args.centre_only:
        task_centre_pass(np.random.default_rng(1), args.out)
    else:
        layout_pass(args.out)
        print("(task centre pass: rerun with --centre-only after setting the layout in kinematics.py)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
