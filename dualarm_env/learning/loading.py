"""Trained Stable-Baselines3 policies: the shipped ones, and loading any for evaluation.

(Over 600 lines for now: it also holds the save manifests the trainer and the loader share; they
are to move next to the trainer's saves.)

This module does not import the trainer (:mod:`dualarm_env.learning.train`); Stable-Baselines3 is
imported only when a model is loaded, so ``import dualarm_env.learning.loading`` is cheap.

* :func:`shipped_policies`: the policies that ship with the package
  (``dualarm_env/assets/policies/<name>/``: ``model.zip``, ``vecnormalize.pkl``, ``config.yaml``,
  ``RECORD.md``, ``eval_log.csv``), by name.
* :func:`load_policy`: a shipped policy's name, a run folder or a model zip ->
  :class:`LoadedPolicy`, whose ``predict`` takes raw observations.

Observation normalisation (VecNormalize): :func:`load_policy` never silently evaluates a model
on raw observations it was not trained on. It looks for the statistics, in this order:

* a checkpoint ``<prefix>_<N>_steps.zip``: its matching ``<prefix>_vecnormalize_<N>_steps.pkl``
  beside it (what SB3's ``CheckpointCallback`` writes, for dualarm-train and rl-baselines3-zoo alike);
* any other zip: ``vecnormalize.pkl`` beside it (dualarm-train's run folder), then
  rl-baselines3-zoo's layout: ``<run>/<env_id>/vecnormalize.pkl`` beside ``<run>/<env_id>.zip``
  (then the same file in any ``<run>/<sub>/`` that holds a zoo ``config.yml``).

And for the config that says whether the model was trained with normalisation: dualarm-train's
``config.yaml`` (key ``normalize``) beside the model or, for a checkpoint in ``<run>/checkpoints/``,
in the run folder; rl-baselines3-zoo's ``<run>/<env_id>/config.yml`` (key ``normalize``: a bool,
a mapping or a ``"dict(norm_obs=..., ...)"`` string; its ``!!python/object/apply:collections.OrderedDict``
tag is read without running any code). Statistics found: they are used. None found: if a
config says the observations were normalised, :class:`~dualarm_env.exceptions.ModelLoadError`
names every path looked at; if there is no config at all, a ``UserWarning`` says the model runs
on raw observations; if the config says no normalisation, raw observations are right.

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

import ast
import contextlib
import datetime as _dt
import functools
import hashlib
import json
import os
import pickle
import re
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dualarm_env.common.config import load_yaml, parse_yaml
from dualarm_env.common.io import atomic_write_text
from dualarm_env.exceptions import ConfigError, ModelLoadError, OutputError
from dualarm_env.learning.chunking import chunked

if TYPE_CHECKING:  # pragma: no cover
    import gymnasium as gym
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize

__all__ = [
    "ALGO_NAMES",
    "POLICY_DIR",
    "LoadedPolicy",
    "ModelLoadError",
    "adopt_save",
    "algo_class",
    "algo_from_zip",
    "companions",
    "copy_save",
    "has_manifests",
    "latest_model",
    "load_model",
    "load_policy",
    "load_vecnormalize",
    "manifest_path",
    "normalizes_observations",
    "prune_replay_buffers",
    "read_manifest",
    "read_zoo_config",
    "replay_buffer_of",
    "resolve_model",
    "run_saves",
    "save_problem",
    "shipped_policies",
    "write_save",
    "zip_timesteps",
]

#: Folder of the shipped policies: ``<name>/model.zip`` (+ ``vecnormalize.pkl``, ``config.yaml``, ...).
POLICY_DIR = Path(str(resources.files("dualarm_env") / "assets" / "policies"))
#: The trainer's algorithms (train_schema.ALGOS, without importing SB3 here); ``caps`` is
#: :class:`dualarm_env.learning.algos.caps.CAPSSAC`, SB3's SAC with a regularised actor; ``sbx_sac`` SBX's SAC (JAX, optional).
ALGO_NAMES = ("sac", "td3", "ppo", "caps", "sbx_sac")
_CHECKPOINT = re.compile(r"(.*)_(\d+)_steps\.zip")
MANIFEST_FORMAT = "dualarm-train save 1"
_ZOO_TAG = "!!python/object/apply:collections.OrderedDict"


def shipped_policies() -> dict[str, Path]:
    """name -> folder of every shipped policy (a folder of :data:`POLICY_DIR` holding a ``model.zip``)."""
    if not POLICY_DIR.is_dir():
        return {}
    return {d.name: d for d in sorted(POLICY_DIR.iterdir()) if (d / "model.zip").is_file()}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of an algorithm name (``sac``, ``td3``, ``ppo``; ``caps``: :class:`~dualarm_env.learning.algos.caps.CAPSSAC`)."""
    if algo not in ALGO_NAMES:
        raise ConfigError(f"unknown algo {algo!r}: expected one of {sorted(ALGO_NAMES)}")
    if algo == "caps":
        from dualarm_env.learning.algos.caps import CAPSSAC

        return CAPSSAC
    if algo == "sbx_sac":
        from dualarm_env.learning.algos.sbx import sbx_sac

        return sbx_sac()
    import stable_baselines3

    return getattr(stable_baselines3, algo.upper())


