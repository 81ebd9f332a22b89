"""Writing results safely: atomic files and output folders checked before any work starts.

Every file a script writes goes through :func:`atomic_write_bytes` (a temporary file in the same
folder, flushed, then ``os.replace``), so an interrupted run leaves the old file or the new one,
never half of one. :func:`ensure_writable` is called before the first episode or measurement,
so a bad ``--out`` fails at once with a message instead of after the work.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from dualarm_env.exceptions import OutputError

__all__ = ["atomic_write_bytes", "atomic_write_text", "ensure_writable"]


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically, with the permissions a plain ``open`` would give."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates the file 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def ensure_writable(folder: str | Path, what: str = "output folder") -> Path:
    """Create ``folder`` if needed and check a file can be written in it; else raise OutputError."""
    folder = Path(folder)
    for parent in (folder, *folder.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{what} {str(folder)!r} is invalid: {str(parent)!r} is a file, not a folder")
        if parent.exists():
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{what} {str(folder)!r} is not writable: {exc.strerror or exc}") from exc
    return folder
