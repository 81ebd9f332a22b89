"""Benchmark scripted against learned policies on ``DualArmCarry-v0``: success, accuracy, smoothness, forces.

Usage (from the repo root; ``python -m train.benchmark`` works the same)::

    python train/benchmark.py                                  # every policy, 100 episodes each
    python train/benchmark.py --policies joint,random --episodes 20 --task hard
    python train/benchmark.py --policies joint,runs/my_run/model.zip --mass 0.45 --com-offset 0 0.01 0
    python train/benchmark.py --ablation                       # constraint projection on / off
    python train/benchmark.py --payload-sweep                  # held-out payload masses and CoM offsets

Policies (``--policies``, comma separated; default: all scripted + every shipped one + random):

* ``joint``: :class:`~dualarm_env.policies.QuinticJointPolicy`, ``master`` mode (``--action-mode
  projected`` plans both arms);
* ``cartesian``: :class:`~dualarm_env.policies.QuinticCartesianPolicy`, ``object`` mode
  (``--action-mode master`` is the other supported one);
* ``random``: :class:`~dualarm_env.policies.RandomPolicy`, ``master`` mode (any mode), seeded
  with the episode's seed, so every run of a seed draws the same actions;
* a shipped learned policy: the name of a folder ``benchmarks/policies/<name>/`` that holds a
  ``model.zip`` (and the ``config.yaml`` + ``vecnormalize.pkl`` that ``train/train.py`` wrote
  beside it);
* your own SB3 model: a path to a ``.zip`` or to a ``train/train.py`` run folder (named after the
  folder, or after the zip's file name when it is not ``model.zip``).

Learned policies are loaded with :func:`train.train.load_policy` (raw observations are normalised
with the run's VecNormalize statistics) and act deterministically. Their env is built with the
training run's ``env_kwargs`` (action mode, speeds, reward weights, ...) except what the benchmark
sets for every policy alike: ``task`` (``--task``) and the payload distribution
(``object_mass_range``, ``com_offset_range``: the env defaults, or the fixed ``--mass`` /
``--com-offset``); the time limit is the run's (``max_episode_steps``). ``--action-mode`` applies to scripted policies (and to a model zip without a
``config.yaml``); a learned policy keeps its training action mode. The model's observation and
action spaces must match that env's (checked before anything runs). ``return`` is the sum of each
policy's own env reward, so it compares only policies trained with the same reward weights; every
other metric is measured the same way for all.

Episodes: ``--episodes`` (100) held-out episodes per policy, ``env.reset(seed=seed_base + i)``,
``i = 0..N-1``, ``--seed-base`` 1_000_000 -- far from the seeds training uses (train.py seeds its
envs with the run seed, its eval env with seed + 10_000). Every policy gets the same seeds, hence
the same start/goal poses and payloads when they share task and payload options. A fixed payload
(``--mass`` and/or ``--com-offset``, and every ``--payload-sweep`` condition) is passed to
``reset(options=...)`` with both entries set (the one not given is drawn from the env's default
range with ``numpy.random.default_rng([seed, 7])``), so the env's own random stream only draws the
start and goal: all fixed-payload runs of a seed share the start and goal poses (drawn from the task's
pose table; the start then differs by how far the arms sag under each payload while the env settles
them at reset), which differ from those of a run with a random payload. Episodes last until success, a broken grasp or the time limit (the
env's ``max_episode_steps``, 250 steps = 5 s).

Per-episode record (``episodes.csv``; an empty field means "undefined", never NaN):

| column | meaning |
|---|---|
| policy, seed | policy name, reset seed |
| success | the success condition held at some step (the env ends the episode there) |
| steps | env steps taken |
| time_to_success | [s] steps until the first success times dt (0.02 s); empty without success |
| final_pos_error | [m] object to goal distance after the last step |
| final_rot_error | [deg] object to goal rotation angle after the last step |
| grasp_broken | a hand's grasp broke (force/torque above the env's limits) |
| peak_internal_force, mean_internal_force | [N] max / mean of abs(info["internal_force"]) over the steps (on the step a grasp breaks, the force that broke it) |
| rms_joint_jerk | [rad/s^3] :func:`dualarm_env.metrics.rms_joint_jerk` of both arms' measured joint angles (obs[0:12], reset observation included), at the control rate; empty below 4 samples |
| object_ldlj | :func:`dualarm_env.metrics.log_dimensionless_jerk` of the object path obs[24:27] (reset included); empty if the object does not move |
| action_change | :func:`dualarm_env.metrics.mean_squared_action_change` of the actions; empty for one step |
| path_length | [m] length of the object's sampled position path |
| path_ratio | path_length / straight-line distance from the start to the goal position |
| joint_energy | [rad^2/s] sum over steps of abs(qd)^2 dt, qd = obs[12:24] (both arms) |
| return | sum of the rewards |

Output (``--out``, default ``benchmarks/results`` in the repo):

* ``summary.md`` (also printed): a header line (date, git commit, machine, episodes, task, seeds,
  payload) and a table per policy: success count, success rate with its 95% Wilson interval
  (:func:`wilson_interval`), grasp-break count, and mean +- std (sample std, ddof 1) of every
  continuous metric over all episodes where it is defined -- time to success over the successful
  ones; ``(n=K)`` marks a metric defined in K episodes when K differs from the episode count;
* ``summary.csv`` (the same numbers, full precision: ``<metric>_mean``, ``_std``, ``_n``),
  ``episodes.csv``;
* ``metrics.png``: bar charts per policy of the success rate (95% CI), final errors, RMS joint
  jerk, object LDLJ, action change and internal force (mean, +- std);
* ``curves_<policy>.png``: the first seed's episode -- master-arm joint angles, velocities
  (obs) and accelerations (finite differences of the obs velocities), and the object's
  displacement from its start, velocity and acceleration (finite differences of its position),
  xyz and norm -- drawn like the paper's Figures 5-7 and 9-11.

``--ablation``, instead of the benchmark above: every policy with the closed-chain projection on
(``projected`` mode: 12-D both-arm joint rates projected onto the constraint) and off (``free``
mode: the same 12-D command, clipped per joint). ``joint`` plans both arms' quintics as in
``projected`` mode (the policy is built on a ``projected`` env) and the same plan is fed to both
envs; ``random`` draws the same actions in both; learned policies with a 12-D action (trained in
``projected`` or ``free`` mode) run in both modes. Default policies: ``joint``, ``random`` and the
shipped 12-D learned ones. Output: ``ablation.md``/``ablation.csv`` (success, grasp breaks,
peak/mean internal force, final position error, per policy x mode) and ``ablation_episodes.csv``.

``--payload-sweep``, instead of the benchmark above: held-out payloads, with the training ranges
read from the env's defaults (mass U(0.3, 0.5) kg, CoM offset U(-0.02, 0.02)^3 m): a reference
payload inside them (the range's middle mass, CoM offset 0), the masses 0.2, 0.6 and 0.8 kg
(CoM offset 0) and the CoM offsets (0.04, 0, 0) and (0, 0.04, 0) m (middle mass). Output:
``payload.md``/``payload.csv`` (success, grasp breaks, final errors per policy x payload; a column
says whether the payload lies in that policy's training ranges) and ``payload_episodes.csv``.
``--ablation`` and ``--payload-sweep`` may be combined; neither draws plots.

Errors (:class:`BenchmarkError`, a ValueError; the command exits with ``error: ...``) are raised
before any episode runs: an unknown policy name (listing the valid ones), a model that does not
exist, cannot be loaded, or whose spaces do not match its env (naming both shapes), malformed
options (episodes < 1, a mass <= 0, ...), an action mode a scripted policy does not support.

Parallelism: episodes are split into chunks of at most 10 per policy, run by a
``concurrent.futures.ProcessPoolExecutor`` of ``--workers`` processes (default ``os.cpu_count()``;
``spawn`` start method; each worker builds and caches its own env and policy per policy, with
``torch.set_num_threads(1)``), with a tqdm progress bar over completed episodes. ``--workers 1``
runs in this process. Results do not depend on the number of workers.

In-process use: :func:`main` (``argv`` list; returns a dict with the summary rows, the episode
records, the output files and the wall time).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import dataclasses
import datetime as _dt
import inspect
import math
import multiprocessing
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:  # run as a script from a clone without install
    sys.path.insert(0, str(REPO_ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import dualarm_env  # noqa: E402,F401  (registers DualArmCarry-v0)
from dualarm_env.env import ACTION_MODES, TASK_PRESETS, DualArmCarryEnv  # noqa: E402
from dualarm_env.exceptions import InvalidInput  # noqa: E402
from dualarm_env.metrics import log_dimensionless_jerk, mean_squared_action_change, rms_joint_jerk  # noqa: E402
from dualarm_env.policies import QuinticCartesianPolicy, QuinticJointPolicy, RandomPolicy  # noqa: E402

__all__ = ["main", "wilson_interval", "summarize", "run_episode", "BenchmarkError", "EPISODE_FIELDS",
           "METRICS", "POLICY_DIR", "SEED_BASE"]

ENV_ID = "DualArmCarry-v0"
SEED_BASE = 1_000_000
POLICY_DIR = REPO_ROOT / "benchmarks" / "policies"  # shipped learned policies: <name>/model.zip
DEFAULT_OUT = REPO_ROOT / "benchmarks" / "results"
MAX_CHUNK = 10  # episodes per worker task (progress granularity; env/policy are cached per worker)
Z95 = 1.959963984540054  # standard normal 97.5% quantile

#: Scripted policies: class and default action mode.
SCRIPTED: dict[str, tuple[type, str]] = {
    "joint": (QuinticJointPolicy, "master"),
    "cartesian": (QuinticCartesianPolicy, "object"),
    "random": (RandomPolicy, "master"),
}

#: episodes.csv columns, in order.
EPISODE_FIELDS = (
    "policy", "seed", "success", "steps", "time_to_success", "final_pos_error", "final_rot_error",
    "grasp_broken", "peak_internal_force", "mean_internal_force", "rms_joint_jerk", "object_ldlj",
    "action_change", "path_length", "path_ratio", "joint_energy", "return",
)
#: Continuous metrics summarised as mean +- std: (key, Markdown header with unit).
METRICS: tuple[tuple[str, str], ...] = (
    ("time_to_success", "time to success [s]"),
    ("steps", "steps"),
    ("final_pos_error", "final pos error [m]"),
    ("final_rot_error", "final rot error [deg]"),
    ("peak_internal_force", "peak internal force [N]"),
    ("mean_internal_force", "mean internal force [N]"),
    ("rms_joint_jerk", "RMS joint jerk [rad/s^3]"),
    ("object_ldlj", "object LDLJ"),
    ("action_change", "action change"),
    ("path_length", "path length [m]"),
    ("path_ratio", "path ratio"),
    ("joint_energy", "joint energy [rad^2/s]"),
    ("return", "return"),
)


class BenchmarkError(ValueError):
    """Bad benchmark input (policy name, model file, option); raised before any episode runs."""


# ---------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for the default z); (0, 1) for n = 0.

    ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = successes / n``.
    """
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes={successes} must be in [0, n={n}]")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact bounds, no rounding residue
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def _mean_std(values) -> tuple[float | None, float | None, int]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return None, None, 0
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else None), len(v)