# ---------------------------------------------------------------------------------------------
# Model files
# ---------------------------------------------------------------------------------------------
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


def algo_from_zip(path: Path) -> str:
    """The algorithm of an SB3 model zip, from its policy class's module (``caps``: SAC's policy, with CAPS weights saved)."""
    zip_timesteps(path)  # clear error if missing/corrupt
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    module = data.get("policy_class", {}).get("__module__", "")
    if module.startswith("sbx.sac."):  # SBX's SAC (before SB3's: the module names share ".sac.")
        return "sbx_sac"
    if ".sac." in module and "caps_temporal" in data:  # CAPSSAC saves its attributes beside SAC's
        return "caps"
    for name in ALGO_NAMES:
        if f".{name}." in module:
            return name
    raise ModelLoadError(f"cannot tell the algorithm of {str(path)!r} (policy module {module!r}): pass algo=")


def companions(model_path: Path) -> tuple[Path, Path]:
    """(replay buffer, VecNormalize) files saved with a model: ``model.zip``'s or a checkpoint's."""
    model_path = Path(model_path)
    m = _CHECKPOINT.fullmatch(model_path.name)
    if m:
        prefix, steps = m.groups()
        d = model_path.parent
        return d / f"{prefix}_replay_buffer_{steps}_steps.pkl", d / f"{prefix}_vecnormalize_{steps}_steps.pkl"
    return model_path.with_name("replay_buffer.pkl"), model_path.with_name("vecnormalize.pkl")


def load_model(algo: str, path: Path, **kwargs) -> BaseAlgorithm:
    """``ALGO.load`` with a clear ModelLoadError naming the file."""
    path = Path(path)
    cls = algo_class(algo)
    if not path.is_file():
        raise ModelLoadError(f"model file {str(path)!r} does not exist")
    try:
        return cls.load(str(path), **kwargs)
    except Exception as exc:  # noqa: BLE001  (zipfile, pickle, torch and key errors)
        raise ModelLoadError(f"cannot load {algo} model {str(path)!r}: {type(exc).__name__}: {exc}") from exc


def load_vecnormalize(path: Path, venv: VecEnv | None = None) -> VecNormalize:
    """VecNormalize statistics from ``path``, wrapping ``venv`` if given (else attached to no env)."""
    try:
        with Path(path).open("rb") as f:
            vn = pickle.load(f)  # what VecNormalize.load does, without requiring an env
        if venv is not None:
            vn.set_venv(venv)
    except Exception as exc:  # noqa: BLE001  (pickle errors come in many types)
        raise ModelLoadError(f"cannot load VecNormalize statistics {str(path)!r}: {type(exc).__name__}: {exc}") from exc
    return vn


# ---------------------------------------------------------------------------------------------
# Saves: each file atomic, the manifest last; which saves of a run folder are intact
# ---------------------------------------------------------------------------------------------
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
        m = _CHECKPOINT.fullmatch(p.name)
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


# ---------------------------------------------------------------------------------------------
# Finding a model, its config and its statistics
# ---------------------------------------------------------------------------------------------
def _zoo_param_dirs(run: Path) -> list[Path]:
    """rl-baselines3-zoo's ``<run>/<env_id>/`` folders (holding config.yml or vecnormalize.pkl)."""
    if not run.is_dir():
        return []
    return [
        d
        for d in sorted(run.iterdir())
        if d.is_dir() and ((d / "config.yml").is_file() or (d / "vecnormalize.pkl").is_file())
    ]


