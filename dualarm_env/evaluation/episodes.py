"""The benchmark's policies and episodes: resolving policy names, building envs, running episodes in workers.

Used by :mod:`dualarm_env.evaluation.benchmark` (whose docstring says what is measured and how). Workers
are ``spawn``-started processes that import this module, build and cache one (env, policy) per
policy spec, and return episode records; nothing here writes a file.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import math
import multiprocessing
import os
import re
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_env.common.config import load_env_config
from dualarm_env.common.metrics import (
    caps_smoothness,
    first_step_acceleration,
    jerk_ratio,
    log_dimensionless_jerk,
    mean_squared_action_change,
    peak_joint_acceleration,
    rms_joint_jerk,
)
from dualarm_env.control.modes import ACTION_MODES
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.params import PARAM_NAMES, EnvParams
from dualarm_env.envs.carry.primitive import PRIMITIVE_ARGS, PRIMITIVE_ID, action_size, primitive_policy
from dualarm_env.envs.carry.ruckig_carry import RuckigCarryPolicy
from dualarm_env.envs.carry.scripted import (
    QuinticCartesianPolicy,
    QuinticJointPolicy,
    RandomPolicy,
    ViaPointCartesianPolicy,
)
from dualarm_env.envs.carry.toppra_carry import TOPPRACarryPolicy
from dualarm_env.envs.suite import TASK_SUITE
from dualarm_env.evaluation.progress import progress_bar
from dualarm_env.evaluation.task_choice import ENV_ID, bench_env_id
from dualarm_env.exceptions import DualArmError, InvalidInput
from dualarm_env.learning import loading as learned

__all__ = [
    "ENV_ID",
    "SCRIPTED",
    "BenchmarkError",
    "build_policy",
    "env_defaults",
    "make_env",
    "payload_options",
    "progress_bar",
    "resolve_policies",
    "run_episode",
    "run_jobs",
]

MAX_CHUNK = 10  # episodes per worker task (progress granularity; env/policy are cached per worker)
RENDER_ARGS = ("render_mode", "width", "height", "camera_name")


#: Scripted policies: class and default action mode.
SCRIPTED: dict[str, tuple[Any, str]] = {
    "joint": (QuinticJointPolicy, "master"),
    "cartesian": (QuinticCartesianPolicy, "object"),
    # the Cartesian quintic replanned whenever the observed goal changes: segments through via points
    "via": (ViaPointCartesianPolicy, "object"),
    "random": (RandomPolicy, "master"),
    # Ruckig's jerk-limited online trajectory of the bar's pose (needs the planners extra; not in the default run)
    "ruckig": (RuckigCarryPolicy, "object"),
    # TOPP-RA: time-optimal along the via-point path under joint limits (planners extra; not in the default run)
    "toppra": (TOPPRACarryPolicy, "master"),
}


class BenchmarkError(DualArmError, ValueError):
    """Bad benchmark input (policy name, model file, option); raised before any episode runs."""


# ---------------------------------------------------------------------------------------------
# Envs, policies and one episode (these run in the worker processes)
# ---------------------------------------------------------------------------------------------
def make_env(env_kwargs: dict, time_limit: int, env_id: str = ENV_ID) -> gym.Env:
    """``gym.make(env_id, max_episode_steps=time_limit, **env_kwargs)`` (a task of the suite).

    The horizon goes only to gym.make (the TimeLimit, which the env's elapsed-time observation
    follows); ``env_kwargs`` must not hold ``max_episode_steps``.
    """
    return gym.make(env_id, max_episode_steps=time_limit, disable_env_checker=True, **env_kwargs)


_CACHE: dict[str, tuple[gym.Env, Any]] = {}  # per process: policy key -> (env, policy)


def build_policy(spec: dict):
    """(env, policy) for a policy spec; policy None for ``random`` (one RandomPolicy per episode).

    A scripted spec with a ``duration`` [s] (not None) builds ``cls(env, duration=duration)``: a
    quintic planner with that fixed plan duration; a ``duration_scale`` builds
    ``cls(env, duration_scale=...)``: its default duration times that factor.
    """
    env_id = spec.get("env_id", ENV_ID)
    env = make_env(spec["env_kwargs"], spec["time_limit"], env_id)
    if spec["kind"] == "learned":
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        import torch

        torch.set_num_threads(1)
        loaded = learned.load_policy(spec["model"])
        return env, loaded if spec.get("primitive") is None else primitive_policy(env, loaded, **spec["primitive"])
    cls = SCRIPTED[spec["scripted"]][0]
    if cls is RandomPolicy:
        return env, None
    kw = {} if spec.get("duration") is None else {"duration": float(spec["duration"])}
    if spec.get("duration_scale") is not None:
        kw["duration_scale"] = float(spec["duration_scale"])
    if spec["plan_mode"] != spec["env_kwargs"]["action_mode"]:  # the ablation's joint plan in free mode
        plan_env = make_env({**spec["env_kwargs"], "action_mode": spec["plan_mode"]}, spec["time_limit"], env_id)
        policy = cls(plan_env, **kw)
        plan_env.close()
        return env, policy
    return env, cls(env, **kw)


def payload_options(payload: dict | None, seed: int, env_kwargs: dict) -> dict | None:
    """reset() options for a fixed payload: both entries set (see the module docstring)."""
    if not payload:
        return None
    rng = np.random.default_rng([seed, 7])
    mass = payload.get("mass")
    com = payload.get("com_offset")
    if mass is None:
        mass = float(rng.uniform(*env_kwargs["object_mass_range"]))
    if com is None:
        r = env_kwargs["com_offset_range"]
        com = rng.uniform(-r, r, 3)
    return dict(object_mass=float(mass), com_offset=np.asarray(com, dtype=float))


def _defined(fn, *args) -> float | None:
    """``fn(*args)`` as a float; None where it is undefined (InvalidInput) or not finite."""
    try:
        v = float(fn(*args))
    except InvalidInput:  # too few samples, a path that does not move, q back where it started
        return None
    return v if math.isfinite(v) else None


def _smoothness(q: np.ndarray, qd: np.ndarray, p: np.ndarray, actions: np.ndarray, dt: float) -> dict:
    """The record's :mod:`dualarm_env.common.metrics` entries (joints q [rad], qd [rad/s], object path p [m])."""
    return dict(
        rms_joint_jerk=_defined(rms_joint_jerk, q, dt),
        jerk_ratio=_defined(jerk_ratio, q, dt),
        peak_joint_acceleration=_defined(peak_joint_acceleration, qd, dt),
        first_step_acceleration=_defined(first_step_acceleration, qd, dt),
        object_ldlj=_defined(log_dimensionless_jerk, p, dt),
        action_change=_defined(mean_squared_action_change, actions),
        caps_smoothness=_defined(caps_smoothness, actions),
    )


