"""The one wrapper of every console command: bad input as ``error: ...``, exit codes as documented.

``run_command(main, argv)`` runs ``main(argv)`` and returns the process exit code:

* 0 when it returns (or ``exit_code(result)`` when given, e.g. the sweep's 3 for a failed trial);
* 1 for a :class:`~dualarm_env.exceptions.DualArmError` (bad input, an unreadable file, an output
  folder that cannot be written), printed as ``error: <message>`` on stderr, no traceback;
* argparse's own codes (0 for ``--help``, 2 for a usage error) and any ``SystemExit`` code;
* 130 after Ctrl-C, with ``interrupted`` printed on stderr (None: nothing printed; what the
  command had finished is on disk and was said by the command).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from dualarm_env.exceptions import DualArmError

__all__ = ["run_command"]


def run_command(
    main: Callable[[Any], Any],
    argv: Any = None,
    *,
    interrupted: str | None = "interrupted",
    exit_code: Callable[[Any], int] | None = None,
) -> int:
    try:
        result = main(argv)
    except DualArmError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except KeyboardInterrupt:
        if interrupted:
            print(interrupted, file=sys.stderr)
        return 130
    return exit_code(result) if exit_code is not None else 0