def summarize(records: list[dict], **extra) -> dict:
    """Summary row of one policy's (or condition's) episode records (see the module docstring)."""
    n = len(records)
    succ = sum(bool(r["success"]) for r in records)
    lo, hi = wilson_interval(succ, n)
    row = dict(extra, episodes=n, successes=succ, success_rate=succ / n if n else None, ci_low=lo, ci_high=hi,
               grasp_breaks=sum(bool(r["grasp_broken"]) for r in records))
    for key, _ in METRICS:
        src = [r for r in records if r["success"]] if key == "time_to_success" else records
        row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"] = _mean_std(r[key] for r in src)
    return row


# ---------------------------------------------------------------------------------------------
# Envs, policies and one episode (these run in the worker processes)
# ---------------------------------------------------------------------------------------------
def make_env(env_kwargs: dict, time_limit: int) -> gym.Env:
    """``gym.make(DualArmCarry-v0)`` with constructor ``env_kwargs`` and a ``time_limit``-step TimeLimit."""
    base = gym.spec(ENV_ID)
    # through a copy of the spec, so an env argument named `max_episode_steps` reaches the constructor
    spec = dataclasses.replace(base, kwargs={**base.kwargs, **env_kwargs})
    return gym.make(spec, max_episode_steps=time_limit, disable_env_checker=True)