def _joint_state(env) -> np.ndarray:
    """Both arms' simulated joint angles [rad] and velocities [rad/s] (24,): the motion itself,
    not the observation (which may be noisy or delayed with the env's sim-to-real knobs on)."""
    return np.concatenate([env.data.qpos[:12], env.data.qvel[:12]])


def run_episode(env: gym.Env, policy, seed: int, options: dict | None = None, keep_trace: bool = False):
    """Run one episode; return (record without "policy", trace or None).

    ``policy`` is anything with SB3's ``predict`` (or None: a :class:`RandomPolicy` seeded with
    ``seed``). The trace holds the time [s], the master arm's joint angles ``obs[OBS["q_left"]]``
    and velocities ``obs[OBS["qd_left"]]`` and the object positions ``obs[OBS["object_pos"]]``,
    reset observation included.
    """
    if policy is None:
        policy = RandomPolicy(env, seed=seed)
    obs, _ = env.reset(seed=int(seed), options=options)
    dt = float(env.unwrapped.dt)  # type: ignore[attr-defined]
    u = env.unwrapped
    obs_list, states = [obs], [_joint_state(u)]
    actions, forces, collisions, depths, grips = [], [], [], [], []
    info: dict[str, Any] = {}
    total, t_success, start = 0.0, None, True
    while True:
        action, _ = policy.predict(obs, state=None, episode_start=np.array([start]), deterministic=True)
        start = False
        action = np.asarray(action, dtype=np.float32).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        obs_list.append(obs)
        states.append(_joint_state(u))
        actions.append(action)
        forces.append(abs(float(info["internal_force"])))
        grips.append(max(info["grasp_force"]))
        collisions.append(int(info["collision_count"]))
        depths.append(float(info["collision_depth"]))
        total += float(reward)
        if info["is_success"] and t_success is None:
            t_success = len(actions) * dt
        if terminated or truncated:
            break
    hist = np.asarray(obs_list, dtype=float)
    joints = np.asarray(states)
    q, qd, p = joints[:, :12], joints[:, 12:], hist[:, OBS["object_pos"]]
    goal = hist[0, OBS["goal_pos"]]
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    straight = float(np.linalg.norm(goal - p[0]))

    rec = dict(
        seed=int(seed),
        success=t_success is not None,
        steps=len(actions),
        time_to_success=t_success,
        final_pos_error=float(info["pos_error"]),
        final_rot_error=math.degrees(float(info["rot_error"])),
        grasp_broken=bool(info["grasp_broken"]),
        peak_internal_force=max(forces),
        mean_internal_force=float(np.mean(forces)),
        peak_grasp_force=float(max(grips)),
        **_smoothness(q, qd, p, np.asarray(actions), dt),
        path_length=path,
        path_ratio=path / straight if straight > 0 else None,
        joint_energy=float(np.sum(qd[1:] ** 2) * dt),
        collided=any(n > 0 for n in collisions),
        collision_steps=sum(n > 0 for n in collisions),
        max_collision_depth=max(depths),
        physics_error=info.get("physics_error"),
        **{"return": total},
    )
    trace = None
    if keep_trace:
        trace = {
            "t": np.arange(len(hist)) * dt,
            "q_master": hist[:, OBS["q_left"]],
            "qd_master": hist[:, OBS["qd_left"]],
            "p": p,
            "seed": int(seed),
            "success": rec["success"],
            "steps": len(actions),
            "grasp_broken": rec["grasp_broken"],
        }
    return rec, trace


