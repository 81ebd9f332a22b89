"""YAML presets for the environment: ``gymnasium.make("DualArmCarry-v0", config="...yaml")``.

A preset is a mapping whose keys are :class:`~dualarm_env.env.DualArmCarryEnv` constructor
arguments. Keyword arguments given to ``make`` next to ``config`` are overridden by the file, so
put everything that differs from the defaults in one place. Unknown keys raise
:class:`~dualarm_env.exceptions.ConfigError` naming them and listing the allowed ones; values are
then checked by the constructor (``InvalidInput``), which names the key and what it expects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .exceptions import ConfigError

__all__ = ["load_env_config", "CONFIG_DIR"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "env"


def load_env_config(path: str | Path, allowed: set[str]) -> dict[str, Any]:
    """Read a YAML mapping of env arguments from ``path`` and check its keys against ``allowed``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"env config file {str(path)!r} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"env config {str(path)!r} is not valid YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"env config {str(path)!r} must be a mapping of argument: value, got {type(data).__name__}")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(
            f"env config {str(path)!r} has unknown key(s) {unknown}; allowed keys: {sorted(allowed)}"
        )
    # YAML has no tuples; the constructor expects a pair for ranges.
    if isinstance(data.get("object_mass_range"), list):
        data["object_mass_range"] = tuple(data["object_mass_range"])
    return data
