"""Episodes in LeRobot's on-disk dataset format, version 3.0 (what ``lerobot`` 0.4 reads).

LeRobot itself does not install beside this package's torch (it asks for ``torch < 2.11``), so
the files are written here with pyarrow, following LeRobot's own layout
(``lerobot/datasets/utils.py``: ``INFO_PATH``, ``DEFAULT_DATA_PATH``, ``DEFAULT_EPISODES_PATH``,
``DEFAULT_TASKS_PATH``, ``STATS_PATH``; the per-feature statistics of ``compute_stats.py``)::

    meta/info.json                                codebase_version v3.0, fps, features, totals
    meta/stats.json                               min, max, mean, std, count, q01..q99 per feature
    meta/tasks.parquet                            one task (its text is the index), task_index 0
    meta/episodes/chunk-000/file-000.parquet      per episode: index, length, frame range, seed
    data/chunk-000/file-000.parquet               one row per frame

A frame is the state the policy saw and the action it took: ``observation.state`` (the env's
observation), ``action``, ``next.reward``, ``next.done``, ``next.success``, ``timestamp`` [s],
``frame_index``, ``episode_index``, ``index``, ``task_index``; with cameras (``dualarm-demos
--cameras``), ``observation.images.<camera>``: an ``image`` feature (height, width, 3), stored as
LeRobot stores images without video, a ``{bytes: PNG, path}`` struct per frame, with per-channel
statistics of the pixel values scaled to [0, 1], shape (3, 1, 1). The folder is written under a
temporary name and renamed into place.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CODEBASE_VERSION", "write_lerobot", "read_lerobot"]

CODEBASE_VERSION = "v3.0"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"


def _stats(x: np.ndarray) -> dict[str, Any]:
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    out: dict[str, Any] = {
        "min": x.min(0).tolist(),
        "max": x.max(0).tolist(),
        "mean": x.mean(0).tolist(),
        "std": x.std(0).tolist(),
        "count": [len(x)],
    }
    out.update({k: np.quantile(x, q, axis=0).tolist() for k, q in QUANTILES.items()})
    return out


IMAGE_KEY = "observation.images.{}"


def _png(image: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return buf.getvalue()


def _image_stats(images: list[np.ndarray]) -> dict[str, Any]:
    """Per-channel statistics of pixel values / 255, shaped (3, 1, 1) like LeRobot's."""
    x = np.concatenate([im.reshape(-1, 3) for im in images]).astype(np.float64) / 255.0
    s = _stats(x)
    return {k: [[[v]] for v in vals] if k != "count" else vals for k, vals in s.items()}


def _frames(episodes, fps: int) -> dict[str, np.ndarray]:
    cols: dict[str, list] = {k: [] for k in ("observation.state", "action", "next.reward", "next.done", "next.success")}
    idx: dict[str, list] = {k: [] for k in ("timestamp", "frame_index", "episode_index")}
    for e, ep in enumerate(episodes):
        n = len(ep.actions)
        cols["observation.state"].append(ep.obs[:n])
        cols["action"].append(ep.actions)
        cols["next.reward"].append(ep.rewards)
        cols["next.done"].append(ep.terminations | ep.truncations)
        cols["next.success"].append(ep.infos["is_success"][1:])
        idx["timestamp"].append(np.arange(n) / fps)
        idx["frame_index"].append(np.arange(n))
        idx["episode_index"].append(np.full(n, e))
    out = {k: np.concatenate(v) for k, v in {**cols, **idx}.items()}
    out["index"] = np.arange(len(out["timestamp"]))
    out["task_index"] = np.zeros(len(out["timestamp"]), dtype=np.int64)
    return out


_DTYPES = {
    "observation.state": "float32",
    "action": "float32",
    "next.reward": "float32",
    "next.done": "bool",
    "next.success": "bool",
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}


def _features(frames: dict[str, np.ndarray]) -> dict[str, dict]:
    feats = {}
    for k, dt in _DTYPES.items():
        shape = list(frames[k].shape[1:]) or [1]
        feats[k] = {"dtype": dt, "shape": shape, "names": None}
    return feats


def _cameras(episodes) -> list[str]:
    names = list(episodes[0].images) if episodes else []
    if any(list(ep.images) != names for ep in episodes):
        raise ValueError("every episode must have images of the same cameras")
    return names


def _table(frames: dict[str, np.ndarray], episodes=(), cameras=()):
    import pyarrow as pa

    arrays = {}
    for k, dt in _DTYPES.items():
        v = frames[k].astype(dt)
        if v.ndim == 2:
            arrays[k] = pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
        else:
            arrays[k] = pa.array(v)
    image_type = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    for cam in cameras:  # the image each observation.state row was taken with
        rows = [{"bytes": _png(im), "path": None} for ep in episodes for im in ep.images[cam][: len(ep.actions)]]
        arrays[IMAGE_KEY.format(cam)] = pa.array(rows, type=image_type)
    return pa.table(arrays)