def _run_chunk(spec: dict, seeds: list[int], trace_seed: int | None) -> tuple[list[dict], dict | None]:
    """Worker task: one policy spec, a chunk of seeds. Returns (records, trace of trace_seed or None)."""
    # everything build_policy reads: one process may run several tasks (dualarm-suite, --workers 1)
    built = (
        "env_id",
        "env_kwargs",
        "time_limit",
        "kind",
        "model",
        "scripted",
        "duration",
        "duration_scale",
        "plan_mode",
    )
    key = repr((spec["key"], *(spec.get(k) for k in built)))
    if key not in _CACHE:
        _CACHE[key] = build_policy(spec)
    env, policy = _CACHE[key]
    records, trace = [], None
    for seed in seeds:
        opts = payload_options(spec.get("payload"), seed, spec["env_kwargs"])
        rec, tr = run_episode(env, policy, seed, opts, keep_trace=seed == trace_seed)
        rec = dict(policy=spec["name"], **(spec.get("labels") or {}), **rec)
        records.append(rec)
        trace = tr if tr is not None else trace
    return records, trace


def _worker_init() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # between chunks: see _worker_chunk


def _worker_chunk(spec: dict, seeds: list[int], trace_seed: int | None) -> tuple[list[dict], dict | None]:
    """:func:`_run_chunk` in a worker process, which Ctrl-C stops while it runs a chunk.

    A Ctrl-C in a terminal reaches the command and its workers. A worker running a chunk stops it
    (the KeyboardInterrupt goes back to the command as the chunk's result); a worker waiting for
    its next chunk ignores it, instead of dying with a traceback, and exits when the command
    shuts the pool down.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _run_chunk(spec, seeds, trace_seed)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_jobs(
    specs: list[dict],
    seeds: list[int],
    workers: int,
    trace: bool = False,
    desc: str = "episodes",
    on_progress: Callable[[list[dict]], None] | None = None,
):
    """Run every spec on every seed; return (records ordered by spec then seed, {spec key: trace}).

    ``on_progress``, if given, is called after every finished chunk with the records finished so
    far (in the same order), so a caller can write them before the run ends: an exception or a
    Ctrl-C then loses at most the chunks still running.
    """
    chunk = max(1, min(MAX_CHUNK, math.ceil(len(seeds) / (2 * workers))))
    tasks = [(s, seeds[i : i + chunk], seeds[0] if trace else None) for s in specs for i in range(0, len(seeds), chunk)]
    results: dict[tuple[str, int], list[dict]] = {}
    traces: dict[str, dict] = {}

    def ordered() -> list[dict]:
        keys = [(s["key"], seeds[i]) for s in specs for i in range(0, len(seeds), chunk)]
        return [r for k in keys if k in results for r in results[k]]

    def finished(spec: dict, chunk_seeds: list[int], recs: list[dict], tr: dict | None) -> None:
        results[(spec["key"], chunk_seeds[0])] = recs
        if tr is not None:
            traces[spec["key"]] = tr
        bar.update(len(chunk_seeds))
        if on_progress is not None:
            on_progress(ordered())

    bar = progress_bar(len(specs) * len(seeds), desc)
    try:
        if workers == 1:
            for spec, chunk_seeds, ts in tasks:
                finished(spec, chunk_seeds, *_run_chunk(spec, chunk_seeds, ts))
        else:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold torch threads
            with cf.ProcessPoolExecutor(
                max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_worker_init
            ) as pool:
                futures = {pool.submit(_worker_chunk, *t): t for t in tasks}
                try:
                    for fut in cf.as_completed(futures):
                        spec, chunk_seeds, _ = futures[fut]
                        finished(spec, chunk_seeds, *fut.result())
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()
    records = ordered()
    if len(records) != len(specs) * len(seeds):  # every chunk returns one record per seed
        raise RuntimeError(f"{len(records)} episode records for {len(specs)} policies x {len(seeds)} seeds")
    return records, traces


# ---------------------------------------------------------------------------------------------
# Resolving policy names into specs (main process; everything is checked here)
# ---------------------------------------------------------------------------------------------
def env_defaults() -> dict:
    """The env's default parameters (:class:`~dualarm_env.envs.carry.params.EnvParams`), the horizon filled in.

    ``max_episode_steps`` is the registered TimeLimit's (250) when the parameters leave it to gym.make.
    """
    d = EnvParams().as_dict()
    if d["max_episode_steps"] is None:
        d["max_episode_steps"] = gym.spec(ENV_ID).max_episode_steps
    return d


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "policy"


def _looks_like_path(name: str) -> bool:
    return name.endswith(".zip") or "/" in name or os.sep in name or Path(name).exists()


def _training_env_kwargs(name: str, cfg: dict, opts: argparse.Namespace) -> tuple[dict, int | None]:
    """The env arguments a learned policy was trained with (a preset resolved) and its run's horizon."""
    train_kwargs = dict(cfg.get("env_kwargs") or {})
    preset = train_kwargs.pop("config", None)
    if preset:  # an env preset named in env_kwargs: explicit arguments beat its keys, as in the env
        try:
            values, _ = load_env_config(preset, allowed=set(PARAM_NAMES))
        except DualArmError as exc:
            raise BenchmarkError(f"policy {name!r}: cannot read its env config preset {preset!r}: {exc}") from exc
        train_kwargs = {**values, **train_kwargs}
    for k in RENDER_ARGS:
        train_kwargs.pop(k, None)
    # the horizon is gym.make's max_episode_steps only; an old run also stored it as an env argument
    kw_horizon = train_kwargs.pop("max_episode_steps", None)
    if not cfg and opts.action_mode:
        train_kwargs["action_mode"] = opts.action_mode
    return train_kwargs, cfg.get("max_episode_steps") or kw_horizon