def _model_in(folder: Path) -> Path:
    """The model zip of a run folder: dualarm-train's model.zip, else zoo's ``<env_id>.zip``."""
    if (folder / "model.zip").is_file():
        return folder / "model.zip"
    zoo = [d.with_suffix(".zip") for d in _zoo_param_dirs(folder) if d.with_suffix(".zip").is_file()]
    if len(zoo) == 1:
        return zoo[0]
    raise ModelLoadError(
        f"no model in folder {str(folder)!r}: expected {str(folder / 'model.zip')!r} (dualarm-train) or "
        "<env_id>.zip beside an <env_id>/ folder holding config.yml (rl-baselines3-zoo)"
        + (f"; found several: {[str(p) for p in zoo]}: pass the zip" if zoo else "")
    )


def resolve_model(name_or_path: str | Path) -> Path:
    """The model zip that a shipped policy's name, a run folder or a zip path means."""
    p = Path(name_or_path)
    if p.is_dir():
        return _model_in(p)
    if p.is_file() or p.suffix == ".zip":
        return p
    shipped = shipped_policies()
    if isinstance(name_or_path, str) and name_or_path in shipped:
        return _model_in(shipped[name_or_path])
    raise ModelLoadError(
        f"policy {str(name_or_path)!r} is neither an existing run folder or model zip nor a shipped policy; "
        f"shipped policies: {sorted(shipped)}"
    )


def _stats_candidates(model: Path) -> list[Path]:
    """Where the VecNormalize statistics of a model may be, in order (see the module docstring)."""
    _, beside = companions(model)
    if _CHECKPOINT.fullmatch(model.name):
        return [beside]
    out = [beside, model.parent / model.stem / "vecnormalize.pkl"]
    out += [d / "vecnormalize.pkl" for d in _zoo_param_dirs(model.parent) if (d / "config.yml").is_file()]
    return list(dict.fromkeys(out))


def _config_candidates(model: Path) -> list[tuple[Path, str]]:
    """(path, format) of the configs that may describe a model: ours ("run"), zoo's ("zoo")."""
    out = [(model.parent / "config.yaml", "run")]
    if model.parent.name == "checkpoints":
        out.append((model.parent.parent / "config.yaml", "run"))
    runs = [model.parent] + ([model.parent.parent] if model.parent.name == "checkpoints" else [])
    for run in runs:
        out.append((run / model.stem / "config.yml", "zoo"))
        out += [(d / "config.yml", "zoo") for d in _zoo_param_dirs(run)]
    return list(dict.fromkeys(out))


def read_zoo_config(path: Path) -> dict:
    """An rl-baselines3-zoo ``config.yml`` as a dict (its OrderedDict tag read as data, never run)."""
    text = Path(path).read_text()
    ordered = text.lstrip().startswith(_ZOO_TAG)
    if ordered:
        text = text.lstrip()[len(_ZOO_TAG) :]
    data = parse_yaml(text, f"rl-baselines3-zoo config {str(path)!r}")
    if ordered:  # [[[key, value], ...]]: the OrderedDict constructor's one argument, its items
        try:
            data = {k: v for k, v in data[0]}
        except (TypeError, ValueError, IndexError, KeyError) as exc:
            raise ConfigError(f"rl-baselines3-zoo config {str(path)!r} is not a list of (key, value) pairs") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"rl-baselines3-zoo config {str(path)!r} must be a mapping, got {type(data).__name__}")
    return data


def _find_config(model: Path) -> tuple[dict, Path | None, str | None]:
    for path, kind in _config_candidates(model):
        if path.is_file():
            data = load_yaml(path, "run config") if kind == "run" else read_zoo_config(path)
            return (data if isinstance(data, dict) else {}), path, kind
    return {}, None, None


def _zoo_normalize_kwargs(value: str) -> dict | None:
    """``"dict(norm_obs=False, ...)"`` or ``"{'norm_obs': False}"`` -> dict; None if not literal."""
    try:
        node = ast.parse(value, mode="eval").body
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords}
        out = ast.literal_eval(node)
        return out if isinstance(out, dict) else None
    except (SyntaxError, ValueError, TypeError):
        return None


def normalizes_observations(config: dict) -> bool:
    """Whether a run config (ours or zoo's) says observations were normalised (VecNormalize norm_obs)."""
    value = config.get("normalize", False)
    if isinstance(value, str):
        value = _zoo_normalize_kwargs(value)
        if value is None:  # not a literal: assume normalised, the safe side
            return True
    if isinstance(value, dict):
        return bool(value.get("norm_obs", True))
    return bool(value)


