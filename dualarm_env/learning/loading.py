"""Trained Stable-Baselines3 policies: the shipped ones, and loading any for evaluation.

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

Saves -- what dualarm-train writes and this module loads, each save's files and manifest, which
saves of a run folder are intact -- are :mod:`dualarm_env.learning.saves`; their functions are
re-exported here under their old names.
"""

from __future__ import annotations

import ast
import json
import pickle
import warnings
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from dualarm_env.common.config import load_yaml, parse_yaml
from dualarm_env.exceptions import ConfigError, ModelLoadError
from dualarm_env.learning.chunking import chunked
from dualarm_env.learning.saves import (
    CHECKPOINT_NAME,
    adopt_save,
    companions,
    copy_save,
    has_manifests,
    latest_model,
    manifest_path,
    prune_replay_buffers,
    read_manifest,
    replay_buffer_of,
    run_saves,
    save_problem,
    write_save,
    zip_timesteps,
)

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
    if CHECKPOINT_NAME.fullmatch(model.name):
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
