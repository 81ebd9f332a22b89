"""Typed errors raised by :mod:`dualarm_env`.

Every error derives from :class:`DualArmError`; the ones that signal bad input also derive from
:class:`ValueError`, so ``except ValueError`` keeps working for callers that do not know this
package.
"""

from __future__ import annotations

from gymnasium.error import ResetNeeded as _GymResetNeeded

__all__ = [
    "DualArmError",
    "InvalidInput",
    "IKNotConverged",
    "TrajectoryFileError",
    "ConfigError",
    "ModelLoadError",
    "OutputError",
    "ResetNeeded",
]


class DualArmError(Exception):
    """Base class of every error raised by dualarm_env."""


class InvalidInput(DualArmError, ValueError):
    """An argument had the wrong shape, type, or a non-finite value."""


class IKNotConverged(DualArmError):
    """Inverse kinematics did not reach the target within tolerance.

    Attributes:
        q: the best joint configuration found [rad], shape (6,).
        pos_error: its remaining position error [m].
        rot_error: its remaining orientation error [rad].
    """

    def __init__(self, message: str, q, pos_error: float, rot_error: float):
        super().__init__(message)
        self.q = q
        self.pos_error = pos_error
        self.rot_error = rot_error


class TrajectoryFileError(DualArmError, ValueError):
    """A trajectory text file is malformed; the message names the file and line."""


class ConfigError(DualArmError, ValueError):
    """A configuration key or value is invalid; the message names it and what is allowed."""


class ModelLoadError(DualArmError, ValueError):
    """A trained model, replay buffer or VecNormalize file is missing or cannot be loaded; the message names it."""


class OutputError(DualArmError, OSError):
    """An output folder or file cannot be written (a file in the way, no permission)."""


class ResetNeeded(DualArmError, _GymResetNeeded):
    """``step`` was called before ``reset`` or after the episode ended (Gymnasium's ``ResetNeeded``)."""