# ---------------------------------------------------------------------------------------------
# load_policy
# ---------------------------------------------------------------------------------------------
@dataclass
class LoadedPolicy:
    """What :func:`load_policy` returns.

    Attributes:
        model: the SB3 algorithm (SAC/TD3/PPO, CAPSSAC; a dualarm-imitate --chunk run's in a ChunkedModel).
        obs_rms: the VecNormalize statistics (a VecNormalize with ``training=False``,
            ``norm_reward=False`` and no env attached) or None when the run did not normalise.
        env: when ``load_policy`` got an ``env``: it as a VecEnv (a gym.Env is put in a
            DummyVecEnv), wrapped with the statistics when there are any, ready for
            ``stable_baselines3.common.evaluation.evaluate_policy(p.model, p.env)``; else None.
        config: the run's config (dualarm-train's ``config.yaml`` or zoo's ``config.yml``) as a
            dict, {} if none was found.
        path: the model file that was loaded.
        stats_path: the VecNormalize file used, or None.
        config_path: the config file read, or None.
    """

    model: BaseAlgorithm
    obs_rms: VecNormalize | None
    env: VecEnv | None
    config: dict
    path: Path
    stats_path: Path | None = None
    config_path: Path | None = None

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """``model.predict`` on RAW observations (normalised here if the run used VecNormalize)."""
        if self.obs_rms is not None:
            obs = self.obs_rms.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def _find_stats(model: Path, config: dict, config_path: Path | None) -> Path | None:
    """The statistics file, None when there are none and that is right (or only warned about)."""
    looked = _stats_candidates(model)
    for p in looked:
        if p.is_file():
            return p
    if config_path is None:
        warnings.warn(
            f"no VecNormalize statistics and no run config for {str(model)!r}: evaluating on RAW observations "
            f"(looked for statistics at {[str(p) for p in looked]} and for a config at "
            f"{[str(p) for p, _ in _config_candidates(model)]})",
            UserWarning,
            stacklevel=3,
        )
    elif normalizes_observations(config):
        raise ModelLoadError(
            f"{str(config_path)!r} says the model {str(model)!r} was trained on normalised observations "
            f"(normalize: {config.get('normalize')!r}), but no VecNormalize statistics were found; looked at: "
            + ", ".join(repr(str(p)) for p in looked)
        )
    return None


def load_policy(
    name_or_path: str | Path, env: gym.Env | VecEnv | None = None, algo: str | None = None, device: str = "cpu"
) -> LoadedPolicy:
    """Load a trained model (+ its VecNormalize statistics) for evaluation.

    ``name_or_path``: a shipped policy's name (:func:`shipped_policies`, e.g. ``"sac_master_lowpass"``),
    a run folder (dualarm-train's, loads ``model.zip``; rl-baselines3-zoo's, loads ``<env_id>.zip``)
    or a model zip (``model.zip``, a checkpoint ``model_<N>_steps.zip``, ...). An existing path wins
    over a shipped name. The algorithm comes from the run's config.yaml, else ``algo``, else the
    zip's policy class. Statistics and config are looked up as the module docstring says.

    Returns a :class:`LoadedPolicy` (``.predict(raw_obs)``, ``.model``, ``.env``, ...). Raises
    :class:`~dualarm_env.exceptions.ModelLoadError` naming the file when a model or statistics
    file is missing or unreadable, or when the config says normalised and no statistics exist.
    """
    path = resolve_model(name_or_path)
    if not path.is_file():
        raise ModelLoadError(f"model file {str(path)!r} does not exist")
    config, config_path, kind = _find_config(path)
    algo = (config.get("algo") if kind == "run" else None) or algo or algo_from_zip(path)
    model = chunked(config, load_model(algo, path, device=device))  # unchanged unless a --chunk run
    stats_path = _find_stats(path, config, config_path)
    obs_rms = vec = None
    if stats_path is not None:
        obs_rms = load_vecnormalize(stats_path)
        obs_rms.training, obs_rms.norm_reward = False, False
    if env is not None:
        from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

        vec = env if isinstance(env, VecEnv) else DummyVecEnv([lambda: env])
        if stats_path is not None:
            vec = load_vecnormalize(stats_path, vec)
            vec.training, vec.norm_reward = False, False
    return LoadedPolicy(model, obs_rms, vec, config, path, stats_path=stats_path, config_path=config_path)
