"""How big a run folder gets: the replay buffer file and the model saves, forecast at the start, reported at the end."""

from __future__ import annotations

import copy
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import recursive_getattr

from dualarm_env.learning.config import TimestepPlan
from dualarm_env.learning.saves import REPLAY_BUFFER
from dualarm_env.learning.schema import OFF_POLICY

__all__ = [
    "checkpoints_ahead",
    "folder_bytes",
    "folder_report",
    "listing",
    "model_file_bytes",
    "replay_buffer_file_bytes",
    "size_forecast",
    "size_text",
]


def replay_buffer_file_bytes(model: BaseAlgorithm) -> int | None:
    """The size [bytes] of the replay buffer file SB3 writes for ``model``; None: it has no replay buffer.

    SB3 pickles the whole buffer object: every allocated row (``buffer_size``), filled or not, of
    observations, next observations, actions, rewards, dones and timeouts. That is the arrays'
    bytes plus the pickle of the rest, measured on a copy of the buffer with empty arrays.
    """
    rb = getattr(model, "replay_buffer", None)
    if rb is None:
        return None
    shell, arrays = copy.copy(rb), 0
    for key, value in vars(rb).items():
        if isinstance(value, np.ndarray):
            arrays += value.nbytes
            setattr(shell, key, value[:0])
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            arrays += sum(v.nbytes for v in value.values())  # DictReplayBuffer: one array per observation key
            setattr(shell, key, {k: v[:0] for k, v in value.items()})
    return arrays + len(pickle.dumps(shell, protocol=pickle.HIGHEST_PROTOCOL))


def _state_bytes_at_first_step(opt: torch.optim.Optimizer) -> int:
    """The bytes an optimiser's saved state grows by at its first step (Adam: two moments and a step count per
    parameter), measured on a copy of it (and of its parameters) stepped once with zero gradients."""
    twin = copy.deepcopy(opt)
    for group in twin.param_groups:
        for p in group["params"]:
            p.grad = torch.zeros_like(p)
    twin.step()
    sizes = []
    for o in (twin, opt):
        buf = io.BytesIO()
        torch.save(o.state_dict(), buf)
        sizes.append(len(buf.getvalue()))
    return sizes[0] - sizes[1]


def model_file_bytes(model: BaseAlgorithm) -> int:
    """The size [bytes] of a model zip of ``model`` once it has trained.

    A save to memory now, plus the state its torch optimisers allocate at their first step (SB3's
    zip is not compressed), which a model that has not trained yet does not hold: a SAC checkpoint
    from before ``learning_starts`` is about half the size of the later ones.
    """
    buf = io.BytesIO()
    model.save(buf)
    size = len(buf.getvalue())
    for name in model._get_torch_save_params()[0]:  # noqa: SLF001  (the state dicts SB3 saves)
        opt = recursive_getattr(model, name)
        if isinstance(opt, torch.optim.Optimizer) and not opt.state:
            size += _state_bytes_at_first_step(opt)
    return size


def size_text(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def folder_bytes(folder: Path, skip: tuple[str, ...] = ()) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and p.name not in skip)


def checkpoints_ahead(cfg: dict, plan: TimestepPlan) -> int:
    """The checkpoints a session will write: at the first consistent point at or after each
    multiple of checkpoint_freq (:class:`dualarm_env.learning.callbacks.Saver`), and the last save."""
    end, freq = plan.end if plan.end is not None else plan.asked, cfg["checkpoint_freq"]
    step = (plan.rollout if cfg["algo"] in OFF_POLICY else None) or cfg["n_envs"]
    due = range((plan.start // freq + 1) * freq, end + 1, freq) if freq > 0 else range(0)
    return len({plan.start + -(-(d - plan.start) // step) * step for d in due} | {end})


def size_forecast(cfg: dict, run_dir: Path, model: BaseAlgorithm, plan: TimestepPlan) -> str:
    """What the run folder will hold when the session ends (what is there now, the buffer, the model saves)."""
    buffer, each, saves = replay_buffer_file_bytes(model), model_file_bytes(model), checkpoints_ahead(cfg, plan) + 1
    total = folder_bytes(run_dir, skip=("model.zip", REPLAY_BUFFER)) + saves * each + (buffer or 0)
    parts = [f"{saves} model saves (checkpoints/, model.zip) of about {size_text(each)}"]
    if buffer is not None:
        rb: Any = getattr(model, "replay_buffer", None)
        rows, end = rb.buffer_size * rb.n_envs, plan.end if plan.end is not None else plan.asked
        text = f"{REPLAY_BUFFER} {size_text(buffer)} (all buffer_size={rows} rows from the first save on"
        if rows > end and not cfg.get("resumes"):
            text += f"; this run fills {end}: --hyperparams buffer_size={end} would make it {size_text(buffer * end / rows)}"
        parts.insert(0, text + ")")
    return f"Run folder: about {size_text(total)} when done: " + ", ".join(parts)


def folder_report(run_dir: Path) -> str:
    """The run folder's size now, and its largest entries."""
    sizes = {
        p.name + ("/" if p.is_dir() else ""): folder_bytes(p) if p.is_dir() else p.stat().st_size
        for p in run_dir.iterdir()
    }
    largest = sorted(sizes.items(), key=lambda kv: -kv[1])[:3]
    return (
        f"Run folder size: {size_text(sum(sizes.values()))} ("
        + ", ".join(f"{n} {size_text(b)}" for n, b in largest)
        + ")"
    )


def listing(run_dir: Path) -> str:
    order = ["model.zip", "config.yaml"]
    names = sorted(
        (p.name + ("/" if p.is_dir() else "") for p in run_dir.iterdir() if not p.name.startswith(".")),
        key=lambda n: (order.index(n) if n in order else len(order), n),
    )
    return ", ".join(names)
