"""dualarm_env: the dual-arm robot of Zhuang et al. as a MuJoCo-backed Gymnasium environment.

``import dualarm_env`` registers ``DualArmCarry-v0``; ``gymnasium.make("dualarm_env:DualArmCarry-v0")``
works without the import.
"""

from gymnasium.envs.registration import WrapperSpec, register, registry

from . import kinematics
from .exceptions import ConfigError, DualArmError, IKNotConverged, InvalidInput, TrajectoryFileError

__version__ = "0.1.0"

__all__ = [
    "kinematics",
    "DualArmCarryEnv",
    "DualArmError",
    "InvalidInput",
    "IKNotConverged",
    "TrajectoryFileError",
    "ConfigError",
    "__version__",
]

if "DualArmCarry-v0" not in registry:
    register(
        id="DualArmCarry-v0",
        entry_point="dualarm_env.env:DualArmCarryEnv",
        max_episode_steps=250,
        # not a wrapper: tells the env its TimeLimit's length (the elapsed-time observation's horizon)
        additional_wrappers=(WrapperSpec("sync_horizon", "dualarm_env.env:sync_horizon", {}),),
    )


def __getattr__(name):
    # Import the env lazily so `from dualarm_env import kinematics` does not load Gymnasium's MuJoCo stack.
    if name == "DualArmCarryEnv":
        from .env import DualArmCarryEnv

        return DualArmCarryEnv
    raise AttributeError(f"module 'dualarm_env' has no attribute {name!r}")
