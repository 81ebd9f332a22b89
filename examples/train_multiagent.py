"""Train SAC on the two-agent view of ``DualArmCarry-v0`` (``dualarm_env.views.multiagent``).

``DualArmCarryParallel`` gives each arm to one PettingZoo agent: ``"master"`` (left) and
``"slave"`` (right), 6 joint rates each, one team reward. Stable-Baselines3 trains single-agent
learners, and training two SAC learners side by side through one env does not fit its loop; the
simplest honest route is a centralised controller: ``JointActionEnv`` concatenates the agents'
observations (master first) and splits one 12-D action into theirs, so one SAC policy acts for
both arms. (SuperSuit's vectorisation would instead share one policy between the agents, which
does not fit two mirrored arms with different roles; it is not a dependency either.)
``--no-projection`` trains the ablation: the joint rates are applied without the closed-chain
projection (``action_mode="free"``), and the grasp usually breaks within a few steps.

The trained policy is then evaluated through the ParallelEnv API itself: every step its 12-D
action is split into the master's and the slave's.

Usage (after ``pip install dualarm-env[train] pettingzoo``)::

    python examples/train_multiagent.py --steps 300              # smoke run, well under a minute
    python examples/train_multiagent.py --steps 50000 --seed 1
    python examples/train_multiagent.py --no-projection          # the ablation

Writes ``{out}/{env_id}__sac__{seed}__{YYYYmmdd-HHMMSS}/`` (``env_id``: ``DualArmCarryParallel``,
or ``DualArmCarryParallel-free`` without projection): ``config.yaml`` (the arguments and package
versions), ``model.zip`` (SB3's SAC; ``SAC.load`` it) and ``eval.yaml`` (mean team return,
success rate and grasp-break rate of ``--eval-episodes`` deterministic episodes, seeded
``seed + 10_000 + episode``). Every file is written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from dualarm_env.common.io import atomic_write_bytes, atomic_write_text, ensure_writable
from dualarm_env.views.multiagent import DualArmCarryParallel, JointActionEnv


@dataclass
class Args:
    steps: int = field(default=20_000, metadata={"help": "environment steps to train for"})
    seed: int = field(default=0, metadata={"help": "seed of SAC, the training env and (+10_000) the evaluation"})
    projection: bool = field(default=True, metadata={"help": "project the joint rates onto the closed chain"})
    max_episode_steps: int = field(default=250, metadata={"help": "episode length (TimeLimit) [steps]"})
    learning_starts: int = field(default=100, metadata={"help": "random steps before the first update"})
    batch_size: int = field(default=256, metadata={"help": "SAC minibatch size"})
    eval_episodes: int = field(default=2, metadata={"help": "deterministic evaluation episodes after training"})
    torch_threads: int = field(default=1, metadata={"help": "torch intra-op threads (1 is fastest on 2 cores)"})
    out: str = field(default="runs", metadata={"help": "folder of the run folders"})


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type in (bool, "bool"):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default, help=f.metadata["help"])
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default, help=f.metadata["help"])
    return Args(**vars(parser.parse_args(argv)))


def make_env(args: Args) -> DualArmCarryParallel:
    return DualArmCarryParallel(projection=args.projection, max_episode_steps=args.max_episode_steps)


def train(args: Args):
    from stable_baselines3 import SAC

    env = JointActionEnv(make_env(args))
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.steps, progress_bar=False)
    return model


def evaluate(model, args: Args) -> dict:
    """Runs the joint policy through the ParallelEnv API: one 12-D action, split per agent."""
    par_env = make_env(args)
    agents = par_env.possible_agents
    returns, successes, breaks = [], [], []
    for episode in range(args.eval_episodes):
        observations, _ = par_env.reset(seed=args.seed + 10_000 + episode)
        total, info = 0.0, {}
        while par_env.agents:
            joint_obs = np.concatenate([observations[a] for a in agents])
            joint_action, _ = model.predict(joint_obs, deterministic=True)
            actions = dict(zip(agents, np.split(joint_action, len(agents))))
            observations, rewards, _, _, infos = par_env.step(actions)
            total += rewards["master"]  # the team reward: the same for both agents
            info = infos["master"]
        returns.append(total)
        successes.append(bool(info.get("is_success", False)))
        breaks.append(bool(info.get("grasp_broken", False)))
    par_env.close()
    return {
        "episodes": args.eval_episodes,
        "mean_return": float(np.mean(returns)),
        "success_rate": float(np.mean(successes)),
        "grasp_break_rate": float(np.mean(breaks)),
    }


def versions() -> dict:
    import pettingzoo
    import stable_baselines3
    import torch

    import dualarm_env

    return {
        "dualarm_env": dualarm_env.__version__,
        "pettingzoo": pettingzoo.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),  # a str subclass YAML cannot represent
    }


def main(argv: list[str] | None = None) -> Path:
    import torch

    args = parse_args(argv)
    torch.set_num_threads(args.torch_threads)
    env_id = "DualArmCarryParallel" if args.projection else "DualArmCarryParallel-free"
    run = ensure_writable(Path(args.out) / f"{env_id}__sac__{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}")
    atomic_write_text(run / "config.yaml", yaml.safe_dump({"args": dataclasses.asdict(args), "versions": versions()}))
    model = train(args)
    buffer = io.BytesIO()
    model.save(buffer)
    atomic_write_bytes(run / "model.zip", buffer.getvalue())
    results = evaluate(model, args)
    atomic_write_text(run / "eval.yaml", yaml.safe_dump(results))
    print(f"{env_id}: {args.steps} steps, evaluation {results}")
    print(f"run folder: {run}")
    return run


if __name__ == "__main__":
    main()
