"""dualarm_env: the dual-arm robot of Zhuang et al. as a MuJoCo-backed Gymnasium environment.

``import dualarm_env`` registers ``DualArmCarry-v0`` and the rest of the task suite
(:data:`TASK_SUITE`: ``DualArmCarryHard-v0``, ``DualArmCarryHeavy-v0``, ``DualArmCarryMovingGoal-v0``,
``DualArmCarryWaypoints-v0``, ``DualArmCarryObstacle-v0``, ``DualArmCarryDisturbance-v0``) and
``DualArmCarryPrimitive-v0`` (the carry as one choice of a movement primitive's parameters,
:mod:`dualarm_env.envs.carry.primitive`); ``gymnasium.make("dualarm_env:DualArmCarry-v0")`` works without the import.

Layers, each importing only the ones below it (a test checks): ``sweep`` > ``evaluation``,
``datasets`` > ``learning`` > ``views``, ``analysis`` > ``envs`` (``envs.carry``) > ``planning``,
``control``, ``robot`` > ``common`` > ``exceptions``. The flat layout's module names
(``dualarm_env.policies``, ``dualarm_env.learned``, ``python -m dualarm_env.benchmark``, ...)
are aliases of their new homes (:mod:`dualarm_env._aliases`).
"""

from gymnasium.envs.registration import WrapperSpec, register, registry

from dualarm_env import _aliases
from dualarm_env._version import __version__
from dualarm_env.envs.suite import TASK_SUITE, SuiteTask
from dualarm_env.exceptions import ConfigError, DualArmError, IKNotConverged, InvalidInput, TrajectoryFileError
from dualarm_env.robot import kinematics as kinematics

_aliases.install()  # the flat layout's module names (dualarm_env.policies, ...) keep working


__all__ = [
    "kinematics",
    "DualArmCarryEnv",
    "DualArmError",
    "InvalidInput",
    "IKNotConverged",
    "TrajectoryFileError",
    "ConfigError",
    "__version__",
    "TASK_SUITE",
    "SuiteTask",
]

for _id, _t in TASK_SUITE.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point=_t.entry_point,
            max_episode_steps=_t.max_episode_steps,
            kwargs={} if _t.config is None else {"config": _t.config},
            # not a wrapper: tells the env its TimeLimit's length (the elapsed-time observation's horizon)
            additional_wrappers=(WrapperSpec("sync_horizon", "dualarm_env.envs.carry.env:sync_horizon", {}),),
        )
del _id, _t
if "DualArmCarryPrimitive-v0" not in registry:  # the carry as one decision: a movement primitive's parameters
    register(id="DualArmCarryPrimitive-v0", entry_point="dualarm_env.envs.carry.primitive:DualArmCarryPrimitiveEnv")


def __getattr__(name):
    # Import the env lazily so `from dualarm_env import kinematics` does not load Gymnasium's MuJoCo stack.
    if name == "DualArmCarryEnv":
        from dualarm_env.envs.carry.env import DualArmCarryEnv

        return DualArmCarryEnv
    raise AttributeError(f"module 'dualarm_env' has no attribute {name!r}")
