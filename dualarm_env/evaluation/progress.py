"""The episode progress bar of the benchmark and the demonstration recorder (tqdm when installed, else none)."""

from __future__ import annotations

import sys

__all__ = ["progress_bar"]


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


class _Bar:
    """A tqdm bar over the episodes, redrawn after every finished chunk, whose 100% line is written once.

    tqdm draws the bar on an update and again when closed; on a terminal the second drawing
    overwrites the first, in a log both stay. So the update that completes the total only
    counts, and :meth:`close` draws the final line (with the run's overall rate).
    """

    def __init__(self, total: int, desc: str):
        from tqdm import tqdm

        self.bar = tqdm(
            total=total, desc=desc, unit="ep", file=sys.stderr, dynamic_ncols=True, mininterval=0, miniters=1
        )

    def update(self, n: int) -> None:
        if self.bar.total is not None and self.bar.n + n >= self.bar.total:
            self.bar.n += n  # counted, not drawn: close() draws it
        else:
            self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


def progress_bar(total: int, desc: str) -> _Bar | _NoBar:
    try:
        import tqdm  # noqa: F401
    except ImportError:
        return _NoBar()
    return _Bar(total, desc)