_CACHE: dict[str, tuple[gym.Env, Any]] = {}  # per process: policy key -> (env, policy)


def _build(spec: dict):
    """(env, policy) for a policy spec; policy None for ``random`` (one RandomPolicy per episode)."""
    env = make_env(spec["env_kwargs"], spec["time_limit"])
    if spec["kind"] == "learned":
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        import torch

        torch.set_num_threads(1)
        from train.train import load_policy

        return env, load_policy(spec["model"])
    cls = SCRIPTED[spec["scripted"]][0]
    if cls is RandomPolicy:
        return env, None
    if spec["plan_mode"] != spec["env_kwargs"]["action_mode"]:  # the ablation's joint plan in free mode
        plan_env = make_env({**spec["env_kwargs"], "action_mode": spec["plan_mode"]}, spec["time_limit"])
        policy = cls(plan_env)
        plan_env.close()
        return env, policy
    return env, cls(env)


def _payload_options(payload: dict | None, seed: int, env_kwargs: dict) -> dict | None:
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


def run_episode(env: gym.Env, policy, seed: int, options: dict | None = None, keep_trace: bool = False):
    """Run one episode; return (record without "policy", trace or None).

    ``policy`` is anything with SB3's ``predict`` (or None: a :class:`RandomPolicy` seeded with
    ``seed``). The trace holds the time [s], joint angles/velocities (obs[0:24]) and object
    positions, reset observation included.
    """
    if policy is None:
        policy = RandomPolicy(env, seed=seed)
    obs, _ = env.reset(seed=int(seed), options=options)
    dt = float(env.unwrapped.dt)
    obs_list = [obs]
    actions, forces = [], []
    total, t_success, start, info = 0.0, None, True, {}
    while True:
        action, _ = policy.predict(obs, state=None, episode_start=np.array([start]), deterministic=True)
        start = False
        action = np.asarray(action, dtype=np.float32).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        obs_list.append(obs)
        actions.append(action)
        forces.append(abs(float(info["internal_force"])))
        total += float(reward)
        if info["is_success"] and t_success is None:
            t_success = len(actions) * dt
        if terminated or truncated:
            break
    O = np.asarray(obs_list, dtype=float)
    q, qd, p = O[:, 0:12], O[:, 12:24], O[:, 24:27]
    goal = O[0, 31:34]
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    straight = float(np.linalg.norm(goal - p[0]))

    def defined(fn, *a):
        try:
            v = float(fn(*a))
        except InvalidInput:  # too few samples, or a path that does not move
            return None
        return v if math.isfinite(v) else None

    rec = dict(
        seed=int(seed), success=t_success is not None, steps=len(actions), time_to_success=t_success,
        final_pos_error=float(info["pos_error"]), final_rot_error=math.degrees(float(info["rot_error"])),
        grasp_broken=bool(info["grasp_broken"]), peak_internal_force=max(forces), mean_internal_force=float(np.mean(forces)),
        rms_joint_jerk=defined(rms_joint_jerk, q, dt), object_ldlj=defined(log_dimensionless_jerk, p, dt),
        action_change=defined(mean_squared_action_change, np.asarray(actions)),
        path_length=path, path_ratio=path / straight if straight > 0 else None,
        joint_energy=float(np.sum(qd[1:] ** 2) * dt), physics_error=info.get("physics_error"),
        **{"return": total},
    )
    trace = dict(t=np.arange(len(O)) * dt, q=q, qd=qd, p=p, seed=int(seed), success=rec["success"],
                 steps=len(actions), grasp_broken=rec["grasp_broken"]) if keep_trace else None
    return rec, trace


def _run_chunk(spec: dict, seeds: list[int], trace_seed: int | None) -> tuple[list[dict], dict | None]:
    """Worker task: one policy spec, a chunk of seeds. Returns (records, trace of trace_seed or None)."""
    if spec["key"] not in _CACHE:
        _CACHE[spec["key"]] = _build(spec)
    env, policy = _CACHE[spec["key"]]
    records, trace = [], None
    for seed in seeds:
        opts = _payload_options(spec.get("payload"), seed, spec["env_kwargs"])
        rec, tr = run_episode(env, policy, seed, opts, keep_trace=seed == trace_seed)
        rec = dict(policy=spec["name"], **(spec.get("labels") or {}), **rec)
        records.append(rec)
        trace = tr if tr is not None else trace
    return records, trace


def _worker_init() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"


