"""Behaviour cloning from a demonstration dataset (``dualarm-demos``), saved as a run folder.

``dualarm-imitate --dataset out/demos/minari/dualarm/default-cartesian-v0 --seed 0`` fits a
deterministic policy to the dataset's (observation, action) pairs by mean-squared error and
writes an ordinary run folder (``model.zip``, ``vecnormalize.pkl``, ``config.yaml``), so the
benchmark, the video command and :func:`dualarm_env.learning.loading.load_policy` use it like any learned
policy. The policy is the actor of an SB3 TD3 model (an MLP with a tanh output, actions in
[-1, 1]); the observations are standardised with the dataset's mean and standard deviation
(floored at 1e-3 of the unit, clipped to +-10), stored as the run's VecNormalize statistics.
The env it runs in is the dataset's (``recover_environment``): the same action mode and task.

``--chunk H`` makes it an action-chunking policy (ACT, Zhao et al. 2023): the actor outputs the
next H actions (the targets of a step past its episode's end are masked out of the loss), and
:func:`~dualarm_env.learning.loading.load_policy` executes the temporal ensemble of the chunks
(:mod:`dualarm_env.learning.chunking`), so it needs ``episode_start`` at each episode's first
step, as SB3's ``evaluate_policy`` and the benchmark pass it.

At run time the policy passes through no planner; the planner is in the data only, so in
result tables it belongs to the "from demonstrations" category.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.exceptions import DualArmError
from dualarm_env.learning.chunking import check_chunking, chunk_targets

__all__ = ["ImitationError", "load_demos", "load_demo_episodes", "train_bc", "main", "cli"]

STD_FLOOR = 1e-3


class ImitationError(DualArmError, ValueError):
    """Bad input to dualarm-imitate (dataset, hyperparameters, output folder)."""


def load_demos(dataset_dir: Path) -> tuple[Any, np.ndarray, np.ndarray]:
    """(Minari dataset, observations (N, n), actions (N, m)) of a dataset folder written by dualarm-demos."""
    dataset, obs, act = load_demo_episodes(dataset_dir)
    return dataset, np.concatenate(obs), np.concatenate(act)


def load_demo_episodes(dataset_dir: Path) -> tuple[Any, list[np.ndarray], list[np.ndarray]]:
    """(Minari dataset, per-episode observations (T_i, n), per-episode actions (T_i, m)), float32."""
    import os

    import minari

    dataset_dir = Path(dataset_dir)
    meta_file = dataset_dir / "data" / "metadata.json"
    if not meta_file.is_file():
        raise ImitationError(f"--dataset {str(dataset_dir)!r} is not a Minari dataset folder (no data/metadata.json)")
    dataset_id = json.loads(meta_file.read_text())["dataset_id"]
    root = dataset_dir
    for _ in dataset_id.split("/"):
        root = root.parent
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root.resolve())  # Minari mangles a relative one
    try:
        dataset = minari.load_dataset(dataset_id)
        obs, act = [], []
        for ep in dataset.iterate_episodes():
            obs.append(ep.observations[:-1])
            # the demonstrator's own action (with --action-noise, the env got a noisy one)
            act.append(ep.infos["expert_action"][1:] if "expert_action" in ep.infos else ep.actions)
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous
    return dataset, [o.astype(np.float32) for o in obs], [a.astype(np.float32) for a in act]


def _model(env_spec, obs: np.ndarray, seed: int, net: list[int], chunk: int = 1):
    """A TD3 model on the dataset's env whose actor outputs ``chunk`` actions, and the statistics."""
    import gymnasium as gym
    from stable_baselines3 import TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    class ChunkSpace(gym.Wrapper):  # the model's action is the chunk; this env is never stepped
        def __init__(self, env):
            super().__init__(env)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (chunk * env.action_space.shape[0],), dtype=np.float32)

    def make():
        env = gym.make(env_spec)
        return ChunkSpace(env) if chunk > 1 else env

    venv = VecNormalize(DummyVecEnv([make]), norm_obs=True, norm_reward=False, training=False)
    rms: Any = venv.obs_rms
    rms.mean = obs.mean(0).astype(np.float64)
    rms.var = np.maximum(obs.std(0), STD_FLOOR).astype(np.float64) ** 2
    rms.count = float(len(obs))
    model = TD3("MlpPolicy", venv, seed=seed, policy_kwargs={"net_arch": list(net)}, learning_starts=0, device="cpu")
    return model, venv


