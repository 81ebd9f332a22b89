"""One picture of every task of the suite: the via-point planner's episode on the benchmark's first
seed, four frames per task (the start, two moments of the carry, the end), a row per task.

    MUJOCO_GL=egl python tools/task_pictures.py --out results/suite/tasks.png

The goal is the translucent green bar; the obstacle task's post is the grey box. Needs the
``video`` extra (Pillow comes with it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dualarm_env.common.io import atomic_write_bytes
from dualarm_env.envs.suite import TASK_SUITE
from dualarm_env.evaluation.benchmark import SEED_BASE
from dualarm_env.evaluation.video import _font, _label, open_policy, record_episode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/suite/tasks.png", help="PNG file (default: out/suite/tasks.png)")
    ap.add_argument("--policy", default="via", help="any benchmark policy (default: via)")
    ap.add_argument("--size", type=int, nargs=2, default=(240, 180), metavar=("W", "H"), help="frame size [px]")
    opts = ap.parse_args()
    import io

    from PIL import Image

    rows = []
    for task in TASK_SUITE:
        penv = open_policy(opts.policy, camera="overview", width=opts.size[0], height=opts.size[1], task=task)
        try:
            ep = record_episode(penv, SEED_BASE)
        finally:
            penv.close()
        black = [i for i, f in enumerate(ep.frames) if f.mean() < 20]
        if black:  # a GL context freed late once blanked the next env's frames (evaluation/video.PolicyEnv.close)
            raise SystemExit(f"{task}: {len(black)} black frames from frame {black[0]} on: not writing {opts.out}")
        n = len(ep.frames)
        picks = [0, n // 3, (2 * n) // 3, n - 1]
        font = _font(opts.size[1])
        frames = [
            _label(
                ep.frames[i],
                [x for x in (task if k == 0 else "", f"t = {ep.times[i]:.2f} s", ep.outcome if k == 3 else "") if x],
                font,
            )
            for k, i in enumerate(picks)
        ]
        rows.append(np.concatenate(frames, axis=1))
        print(f"{task}: {ep.outcome} at {ep.times[-1]:.2f} s", flush=True)
    buf = io.BytesIO()
    Image.fromarray(np.concatenate(rows, axis=0)).save(buf, format="PNG", optimize=True)
    Path(opts.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(opts.out, buf.getvalue())
    print(f"wrote {opts.out}")


if __name__ == "__main__":
    main()