def run_jobs(specs: list[dict], seeds: list[int], workers: int, trace: bool = False, desc: str = "episodes"):
    """Run every spec on every seed; return (records ordered by spec then seed, {spec key: trace})."""
    chunk = max(1, min(MAX_CHUNK, math.ceil(len(seeds) / (2 * workers))))
    tasks = [(s, seeds[i:i + chunk], seeds[0] if trace else None) for s in specs for i in range(0, len(seeds), chunk)]
    results: dict[tuple[str, int], list[dict]] = {}
    traces: dict[str, dict] = {}
    bar = _progress(len(specs) * len(seeds), desc)
    try:
        if workers == 1:
            for spec, chunk_seeds, ts in tasks:
                recs, tr = _run_chunk(spec, chunk_seeds, ts)
                results[(spec["key"], chunk_seeds[0])] = recs
                if tr is not None:
                    traces[spec["key"]] = tr
                bar.update(len(chunk_seeds))
        else:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold torch threads
            with cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx,
                                        initializer=_worker_init) as pool:
                futures = {pool.submit(_run_chunk, *t): t for t in tasks}
                try:
                    for fut in cf.as_completed(futures):
                        spec, chunk_seeds, _ = futures[fut]
                        recs, tr = fut.result()
                        results[(spec["key"], chunk_seeds[0])] = recs
                        if tr is not None:
                            traces[spec["key"]] = tr
                        bar.update(len(chunk_seeds))
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()
    ordered = [r for s in specs for i in range(0, len(seeds), chunk) for r in results[(s["key"], seeds[i])]]
    return ordered, traces


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(total: int, desc: str):
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, desc=desc, unit="ep", file=sys.stderr, dynamic_ncols=True)


# ---------------------------------------------------------------------------------------------
# Resolving policy names into specs (main process; everything is checked here)
# ---------------------------------------------------------------------------------------------
def env_defaults() -> dict:
    """The env constructor's default arguments."""
    params = inspect.signature(DualArmCarryEnv.__init__).parameters
    return {k: p.default for k, p in params.items() if k != "self" and p.default is not inspect.Parameter.empty}


def shipped_policies() -> dict[str, Path]:
    """name -> folder of every ``POLICY_DIR/<name>/`` that holds a ``model.zip``."""
    if not POLICY_DIR.is_dir():
        return {}
    return {d.name: d for d in sorted(POLICY_DIR.iterdir()) if (d / "model.zip").is_file()}


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "policy"


def _looks_like_path(name: str) -> bool:
    return name.endswith(".zip") or "/" in name or os.sep in name or Path(name).exists()


def _learned_spec(name: str, path: Path, opts: argparse.Namespace, base_kwargs: dict) -> dict:
    """Load the model once here: check it loads and its spaces match the env it will run in."""
    from train.train import TrainError, load_policy

    zip_path = path / "model.zip" if path.is_dir() else path
    if not zip_path.is_file():
        raise BenchmarkError(f"policy {name!r}: model file {str(zip_path)!r} does not exist")
    try:
        loaded = load_policy(path)
    except TrainError as exc:
        raise BenchmarkError(f"policy {name!r}: {exc}") from exc
    cfg = loaded.config or {}
    if cfg.get("env_id", ENV_ID) != ENV_ID:
        raise BenchmarkError(f"policy {name!r} was trained on {cfg['env_id']!r}, not {ENV_ID}")
    train_kwargs = dict(cfg.get("env_kwargs") or {})
    preset = train_kwargs.pop("config", None)
    if preset:  # an env config preset named in env_kwargs: its keys win, as in the env
        import yaml

        p = Path(preset) if Path(preset).is_file() else REPO_ROOT / preset
        try:
            train_kwargs.update(yaml.safe_load(p.read_text()) or {})
        except (OSError, yaml.YAMLError) as exc:
            raise BenchmarkError(f"policy {name!r}: cannot read its env config preset {preset!r}: {exc}") from exc
    for k in ("render_mode", "width", "height", "camera_name"):
        train_kwargs.pop(k, None)
    if not cfg and opts.action_mode:
        train_kwargs["action_mode"] = opts.action_mode
    defaults = env_defaults()
    train_ranges = dict(
        object_mass_range=tuple(train_kwargs.get("object_mass_range", defaults["object_mass_range"])),
        com_offset_range=float(train_kwargs.get("com_offset_range", defaults["com_offset_range"])),
    )
    env_kwargs = {**train_kwargs, **base_kwargs}  # the benchmark's task and payload distribution win
    env_kwargs.setdefault("action_mode", defaults["action_mode"])
    time_limit = int(cfg.get("max_episode_steps") or env_kwargs.get("max_episode_steps") or defaults["max_episode_steps"])
    try:
        env = make_env(env_kwargs, time_limit)
    except (InvalidInput, TypeError, ValueError) as exc:
        raise BenchmarkError(f"policy {name!r}: cannot build its env with {env_kwargs}: {exc}") from exc
    try:
        m = loaded.model
        for what, ms, es in (("observation", m.observation_space, env.observation_space),
                             ("action", m.action_space, env.action_space)):
            if getattr(ms, "shape", None) != es.shape:
                raise BenchmarkError(
                    f"policy {name!r} ({zip_path}): the model's {what} space has shape {getattr(ms, 'shape', ms)}, "
                    f"but {ENV_ID} with action_mode={env_kwargs['action_mode']!r} has {what} shape {es.shape}"
                )
        if loaded.obs_rms is not None:
            rms = loaded.obs_rms.obs_rms
            if getattr(rms, "mean", np.zeros(env.observation_space.shape)).shape != env.observation_space.shape:
                raise BenchmarkError(f"policy {name!r}: its VecNormalize statistics have shape {rms.mean.shape}, "
                                     f"the env's observations {env.observation_space.shape}")
    finally:
        env.close()
    return dict(name=name, kind="learned", model=str(zip_path), env_kwargs=env_kwargs, time_limit=time_limit,
                plan_mode=env_kwargs["action_mode"], train_ranges=train_ranges, n_act=env.action_space.shape[0])


