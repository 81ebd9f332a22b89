"""Saves of a trained model: what dualarm-train writes and :mod:`dualarm_env.learning.loading` reads.

Saves (what dualarm-train writes, :func:`write_save`): one save is a model zip with the replay
buffer and VecNormalize statistics saved at the same moment, each file written atomically (a
temporary file in the same folder, then ``os.replace``), and a manifest (:func:`manifest_path`:
``model.json``, ``model_<N>_steps.json``) that lists each file with its size and SHA-256. A save
is intact (:func:`save_problem`) when its manifest exists and every file matches it, so a save
cut short, by ``kill -9`` or a full disk, is never taken for a complete one. The statistics sit
beside their model (:func:`companions`); the replay buffer -- the whole buffer, often far larger
than the model -- is one file per run folder, ``replay_buffer.pkl``, which only the newest save
lists (:func:`replay_buffer_of`, :func:`prune_replay_buffers`); older dualarm-train versions kept
one beside each checkpoint. :func:`latest_model` is the newest intact save of a run folder; in a
folder written before manifests existed, the newest readable zip.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import hashlib
import json
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dualarm_env.common.io import atomic_write_text
from dualarm_env.exceptions import ModelLoadError, OutputError

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = [
    "CHECKPOINT_NAME",
    "MANIFEST_FORMAT",
    "REPLAY_BUFFER",
    "adopt_save",
    "companions",
    "copy_save",
    "has_manifests",
    "latest_model",
    "manifest_path",
    "prune_replay_buffers",
    "read_manifest",
    "replay_buffer_of",
    "run_saves",
    "save_problem",
    "write_save",
    "zip_timesteps",
]

#: A checkpoint's file name, ``<prefix>_<N>_steps.zip`` (what SB3's CheckpointCallback writes).
#: The run folder's one replay buffer file, rewritten by every save (SAC/TD3).
REPLAY_BUFFER = "replay_buffer.pkl"
CHECKPOINT_NAME = re.compile(r"(.*)_(\d+)_steps\.zip")
MANIFEST_FORMAT = "dualarm-train save 1"


def zip_timesteps(path: Path) -> int:
    """num_timesteps stored in an SB3 model zip, without loading the networks."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as z:
            return int(json.loads(z.read("data"))["num_timesteps"])
    except Exception as exc:  # noqa: BLE001
        raise ModelLoadError(
            f"model file {str(path)!r} is not a readable SB3 model: {type(exc).__name__}: {exc}"
        ) from exc


def companions(model_path: Path) -> tuple[Path, Path]:
    """(replay buffer, VecNormalize) files saved with a model: ``model.zip``'s or a checkpoint's."""
    model_path = Path(model_path)
    m = CHECKPOINT_NAME.fullmatch(model_path.name)
    if m:
        prefix, steps = m.groups()
        d = model_path.parent
        return d / f"{prefix}_replay_buffer_{steps}_steps.pkl", d / f"{prefix}_vecnormalize_{steps}_steps.pkl"
    return model_path.with_name(REPLAY_BUFFER), model_path.with_name("vecnormalize.pkl")


def manifest_path(model_path: Path) -> Path:
    """The manifest of the save whose model is ``model_path``: ``model.json``, ``model_<N>_steps.json``."""
    return Path(model_path).with_suffix(".json")


def _role_paths(model_path: Path) -> dict[str, Path]:
    replay, vecnormalize = companions(model_path)
    return {"model": Path(model_path), "replay_buffer": replay, "vecnormalize": vecnormalize}


def _digest(path: Path, fsync: bool = False) -> dict[str, Any]:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
        if fsync:
            os.fsync(f.fileno())
    return {"bytes": Path(path).stat().st_size, "sha256": h.hexdigest()}


def _staged_file(path: Path, write: Callable[[str], Any]) -> tuple[Path, dict[str, Any]]:
    """``write(tmp)`` to a temporary file beside ``path``, fsynced, not yet renamed; (tmp, its manifest entry).

    :mod:`dualarm_env.common.io` writes bytes held in memory; SB3's savers take a path (a replay buffer
    is hundreds of MB), hence this twin of :func:`~dualarm_env.common.io.atomic_write_bytes`.
    """
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(name)
        entry = _digest(tmp, fsync=True)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates the file 0600
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):  # a full disk: the older saves are intact
            raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from exc
        raise
    return tmp, {"name": path.name, **entry}


def _atomic_file(path: Path, write: Callable[[str], Any]) -> dict[str, Any]:
    """:func:`_staged_file`, then ``os.replace`` onto ``path``; its manifest entry."""
    tmp, entry = _staged_file(path, write)
    try:
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from exc
    return entry


def _write_manifest(path: Path, data: dict[str, Any]) -> Path:
    data = {"format": MANIFEST_FORMAT, **data, "written": _dt.datetime.now().isoformat(timespec="seconds")}
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")
    _fsync_folder(path.parent)
    return path


