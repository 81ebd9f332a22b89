"""A view of a trained run that evaluates in a changed env: ``the same filter bolted onto a policy``.

    python tools/with_env_args.py RUN_DIR OUT_DIR action_smoothing=0.8 [KEY=VALUE ...]

Makes ``OUT_DIR`` with links to ``RUN_DIR``'s ``model.zip`` and ``vecnormalize.pkl`` and a copy of
its ``config.yaml`` whose ``env_kwargs`` carry the given values (YAML-parsed), so
``dualarm-benchmark --policies OUT_DIR`` runs the unchanged policy in that env. The smoothness
study uses it to put the action low-pass on policies trained without it (docs/details.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from dualarm_env.common.config import load_yaml, parse_yaml
from dualarm_env.common.io import atomic_write_text


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 3 or any("=" not in a for a in args[2:]):
        print(__doc__, file=sys.stderr)
        return 2
    run, out = Path(args[0]).resolve(), Path(args[1])
    cfg = load_yaml(run / "config.yaml")
    kwargs = dict(cfg.get("env_kwargs") or {})
    for item in args[2:]:
        key, value = item.split("=", 1)
        kwargs[key] = parse_yaml(value, f"{key}=")
    cfg["env_kwargs"] = kwargs
    out.mkdir(parents=True, exist_ok=True)
    for name in ("model.zip", "vecnormalize.pkl"):
        link = out / name
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(run / name)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(cfg, sort_keys=False))
    print(f"{out}: {run.name} with env_kwargs {kwargs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