def resolve_policies(names: list[str], opts: argparse.Namespace, base_kwargs: dict) -> list[dict]:
    """Policy specs (picklable dicts) for the requested names; BenchmarkError on any bad one."""
    shipped = shipped_policies()
    defaults = env_defaults()
    specs, seen = [], set()
    for raw in names:
        name = raw.strip()
        if not name:
            raise BenchmarkError(f"--policies has an empty name: {','.join(names)!r}")
        if name in SCRIPTED:
            cls, mode = SCRIPTED[name]
            mode = opts.action_mode or mode
            if mode not in cls.supported_modes:
                raise BenchmarkError(f"policy {name!r} ({cls.__name__}) does not support --action-mode {mode!r}; "
                                     f"supported: {', '.join(cls.supported_modes)}")
            env_kwargs = {**base_kwargs, "action_mode": mode}
            spec = dict(name=name, kind="scripted", scripted=name, env_kwargs=env_kwargs,
                        time_limit=int(defaults["max_episode_steps"]), plan_mode=mode,
                        train_ranges=dict(object_mass_range=tuple(defaults["object_mass_range"]),
                                          com_offset_range=float(defaults["com_offset_range"])),
                        n_act=6 if mode in ("master", "object") else 12)
        elif name in shipped:
            spec = _learned_spec(name, shipped[name], opts, base_kwargs)
        elif _looks_like_path(name):
            p = Path(name)
            if not p.exists():
                raise BenchmarkError(f"policy {name!r}: model file {str(p)!r} does not exist")
            label = (p.parent.name if p.name == "model.zip" else p.stem) if p.suffix == ".zip" else p.name
            label = _safe_name(label)
            while label in seen or label in SCRIPTED or label in shipped:
                label += "_model"
            spec = _learned_spec(label, p, opts, base_kwargs)
        else:
            valid = list(SCRIPTED) + list(shipped)
            raise BenchmarkError(f"unknown policy {name!r}: valid names are {', '.join(valid)}, "
                                 "or a path to an SB3 model .zip / train.py run folder")
        if spec["name"] in seen:
            raise BenchmarkError(f"policy {spec['name']!r} is listed twice in --policies")
        seen.add(spec["name"])
        spec["key"] = spec["name"]
        specs.append(spec)
    return specs