def _fsync_folder(folder: Path) -> None:
    """The renames in ``folder`` reach the disk (a folder cannot be opened on Windows: skipped)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        os.fsync(fd)
        os.close(fd)


def read_manifest(model_path: Path) -> dict[str, Any] | None:
    """The manifest of a save as a dict; None if there is none or it is unreadable."""
    try:
        data = json.loads(manifest_path(model_path).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(data, dict) and data.get("format") == MANIFEST_FORMAT and isinstance(data.get("files"), dict)
    return data if ok else None


def write_save(model: BaseAlgorithm, model_path: Path, replay_buffer: Path | None = None) -> Path:
    """Save ``model``, its replay buffer and VecNormalize statistics as one save; return its manifest.

    ``replay_buffer``: where the buffer goes (dualarm-train: the run folder's ``replay_buffer.pkl``,
    for every save; default: :func:`companions`). The manifest (``timesteps``, ``transitions`` in
    the buffer, each file's name relative to the model's folder, size and SHA-256) is written
    before the new buffer is renamed over the old one: until the rename this save does not match
    its manifest and the previous save still matches the old buffer, so a save cut short at any
    point leaves one intact save with its buffer. An older manifest of the same name is removed
    first: while its files are rewritten, the save is incomplete.
    """
    paths = _role_paths(model_path)
    manifest_path(model_path).unlink(missing_ok=True)
    files = {"model": _atomic_file(paths["model"], model.save)}
    rb = getattr(model, "replay_buffer", None)
    target, staged = Path(replay_buffer or paths["replay_buffer"]), None
    try:
        if rb is not None:
            staged, entry = _staged_file(target, model.save_replay_buffer)  # type: ignore[attr-defined]
            files["replay_buffer"] = {**entry, "name": os.path.relpath(target, Path(model_path).parent)}
        vn = model.get_vec_normalize_env()
        if vn is not None:
            files["vecnormalize"] = _atomic_file(paths["vecnormalize"], vn.save)
        transitions = None if rb is None else (rb.buffer_size if rb.full else rb.pos) * rb.n_envs
        data = {"timesteps": int(model.num_timesteps), "transitions": transitions, "files": files}
        done = _write_manifest(manifest_path(model_path), data)
        if staged is not None:
            os.replace(staged, target)
            _fsync_folder(target.parent)
    finally:
        if staged is not None:
            staged.unlink(missing_ok=True)  # already renamed, or a save that failed
    return done


def copy_save(src_model: Path, dst_model: Path) -> Path:
    """Copy an intact save to the names of ``dst_model`` (a run folder's ``model.zip``, ...), manifest last."""
    src = read_manifest(src_model)
    if src is None:
        raise OutputError(f"cannot copy the save {str(src_model)!r}: it has no manifest")
    dst = read_manifest(dst_model)
    if dst is not None and dst["files"] == _renamed(src["files"], dst_model) and save_problem(dst_model, True) is None:
        return manifest_path(dst_model)  # already there
    manifest_path(dst_model).unlink(missing_ok=True)
    targets, files = _role_paths(dst_model), {}
    for role, entry in src["files"].items():
        source = Path(src_model).parent / entry["name"]
        if source.resolve() == targets[role].resolve():  # the run folder's one replay buffer: listed, not copied
            files[role] = {**entry, "name": targets[role].name}
            continue
        files[role] = _atomic_file(targets[role], functools.partial(shutil.copyfile, source))
        if files[role]["sha256"] != entry["sha256"]:
            raise OutputError(f"copying {str(source)!r} to {str(targets[role])!r} changed it (SHA-256 differs)")
    data = {k: v for k, v in src.items() if k not in ("format", "files", "written")}
    source = os.path.relpath(src_model, Path(dst_model).parent)
    return _write_manifest(manifest_path(dst_model), {**data, "copied_from": source, "files": files})


def _renamed(files: dict[str, Any], model_path: Path) -> dict[str, Any]:
    names = _role_paths(model_path)
    return {role: {**e, "name": names[role].name} for role, e in files.items()}


def save_problem(model_path: Path, strict: bool | None = None, ignore_buffer: bool = False) -> str | None:
    """Why the save of ``model_path`` is not intact; None when it is.

    ``strict`` (default: whether its run folder holds any manifest): the manifest must exist and
    every file it lists must have its size and SHA-256. Not strict (a folder from before
    manifests): the zip must be readable and pass its CRC checks. ``ignore_buffer``: the replay
    buffer the manifest lists is not checked (is the rest of the save intact?).
    """
    model_path = Path(model_path)
    if strict is None:
        strict = has_manifests(_run_folder_of(model_path))
    if not strict:
        return _zip_problem(model_path)
    data = read_manifest(model_path)
    if data is None:
        if manifest_path(model_path).exists():
            return f"its manifest {manifest_path(model_path).name} is unreadable"
        return f"incomplete: no manifest {manifest_path(model_path).name} (the save did not finish)"
    if data["files"].get("model", {}).get("name") != model_path.name:
        return f"its manifest {manifest_path(model_path).name} describes another save"
    for role, entry in data["files"].items():
        if ignore_buffer and role == "replay_buffer":
            continue
        p = model_path.parent / entry["name"]
        if not p.is_file():
            return f"{p.name} is missing"
        if p.stat().st_size != entry["bytes"]:
            return f"{p.name} has {p.stat().st_size} bytes, {entry['bytes']} were saved (truncated or overwritten)"
        if _digest(p)["sha256"] != entry["sha256"]:
            return f"{p.name} is not the file that was saved (its SHA-256 differs)"
    return None


def _zip_problem(path: Path) -> str | None:
    try:
        zip_timesteps(path)
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except ModelLoadError as exc:
        return str(exc)
    except Exception as exc:  # noqa: BLE001  (zlib and zipfile errors)
        return f"not a readable zip: {type(exc).__name__}: {exc}"
    return None if bad is None else f"its member {bad!r} is damaged (CRC)"


def _run_folder_of(model_path: Path) -> Path:
    parent = Path(model_path).parent
    return parent.parent if parent.name == "checkpoints" else parent


def has_manifests(run_dir: Path) -> bool:
    """Whether a run folder holds any save manifest (then a save without one is incomplete)."""
    run_dir = Path(run_dir)
    return manifest_path(run_dir / "model.zip").exists() or any((run_dir / "checkpoints").glob("*_steps.json"))


def run_saves(run_dir: Path) -> list[Path]:
    """The model zips of a run folder's saves, newest first: ``model.zip`` and ``checkpoints/*_steps.zip``.

    Ordered by timesteps (a checkpoint's from its name, model.zip's from its manifest or zip; an
    unreadable one first: it may be the newest); at equal timesteps model.zip first. Not checked:
    see :func:`save_problem`.
    """
    run_dir = Path(run_dir)
    found: list[tuple[float, int, Path]] = []
    final = run_dir / "model.zip"
    if final.exists():
        data = read_manifest(final)
        try:
            steps: float = int(data["timesteps"]) if data else zip_timesteps(final)
        except (ModelLoadError, KeyError, TypeError, ValueError):
            steps = float("inf")
        found.append((steps, 1, final))
    for p in (run_dir / "checkpoints").glob("*_steps.zip"):
        m = CHECKPOINT_NAME.fullmatch(p.name)
        if m:
            found.append((int(m.group(2)), 0, p))
    return [p for *_, p in sorted(found, key=lambda t: (t[0], t[1]), reverse=True)]


def latest_model(run_dir: Path) -> Path:
    """The model zip of the newest intact save in a run folder (:func:`save_problem`); ModelLoadError if none."""
    run_dir = Path(run_dir)
    saves = run_saves(run_dir)
    if not saves:
        raise ModelLoadError(
            f"no model to resume in {str(run_dir)!r}: expected {str(run_dir / 'model.zip')!r} or checkpoints/*_steps.zip"
        )
    strict = has_manifests(run_dir)
    problems = []
    for p in saves:
        problem = save_problem(p, strict)
        if problem is None:
            return p
        problems.append(f"{str(p)!r}: {problem}")
    raise ModelLoadError(f"no intact save to resume in {str(run_dir)!r}: " + "; ".join(problems))


def adopt_save(model_path: Path) -> Path:
    """Write the manifest of a save made before manifests existed, for its files as they are now."""
    files = {role: {"name": p.name, **_digest(p)} for role, p in _role_paths(model_path).items() if p.is_file()}
    data = {"timesteps": zip_timesteps(model_path), "transitions": None, "adopted": True, "files": files}
    return _write_manifest(manifest_path(model_path), data)


def replay_buffer_of(model_path: Path) -> Path | None:
    """The replay buffer file of a save: the one its manifest lists (None: it lists none); for a save
    without a manifest (a folder from before manifests), :func:`companions`'s if it exists."""
    data = read_manifest(model_path)
    if data is not None:
        entry = data["files"].get("replay_buffer")
        return None if entry is None else Path(model_path).parent / entry["name"]
    legacy = companions(model_path)[0]
    return legacy if legacy.is_file() else None


def prune_replay_buffers(keep: Path) -> list[Path]:
    """After the save of ``keep``, no other save of its run folder keeps a replay buffer (each is the whole buffer).

    Every other save's manifest that lists a buffer is rewritten without it (the save stays intact:
    model and statistics), then that buffer file is deleted unless it is ``keep``'s (a run folder
    keeps one; an older version's checkpoint buffer goes here). Returns the deleted files.
    """
    keep_buffer = replay_buffer_of(keep)
    kept = keep_buffer.resolve() if keep_buffer is not None else None
    run, deleted = _run_folder_of(keep), []
    for model in run_saves(run):
        data = read_manifest(model)
        if model == Path(keep) or data is None or "replay_buffer" not in data["files"]:
            continue
        buffer = model.parent / data["files"].pop("replay_buffer")["name"]
        rest = {k: v for k, v in data.items() if k not in ("format", "written")}
        _write_manifest(manifest_path(model), {**rest, "replay_buffer_pruned": True})
        if buffer.resolve() != kept and buffer.exists():
            buffer.unlink()
            deleted.append(buffer)
    return deleted
