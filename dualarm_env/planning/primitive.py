"""A learnable rest-to-rest time law: the path parameter s(t) of a movement primitive, as a quintic B-spline.

:class:`SplineTimeLaw` is ``s(tau)``, ``tau = t / T`` in [0, 1], a degree-5 B-spline on the knots
``0 (x6), 0.25, 0.5, 0.75, 1 (x6)`` with nine control points ``(0, 0, 0, c1, c2, c3, 1, 1, 1)``:
the three repeated end points give ``s = 0, s' = s'' = 0`` at the start and ``s = 1, s' = s'' = 0``
at the end whatever the three free control points ``c``, so every law starts and ends at rest,
and its third derivative is bounded. The space holds the quintic ``10 tau^3 - 15 tau^4 + 6 tau^5``
(the minimum-jerk law, :func:`dualarm_env.planning.trajectory.quintic_time_scaling`) at
:data:`QUINTIC_INNER`, and every other law of the space has a larger jerk cost
``integral_0^1 s'''(tau)^2 dtau`` (the quintic's is 720): :meth:`SplineTimeLaw.jerk_ratio` is
``sqrt(cost / 720) >= 1``, the RMS jerk of the move over that of the minimum-jerk move of the
same duration, path and end points (the jerk of ``x(s(t))`` along a straight path is
``(x1 - x0) s'''(tau) / T^3``).

Used by :class:`dualarm_env.envs.carry.primitive.PrimitiveCarryPolicy`, whose learned policy picks
the duration ``T`` and ``c`` once per carry from the first observation.

:func:`plateau` is the shape of a primitive's detour along its path parameter: 0 at both ends,
rising to 1 over the first ``width`` of the path by the quintic smoothstep, level, and falling
again over the last ``width``; C2 in ``s``, with zero slope and curvature at both ends.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning.trajectory import quintic_time_scaling

__all__ = ["DEGREE", "KNOTS", "QUINTIC_INNER", "QUINTIC_JERK_COST", "SplineTimeLaw", "plateau"]

DEGREE = 5
#: The clamped knot vector on [0, 1]: three interior knots.
KNOTS = np.r_[np.zeros(DEGREE + 1), 0.25, 0.5, 0.75, np.ones(DEGREE + 1)]
#: integral_0^1 s'''(tau)^2 dtau of the quintic s = 10 tau^3 - 15 tau^4 + 6 tau^5 (s''' = 60 - 360 tau + 360 tau^2).
QUINTIC_JERK_COST = 720.0
# Gauss-Legendre nodes per knot span: s''' is quadratic there, its square quartic, 3 nodes are exact.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)


def _control_points(inner) -> np.ndarray:
    return np.r_[0.0, 0.0, 0.0, inner, 1.0, 1.0, 1.0]


class SplineTimeLaw:
    """``s(tau)`` with the free control points ``inner`` (3,) [-]; see the module docstring."""

    def __init__(self, inner):
        try:
            c = np.asarray(inner, dtype=float)
        except (TypeError, ValueError):
            c = np.full(0, np.nan)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InvalidInput(f"inner control points: expected 3 finite numbers, got {inner!r}")
        self.inner = c
        self._s = BSpline(KNOTS, _control_points(c), DEGREE, extrapolate=False)
        self._ds, self._dds, self._ddds = (self._s.derivative(k) for k in (1, 2, 3))

    def __call__(self, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, ds/dtau, d2s/dtau2)`` at ``tau``, held at ``(0, 0, 0)`` before 0 and ``(1, 0, 0)`` after 1."""
        tau = np.asarray(tau, dtype=float)
        t = np.clip(tau, 0.0, 1.0)
        s, ds, dds = self._s(t), self._ds(t), self._dds(t)
        s = np.clip(s, 0.0, 1.0)  # in [0, 1] exactly (convex hull), not 1 + 2e-16 by rounding near c = 1
        return np.where(tau >= 1.0, 1.0, s), np.where(tau >= 1.0, 0.0, ds), np.where(tau >= 1.0, 0.0, dds)

    def at(self, T: float, t: float) -> tuple[float, float, float]:
        """``(s, ds/dt [1/s], d2s/dt2 [1/s^2])`` at time ``t`` [s] of a move lasting ``T`` [s]."""
        s, ds, dds = self(t / T)
        return float(s), float(ds) / T, float(dds) / T**2

    def jerk_cost(self) -> float:
        """``integral_0^1 s'''(tau)^2 dtau`` (exact: Gauss-Legendre on each knot span)."""
        edges = np.unique(KNOTS)
        a, b = edges[:-1, None], edges[1:, None]
        x = 0.5 * (b - a) * _GL_X + 0.5 * (a + b)
        return float(np.sum(0.5 * (b - a) * _GL_W * self._ddds(x) ** 2))

    def jerk_ratio(self) -> float:
        """``sqrt(jerk_cost / 720)``: 1 for the quintic, more for every other law of the space."""
        return float(np.sqrt(self.jerk_cost() / QUINTIC_JERK_COST))


def _quintic_inner() -> np.ndarray:
    """The control points of the quintic: a least-squares fit, exact since the space holds it."""
    tau = np.linspace(0.0, 1.0, 41)
    basis = BSpline.design_matrix(tau, KNOTS, DEGREE).toarray()
    quintic = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    fixed = basis[:, :3] @ np.zeros(3) + basis[:, 6:] @ np.ones(3)
    return np.linalg.lstsq(basis[:, 3:6], quintic - fixed, rcond=None)[0]


#: The free control points at which :class:`SplineTimeLaw` is the quintic (minimum-jerk) law.
QUINTIC_INNER = _quintic_inner()


def plateau(s: float, width: float) -> tuple[float, float, float]:
    """``(b, db/ds, d2b/ds2)`` of the plateau at ``s`` in [0, 1] (module docstring), ``width`` in (0, 0.5].

    ``b = S(s / width)`` on ``[0, width]``, 1 between, ``S((1 - s) / width)`` on ``[1 - width, 1]``,
    with ``S(x) = 10 x^3 - 15 x^4 + 6 x^5``; ``width = 0.5``: one smooth bump, its top at ``s = 0.5``.
    """
    if not (0.0 < width <= 0.5):
        raise InvalidInput(f"plateau width must be in (0, 0.5], got {width!r}")
    if s <= 0.0 or s >= 1.0:
        return 0.0, 0.0, 0.0
    if width < s < 1.0 - width:
        return 1.0, 0.0, 0.0
    rising = s <= width
    b, db, ddb = quintic_time_scaling(width, s if rising else 1.0 - s)  # S(x / width) and its derivatives
    return b, (db if rising else -db), ddb
