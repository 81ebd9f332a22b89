"""Action chunking with temporal ensembling (Zhao et al. 2023, "Learning Fine-Grained Bimanual
Manipulation with Low-Cost Hardware", the ACT policy's execution scheme) for behaviour cloning.

A chunked policy maps one observation to the next ``horizon`` actions (a flat vector of
``horizon * action_size`` values, step-major). It is queried at every control step; the action
executed at step t is the weighted mean of every chunk's entry for step t among the chunks
predicted at steps t - horizon + 1 .. t of the same episode, a prediction ``age`` steps old
weighing ``exp(k * age)`` relative to the newest (ACT's ``w_i = exp(-k i)`` with i = 0 the
oldest; k = 0 is the plain mean; a larger k trusts older predictions more, which smooths and
lags). The executor keeps running sums, so one step costs O(horizon * action_size).

:func:`chunk_targets` builds the training targets from a dataset's episodes: the action at t and
the next ``horizon - 1`` ones, entries past the episode's end masked out of the loss (ACT's
``is_pad``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ActionChunker", "ChunkedModel", "check_chunking", "chunk_targets", "chunked"]

MAX_K_HORIZON = 50.0  # exp(k * horizon) stays far from overflow in the running sums


def check_chunking(horizon: int, k: float) -> None:
    """Raise ValueError naming the bad value: horizon >= 1, k finite, 0 <= k * horizon <= 50."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"chunk horizon must be an integer >= 1, got {horizon!r}")
    if not (isinstance(k, (int, float)) and math.isfinite(k) and k >= 0.0):
        raise ValueError(f"temporal-ensembling weight k must be a finite number >= 0, got {k!r}")
    if k * horizon > MAX_K_HORIZON:
        raise ValueError(f"k * horizon must be <= {MAX_K_HORIZON:g} (exp(k * horizon) weights), got {k} * {horizon}")


def chunk_targets(episodes: list[np.ndarray], horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(targets (N, horizon * m), mask (N, horizon)) for the per-episode action arrays (T_i, m).

    Row t of an episode holds its actions t .. t + horizon - 1; entries past the episode's last
    action repeat it and have mask 0.
    """
    check_chunking(horizon, 0.0)
    targets, masks = [], []
    for actions in episodes:
        a = np.asarray(actions, dtype=np.float32)
        if a.ndim != 2 or len(a) == 0:
            raise ValueError(f"each episode's actions must be a non-empty (T, m) array, got shape {a.shape}")
        steps = np.arange(len(a))[:, None] + np.arange(horizon)[None, :]  # (T, H)
        masks.append((steps < len(a)).astype(np.float32))
        targets.append(a[np.minimum(steps, len(a) - 1)].reshape(len(a), -1))
    return np.concatenate(targets), np.concatenate(masks)


class ActionChunker:
    """Temporal ensembling of predicted chunks for ``n_envs`` parallel episodes.

    ``step(chunks, episode_start)``: ``chunks`` (n_envs, horizon * action_size) predicted for the
    current step; ``episode_start`` (n_envs,) bool, True where this is an episode's first step
    (its earlier predictions are dropped). Returns the actions (n_envs, action_size).
    """

    def __init__(self, horizon: int, action_size: int, k: float = 0.01, n_envs: int = 1):
        check_chunking(horizon, k)
        self.horizon, self.action_size, self.k = int(horizon), int(action_size), float(k)
        self.growth = math.exp(self.k)
        self.sums = np.zeros((int(n_envs), self.horizon, self.action_size))
        self.weights = np.zeros((int(n_envs), self.horizon))

    def reset(self, n_envs: int | None = None) -> None:
        """Forget every pending prediction (and resize to ``n_envs``)."""
        n = self.sums.shape[0] if n_envs is None else int(n_envs)
        self.sums = np.zeros((n, self.horizon, self.action_size))
        self.weights = np.zeros((n, self.horizon))

    @property
    def action_space(self):
        import gymnasium as gym

        return gym.spaces.Box(-1.0, 1.0, (self.action_size,), dtype=np.float32)

    def execute(self, chunks: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """:meth:`step` for one observation's chunk (n * m,) -> (m,) or a batch's (n_envs, ...) -> (n_envs, m)."""
        c = np.asarray(chunks)
        action = self.step(c.reshape(1, -1) if c.ndim == 1 else c, episode_start)
        return action[0] if c.ndim == 1 else action

    def step(self, chunks: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        c = np.asarray(chunks, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != self.horizon * self.action_size:
            raise ValueError(
                f"expected chunks of shape (n_envs, {self.horizon * self.action_size}) "
                f"(horizon {self.horizon} x action size {self.action_size}), got {c.shape}"
            )
        if c.shape[0] != self.sums.shape[0]:
            self.reset(c.shape[0])
        if episode_start is not None:
            fresh = np.asarray(episode_start, dtype=bool).reshape(-1)
            self.sums[fresh] = 0.0
            self.weights[fresh] = 0.0
        self.sums *= self.growth  # every pending prediction one step older
        self.weights *= self.growth
        self.sums += c.reshape(-1, self.horizon, self.action_size)
        self.weights += 1.0
        action = self.sums[:, 0] / self.weights[:, :1]
        # shift: slot j + 1 becomes slot j; the last slot is empty until the next prediction
        self.sums[:, :-1] = self.sums[:, 1:]
        self.sums[:, -1] = 0.0
        self.weights[:, :-1] = self.weights[:, 1:]
        self.weights[:, -1] = 0.0
        return action.astype(np.float32)


class ChunkedModel:
    """An SB3 model whose action is a chunk, seen as a model acting in the env's action space.

    ``predict`` executes the temporal ensemble (pass ``episode_start`` at each episode's first
    step, as SB3's ``evaluate_policy`` does; without it an episode continues the last one's
    pending predictions); ``action_space`` is the env's; every other attribute is the model's.
    """

    def __init__(self, model, chunker: ActionChunker):
        self.model, self.chunker, self.action_space = model, chunker, chunker.action_space

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        chunks, state = self.model.predict(observation, state, episode_start, deterministic)
        return self.chunker.execute(chunks, episode_start), state

    def __getattr__(self, name: str):
        return getattr(self.model, name)


def chunked(config: dict, model):
    """``model`` as a :class:`ChunkedModel` when a run's config asks for chunks (``chunk: {horizon,
    ensemble_k}``, what dualarm-imitate --chunk writes), else ``model`` itself."""
    spec = config.get("chunk")
    if not spec:
        return model
    horizon = int(spec["horizon"])
    size = int(model.action_space.shape[0])
    if size % horizon:
        raise ValueError(f"the model's action size {size} is not a multiple of its chunk horizon {horizon}")
    return ChunkedModel(model, ActionChunker(horizon, size // horizon, float(spec.get("ensemble_k", 0.01))))