def _episodes_table(episodes, frames: dict[str, np.ndarray], task: str):
    import pyarrow as pa

    lengths = np.array([len(ep.actions) for ep in episodes])
    ends = np.cumsum(lengths)
    rows = {
        "episode_index": np.arange(len(episodes)),
        "tasks": [[task] for _ in episodes],
        "length": lengths,
        "data/chunk_index": np.zeros(len(episodes), dtype=np.int64),
        "data/file_index": np.zeros(len(episodes), dtype=np.int64),
        "dataset_from_index": ends - lengths,
        "dataset_to_index": ends,
        "meta/episodes/chunk_index": np.zeros(len(episodes), dtype=np.int64),
        "meta/episodes/file_index": np.zeros(len(episodes), dtype=np.int64),
        "seed": np.array([ep.seed for ep in episodes]),
        "success": np.array([ep.success for ep in episodes]),
    }
    return pa.table({k: pa.array(v) for k, v in rows.items()})


def write_lerobot(episodes, root: Path, fps: int, meta: dict, task: str | None = None) -> Path:
    """Write ``episodes`` (:class:`dualarm_env.datasets.demos.Episode`) as a LeRobot v3.0 dataset at ``root``."""
    import pandas as pd
    import pyarrow.parquet as pq

    root = Path(root)
    task = task or f"carry the bar to the goal pose ({meta.get('task', 'default')} task)"
    frames = _frames(episodes, fps)
    cameras = _cameras(episodes)
    staging = root.with_name(f".{root.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    for sub in ("data/chunk-000", "meta/episodes/chunk-000"):
        (staging / sub).mkdir(parents=True)
    pq.write_table(_table(frames, episodes, cameras), staging / DATA_FILE)
    pq.write_table(_episodes_table(episodes, frames, task), staging / EPISODES_FILE)
    pd.DataFrame({"task_index": [0]}, index=pd.Index([task], name="task")).to_parquet(staging / "meta/tasks.parquet")
    features = _features(frames)
    for cam in cameras:
        h, w, c = episodes[0].images[cam].shape[1:]
        features[IMAGE_KEY.format(cam)] = {
            "dtype": "image",
            "shape": [h, w, c],
            "names": ["height", "width", "channels"],
        }
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "dualarm_zhuang",
        "total_episodes": len(episodes),
        "total_frames": int(len(frames["index"])),
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": int(fps),
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
        "dualarm_env": meta,
    }
    (staging / "meta/info.json").write_text(json.dumps(info, indent=2))
    stats = {k: _stats(frames[k]) for k in ("observation.state", "action", "next.reward")}
    for cam in cameras:
        stats[IMAGE_KEY.format(cam)] = _image_stats([ep.images[cam][: len(ep.actions)] for ep in episodes])
    flat = {f"{k}/{s}": v for k, d in stats.items() for s, v in d.items()}
    (staging / "meta/stats.json").write_text(json.dumps(flat, indent=2))
    shutil.rmtree(root, ignore_errors=True)
    os.replace(staging, root)
    return root


def read_lerobot(root: Path) -> dict[str, Any]:
    """Read a dataset written by :func:`write_lerobot` (or any single-file v3.0 one) back:
    ``info``, ``episodes`` and ``frames`` (column -> numpy array; ``image`` features decoded to
    (frames, height, width, 3) uint8); checks the totals agree."""
    import io

    import pyarrow.parquet as pq
    from PIL import Image

    root = Path(root)
    info = json.loads((root / "meta/info.json").read_text())
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise ValueError(f"{root}: codebase_version {info.get('codebase_version')!r}, expected {CODEBASE_VERSION!r}")
    data = pq.read_table(root / DATA_FILE)
    images = {k for k, f in info["features"].items() if f["dtype"] == "image"}
    frames = {}
    for name in data.column_names:
        if name in images:
            rows = data.column(name).to_pylist()
            frames[name] = np.stack([np.asarray(Image.open(io.BytesIO(r["bytes"])).convert("RGB")) for r in rows])
        else:
            frames[name] = np.asarray(data.column(name).to_pylist())
    episodes = pq.read_table(root / EPISODES_FILE).to_pydict()
    if len(frames["index"]) != info["total_frames"] or len(episodes["episode_index"]) != info["total_episodes"]:
        raise ValueError(f"{root}: info.json's totals disagree with the parquet files")
    return {"info": info, "episodes": episodes, "frames": frames}