def _check_spaces(
    name: str,
    zip_path: Path,
    loaded: learned.LoadedPolicy,
    env_kwargs: dict,
    time_limit: int,
    env_id: str,
    primitive: dict | None = None,
) -> int:
    """Build the policy's env once: its spaces must match the model's (a primitive's action: its
    parameters); returns the env's action size."""
    try:
        env = make_env(env_kwargs, time_limit, env_id)
    except (InvalidInput, TypeError, ValueError) as exc:
        raise BenchmarkError(f"policy {name!r}: cannot build its env with {env_kwargs}: {exc}") from exc
    try:
        m = loaded.model
        act = env.action_space  # a primitive's: its parameters
        if primitive is not None:
            act = gym.spaces.Box(-1, 1, (action_size(bool(primitive.get("detour", False))),))
        for what, ms, es in (
            ("observation", m.observation_space, env.observation_space),
            ("action", m.action_space, act),
        ):
            if getattr(ms, "shape", None) != es.shape:
                raise BenchmarkError(
                    f"policy {name!r} ({zip_path}): the model's {what} space has shape {getattr(ms, 'shape', ms)}, "
                    f"but {env_id} with action_mode={env_kwargs['action_mode']!r} has {what} shape {es.shape}"
                )
        if loaded.obs_rms is not None:
            rms: Any = loaded.obs_rms.obs_rms
            obs_shape: Any = env.observation_space.shape
            if getattr(rms, "mean", np.zeros(obs_shape)).shape != obs_shape:
                raise BenchmarkError(
                    f"policy {name!r}: its VecNormalize statistics have shape {rms.mean.shape}, "
                    f"the env's observations {env.observation_space.shape}"
                )
        return int(env.action_space.shape[0])  # type: ignore[index]
    finally:
        env.close()