# ---------------------------------------------------------------------------------------------
# Output: CSV, Markdown, plots
# ---------------------------------------------------------------------------------------------
def _cell(v) -> str:
    """CSV field: empty for undefined, full precision floats."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v)) if math.isfinite(v) else ""
    if isinstance(v, (tuple, list, np.ndarray)):
        return " ".join(_cell(x) for x in v)
    return str(v)


def write_csv(path: Path, rows: list[dict], fields: list[str] | tuple[str, ...]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for r in rows:
            w.writerow([_cell(r.get(k)) for k in fields])
    return path


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _pm(row: dict, key: str, n_ref: int | None = None) -> str:
    m, s, n = row[f"{key}_mean"], row[f"{key}_std"], row[f"{key}_n"]
    if m is None:
        return "-"
    text = _num(m) + ("" if s is None else f" ± {_num(s)}")
    return text + (f" (n={n})" if n_ref is not None and n != n_ref else "")


def _rate(row: dict) -> str:
    if row["success_rate"] is None:
        return "-"
    return f"{row['success_rate']:.4g} [{row['ci_low']:.4g}, {row['ci_high']:.4g}]"


def markdown_table(rows: list[dict], lead: list[tuple[str, str]], metrics=METRICS) -> str:
    """Markdown table: ``lead`` columns (key, header), success, CI, grasp breaks, metrics (mean ± std)."""
    heads = [h for _, h in lead] + ["success", "success rate [95% CI]", "grasp breaks"] + [h for _, h in metrics]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [_cell(r[k]) for k, _ in lead] + [f"{r['successes']}/{r['episodes']}", _rate(r), str(r["grasp_breaks"])]
        cells += [_pm(r, k, r["episodes"]) for k, _ in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_fields(lead: list[str], metrics=METRICS) -> list[str]:
    out = lead + ["episodes", "successes", "success_rate", "ci_low", "ci_high", "grasp_breaks"]
    for k, _ in metrics:
        out += [f"{k}_mean", f"{k}_std", f"{k}_n"]
    return out


def _figure(**kw):
    from matplotlib.figure import Figure  # object-oriented API: no pyplot, no display needed

    return Figure(**kw)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


_PANELS = (
    ("success_rate", "success rate", 1.0),
    ("final_pos_error", "final position error [mm]", 1e3),
    ("final_rot_error", "final rotation error [deg]", 1.0),
    ("rms_joint_jerk", "RMS joint jerk [rad/s$^3$]", 1.0),
    ("object_ldlj", "object LDLJ (higher = smoother)", 1.0),
    ("action_change", "mean squared action change", 1.0),
    ("peak_internal_force", "peak |internal force| [N]", 1.0),
    ("mean_internal_force", "mean |internal force| [N]", 1.0),
)


def plot_metrics(rows: list[dict], path: Path) -> Path:
    """Bar chart per metric and policy: success rate with its 95% CI, the others mean ± std."""
    fig = _figure(figsize=(16, 7.5))
    names = [r["policy"] for r in rows]
    x = np.arange(len(rows))
    colors = [f"C{i % 10}" for i in range(len(rows))]
    for k, (key, title, scale) in enumerate(_PANELS):
        ax = fig.add_subplot(2, 4, k + 1)
        if key == "success_rate":
            h = np.array([r["success_rate"] or 0.0 for r in rows])
            err = np.array([[max(hh - r["ci_low"], 0.0) for hh, r in zip(h, rows)],
                            [max(r["ci_high"] - hh, 0.0) for hh, r in zip(h, rows)]])
            ax.set_ylim(0, 1.05)
        else:
            h = np.array([np.nan if r[f"{key}_mean"] is None else r[f"{key}_mean"] * scale for r in rows])
            err = np.array([0.0 if r[f"{key}_std"] is None else r[f"{key}_std"] * scale for r in rows])
            pos = h[np.isfinite(h)]
            if key in ("rms_joint_jerk", "action_change") and len(pos) and pos.min() > 0 and pos.max() / pos.min() > 100:
                ax.set_yscale("log")
                err = np.minimum(err, 0.999 * np.nan_to_num(h))  # log axis: keep the lower bar above 0
        ax.bar(x, np.nan_to_num(h), yerr=err, color=colors, capsize=4, edgecolor="k", lw=0.6)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("DualArmCarry-v0 benchmark (bars: mean, whiskers: std; success: 95% Wilson CI)", fontsize=11)
    return _save(fig, path)


def plot_curves(name: str, tr: dict, path: Path) -> Path:
    """The paper's figure style: master joints (angle, velocity, acceleration) and object (disp., vel., acc.)."""
    t, dt = tr["t"], (tr["t"][1] - tr["t"][0]) if len(tr["t"]) > 1 else 0.02
    q, qd, p = tr["q"][:, :6], tr["qd"][:, :6], tr["p"]
    edge = 1 if len(t) > 2 else 0
    qdd = np.gradient(qd, dt, axis=0, edge_order=edge + 1) if len(t) > 1 else np.zeros_like(qd)
    disp = p - p[0]
    vel = np.gradient(p, dt, axis=0, edge_order=edge + 1) if len(t) > 1 else np.zeros_like(p)
    acc = np.gradient(vel, dt, axis=0, edge_order=edge + 1) if len(t) > 1 else np.zeros_like(p)
    every = max(1, len(t) // 25)  # markers at about the paper's 26 samples
    fig = _figure(figsize=(13, 10.5))
    joint_panels = ((q, "joint angle [rad]", "Master joint angles"), (qd, "joint velocity [rad/s]", "Master joint velocities"),
                    (qdd, "joint acceleration [rad/s$^2$]", "Master joint accelerations"))
    obj_panels = ((disp, "[m]", "Object displacement", "|d|"), (vel, "[m/s]", "Object velocity", "|v|"),
                  (acc, "[m/s$^2$]", "Object acceleration", "|a|"))
    for i, (Y, ylabel, title) in enumerate(joint_panels):
        ax = fig.add_subplot(3, 2, 2 * i + 1)
        for j in range(6):
            ax.plot(t, Y[:, j], "o-", ms=3, markevery=every, lw=1.2, label=f"joint {j + 1}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(ncol=3, fontsize=8)
    for i, (Y, unit, title, norm_label) in enumerate(obj_panels):
        ax = fig.add_subplot(3, 2, 2 * i + 2)
        cols = np.column_stack([Y, np.linalg.norm(Y, axis=1)])
        for c, lab, col in zip(cols.T, ("x", "y", "z", norm_label), ("tab:red", "tab:green", "tab:blue", "k")):
            ax.plot(t, c, "-", color=col, lw=1.4, label=lab)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(ncol=4, fontsize=8)
    outcome = "success" if tr["success"] else ("grasp broken" if tr["grasp_broken"] else "no success")
    fig.suptitle(f"{name}: seed {tr['seed']}, {tr['steps']} steps ({tr['steps'] * dt:.2f} s), {outcome}", fontsize=12)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------
# Header: date, commit, machine
# ---------------------------------------------------------------------------------------------
def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def git_commit() -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        if not sha:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO_ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="train/benchmark.py", description=__doc__.split("\n")[0])
    ap.add_argument("--policies", default=None,
                    help="comma-separated: joint, cartesian, random, shipped folder names in benchmarks/policies, "
                         "or paths to SB3 model zips / run folders (default: all scripted + shipped)")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per policy (default: 100)")
    ap.add_argument("--seed-base", type=int, default=SEED_BASE, help=f"episode i uses seed SEED_BASE + i (default: {SEED_BASE})")
    ap.add_argument("--action-mode", default=None, choices=ACTION_MODES,
                    help="action mode of the scripted policies (default: joint master, cartesian object, random master)")
    ap.add_argument("--task", default="default", choices=tuple(TASK_PRESETS), help="task preset (default: default)")
    ap.add_argument("--mass", type=float, default=None, help="fixed payload mass [kg] for every episode")
    ap.add_argument("--com-offset", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                    help="fixed payload centre-of-mass offset [m] for every episode")
    ap.add_argument("--ablation", action="store_true", help="constraint ablation: projection on (projected) vs off (free)")
    ap.add_argument("--payload-sweep", action="store_true", help="held-out payload masses and CoM offsets")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: benchmarks/results)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: os.cpu_count(); 1 = in-process)")
    ap.add_argument("--no-plots", action="store_true", help="skip metrics.png and curves_*.png")
    opts = ap.parse_args(argv)
    if opts.episodes < 1:
        raise BenchmarkError(f"--episodes={opts.episodes} is invalid: expected an int >= 1")
    if opts.seed_base < 0:
        raise BenchmarkError(f"--seed-base={opts.seed_base} is invalid: expected an int >= 0")
    if opts.workers is None:
        opts.workers = os.cpu_count() or 1
    if opts.workers < 1:
        raise BenchmarkError(f"--workers={opts.workers} is invalid: expected an int >= 1")
    if opts.mass is not None and not (math.isfinite(opts.mass) and opts.mass > 0):
        raise BenchmarkError(f"--mass={opts.mass} is invalid: expected a finite number > 0 [kg]")
    if opts.com_offset is not None and not all(math.isfinite(c) for c in opts.com_offset):
        raise BenchmarkError(f"--com-offset={opts.com_offset} is invalid: expected 3 finite numbers [m]")
    if opts.payload_sweep and (opts.mass is not None or opts.com_offset is not None):
        raise BenchmarkError("--mass/--com-offset cannot be combined with --payload-sweep (it sets the payloads)")
    if opts.ablation and opts.action_mode:
        raise BenchmarkError("--action-mode cannot be combined with --ablation (it runs projected and free)")
    return opts


