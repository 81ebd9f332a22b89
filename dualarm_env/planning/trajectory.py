"""Reference trajectories: quintic joint paths, Cartesian pose interpolation, Akima joint drivers.

* :func:`quintic` -- per-joint quintic polynomial with the semantics of Peter Corke's Robotics
  Toolbox ``jtraj`` (real-time units when given a time vector).
* :func:`quintic_time_scaling` -- the same quintic as a path parameter s(t) in [0, 1].
* Quaternion helpers (:func:`quat_mul`, :func:`quat_conj`, :func:`quat_slerp`, :func:`quat_to_mat`,
  :func:`mat_to_quat`, :func:`quat_log`), re-exported from :mod:`dualarm_env.common.transforms`,
  which states the convention: (w, x, y, z), MuJoCo's order; ``world_R_body`` matrices; w >= 0.
* :class:`PoseInterpolator` -- straight line in position, slerp in orientation.
* :class:`AkimaJointDriver` -- Akima spline through joint-angle knots, like the ADAMS
  ``AKISPL(time, 0, Spline_1, 0)`` motion driver, plus the trajectory text-file reader/writer.

Angles are in [rad], times in [s], positions in [m].
"""

from __future__ import annotations

import os
import re
import tempfile
from typing import NamedTuple

import numpy as np
from scipy.interpolate import Akima1DInterpolator

from dualarm_env.common.transforms import (  # the quaternion helpers live there; re-exported here
    check_quat,
    mat_to_quat,
    quat_conj,
    quat_log,
    quat_mul,
    quat_slerp,
    quat_to_mat,
)
from dualarm_env.exceptions import InvalidInput, TrajectoryFileError

__all__ = [
    "quintic",
    "quintic_time_scaling",
    "quat_mul",
    "quat_conj",
    "quat_slerp",
    "quat_to_mat",
    "mat_to_quat",
    "quat_log",
    "PoseSample",
    "PoseInterpolator",
    "AkimaJointDriver",
    "read_trajectory_file",
    "write_trajectory_file",
]


# ----------------------------------------------------------------------------------------------
# input validation
# ----------------------------------------------------------------------------------------------