def _learned_spec(name: str, path: Path, opts: argparse.Namespace, base_kwargs: dict) -> dict:
    """Load the model once here: check it loads and its spaces match the env it will run in."""
    try:
        zip_path = learned.resolve_model(path)
    except DualArmError as exc:
        raise BenchmarkError(f"policy {name!r}: {exc}") from exc
    if not zip_path.is_file():
        raise BenchmarkError(f"policy {name!r}: model file {str(zip_path)!r} does not exist")
    try:
        loaded = learned.load_policy(zip_path)
    except DualArmError as exc:
        raise BenchmarkError(f"policy {name!r}: {exc}") from exc
    cfg = loaded.config or {}
    env_id = bench_env_id(opts)
    trained_on = cfg.get("env_id", ENV_ID)
    if trained_on not in (*TASK_SUITE, PRIMITIVE_ID):
        raise BenchmarkError(
            f"policy {name!r} was trained on {trained_on!r}, not a task of the suite ({', '.join(TASK_SUITE)})"
        )
    train_kwargs, horizon = _training_env_kwargs(name, cfg, opts)
    # a movement primitive's model acts once per carry, through its primitive, in object mode
    primitive = {k: train_kwargs.pop(k) for k in PRIMITIVE_ARGS if k in train_kwargs}
    if trained_on == PRIMITIVE_ID:
        horizon, train_kwargs["action_mode"] = None, "object"
    defaults = env_defaults()
    train_ranges = {
        "object_mass_range": tuple(train_kwargs.get("object_mass_range", defaults["object_mass_range"])),
        "com_offset_range": float(train_kwargs.get("com_offset_range", defaults["com_offset_range"])),
    }
    env_kwargs = {**train_kwargs, **base_kwargs}  # the benchmark's task and payload distribution win
    env_kwargs.setdefault("action_mode", defaults["action_mode"])
    if trained_on != env_id:  # another task of the suite: its own horizon (the spaces must match)
        horizon = TASK_SUITE[env_id].max_episode_steps
    time_limit = int(horizon or defaults["max_episode_steps"])
    n_act = _check_spaces(
        name, zip_path, loaded, env_kwargs, time_limit, env_id, primitive if trained_on == PRIMITIVE_ID else None
    )
    return {
        "name": name,
        "env_id": env_id,
        "kind": "learned",
        "model": str(zip_path),
        "env_kwargs": env_kwargs,
        "time_limit": time_limit,
        "plan_mode": env_kwargs["action_mode"],
        "train_ranges": train_ranges,
        "n_act": n_act,
        "primitive": primitive if trained_on == PRIMITIVE_ID else None,
    }


