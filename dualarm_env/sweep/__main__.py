"""``python -m dualarm_env.sweep``: the ``dualarm-sweep`` command."""

from dualarm_env.sweep.command import cli

raise SystemExit(cli())
