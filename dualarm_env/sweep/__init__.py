"""Ray Tune sweeps over training configs and seeds (``dualarm-sweep``): :mod:`dualarm_env.sweep.command`."""
