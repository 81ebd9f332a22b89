"""A jerk integrator for the action: the agent sets the command's jerk, the env integrates it.

With ``action_integrator="jerk"`` the action ``a`` (in [-1, 1], the action mode's size) is no
longer the command ``c`` (the table of the env's Action Space: joint rates or the bar's twist, in
action units) but its second derivative, the *jerk* of the motion, as in Kiemel et al. 2020
("Learning Robot Trajectories subject to Kinematic Joint Constraints", arXiv 2011.00563). Per
control step of ``dt`` [s], per entry, with the command's rate ``r = dc/dt`` [1/s]:

    j  = J a                                     requested jerk [1/s^2], J = command_max_jerk
    r' = clip(r + j dt, r_lo, r_hi)              the rate, within the limits below
    c' = c + (r + r') dt / 2                     exact for a jerk constant over the step

``r_lo, r_hi`` keep every limit by construction: ``|r'| <= A`` (``command_max_acceleration``)
and, so that the command can always brake to ``|c| <= 1`` with jerk at most ``J``,
``c' + r' |r'| / (2 J)`` in ``[-1, 1]`` (the distance in ``c`` that a rate ``r'`` still covers
while it is brought to zero at jerk ``J``). Solved in closed form (:func:`rate_bounds`), so the
command stays in [-1, 1] (the speed limits of the action mode) and never needs clipping from a
feasible state; the jerk applied, ``(r' - r) / dt``, equals ``J a`` unless a limit binds, when
it is what the limit allows (it can then exceed ``J`` only to keep ``|c| <= 1``).

The state ``(c, r)`` is zero at reset. The observation carries both: ``command`` (``c``, as
always) and ``command_rate`` (``r / A``, in [-1, 1]), so the jerk the agent chooses has a Markov
cost: the reward term ``command_jerk`` is ``-command_jerk_weight * mean((j_applied / J)^2)``.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.exceptions import InvalidInput

__all__ = ["JerkIntegrator", "rate_bounds"]


def _upper(c: np.ndarray, r: np.ndarray, dt: float, J: float) -> np.ndarray:
    """Largest r' with c + (r + r') dt / 2 + r' |r'| / (2 J) <= 1 (the left side grows with r')."""
    k = c + 0.5 * r * dt - 1.0  # the left side minus 1 at r' = 0
    h = 0.5 * dt
    pos = J * (-h + np.sqrt(h * h - np.minimum(k, 0.0) * 2.0 / J))  # root with r' >= 0 (k <= 0)
    neg = J * (h - np.sqrt(h * h + np.maximum(k, 0.0) * 2.0 / J))  # root with r' <= 0 (k > 0)
    return np.where(k <= 0.0, pos, neg)


def rate_bounds(c: np.ndarray, r: np.ndarray, dt: float, A: float, J: float) -> tuple[np.ndarray, np.ndarray]:
    """``(r_lo, r_hi)``: the next rate's admissible range, ``|r'| <= A`` and brakeable to ``|c| <= 1``.

    The braking bound is symmetric: the lower one is minus the upper one of ``(-c, -r)``. From a
    state that no rate can keep feasible (only after an outside change of ``c``) the range is
    the single rate that brakes hardest.
    """
    hi = np.minimum(_upper(c, r, dt, J), A)
    lo = np.maximum(-_upper(-c, -r, dt, J), -A)
    bad = lo > hi
    if bad.any():  # infeasible: brake toward the nearer bound
        mid = np.where(c > 0, hi, lo)
        lo = np.where(bad, mid, lo)
        hi = np.where(bad, mid, hi)
    return lo, hi


class JerkIntegrator:
    """Integrates the agent's jerk into the command (see the module docstring).

    Args:
        n: the action's size.
        dt: control step [s].
        max_acceleration: ``A``, the largest command rate [1/s] (action units per second).
        max_jerk: ``J``, the jerk at action 1 [1/s^2].
    """

    def __init__(self, n: int, dt: float, max_acceleration: float, max_jerk: float):
        for name, v in (("dt", dt), ("max_acceleration", max_acceleration), ("max_jerk", max_jerk)):
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
                raise InvalidInput(f"{name}={v!r}: expected a finite number > 0")
        self.n, self.dt, self.A, self.J = int(n), float(dt), float(max_acceleration), float(max_jerk)
        self.command = np.zeros(self.n)
        self.rate = np.zeros(self.n)
        self.jerk = np.zeros(self.n)  # the jerk applied on the last step [1/s^2]

    def reset(self) -> None:
        self.command = np.zeros(self.n)
        self.rate = np.zeros(self.n)
        self.jerk = np.zeros(self.n)

    def step(self, action: np.ndarray) -> np.ndarray:
        """Advance one control step with the (clipped) action; returns the new command ``c'`` (a new array)."""
        c, r, dt = self.command, self.rate, self.dt
        lo, hi = rate_bounds(c, r, dt, self.A, self.J)
        r_new = np.minimum(np.maximum(r + self.J * dt * action, lo), hi)
        c_new = np.minimum(np.maximum(c + 0.5 * dt * (r + r_new), -1.0), 1.0)
        self.jerk = (r_new - r) / dt
        self.command, self.rate = c_new, r_new
        return c_new

    def observed_rate(self) -> np.ndarray:
        """``r / A`` in [-1, 1] (the observation's ``command_rate``)."""
        return self.rate / self.A

    def jerk_cost(self) -> float:
        """``mean((j_applied / J)^2)`` of the last step."""
        x = self.jerk / self.J
        return float(np.dot(x, x)) / self.n
