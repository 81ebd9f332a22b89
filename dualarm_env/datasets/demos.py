"""Demonstrations as datasets: record episodes of any benchmark policy into Minari and LeRobot.

``dualarm-demos --policy cartesian --episodes 100`` runs the policy (a scripted planner, a
shipped learned policy or a run folder, by the benchmark's names) with deterministic actions on
the seeds ``--seed-base + i`` of a task, and writes

* a Minari dataset (``minari`` >= 0.5, extra ``[demos]``) under ``<out>/minari/<dataset id>``:
  observations, actions, rewards, terminations, truncations, the info fields of :data:`INFO_FIELDS`
  and the env spec, so ``minari.load_dataset(id).recover_environment()`` makes the same env; the
  policy's name, the commit and the seeds are in the dataset's metadata. Load it with
  ``MINARI_DATASETS_PATH=<out>/minari`` set (Minari finds datasets through that variable);
* a LeRobot dataset (format v3.0) under ``<out>/lerobot`` (:mod:`dualarm_env.datasets.lerobot`),
  state only, or with the images of ``--cameras`` (PNG frames, ``observation.images.<camera>``).

The same seeds give the same data. Ctrl-C stops after the episode in progress is dropped: the
finished episodes are written and load (the exit code is then 130). Episodes are recorded in
this process, one at a time (about 1 s each for a planner on one core).

Info fields per step (row 0 is the reset: the errors are the reset's, the step-only fields 0 or
False): ``is_success``, ``grasp_broken``, ``collision_count``, ``internal_force`` [N],
``grasp_force`` [N] (left, right weld force), ``pos_error`` [m], ``rot_error`` [rad], and
``expert_action``: the policy's action (the recorded ``actions`` are what the env got, which
differ only with ``--action-noise``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import git_commit, versions
from dualarm_env.envs.suite import TASK_SUITE
from dualarm_env.evaluation import episodes as E
from dualarm_env.evaluation.task_choice import add_task_argument, task_kwargs
from dualarm_env.exceptions import DualArmError, OutputError

__all__ = ["INFO_FIELDS", "Episode", "DemoError", "record", "write_minari", "main", "cli"]

#: Info fields kept per step: name -> (dtype, shape).
INFO_FIELDS: dict[str, tuple[str, tuple[int, ...]]] = {
    "is_success": ("bool", ()),
    "grasp_broken": ("bool", ()),
    "collision_count": ("int64", ()),
    "internal_force": ("float64", ()),
    "grasp_force": ("float64", (2,)),
    "pos_error": ("float64", ()),
    "rot_error": ("float64", ()),
}
FORMATS = ("minari", "lerobot")


class DemoError(DualArmError, ValueError):
    """Bad input to dualarm-demos (policy, seeds, dataset id, output folder)."""


@dataclass(frozen=True)
class Episode:
    """One recorded episode: ``obs`` (T+1, n) with the reset's first, ``actions`` (T, m) as given
    to ``env.step``, ``rewards``/``terminations``/``truncations`` (T,), ``infos`` field -> (T+1, ...)."""

    seed: int
    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]
    images: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> (T+1, H, W, 3) uint8

    @property
    def success(self) -> bool:
        return bool(self.infos["is_success"][-1])


def _info_row(info: dict[str, Any]) -> dict[str, Any]:
    return {
        k: np.broadcast_to(np.asarray(info.get(k, 0), dtype=dt), shape).copy() for k, (dt, shape) in INFO_FIELDS.items()
    }


def record_episode(env, policy, seed: int, action_noise: float = 0.0, cameras=None) -> Episode:
    """Run one episode with deterministic actions (``policy`` None: the benchmark's seeded random policy).

    ``action_noise`` > 0: the env gets the policy's action plus Gaussian noise of that standard
    deviation (drawn from a generator seeded by ``seed``; clipped to [-1, 1]), as in DART
    (Laskey et al. 2017): the data then shows the policy correcting from off-plan states. The
    ``actions`` are what the env got; the policy's own are the info field ``expert_action``.
    ``cameras`` (a :class:`~dualarm_env.views.pixels.CameraRenderer`): images of each observation.
    """
    data = env.unwrapped.data
    if policy is None:
        policy = E.SCRIPTED["random"][0](env, seed=seed)
    rng = np.random.default_rng([int(seed), 11])
    obs, info = env.reset(seed=int(seed))
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    observations, infos = [obs], [_info_row(info)]
    frames = [cameras.render(data)] if cameras is not None else []
    experts = [zero]
    actions, rewards, terms, truncs = [], [], [], []
    start = True
    while True:
        expert, _ = policy.predict(obs, state=None, episode_start=np.array([start]), deterministic=True)
        start = False
        expert = np.asarray(expert, dtype=np.float32).reshape(env.action_space.shape)
        action = expert
        if action_noise > 0:
            action = np.clip(expert + rng.normal(0.0, action_noise, expert.shape), -1.0, 1.0).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        infos.append(_info_row(info))
        if cameras is not None:
            frames.append(cameras.render(data))
        experts.append(expert)
        actions.append(action)
        rewards.append(float(reward))
        terms.append(bool(terminated))
        truncs.append(bool(truncated))
        if terminated or truncated:
            break
    return Episode(
        seed=int(seed),
        obs=np.asarray(observations),
        actions=np.asarray(actions),
        rewards=np.asarray(rewards),
        terminations=np.asarray(terms),
        truncations=np.asarray(truncs),
        infos={**{k: np.stack([row[k] for row in infos]) for k in INFO_FIELDS}, "expert_action": np.stack(experts)},
        images={c: np.stack([f[c] for f in frames]) for c in (cameras.cameras if cameras is not None else ())},
    )


def record(
    spec: dict, seeds: list[int], progress: bool = True, action_noise: float = 0.0, camera_args=None
) -> tuple[list[Episode], bool]:
    """Episodes of a benchmark policy spec on ``seeds``; (finished episodes, interrupted).

    ``camera_args`` (cameras, width, height): also record those cameras' images."""
    env, policy = E.build_policy(spec)
    cameras = None
    if camera_args:
        from dualarm_env.views.pixels import CameraRenderer

        cameras = CameraRenderer(env.unwrapped.model, *camera_args)
    episodes: list[Episode] = []
    bar = E.progress_bar(len(seeds), f"recording {spec['name']}") if progress else None
    try:
        for seed in seeds:
            episodes.append(record_episode(env, policy, seed, action_noise, cameras))
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        return episodes, True
    finally:
        if bar is not None:
            bar.close()
        if cameras is not None:
            cameras.close()
        env.close()
    return episodes, False


def _env_spec(spec: dict):
    """(gymnasium EnvSpec, observation space, action space, control period [s]) of the policy's env."""
    env = E.make_env(spec["env_kwargs"], spec["time_limit"], spec.get("env_id", E.ENV_ID))
    try:
        return env.spec, env.observation_space, env.action_space, float(env.unwrapped.dt)  # type: ignore[attr-defined]
    finally:
        env.close()


def write_minari(episodes: list[Episode], spec: dict, root: Path, dataset_id: str, meta: dict) -> Path:
    """A Minari dataset of ``episodes`` at ``root/<dataset_id>``, written to a temporary folder
    and renamed into place (an interrupted write leaves no half dataset)."""
    import minari
    from minari.data_collector import EpisodeBuffer

    env_spec, obs_space, act_space, _ = _env_spec(spec)
    buffers = [
        EpisodeBuffer(
            id=i,
            seed=ep.seed,
            observations=ep.obs,
            actions=ep.actions,
            rewards=list(ep.rewards),
            terminations=list(ep.terminations),
            truncations=list(ep.truncations),
            infos=dict(ep.infos),
        )
        for i, ep in enumerate(episodes)
    ]
    final = root / dataset_id
    staging = root / ".staging"
    shutil.rmtree(staging, ignore_errors=True)
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(staging.resolve())  # Minari mangles a relative one
    try:
        dataset = minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env_spec,
            eval_env=env_spec,
            algorithm_name=meta["policy"],
            author="dualarm_env (dualarm-demos)",
            author_email="https://pypi.org/project/dualarm-env/",
            code_permalink=meta["commit"],
            observation_space=obs_space,
            action_space=act_space,
            description=meta["description"],
            data_format="hdf5",
        )
        dataset.storage.update_metadata({"dualarm_env": json.dumps(meta, sort_keys=True)})
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous
    final.parent.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(staging / dataset_id, final)
    shutil.rmtree(staging, ignore_errors=True)
    return final


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dualarm-demos",
        description="Record episodes of a policy on a task as Minari and LeRobot datasets.",
        epilog=(
            "Load the Minari dataset with MINARI_DATASETS_PATH=<out>/minari set: "
            "minari.load_dataset('<dataset id>'); .recover_environment() rebuilds the env. "
            "The same seeds give the same dataset; Ctrl-C writes the finished episodes."
        ),
    )
    p.add_argument(
        "--policy",
        default="cartesian",
        help="a benchmark policy: joint, cartesian, cartesian@x0.8, a shipped name or a run folder (default: cartesian)",
    )
    p.add_argument("--episodes", type=int, default=100, help="number of episodes (default: 100)")
    p.add_argument(
        "--seed-base",
        type=int,
        default=2_000_000,
        help="episode i uses seed SEED_BASE + i (default: 2000000, apart from the benchmark's held-out 1000000+)",
    )
    add_task_argument(p)
    p.add_argument("--formats", default="minari,lerobot", help="comma-separated: minari, lerobot (default: both)")
    p.add_argument(
        "--dataset-id", default=None, help="Minari id, namespace/name-vN (default: dualarm/<task>-<policy>-v0)"
    )
    p.add_argument("--out", default="out/demos", help="output folder (default: out/demos)")
    p.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        help="standard deviation of Gaussian noise added to the executed actions (DART-style data for imitation; the policy's own actions are the info field expert_action; default: 0)",
    )
    p.add_argument(
        "--cameras",
        default="",
        help="comma-separated cameras (front, overview) whose images go into the LeRobot dataset (default: none, state only)",
    )
    p.add_argument("--camera-size", type=int, default=84, help="image width and height [pixels] (default: 84)")
    p.add_argument("--overwrite", action="store_true", help="replace datasets of the same id already in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


_ID = re.compile(r"[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*-v\d+")


def _check(opts: argparse.Namespace) -> list[str]:
    if opts.dataset_id is not None and not _ID.fullmatch(opts.dataset_id):
        raise DemoError(
            f"--dataset-id {opts.dataset_id!r}: expected namespace/name-vN, e.g. dualarm/carry-cartesian-v0"
        )
    if not (np.isfinite(opts.action_noise) and 0 <= opts.action_noise <= 1):
        raise DemoError(f"--action-noise must be a number in [0, 1], got {opts.action_noise}")
    if opts.episodes < 1:
        raise DemoError(f"--episodes must be >= 1, got {opts.episodes}")
    if opts.seed_base < 0:
        raise DemoError(f"--seed-base must be >= 0, got {opts.seed_base}")
    formats = [f.strip() for f in opts.formats.split(",") if f.strip()]
    bad = [f for f in formats if f not in FORMATS]
    if not formats or bad:
        raise DemoError(f"--formats {opts.formats!r}: expected a comma-separated list of {', '.join(FORMATS)}")
    if opts.cameras.strip() and "lerobot" not in formats:
        raise DemoError(
            "--cameras needs the lerobot format (Minari datasets hold the state only): add lerobot to --formats"
        )
    return formats


def _check_cameras(spec: dict, cameras: tuple[str, ...], size: int) -> None:
    """DemoError before any episode runs if the cameras or the size are not valid."""
    from dualarm_env.exceptions import InvalidInput
    from dualarm_env.views.pixels import CameraRenderer

    env = E.make_env(spec["env_kwargs"], spec["time_limit"], spec.get("env_id", E.ENV_ID))
    try:
        CameraRenderer(env.unwrapped.model, cameras, size, size).close()  # type: ignore[attr-defined]
    except InvalidInput as exc:
        raise DemoError(f"--cameras/--camera-size: {exc}") from exc
    finally:
        env.close()


def _default_id(task: str, policy: str) -> str:
    slug = "".join(c if c.isalnum() else "_" for c in policy).strip("_") or "policy"
    task_slug = "".join(c if c.isalnum() else "_" for c in task)
    return f"dualarm/{task_slug}-{slug}-v0"


def main(argv: list[str] | None = None) -> dict:
    opts = _parser().parse_args(argv)
    formats = _check(opts)
    out = Path(opts.out)
    try:
        ensure_writable(out)
    except OutputError as exc:
        raise DemoError(str(exc)) from exc
    task_opts = argparse.Namespace(action_mode=None, task=opts.task)
    base_kwargs = task_kwargs(task_opts)
    try:
        (spec,) = E.resolve_policies([opts.policy], task_opts, base_kwargs)
    except E.BenchmarkError as exc:
        raise DemoError(str(exc)) from exc
    dataset_id = opts.dataset_id or _default_id(opts.task, spec["name"])
    targets = {"minari": out / "minari" / dataset_id, "lerobot": out / "lerobot"}
    existing = [str(targets[f]) for f in formats if targets[f].exists()]
    if existing and not opts.overwrite:
        raise DemoError(
            f"{', '.join(existing)} already exist(s): pass --overwrite to replace, or another --out / --dataset-id"
        )
    seeds = [opts.seed_base + i for i in range(opts.episodes)]
    cams = tuple(c.strip() for c in opts.cameras.split(",") if c.strip())
    if cams:
        _check_cameras(spec, cams, opts.camera_size)
    camera_args = (cams, opts.camera_size, opts.camera_size) if cams else None
    episodes, interrupted = record(
        spec, seeds, progress=not opts.no_progress, action_noise=opts.action_noise, camera_args=camera_args
    )
    if not episodes:
        print("interrupted before the first episode finished: nothing written", file=sys.stderr)
        raise SystemExit(130)
    meta = dict(
        policy=spec["name"],
        task=opts.task,
        commit=git_commit(),
        seeds=[ep.seed for ep in episodes],
        env_kwargs={k: list(v) if isinstance(v, tuple) else v for k, v in spec["env_kwargs"].items()},
        max_episode_steps=spec["time_limit"],
        action_noise=opts.action_noise,
        versions=versions(),
        interrupted=interrupted,
        description=f"{len(episodes)} episodes of {spec['name']} on {spec['env_id']}"
        + ("" if opts.task in TASK_SUITE else f" task {opts.task}"),
    )
    written: dict[str, Path] = {}
    if "minari" in formats:
        written["minari"] = write_minari(episodes, spec, out / "minari", dataset_id, meta)
    if "lerobot" in formats:
        from dualarm_env.datasets.lerobot import write_lerobot

        fps = round(1.0 / _env_spec(spec)[3])
        written["lerobot"] = write_lerobot(episodes, out / "lerobot", fps=fps, meta=meta)
    atomic_write_text(
        out / "demos.json", json.dumps({**meta, "written": {k: str(v) for k, v in written.items()}}, indent=2)
    )
    n_ok = sum(ep.success for ep in episodes)
    print(
        f"recorded {len(episodes)} of {len(seeds)} episodes ({n_ok} successful); wrote "
        + ", ".join(f"{k}: {v}" for k, v in written.items())
    )
    if interrupted:
        raise KeyboardInterrupt
    return {"episodes": episodes, "written": written, "dataset_id": dataset_id}


def cli(argv: list[str] | None = None) -> int:
    return run_command(main, argv, interrupted="interrupted: the finished episodes were written")


if __name__ == "__main__":
    raise SystemExit(cli())
