"""``DualArmCarry-v0``: carry the bar to a goal pose with both arms (see :class:`dualarm_env.envs.carry.env.DualArmCarryEnv`)."""
