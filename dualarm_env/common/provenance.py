"""Where a measurement came from: machine, commit, package versions (for results headers)."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["machine", "git_commit", "versions"]

_PACKAGE_DIR = Path(__file__).resolve().parents[1]


def machine() -> str:
    """CPU model and core count, e.g. ``"Intel(R) Xeon(R) Processor, 2 cores"``."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def git_commit() -> str:
    """Short commit of the checkout the package runs from (``+ uncommitted changes`` if dirty),
    or the package version when it is installed from a wheel."""
    from dualarm_env._version import __version__

    root = _PACKAGE_DIR.parent
    if not (root / ".git").exists():
        return f"dualarm_env {__version__} (installed, no git checkout)"
    try:
        run = lambda *cmd: subprocess.run(  # noqa: E731
            ["git", *cmd], cwd=root, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        sha = run("rev-parse", "--short", "HEAD")
        if not sha:
            return "unknown"
        dirty = run("status", "--porcelain", "--untracked-files=no")
        return sha + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of Python and the packages a result depends on (those that are installed)."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("dualarm-env", "mujoco", "gymnasium", "numpy", "numba", "stable-baselines3", "torch"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out