def _array(name: str, x, ndim: int | None = None, shape: tuple | None = None) -> np.ndarray:
    """Float array copy of ``x``; raise InvalidInput on bad type, ndim, shape or non-finite values.

    ``shape`` entries that are ``None`` match any length.
    """
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name} must be numeric; got {x!r} ({e})") from None
    if ndim is not None and a.ndim != ndim:
        raise InvalidInput(f"{name} must be {ndim}-D; got shape {a.shape}")
    if shape is not None and (a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape))):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InvalidInput(f"{name} must have shape {want}; got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInput(f"{name} must be finite; got {float(a[tuple(bad)])} at index {tuple(int(i) for i in bad)}")
    return a


def _scalar(name: str, x) -> float:
    if isinstance(x, (bool, np.bool_)):
        raise InvalidInput(f"{name} must be a real number; got {x!r}")
    return float(_array(name, x, ndim=0))


def _times(name: str, t, min_len: int = 2) -> np.ndarray:
    """1-D, finite, strictly increasing time vector [s] with at least ``min_len`` entries."""
    t = _array(name, t, ndim=1)
    if t.size < min_len:
        raise InvalidInput(f"{name} must have at least {min_len} entries; got shape {t.shape}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise InvalidInput(
            f"{name} must be strictly increasing; got {name}[{k}]={float(t[k])!r}, {name}[{k + 1}]={float(t[k + 1])!r}"
        )
    return t


# ----------------------------------------------------------------------------------------------
# quintic joint trajectory and time scaling
# ----------------------------------------------------------------------------------------------


def quintic(q0, qf, t, qd0=None, qd1=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic joint trajectory from ``q0`` to ``qf`` (Robotics Toolbox ``jtraj`` semantics).

    Each joint follows a 5th-order polynomial with boundary positions q0/qf, boundary velocities
    qd0/qd1 (zero unless given) and zero boundary accelerations. With zero boundary velocities
    ``q(tau) = q0 + (qf - q0) (10 tau^3 - 15 tau^4 + 6 tau^5)``, tau = t / T.

    Args:
        q0, qf: start / final joint angles [rad], shape (n,).
        t: either a 1-D strictly increasing array of times [s] with t[0] == 0 and duration
            T = t[-1] -- outputs are then in real time: qd [rad/s], qdd [rad/s^2], and qd0/qd1 are
            [rad/s] (jtraj scales by tscal = max(t)); or an int number of samples n_steps >= 2, in
            which case time is normalised to n_steps points on [0, 1] (``jtraj(q0, qf, n)``) and
            velocities / accelerations / qd0 / qd1 are per unit normalised time.
        qd0, qd1: boundary joint velocities, shape (n,), default zeros.

    Returns:
        (q [rad], qd, qdd), each of shape (len(t), n).
    """
    q0 = _array("q0", q0, ndim=1)
    n = q0.size
    qf = _array("qf", qf, shape=(n,))
    qd0 = np.zeros(n) if qd0 is None else _array("qd0", qd0, shape=(n,))
    qd1 = np.zeros(n) if qd1 is None else _array("qd1", qd1, shape=(n,))

    if isinstance(t, (int, np.integer)) and not isinstance(t, (bool, np.bool_)):
        if t < 2:
            raise InvalidInput(f"t as a number of steps must be >= 2; got {t}")
        tau, T = np.linspace(0.0, 1.0, int(t)), 1.0
    else:
        t = _times("t", t)
        if t[0] != 0.0:
            raise InvalidInput(f"t must start at 0 [s]; got t[0]={float(t[0])!r}")
        tau, T = t / t[-1], float(t[-1])

    # Coefficients of q(tau) = A tau^5 + B tau^4 + C tau^3 + E tau + F (no tau^2 term: qdd(0) = 0),
    # exactly as in jtraj; velocities are scaled to per-normalised-time by T.
    d = qf - q0
    A = 6 * d - 3 * (qd0 + qd1) * T
    B = -15 * d + (8 * qd0 + 7 * qd1) * T
    C = 10 * d - (6 * qd0 + 4 * qd1) * T
    E = qd0 * T
    F = q0
    tau = tau[:, None]  # (len(t), 1)
    q = F + tau * (E + tau**2 * (C + tau * (B + tau * A)))
    qd = (E + tau**2 * (3 * C + tau * (4 * B + tau * 5 * A))) / T
    qdd = tau * (6 * C + tau * (12 * B + tau * 20 * A)) / T**2
    return q, qd, qdd


def quintic_time_scaling(T, t):
    """Quintic path parameter s(t) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T, from 0 to 1.

    Args:
        T: duration [s], finite and > 0.
        t: time(s) [s], scalar or array. For t < 0, s = 0 and for t > T, s = 1, with zero
            derivatives in both cases.

    Returns:
        (s [-], sd [1/s], sdd [1/s^2]) -- floats for scalar ``t``, else arrays shaped like ``t``.
    """
    T = _scalar("T", T)
    if T <= 0:
        raise InvalidInput(f"T must be > 0 [s]; got {T!r}")
    t_arr = _array("t", t)
    tau = np.clip(t_arr / T, 0.0, 1.0)
    s = np.clip(tau**3 * (10 + tau * (-15 + 6 * tau)), 0.0, 1.0)
    sd = 30 * tau**2 * (1 - tau) ** 2 / T
    sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
    if t_arr.ndim == 0:
        return float(s), float(sd), float(sdd)
    return s, sd, sdd


# ----------------------------------------------------------------------------------------------
# Cartesian pose interpolation
# ----------------------------------------------------------------------------------------------


class PoseSample(NamedTuple):
    """A sampled pose with its world-frame derivatives."""

    pos: np.ndarray  # (3,) [m]
    quat: np.ndarray  # (4,) (w, x, y, z)
    lin_vel: np.ndarray  # (3,) [m/s]
    ang_vel: np.ndarray  # (3,) [rad/s], world frame
    lin_acc: np.ndarray  # (3,) [m/s^2]
    ang_acc: np.ndarray  # (3,) [rad/s^2], world frame


class PoseInterpolator:
    """Straight line in position and slerp in orientation, driven by a path parameter s in [0, 1].

    With dp = p1 - p0 and omega_total the world-frame rotation vector [rad] of
    quat1 * conj(quat0) (shortest path, |omega_total| <= pi):

    * pos = (1 - s) p0 + s p1 (= p0 + s dp, written so that both ends are hit exactly),
      lin_vel = sd dp, lin_acc = sdd dp;
    * quat = slerp(quat0, quat1, s) = exp(s omega_total) * quat0 -- a rotation about the fixed
      world axis omega_total, hence ang_vel = sd omega_total and ang_acc = sdd omega_total exactly.

    Drive it with :func:`quintic_time_scaling` for a rest-to-rest motion.

    Args:
        p0, p1: start / end positions [m], shape (3,).
        quat0, quat1: start / end orientations (w, x, y, z), shape (4,); normalised here.
    """

    def __init__(self, p0, quat0, p1, quat1):
        self.p0 = _array("p0", p0, shape=(3,))
        self.p1 = _array("p1", p1, shape=(3,))
        self.quat0 = check_quat("quat0", quat0, batched=False)
        self.quat1 = check_quat("quat1", quat1, batched=False)
        self.omega_total = quat_log(quat_mul(self.quat1, quat_conj(self.quat0)))  # (3,) [rad]

    def __call__(self, s, sd=0.0, sdd=0.0) -> PoseSample:
        """Pose at path parameter s in [0, 1] with path rates sd [1/s] and sdd [1/s^2]."""
        s, sd, sdd = _scalar("s", s), _scalar("sd", sd), _scalar("sdd", sdd)
        if not 0.0 <= s <= 1.0:
            raise InvalidInput(f"s must be in [0, 1]; got {s!r}")
        dp = self.p1 - self.p0
        return PoseSample(
            pos=(1.0 - s) * self.p0 + s * self.p1,
            quat=quat_slerp(self.quat0, self.quat1, s),
            lin_vel=sd * dp,
            ang_vel=sd * self.omega_total,
            lin_acc=sdd * dp,
            ang_acc=sdd * self.omega_total,
        )


# ----------------------------------------------------------------------------------------------
# trajectory text files and the Akima joint driver
# ----------------------------------------------------------------------------------------------


def _read_rows(path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Parse a trajectory file; return t (K,), Q (K, n) and the 1-based line number of each row."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        bad_line = data[: e.start].count(b"\n") + 1
        raise TrajectoryFileError(f"{path}, line {bad_line}: not UTF-8 text ({e.reason})") from None
    rows: list[list[float]] = []
    linenos: list[int] = []
    lines = text.splitlines()
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [x.strip() for x in line.split(",")] if "," in line else line.split()
        where = f"{path}, line {lineno}"
        values = []
        for field in fields:
            if not re.fullmatch(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", field, re.I):
                raise TrajectoryFileError(f"{where}: field {field!r} is not a number")
            v = float(field)
            if not np.isfinite(v):
                raise TrajectoryFileError(f"{where}: value {field!r} is not finite")
            values.append(v)
        if not rows and len(values) < 2:
            raise TrajectoryFileError(
                f"{where}: need at least 2 columns (time [s], then joint angles [rad]); got {len(values)}"
            )
        if rows and len(values) != len(rows[0]):
            raise TrajectoryFileError(
                f"{where}: {len(values)} columns, but the first data row (line {linenos[0]}) has {len(rows[0])}"
            )
        if rows and values[0] <= rows[-1][0]:
            raise TrajectoryFileError(
                f"{where}: time {values[0]!r} [s] is not greater than the previous time "
                f"{rows[-1][0]!r} (line {linenos[-1]}); times must be strictly increasing"
            )
        rows.append(values)
        linenos.append(lineno)
    if len(rows) < 2:
        raise TrajectoryFileError(
            f"{path}, line {max(len(lines), 1)}: file ends after {len(rows)} data row(s); "
            "need at least 2 (time, angle) rows for an Akima spline"
        )
    arr = np.array(rows)
    return arr[:, 0].copy(), arr[:, 1:].copy(), linenos


def read_trajectory_file(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a joint trajectory text file (format of the paper's ``guanjie1.txt`` / ADAMS test data).

    Format: one row per sample, columns separated by whitespace or commas; first column time [s]
    (strictly increasing), then one column per joint angle [rad]. Lines starting with '#' and
    blank lines are ignored. At least 2 data rows are required.

    Returns:
        t (K,) [s], Q (K, n) [rad].

    Raises:
        FileNotFoundError: the file does not exist.
        TrajectoryFileError: malformed content; the message names the file and the 1-based line.
    """
    t, Q, _ = _read_rows(path)
    return t, Q


def _check_knots(t, Q) -> tuple[np.ndarray, np.ndarray]:
    t = _times("t", t)
    Q = _array("Q", Q, ndim=2)
    if Q.shape[0] != t.size:
        raise InvalidInput(f"Q must have shape (K, n) with K = len(t) = {t.size}; got shape {Q.shape}")
    if Q.shape[1] < 1:
        raise InvalidInput(f"Q must have at least one joint column; got shape {Q.shape}")
    return t, Q


def write_trajectory_file(path, t, Q, header: str | None = None) -> None:
    """Write t (K,) [s] and Q (K, n) [rad] in the format read by :func:`read_trajectory_file`.

    Values are written with ``repr`` (shortest round-tripping form), so reading the file back gives
    bit-identical arrays. ``header`` (optional free text, may span lines) is written as '#' comment
    lines, followed by a '#' line naming the columns. An existing file is overwritten; the write is
    atomic (temporary file in the same directory + ``os.replace``), so a crash never leaves a
    partially written file.
    """
    t, Q = _check_knots(t, Q)
    path = os.fspath(path)
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines.append("# time[s] " + " ".join(f"q{j + 1}[rad]" for j in range(Q.shape[1])))
    lines += [" ".join(repr(float(v)) for v in (tk, *qk)) for tk, qk in zip(t, Q)]
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=".tmp-", suffix=".txt")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write("\n".join(lines) + "\n")
            f.flush()
            os.fsync(f.fileno())
        # mkstemp creates the file 0600; give it the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class AkimaJointDriver:
    """Akima-spline joint trajectory through knots, like the ADAMS ``AKISPL(time, 0, Spline_1, 0)`` driver.

    Uses ``scipy.interpolate.Akima1DInterpolator`` (classic Akima 1970 method, C1: q and qd are
    continuous, qdd jumps at the knots; with 2 knots it is linear interpolation). Evaluation
    outside [t[0], t[-1]] raises InvalidInput rather than extrapolating.

    Args:
        t: knot times [s], shape (K,), K >= 2, strictly increasing.
        Q: joint angles at the knots [rad], shape (K, n).
    """

    def __init__(self, t, Q):
        self.t, self.Q = _check_knots(t, Q)
        if len(self.t) == 2:
            # Akima through two knots is the straight line; scipy before 1.16 mishandles it.
            from scipy.interpolate import PPoly

            slope = (self.Q[1] - self.Q[0]) / (self.t[1] - self.t[0])
            self._spline = PPoly(np.stack([slope, self.Q[0]])[:, None, :], self.t)
        else:
            self._spline = Akima1DInterpolator(self.t, self.Q, axis=0)

    @property
    def n_joints(self) -> int:
        return self.Q.shape[1]

    @property
    def t_range(self) -> tuple[float, float]:
        """(first, last) knot time [s]."""
        return float(self.t[0]), float(self.t[-1])

    @classmethod
    def from_file(cls, path) -> AkimaJointDriver:
        """Driver from one trajectory file with a time column and one column per joint."""
        return cls(*read_trajectory_file(path))

    @classmethod
    def from_files(cls, paths) -> AkimaJointDriver:
        """Driver from one file per joint (e.g. guanjie1.txt ... guanjie6.txt), columns concatenated.

        All files must have identical time columns; otherwise TrajectoryFileError names the first
        differing file and line.
        """
        paths = [os.fspath(p) for p in paths]
        if not paths:
            raise InvalidInput("paths must name at least one trajectory file; got none")
        t_ref, Q0, _ = _read_rows(paths[0])
        columns = [Q0]
        for p in paths[1:]:
            t, Q, linenos = _read_rows(p)
            if t.size != t_ref.size:
                raise TrajectoryFileError(
                    f"{p}, line {linenos[min(t.size, t_ref.size) - 1]}: {t.size} data rows, "
                    f"but {paths[0]} has {t_ref.size}"
                )
            if np.any(t != t_ref):
                k = int(np.argmax(t != t_ref))
                raise TrajectoryFileError(
                    f"{p}, line {linenos[k]}: time {float(t[k])!r} [s] differs from {float(t_ref[k])!r} in {paths[0]}"
                )
            columns.append(Q)
        return cls(t_ref, np.hstack(columns))

    def __call__(self, time) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles q [rad], velocities qd [rad/s], accelerations qdd [rad/s^2] at ``time`` [s].

        Scalar time -> three arrays of shape (n,); 1-D array of times (N,) -> shape (N, n).
        """
        time = _array("time", time)
        if time.ndim > 1:
            raise InvalidInput(f"time must be a scalar or 1-D; got shape {time.shape}")
        lo, hi = self.t_range
        outside = (time < lo) | (time > hi)
        if np.any(outside):
            bad = float(np.atleast_1d(time)[np.atleast_1d(outside)][0])
            raise InvalidInput(f"time {bad!r} [s] is outside the knot range [{lo!r}, {hi!r}] [s]")
        return tuple(self._spline(time, nu) for nu in (0, 1, 2))