def _header(opts, seeds, extra: str = "", payload: str | None = None) -> str:
    date = _dt.datetime.now().isoformat(timespec="seconds")
    if payload is not None:
        pass
    elif opts.mass is not None or opts.com_offset is not None:
        payload = f"fixed payload mass {opts.mass if opts.mass is not None else 'random'} kg, CoM offset " \
                  f"{list(opts.com_offset) if opts.com_offset is not None else 'random'} m"
    else:
        d = env_defaults()
        payload = f"random payload (mass U{tuple(d['object_mass_range'])} kg, CoM offset U(+-{d['com_offset_range']})^3 m)"
    return (f"{ENV_ID} benchmark, {date}, commit {git_commit()}, machine: {machine()}; {len(seeds)} episodes per policy, "
            f"task {opts.task!r}, seeds {seeds[0]}..{seeds[-1]} (seed base {opts.seed_base}), {payload}{extra}.")


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark from command-line arguments; return a dict (see the module docstring).

    Keys: ``out`` (folder), ``files`` (written paths), ``summary`` (per-policy rows, also
    ``summary.csv``), ``episodes`` (records), ``ablation`` / ``payload`` (rows or None),
    ``notes`` (printed notes), ``wall_time_s``. Raises :class:`BenchmarkError` for bad input.
    """
    t0 = time.time()
    opts = parse_args(sys.argv[1:] if argv is None else list(argv))
    defaults = env_defaults()
    base_kwargs = dict(task=opts.task, object_mass_range=tuple(defaults["object_mass_range"]),
                       com_offset_range=float(defaults["com_offset_range"]))
    seeds = [opts.seed_base + i for i in range(opts.episodes)]
    notes: list[str] = []
    shipped = shipped_policies()
    if opts.policies is None:
        names = ["joint", "cartesian"] + list(shipped) + ["random"]
        if not shipped:
            notes.append(f"note: no shipped learned policies in {POLICY_DIR} (no <name>/model.zip): "
                         "benchmarking the scripted policies only")
    else:
        names = opts.policies.split(",")
    specs = resolve_policies(names, opts, base_kwargs)
    if opts.ablation:
        ab_specs = _ablation_specs(specs, explicit=opts.policies is not None, notes=notes)
    com_warning = None
    if opts.com_offset is not None and any(c != 0 for c in opts.com_offset):
        com_warning = com_offset_ignored_note(tuple(opts.com_offset))
        if com_warning:
            notes.append("warning: " + com_warning)
    for n in notes:
        print(n, flush=True)
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = dict(out=out, files=[], summary=None, episodes=None, ablation=None, payload=None, notes=notes)

    if opts.ablation or opts.payload_sweep:
        if opts.ablation:
            _run_ablation(ab_specs, seeds, opts, out, result)
        if opts.payload_sweep:
            _run_payload_sweep(specs, seeds, opts, out, result)
    else:
        payload = None
        if opts.mass is not None or opts.com_offset is not None:
            payload = dict(mass=opts.mass, com_offset=opts.com_offset)
        for s in specs:
            s["payload"] = payload
        records, traces = run_jobs(specs, seeds, opts.workers, trace=not opts.no_plots)
        rows = [summarize([r for r in records if r["policy"] == s["name"]], policy=s["name"],
                          action_mode=s["env_kwargs"]["action_mode"]) for s in specs]
        lead = [("policy", "policy"), ("action_mode", "action mode")]
        wall = time.time() - t0
        text = "\n".join([_header(opts, seeds, f"; wall time {wall:.1f} s with {opts.workers} worker(s)"), "",
                          *([f"**Warning**: {com_warning}", ""] if com_warning else []),
                          markdown_table(rows, lead), ""])
        print(text)
        files = [out / "summary.md"]
        files[0].write_text(text)
        files.append(write_csv(out / "summary.csv", rows, summary_fields([k for k, _ in lead])))
        files.append(write_csv(out / "episodes.csv", records, EPISODE_FIELDS))
        if not opts.no_plots:
            files.append(plot_metrics(rows, out / "metrics.png"))
            for s in specs:
                if s["key"] in traces:
                    files.append(plot_curves(s["name"], traces[s["key"]], out / f"curves_{_safe_name(s['name'])}.png"))
        result.update(summary=rows, episodes=records)
        result["files"] += files
    result["wall_time_s"] = time.time() - t0
    print(f"Wrote {', '.join(str(p) for p in result['files'])} ({result['wall_time_s']:.1f} s)", flush=True)
    return result


# ---------------------------------------------------------------------------------------------
# Ablation and payload sweep
# ---------------------------------------------------------------------------------------------
def _ablation_specs(specs: list[dict], explicit: bool, notes: list[str]) -> list[dict]:
    """Each 12-D-capable policy in projected and free mode."""
    out = []
    for s in specs:
        if s["kind"] == "scripted":
            ok = s["scripted"] in ("joint", "random")
        else:
            ok = s["n_act"] == 12
        if not ok:
            why = (f"{s['name']!r} commands a {s['n_act']}-D action ({s['env_kwargs']['action_mode']} mode); "
                   "the ablation needs a 12-D both-arm joint-rate command (joint, random, or a policy trained "
                   "in projected/free mode)")
            if explicit:
                raise BenchmarkError("--ablation: " + why)
            notes.append("note: ablation skips " + why)
            continue
        for mode in ("projected", "free"):
            kw = {**s["env_kwargs"], "action_mode": mode}
            plan = "projected" if s["kind"] == "scripted" and s["scripted"] == "joint" else mode
            out.append(dict(s, key=f"{s['name']}/{mode}", env_kwargs=kw, plan_mode=plan, labels=dict(mode=mode),
                            payload=None))
    if not out:
        raise BenchmarkError("--ablation: none of the policies can run with a 12-D action (use joint, random, "
                             "or a policy trained in projected/free mode)")
    return out


ABLATION_METRICS = tuple(m for m in METRICS if m[0] in (
    "peak_internal_force", "mean_internal_force", "final_pos_error", "time_to_success"))


def _run_ablation(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    payload = dict(mass=opts.mass, com_offset=opts.com_offset) if opts.mass is not None or opts.com_offset is not None else None
    for s in specs:
        s["payload"] = payload
    records, _ = run_jobs(specs, seeds, opts.workers, desc="ablation")
    rows = []
    for s in specs:
        recs = [r for r in records if r["policy"] == s["name"] and r["mode"] == s["labels"]["mode"]]
        row = summarize(recs, policy=s["name"], mode=s["labels"]["mode"],
                        projection="on" if s["labels"]["mode"] == "projected" else "off")
        row["physics_errors"] = sum(r["physics_error"] is not None for r in recs)
        rows.append(row)
    lead = [("policy", "policy"), ("mode", "action mode"), ("projection", "projection")]
    text = "\n".join([
        _header(opts, seeds, "; constraint ablation: the same commands with the closed-chain projection on "
                "(projected) and off (free)"), "",
        markdown_table(rows, lead, ABLATION_METRICS), "",
        "Physics errors (episodes truncated by a MuJoCo warning): "
        + ", ".join(f"{r['policy']}/{r['mode']} {r['physics_errors']}" for r in rows) + ".", ""])
    print(text)
    (out / "ablation.md").write_text(text)
    fields = summary_fields([k for k, _ in lead], ABLATION_METRICS) + ["physics_errors"]
    result["files"] += [out / "ablation.md", write_csv(out / "ablation.csv", rows, fields),
                        write_csv(out / "ablation_episodes.csv", records, ("policy", "mode") + EPISODE_FIELDS[1:] + ("physics_error",))]
    result["ablation"] = rows
    result["ablation_episodes"] = records


def com_offset_ignored_note(offset=(0.04, 0.0, 0.0)) -> str | None:
    """A warning if the env's ``reset(options=dict(com_offset=...))`` does not move the payload's CoM.

    Checked on the simulator: after the reset the object's CoM (``data.xipos``) must sit at its
    body position plus the rotated offset. (MuJoCo skips ``body_ipos`` for bodies compiled with
    ``body_sameframe`` set, which an env that only writes ``body_ipos`` would miss.)
    """
    import mujoco

    env = make_env({}, 10)
    try:
        env.reset(seed=0, options=dict(object_mass=0.4, com_offset=np.asarray(offset, float)))
        m, d = env.unwrapped.model, env.unwrapped.data
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        moved = float(np.linalg.norm(d.xipos[b] - d.xpos[b]))
    finally:
        env.close()
    if abs(moved - float(np.linalg.norm(offset))) < 1e-6:
        return None
    return (f"the env ignores the CoM offset: after reset(options=dict(com_offset={list(offset)})) the object's "
            f"centre of mass is {moved:.3g} m from its body origin, not {float(np.linalg.norm(offset)):.3g} m "
            "(dualarm_env sets model.body_ipos, but the object body has body_sameframe set, so MuJoCo never "
            "reads it); the CoM-offset payloads below therefore behave like the reference payload")


def payload_conditions() -> list[dict]:
    """The sweep's payloads; training ranges from the env defaults (see the module docstring)."""
    d = env_defaults()
    lo, hi = (float(v) for v in d["object_mass_range"])
    mid = 0.5 * (lo + hi)
    zero = (0.0, 0.0, 0.0)
    conds = [dict(label="reference", mass=mid, com_offset=zero)]
    conds += [dict(label=f"mass {m:g} kg", mass=m, com_offset=zero) for m in (0.2, 0.6, 0.8)]
    conds += [dict(label=f"CoM ({c[0]:g}, {c[1]:g}, {c[2]:g}) m", mass=mid, com_offset=c)
              for c in ((0.04, 0.0, 0.0), (0.0, 0.04, 0.0))]
    return conds


