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
``frame_index``, ``episode_index``, ``index``, ``task_index``. State only (no camera frames).
The folder is written under a temporary name and renamed into place.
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


def _table(frames: dict[str, np.ndarray]):
    import pyarrow as pa

    arrays = {}
    for k, dt in _DTYPES.items():
        v = frames[k].astype(dt)
        if v.ndim == 2:
            arrays[k] = pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
        else:
            arrays[k] = pa.array(v)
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
    staging = root.with_name(f".{root.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    for sub in ("data/chunk-000", "meta/episodes/chunk-000"):
        (staging / sub).mkdir(parents=True)
    pq.write_table(_table(frames), staging / DATA_FILE)
    pq.write_table(_episodes_table(episodes, frames, task), staging / EPISODES_FILE)
    pd.DataFrame({"task_index": [0]}, index=pd.Index([task], name="task")).to_parquet(staging / "meta/tasks.parquet")
    features = _features(frames)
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
    flat = {f"{k}/{s}": v for k, d in stats.items() for s, v in d.items()}
    (staging / "meta/stats.json").write_text(json.dumps(flat, indent=2))
    shutil.rmtree(root, ignore_errors=True)
    os.replace(staging, root)
    return root


def read_lerobot(root: Path) -> dict[str, Any]:
    """Read a dataset written by :func:`write_lerobot` (or any single-file v3.0 one) back:
    ``info``, ``episodes`` and ``frames`` (column -> numpy array); checks the totals agree."""
    import pyarrow.parquet as pq

    root = Path(root)
    info = json.loads((root / "meta/info.json").read_text())
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise ValueError(f"{root}: codebase_version {info.get('codebase_version')!r}, expected {CODEBASE_VERSION!r}")
    data = pq.read_table(root / DATA_FILE)
    frames = {name: np.asarray(data.column(name).to_pylist()) for name in data.column_names}
    episodes = pq.read_table(root / EPISODES_FILE).to_pydict()
    if len(frames["index"]) != info["total_frames"] or len(episodes["episode_index"]) != info["total_episodes"]:
        raise ValueError(f"{root}: info.json's totals disagree with the parquet files")
    return {"info": info, "episodes": episodes, "frames": frames}
