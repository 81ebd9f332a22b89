"""Smoothness measures of joint, object and action trajectories (the same ones for every policy).

All signals are sampled at a constant period ``dt`` [s]; derivatives are finite differences.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_env.exceptions import InvalidInput

__all__ = [
    "rms_joint_jerk",
    "sampled_quintic",
    "log_dimensionless_jerk",
    "mean_squared_action_change",
    "caps_smoothness",
    "quintic_rms_jerk",
    "jerk_ratio",
    "peak_joint_acceleration",
    "first_step_acceleration",
    "smoothness_report",
]


def _samples(name: str, x, min_len: int) -> np.ndarray:
    """Finite float array of shape (T, d) with T >= min_len; raise InvalidInput otherwise."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name} must be numeric; got {x!r} ({e})") from None
    if a.ndim != 2 or a.shape[1] < 1:
        raise InvalidInput(f"{name} must have shape (T, d) with d >= 1; got shape {a.shape}")
    if a.shape[0] < min_len:
        raise InvalidInput(f"{name} needs at least {min_len} samples (rows); got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        k, j = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInput(f"{name} must be finite; got {float(a[k, j])} at index ({int(k)}, {int(j)})")
    return a


def _positive(name: str, x) -> float:
    """A finite scalar > 0 [s] (not a bool, not an array); raise InvalidInput naming ``name`` otherwise."""
    try:
        ok = not isinstance(x, (bool, np.bool_)) and np.ndim(x) == 0
        value = float(x) if ok else math.nan
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InvalidInput(f"{name} must be a finite scalar > 0 [s]; got {x!r}")
    return value


def _dt(dt) -> float:
    return _positive("dt", dt)


def _vector(name: str, x) -> np.ndarray:
    """Finite float array of shape (n,), n >= 1; raise InvalidInput otherwise."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name} must be numeric; got {x!r} ({e})") from None
    if a.ndim != 1 or a.shape[0] < 1:
        raise InvalidInput(f"{name} must have shape (n,) with n >= 1; got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        i = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise InvalidInput(f"{name} must be finite; got {float(a[i])} at index {i}")
    return a


def _jerk(x: np.ndarray, dt: float) -> np.ndarray:
    """Third derivative by the forward 4-point stencil (x[k+3] - 3x[k+2] + 3x[k+1] - x[k]) / dt^3.

    (T, d) -> (T-3, d). Row k is a second-order-accurate estimate at the midpoint t_k + 1.5 dt.
    """
    return np.diff(x, n=3, axis=0) / dt**3


def rms_joint_jerk(q, dt) -> float:
    """Root-mean-square joint jerk [rad/s^3].

    Args:
        q: joint positions [rad], shape (T, n), T >= 4, sampled every dt.
        dt: sample period [s].

    Returns:
        sqrt(mean over the T-3 stencil positions and n joints of jerk^2), jerk from the forward
        4-point stencil (q[k+3] - 3 q[k+2] + 3 q[k+1] - q[k]) / dt^3.
    """
    q, dt = _samples("q", q, 4), _dt(dt)
    return float(np.sqrt(np.mean(_jerk(q, dt) ** 2)))


def log_dimensionless_jerk(pos, dt) -> float:
    """Log dimensionless jerk (LDLJ) of a path; more negative = less smooth.

    Definition (Hogan & Sternad 2009, "Sensitivity of smoothness measures to movement duration,
    amplitude, and arrests"; Balasubramanian et al. 2015, "On the analysis of movement
    smoothness"):

        LDLJ = -ln( D^3 / v_peak^2 * integral_0^D ||d^3x/dt^3||^2 dt ),

    with D = (T - 1) dt the movement duration and v_peak the peak speed. Discretisation: speed
    from forward differences (x[k+1] - x[k]) / dt, jerk from the forward 4-point stencil (see
    :func:`rms_joint_jerk`), integral as sum(||jerk||^2) dt. The value is invariant to the
    amplitude, duration, translation and rotation of the path. A minimum-jerk (quintic) point-to-
    point movement gives -ln(720 / 1.875^2) = -ln(204.8) ~ -5.322.

    Args:
        pos: positions [m], shape (T, d) (d = 3 for the object path), T >= 4, sampled every dt.
        dt: sample period [s].

    Returns:
        LDLJ [-]. ``+inf`` if the sampled jerk is exactly zero while the path moves (e.g. exact
        constant velocity).

    Raises:
        InvalidInput: bad shapes / values, or the path does not move (v_peak == 0, LDLJ undefined).
    """
    pos, dt = _samples("pos", pos, 4), _dt(dt)
    v_peak = float(np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) / dt)
    if v_peak == 0.0:
        raise InvalidInput("pos does not move (peak speed 0 [m/s]); LDLJ is undefined")
    duration = (pos.shape[0] - 1) * dt
    jerk_sq_integral = float(np.sum(_jerk(pos, dt) ** 2) * dt)
    if jerk_sq_integral == 0.0:
        return math.inf
    return -math.log(duration**3 / v_peak**2 * jerk_sq_integral)


def mean_squared_action_change(actions) -> float:
    """Mean over steps of ||a[k+1] - a[k]||^2 (squared norm = sum over action dimensions).

    Args:
        actions: policy actions, shape (T, m), T >= 2 (units of the action space).

    Returns:
        (1 / (T-1)) * sum_k sum_j (a[k+1, j] - a[k, j])^2.
    """
    a = _samples("actions", actions, 2)
    return float(np.mean(np.sum(np.diff(a, axis=0) ** 2, axis=1)))


def caps_smoothness(actions) -> float:
    """The CAPS paper's FFT smoothness score of one episode's actions (Mysore et al. 2021) [-].

    Per action dimension j, with N = T samples and n = N // 2 frequency bins:

        M_k = (2 / N) |sum_t a[t, j] exp(-2 pi i k t / N)|,   k = 0 .. n - 1   (FFT amplitudes)
        Sm_j = (1 / n) sum_k M_k f_k,   f_k = k / (n - 1)   (frequency normalised to [0, 1])

    and the score is the mean of Sm_j over the dimensions. This is the paper's
    ``Sm = 2 / (n f_s) sum_k M_k f_k`` as its authors' code computes it (``np.mean(amplitudes *
    np.linspace(0, 1, n))``, so it needs no sample rate); their code scores one dimension and
    averages the amplitudes over episodes cut to the median length, this scores every dimension
    of one episode. Lower is smoother; a constant signal scores 0, a sine of amplitude A in bin
    k scores A k / ((n - 1) n). In units of the action (the env's [-1, 1]), so scores compare
    between policies of the same action mode only.

    Args:
        actions: the actions, shape (T, m), T >= 4.
    """
    a = _samples("actions", actions, 4)
    N = a.shape[0]
    n = N // 2
    amplitudes = 2.0 / N * np.abs(np.fft.rfft(a, axis=0)[:n])
    return float(np.mean(amplitudes * np.linspace(0.0, 1.0, n)[:, None]))


def quintic_rms_jerk(dq, duration) -> float:
    """RMS jerk [rad/s^3] of the rest-to-rest quintic ``q(t) = q0 + dq s(t / T)`` over ``[0, T]``.

    ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` (zero velocity and acceleration at both ends); its jerk is
    ``dq_i s'''(u) / T^3`` with ``s'''(u) = 60 - 360 u + 360 u^2`` and ``integral_0^1 s'''^2 du = 720``,
    so joint i's RMS jerk over the duration is ``|dq_i| sqrt(720) / T^3`` and the RMS over the
    joints (as in :func:`rms_joint_jerk`) is

        sqrt(720 * mean_i(dq_i^2)) / T^3.

    A closed form (no sampling), and the least RMS jerk of any rest-to-rest motion with that
    displacement and duration: the quintic minimises the integral of the squared jerk.

    Args:
        dq: joint displacement q(T) - q(0) [rad], shape (n,), n >= 1.
        duration: T [s], > 0.
    """
    dq, T = _vector("dq", dq), _positive("duration", duration)
    return math.sqrt(720.0 * float(np.mean(dq**2))) / T**3


def sampled_quintic(q0, qf, n: int) -> np.ndarray:
    """``n`` samples, evenly spaced from t = 0 to the end, of the rest-to-rest quintic from ``q0``
    to ``qf``: ``q0 + (qf - q0) s(k / (n - 1))``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``; shape (n, d)."""
    u = np.linspace(0.0, 1.0, int(n))[:, None]
    return np.asarray(q0, dtype=float) + (np.asarray(qf, dtype=float) - q0) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def jerk_ratio(q, dt) -> float:
    """RMS joint jerk over that of the quintic between the same end points in the same time [-].

        jerk_ratio = rms_joint_jerk(q, dt) / rms_joint_jerk(Q, dt),
        Q = sampled_quintic(q[0], q[-1], T)  (T samples every dt, the same as q's),

    the rest-to-rest quintic (minimum-jerk) move between the first and last samples over the
    same duration (T - 1) dt, measured by the same stencil at the same samples: a sampled quintic
    gives exactly 1, and the stencil's own error (about -3.4 dt / duration against the closed
    form :func:`quintic_rms_jerk`, -5 % for 1.5 s at 50 Hz) cancels instead of biasing every
    ratio. A quintic of duration T' followed by a hold at rest until D = (T - 1) dt gives about
    ``(D / T')^(5/2)`` (numerator: the quintic's RMS times sqrt(T' / D); denominator: (T' / D)^3
    times it). Invariant to scaling q and to adding a constant; a hold, a detour or a jerky start
    all raise it, whatever the displacement's size.

    Args:
        q: joint positions [rad], shape (T, n), T >= 4, sampled every dt.
        dt: sample period [s].

    Raises:
        InvalidInput: bad shapes / values, or ``q[-1] == q[0]`` (no displacement: undefined).
    """
    q, dt = _samples("q", q, 4), _dt(dt)
    if not np.any(q[-1] - q[0]):
        raise InvalidInput("q ends where it starts (q[-1] == q[0]); the jerk ratio is undefined")
    return rms_joint_jerk(q, dt) / rms_joint_jerk(sampled_quintic(q[0], q[-1], q.shape[0]), dt)


def peak_joint_acceleration(qd, dt) -> float:
    """Peak joint acceleration [rad/s^2]: ``max over k, j of |qd[k+1, j] - qd[k, j]| / dt``.

    Args:
        qd: joint velocities [rad/s] (measured, not commanded), shape (T, n), T >= 2.
        dt: sample period [s].
    """
    qd, dt = _samples("qd", qd, 2), _dt(dt)
    return float(np.max(np.abs(np.diff(qd, axis=0))) / dt)


def first_step_acceleration(qd, dt) -> float:
    """Joint acceleration of the first step [rad/s^2]: ``max over j of |qd[1, j] - qd[0, j]| / dt``.

    With ``qd[0]`` the reset observation's velocities, this says how hard a policy starts.

    Args:
        qd: joint velocities [rad/s], shape (T, n), T >= 2.
        dt: sample period [s].
    """
    qd, dt = _samples("qd", qd, 2), _dt(dt)
    return float(np.max(np.abs(qd[1] - qd[0])) / dt)


def smoothness_report(q, pos, actions, dt) -> dict[str, float]:
    """All three measures for one episode.

    Args:
        q: joint positions [rad], (T, n). pos: object positions [m], (T, 3).
        actions: actions, (T', m). dt: control period [s].

    Returns:
        {"rms_joint_jerk": [rad/s^3], "ldlj": [-], "mean_squared_action_change": [action units^2]}.
    """
    return {
        "rms_joint_jerk": rms_joint_jerk(q, dt),
        "ldlj": log_dimensionless_jerk(pos, dt),
        "mean_squared_action_change": mean_squared_action_change(actions),
    }