PAYLOAD_METRICS = tuple(m for m in METRICS if m[0] in ("final_pos_error", "final_rot_error", "time_to_success",
                                                        "peak_internal_force"))


def _run_payload_sweep(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    conds = payload_conditions()
    com_warning = com_offset_ignored_note()
    if com_warning:
        result["notes"].append("warning: " + com_warning)
        print("warning: " + com_warning, flush=True)
    jobs = []
    for s in specs:
        for c in conds:
            jobs.append(dict(s, key=f"{s['name']}/{c['label']}", payload=dict(mass=c["mass"], com_offset=c["com_offset"]),
                             labels=dict(payload=c["label"])))
    records, _ = run_jobs(jobs, seeds, opts.workers, desc="payload sweep")
    rows = []
    for j in jobs:
        recs = [r for r in records if r["policy"] == j["name"] and r["payload"] == j["labels"]["payload"]]
        tr = j["train_ranges"]
        m, c = j["payload"]["mass"], np.asarray(j["payload"]["com_offset"])
        inside = tr["object_mass_range"][0] <= m <= tr["object_mass_range"][1] and bool(np.all(np.abs(c) <= tr["com_offset_range"]))
        rows.append(summarize(recs, policy=j["name"], payload=j["labels"]["payload"], mass=m,
                              com_offset=tuple(float(x) for x in c), in_training_range=inside))
    lead = [("policy", "policy"), ("payload", "payload"), ("mass", "mass [kg]"), ("com_offset", "CoM offset [m]"),
            ("in_training_range", "in training range")]
    d = env_defaults()
    text = "\n".join([
        _header(opts, seeds, payload=f"payload sweep (training ranges: mass U{tuple(d['object_mass_range'])} kg, "
                f"CoM offset U(+-{d['com_offset_range']})^3 m; every payload gets the same start/goal poses)"), "",
        *([f"**Warning**: {com_warning}", ""] if com_warning else []),
        markdown_table(rows, lead, PAYLOAD_METRICS), ""])
    print(text)
    (out / "payload.md").write_text(text)
    fields = summary_fields([k for k, _ in lead], PAYLOAD_METRICS)
    result["files"] += [out / "payload.md", write_csv(out / "payload.csv", rows, fields),
                        write_csv(out / "payload_episodes.csv", records, ("policy", "payload") + EPISODE_FIELDS[1:])]
    result["payload"] = rows
    result["payload_episodes"] = records


if __name__ == "__main__":
    try:
        main()
    except BenchmarkError as exc:
        sys.exit(f"error: {exc}")
