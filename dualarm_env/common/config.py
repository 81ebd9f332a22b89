"""The one YAML loader and the name resolution of the configs that ship with the package.

Every file the project reads (env presets, training configs, a run's ``config.yaml``, the
benchmark's inputs) goes through :func:`load_yaml`: PyYAML's safe loader with YAML 1.2 numbers,
so ``2e-8`` is a float (PyYAML alone, following YAML 1.1, reads it as the string ``"2e-8"``).
Errors are :class:`~dualarm_env.exceptions.ConfigError` and name the file.

Shipped configs live in the package (``dualarm_env/configs``; the repository's top-level
``configs`` is a link to it) and resolve by name from any directory after a regular install:
``resolve("hard", "env")`` is ``configs/env/hard.yaml``, ``resolve("sac", "train")`` is
``configs/sac.yaml``. A path (absolute, or relative to the working directory) works wherever a
name does; an argument that is neither raises ``ConfigError`` listing the shipped names.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from dualarm_env.exceptions import ConfigError

__all__ = ["CONFIG_DIR", "load_yaml", "parse_yaml", "resolve", "available", "load_env_config"]

CONFIG_DIR = Path(str(resources.files("dualarm_env") / "configs"))
_KIND_DIRS = {"env": CONFIG_DIR / "env", "train": CONFIG_DIR}
Kind = Literal["env", "train"]


class _Loader(yaml.SafeLoader):
    """SafeLoader whose float resolver is YAML 1.2's: ``3e-4`` and ``1E5`` are floats."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
            |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
            |\.[0-9_]+(?:[eE][-+][0-9]+)?
            |[-+]?\.(?:inf|Inf|INF)
            |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def parse_yaml(text: str, what: str) -> Any:
    """Parse YAML text (YAML 1.2 numbers); ``what`` names the source in the error message."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} is not valid YAML: {exc}") from exc


def load_yaml(path: str | Path, what: str = "config") -> Any:
    """Read and parse a YAML file; a missing, unreadable or malformed file raises ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {str(path)!r} does not exist or is not a file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what} {str(path)!r} cannot be read: {exc}") from exc
    return parse_yaml(text, f"{what} {str(path)!r}")


def available(kind: Kind) -> list[str]:
    """Names of the shipped configs of a kind ("env" presets or "train" configs)."""
    return sorted(p.stem for p in _KIND_DIRS[kind].glob("*.yaml"))


def resolve(name_or_path: str | Path, kind: Kind) -> Path:
    """The file a config argument means: an existing path, else a shipped config's name."""
    if kind not in _KIND_DIRS:
        raise ConfigError(f"config kind {kind!r} is invalid: expected 'env' or 'train'")
    if not isinstance(name_or_path, (str, Path)) or str(name_or_path) == "":
        raise ConfigError(
            f"{kind} config must be a shipped name or a path, got {name_or_path!r}; shipped: {available(kind)}"
        )
    path = Path(name_or_path)
    if path.is_file():
        return path
    stem = path.name[:-5] if path.name.endswith(".yaml") else path.name
    shipped = _KIND_DIRS[kind] / f"{stem}.yaml"
    if isinstance(name_or_path, str) and "/" not in name_or_path and shipped.is_file():
        return shipped
    raise ConfigError(
        f"{kind} config {str(name_or_path)!r} is neither an existing file nor a shipped name; "
        f"shipped {kind} configs: {available(kind)}"
    )


def load_env_config(name_or_path: str | Path, allowed: set[str]) -> tuple[dict[str, Any], Path]:
    """An env preset's mapping (keys checked against ``allowed``) and the file it came from."""
    path = resolve(name_or_path, "env")
    data = load_yaml(path, "env config")
    if data is None:
        return {}, path
    if not isinstance(data, dict):
        raise ConfigError(f"env config {str(path)!r} must be a mapping of argument: value, got {type(data).__name__}")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"env config {str(path)!r} has unknown key(s) {unknown}; allowed keys: {sorted(allowed)}")
    return data, path
