"""Ctrl-C and SIGTERM in the trainer: a stop request, acted on where a save is consistent.

Ctrl-C (SIGINT) or SIGTERM during training stops the trainer: an evaluation in progress is
abandoned (not logged), the run is saved at the next consistent point, the trainer prints where
and exits with 130 (SIGTERM: 143); resume from there with ``--resume``. Further signals are
reported and never interrupt the save. Before training starts (envs built, a model loaded) a
signal ends the trainer at once (exit 130; a new run folder is removed). The handlers are
installed whatever the trainer inherited: Python leaves SIGINT ignored in a process started with
it ignored (a background job of a non-interactive shell), and the trainer must still stop on it.
Subprocess env workers ignore both signals (the trainer closes them after saving). After
``kill -9`` the run folder resumes from its last complete save.

The callbacks that act on a request: :mod:`dualarm_env.learning.callbacks`.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from typing import Any

from dualarm_env.learning.config import PROG

__all__ = ["STOP_SIGNALS", "Signals", "say"]

#: What stops the trainer (after saving): Ctrl-C and ``kill``'s default.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def say(message: str) -> None:
    """To stderr, past Python's buffered streams (a print in a signal handler can hit a reentrant write)."""
    os.write(2, f"\n{PROG}: {message}\n".encode())


class Signals:
    """SIGINT and SIGTERM during one :func:`dualarm_env.learning.train.main` call.

    Until training starts (``deferred`` False) a signal raises KeyboardInterrupt at once. From
    then on it is a stop request (``received``), acted on at the next consistent point
    (:class:`dualarm_env.learning.callbacks.Saver`); never an exception in the middle of a step or a save. At the end the
    previous handlers come back (``restore``, in-process use), or, in the ``dualarm-train``
    process, both signals are ignored for the rest of its exit: a late one must not turn a saved
    run's exit code into a traceback.
    """

    def __init__(self, restore: bool = True) -> None:
        self.received: int | None = None
        self.deferred = self.saving = self.saved = False
        self.restore = restore
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Signals:
        try:
            for sig in STOP_SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not the main thread: the signals stay as they are
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler if self.restore else signal.SIG_IGN)

    @property
    def exit_code(self) -> int:
        return 128 + int(self.received or signal.SIGINT)

    def _handle(self, signum: int, frame: object) -> None:
        name, first = signal.Signals(signum).name, self.received is None
        self.received = self.received or signum
        if not self.deferred:
            self.deferred = True  # a further signal must not interrupt the cleanup
            raise KeyboardInterrupt
        if first:
            say(f"{name}: stopping at the next consistent point to save the run; further signals will not interrupt it")
        elif self.saving:
            say(f"{name} again during the save: the save continues, then exit {self.exit_code}")
        elif self.saved:
            say(f"{name} again: the run is saved, exit {self.exit_code}")
        else:
            say(f"{name} again: stopping, then saving (exit {self.exit_code})")

    @contextlib.contextmanager
    def save(self) -> Iterator[None]:
        self.saving = True
        try:
            yield
        finally:
            self.saving = False