#: A scripted planner with a fixed plan duration [s], ``cartesian@1.5s``, ``joint@0.8s``, or its
#: default duration scaled, ``cartesian@x0.8`` (the base of the residual policies); ``ruckig@x0.8`` time-scales
#: Ruckig's limits, ``ruckig@1.5s`` sets its minimum duration.
_NUMBER = r"(\d+(?:\.\d*)?|\.\d+)"
_TIMED = re.compile(rf"(joint|cartesian|via|ruckig)@(?:{_NUMBER}s|x{_NUMBER})")


def _scripted_spec(
    name: str, base: str, duration: float | None, opts: argparse.Namespace, base_kwargs: dict, defaults: dict
) -> dict:
    """Spec of the scripted policy ``base`` (a SCRIPTED name), its plan fixed to ``duration`` [s] if given."""
    cls, mode = SCRIPTED[base]
    mode = opts.action_mode or mode
    if mode not in cls.supported_modes:
        raise BenchmarkError(
            f"policy {name!r} ({cls.__name__}) does not support --action-mode {mode!r}; "
            f"supported: {', '.join(cls.supported_modes)}"
        )
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise BenchmarkError(f"policy {name!r}: the plan duration must be a finite number > 0 [s]")
    env_id = bench_env_id(opts)
    return dict(
        name=name,
        env_id=env_id,
        kind="scripted",
        scripted=base,
        duration=duration,
        env_kwargs={**base_kwargs, "action_mode": mode},
        time_limit=int(TASK_SUITE[env_id].max_episode_steps),
        plan_mode=mode,
        train_ranges=dict(
            object_mass_range=tuple(defaults["object_mass_range"]),
            com_offset_range=float(defaults["com_offset_range"]),
        ),
        n_act=ACTION_MODES[mode].size,
    )


def resolve_policies(names: list[str], opts: argparse.Namespace, base_kwargs: dict) -> list[dict]:
    """Policy specs (picklable dicts) for the requested names; BenchmarkError on any bad one."""
    shipped = learned.shipped_policies()
    defaults = env_defaults()
    specs, seen = [], set()
    for raw in names:
        name = raw.strip()
        if not name:
            raise BenchmarkError(f"--policies has an empty name: {','.join(names)!r}")
        timed = _TIMED.fullmatch(name)
        if name in SCRIPTED or timed:
            base = timed.group(1) if timed else name
            duration = float(timed.group(2)) if timed and timed.group(2) else None
            spec = _scripted_spec(name, base, duration, opts, base_kwargs, defaults)
            if timed and timed.group(3):
                scale = float(timed.group(3))
                if not 0 < scale <= 4:
                    raise BenchmarkError(f"policy {name!r}: the duration scale must be in (0, 4]")
                spec["duration_scale"] = scale
        elif name in shipped:
            spec = _learned_spec(name, shipped[name], opts, base_kwargs)
        elif _looks_like_path(name):
            p = Path(name)
            if not p.exists():
                raise BenchmarkError(f"policy {name!r}: model file {str(p)!r} does not exist")
            label = (p.parent.name if p.name == "model.zip" else p.stem) if p.suffix == ".zip" else p.name
            label = safe_name(label)
            while label in seen or label in SCRIPTED or label in shipped:
                label += "_model"
            spec = _learned_spec(label, p, opts, base_kwargs)
        else:
            valid = list(SCRIPTED) + list(shipped)
            raise BenchmarkError(
                f"unknown policy {name!r}: valid names are {', '.join(valid)}, "
                "a planner with a fixed duration (joint@<T>s, cartesian@<T>s, via@<T>s, ruckig@<T>s, e.g. cartesian@1.5s) or "
                "a scaled one (joint@x<k>, cartesian@x<k>, ruckig@x<k>, e.g. cartesian@x0.8), "
                "or a path to an SB3 model .zip / run folder (dualarm-train or rl-baselines3-zoo)"
            )
        if spec["name"] in seen:
            raise BenchmarkError(f"policy {spec['name']!r} is listed twice in --policies")
        seen.add(spec["name"])
        spec["key"] = spec["name"]
        specs.append(spec)
    return specs