def train_bc(
    model,
    venv,
    obs: np.ndarray,
    act: np.ndarray,
    epochs: int,
    batch_size: int,
    lr: float,
    seed: int,
    mask: np.ndarray | None = None,
) -> list[float]:
    """Fit ``model.actor`` to the pairs by MSE (Adam); the target actor gets the same weights. Loss per epoch.

    ``act`` (N, chunk * m) with ``mask`` (N, chunk): entries of a masked step do not count.
    """
    import torch

    torch.set_num_threads(1)  # two threads on two shared cores ran this 10-20x slower (README, zoo)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x = torch.as_tensor(venv.normalize_obs(obs), dtype=torch.float32)
    y = torch.as_tensor(np.clip(act, -1.0, 1.0), dtype=torch.float32)
    w = None if mask is None else torch.as_tensor(mask, dtype=torch.float32)
    if w is not None:
        w = w.repeat_interleave(y.shape[1] // w.shape[1], dim=1)  # (N, chunk * m), step-major like the targets
    actor = model.actor
    opt = torch.optim.Adam(actor.parameters(), lr=lr)
    losses = []
    for _ in range(epochs):
        order = rng.permutation(len(x))
        total = 0.0
        for start in range(0, len(x), batch_size):
            idx = torch.as_tensor(order[start : start + batch_size])
            err = (actor(x[idx]) - y[idx]) ** 2
            loss = torch.mean(err) if w is None else torch.sum(w[idx] * err) / torch.sum(w[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(x))
    model.actor_target.load_state_dict(actor.state_dict())
    return losses


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dualarm-imitate",
        description="Behaviour cloning from a dualarm-demos Minari dataset; writes a run folder the benchmark loads.",
    )
    p.add_argument(
        "--dataset", required=True, help="the Minari dataset folder, e.g. out/demos/minari/dualarm/default-cartesian-v0"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the weights and the batches (default: 0)")
    p.add_argument("--epochs", type=int, default=200, help="passes over the data (default: 200)")
    p.add_argument("--batch-size", type=int, default=256, help="pairs per gradient step (default: 256)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam's learning rate (default: 1e-3)")
    p.add_argument("--net", default="256,256", help="hidden layer sizes (default: 256,256)")
    p.add_argument(
        "--chunk",
        type=int,
        default=1,
        help="predict this many future actions per step and execute their temporal ensemble (ACT's action "
        "chunking; 1 = plain behaviour cloning, the default)",
    )
    p.add_argument(
        "--ensemble-k",
        type=float,
        default=0.01,
        help="temporal-ensembling weight: a prediction n steps old weighs exp(k n) against the newest "
        "(default: 0.01, ACT's; 0 = plain mean)",
    )
    p.add_argument("--out", default=None, help="run folder (default: runs/bc_<dataset name>_s<seed>)")
    return p


def _check(opts) -> list[int]:
    for name in ("epochs", "batch_size"):
        if getattr(opts, name) < 1:
            raise ImitationError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(opts, name)}")
    if not (np.isfinite(opts.lr) and opts.lr > 0):
        raise ImitationError(f"--lr must be a finite number > 0, got {opts.lr}")
    try:
        net = [int(v) for v in opts.net.split(",")]
    except ValueError:
        net = []
    if not net or min(net) < 1:
        raise ImitationError(f"--net {opts.net!r}: expected comma-separated layer sizes >= 1, e.g. 256,256")
    try:
        check_chunking(opts.chunk, opts.ensemble_k)
    except ValueError as exc:
        raise ImitationError(f"--chunk {opts.chunk} --ensemble-k {opts.ensemble_k}: {exc}") from None
    return net


def _config(dataset, opts, net: list[int], n_pairs: int, seconds: float, loss: float) -> str:
    import yaml

    spec = dataset.spec.env_spec
    meta = json.loads(dataset.storage.metadata.get("dualarm_env", "{}"))
    cfg = {
        "algo": "td3",
        "env_id": spec.id,
        "seed": opts.seed,
        "trained_by": "dualarm-imitate (behaviour cloning)",
        "category": "from demonstrations",
        "dataset": str(opts.dataset),
        "demonstrator": meta.get("policy"),
        "demo_seeds": [min(meta.get("seeds", [0])), max(meta.get("seeds", [0]))],
        "normalize": {"norm_obs": True, "norm_reward": False},
        "max_episode_steps": spec.max_episode_steps,
        "env_kwargs": {k: list(v) if isinstance(v, tuple) else v for k, v in spec.kwargs.items()},
        "bc": {"epochs": opts.epochs, "batch_size": opts.batch_size, "lr": opts.lr, "net": net},
        **({"chunk": {"horizon": opts.chunk, "ensemble_k": opts.ensemble_k}} if opts.chunk > 1 else {}),
        "pairs": n_pairs,
        "final_mse": loss,
        "wall_time_s": round(seconds, 1),
    }
    return "# Written by dualarm-imitate\n" + yaml.safe_dump(cfg, sort_keys=False)


def main(argv: list[str] | None = None) -> Path:
    opts = _parser().parse_args(argv)
    net = _check(opts)
    dataset, obs_eps, act_eps = load_demo_episodes(Path(opts.dataset))
    obs = np.concatenate(obs_eps)
    act, mask = (np.concatenate(act_eps), None) if opts.chunk == 1 else chunk_targets(act_eps, opts.chunk)
    out = Path(opts.out or f"runs/bc_{Path(opts.dataset).name}_s{opts.seed}")
    if (out / "model.zip").exists():
        raise ImitationError(f"{str(out)!r} already holds a model.zip: choose another --out")
    ensure_writable(out)
    t0 = time.perf_counter()
    model, venv = _model(dataset.spec.env_spec, obs, opts.seed, net, opts.chunk)
    losses = train_bc(model, venv, obs, act, opts.epochs, opts.batch_size, opts.lr, opts.seed, mask)
    seconds = time.perf_counter() - t0
    from dualarm_env.learning.loading import write_save

    # the config first: a folder cut short holds no model.zip, or a model with its config
    atomic_write_text(out / "config.yaml", _config(dataset, opts, net, len(obs), seconds, losses[-1]))
    model.replay_buffer = None  # empty (cloning fills none) but preallocated: saved, 0.1-0.7 GB of zeros
    write_save(model, out / "model.zip")
    venv.close()
    print(f"fitted {len(obs)} pairs in {seconds:.1f} s (final MSE {losses[-1]:.3g}); wrote {out}")
    return out


def cli(argv: list[str] | None = None) -> int:
    return run_command(main, argv, interrupted="interrupted: nothing written")


if __name__ == "__main__":
    raise SystemExit(cli())
