"""The statistics of :mod:`dualarm_env.evaluation.seed_stats` (after Agarwal et al. 2021, "Deep
Reinforcement Learning at the Edge of the Statistical Precipice"): the interquartile mean, the
probability of improvement, the stratified bootstrap, and the dispatch to rliable when it imports
(its results and ours are the same draws; the tests hold them to each other).
"""

from __future__ import annotations

import contextlib
import functools
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from dualarm_env.exceptions import InvalidInput

__all__ = [
    "Estimate",
    "iqm",
    "iqm_function",
    "probability_of_improvement",
    "stratified_bootstrap",
    "interval_estimate",
    "backend_name",
    "derived_seed",
]

Scores = np.ndarray


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its confidence interval."""

    point: float
    low: float
    high: float


# ---------------------------------------------------------------------------------------------
# Statistics: own implementations and the rliable dispatch
# ---------------------------------------------------------------------------------------------
def iqm(scores: Scores) -> float:
    """Interquartile mean of all entries: ``scipy.stats.trim_mean(scores.ravel(), 0.25)``."""
    return float(scipy.stats.trim_mean(np.asarray(scores, dtype=float).ravel(), 0.25))


def probability_of_improvement(x: Scores, y: Scores) -> float:
    """Mean over tasks of ``P(X_m > Y_m) + 0.5 P(X_m = Y_m)`` for runs of X (rows of x) and of Y.

    ``x`` is (n_x, M), ``y`` (n_y, M); rliable's ``metrics.probability_of_improvement`` vectorised.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or x.shape[1] == 0:
        raise InvalidInput(f"score matrices must be (runs, tasks) with the same tasks, got {x.shape} and {y.shape}")
    diff = x[:, None, :] - y[None, :, :]
    return float(np.mean(np.mean(diff > 0, axis=(0, 1)) + 0.5 * np.mean(diff == 0, axis=(0, 1))))


def stratified_bootstrap(
    samples: Sequence[Scores],
    func: Callable[..., float],
    reps: int = 2000,
    seed: int = 0,
    task_bootstrap: bool = False,
    size: float = 0.95,
) -> Estimate:
    """``func(*samples)`` and its percentile CI over stratified bootstrap replicates.

    Each replicate resamples every sample's rows (runs) with replacement within each column
    (task), independently per sample; with ``task_bootstrap`` (one sample only) it also resamples
    the columns. Draws from ``numpy.random.RandomState(seed)`` exactly as rliable 1.2's
    ``StratifiedBootstrap`` / ``StratifiedIndependentBootstrap`` draw from the global state.
    """
    if task_bootstrap and len(samples) != 1:
        raise InvalidInput("task_bootstrap takes one score matrix")
    rs = np.random.RandomState(seed)
    values = np.empty(reps)
    for r in range(reps):
        resampled = []
        for s in samples:
            rows = rs.choice(s.shape[0], s.shape, replace=True)
            cols = (
                rs.choice(s.shape[1], (1, s.shape[1]), replace=True) if task_bootstrap else np.arange(s.shape[1])[None]
            )
            resampled.append(s[rows, cols])
        values[r] = func(*resampled)
    alpha = (1.0 - size) / 2
    low, high = np.percentile(values, [100 * alpha, 100 * (1.0 - alpha)])
    return Estimate(float(func(*samples)), float(low), float(high))


@functools.cache
def _rliable() -> tuple[Any, Any, str]:
    """``(rliable.metrics or None, rliable.library or None, why not)``; any import error counts."""
    try:
        from rliable import metrics
    except Exception as exc:  # a broken dependency raises anything
        return None, None, f"rliable not importable ({type(exc).__name__}: {exc})"
    try:
        from rliable import library
    except Exception as exc:  # rliable 1.2 + arch 7.2 + pandas 3 raises TypeError
        return metrics, None, f"rliable.library not importable ({type(exc).__name__}: {exc})"
    return metrics, library, ""


def _use_rliable(backend: str) -> tuple[Any, Any]:
    """The rliable modules ``backend`` ("auto", "rliable" or "own") uses: (metrics, library), None if not."""
    if backend not in ("auto", "rliable", "own"):
        raise InvalidInput(f"backend must be 'auto', 'rliable' or 'own', got {backend!r}")
    metrics, library, why = _rliable()
    if backend == "rliable" and library is None:
        raise InvalidInput(f"backend 'rliable' requested but {why}")
    return (None, None) if backend == "own" else (metrics, library)


def backend_name(backend: str = "auto") -> str:
    """What ``backend`` resolves to, in words (for ``seeds.md``)."""
    metrics, library = _use_rliable(backend)
    why = "" if backend == "own" else _rliable()[2]
    iqm_by = "rliable.metrics.aggregate_iqm" if metrics is not None else "own IQM"
    ci_by = "rliable.library.get_interval_estimates" if library is not None else "own stratified bootstrap"
    return f"{iqm_by}, {ci_by}, own vectorised probability of improvement" + (f" ({why})" if why else "")


@contextlib.contextmanager
def _global_seed(seed: int) -> Iterator[None]:
    """Seed NumPy's global random state (rliable's bootstrap draws from it); restore it after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interval_estimate(
    samples: Sequence[Scores],
    func: Callable[..., float],
    reps: int = 2000,
    seed: int = 0,
    task_bootstrap: bool = False,
    backend: str = "auto",
) -> Estimate:
    """:func:`stratified_bootstrap`, through rliable's ``get_interval_estimates`` when it is used."""
    _, library = _use_rliable(backend)
    if library is None:
        return stratified_bootstrap(samples, func, reps, seed, task_bootstrap)
    data: Any = samples[0] if len(samples) == 1 else list(samples)
    with _global_seed(seed):
        points, cis = library.get_interval_estimates(
            {"x": data}, lambda *a: np.array([func(*a)]), reps=reps, task_bootstrap=task_bootstrap
        )
    return Estimate(float(np.ravel(points["x"])[0]), float(cis["x"][0][0]), float(cis["x"][1][0]))


def iqm_function(backend: str) -> Callable[[Scores], float]:
    """The IQM ``backend`` computes: rliable's ``aggregate_iqm`` when it is used, else :func:`iqm`."""
    metrics, _ = _use_rliable(backend)
    return iqm if metrics is None else (lambda s: float(metrics.aggregate_iqm(s)))


def derived_seed(seed: int, *names: str) -> int:
    """A 32-bit seed from ``seed`` and names, the same whichever other configs are present."""
    entropy = [seed, *(zlib.crc32(n.encode()) for n in names)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])
