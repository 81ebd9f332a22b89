"""rl-baselines3-zoo hyperparameter files, generated from the shipped training configs.

Our configs (``dualarm_env/configs/<name>.yaml``) are zoo-style but not drop-in: they name
``policy_kwargs`` classes (``activation_fn: relu``) where zoo evaluates a Python string, and they
hold keys zoo does not read. :func:`to_zoo` converts one config entry into zoo's format (as
rl_zoo3 2.9's ``ExperimentManager`` reads it), :func:`render` writes it as YAML with a header, and
:func:`main` (``python -m dualarm_env.learning.zoo``) writes ``dualarm_env/configs/zoo/<name>.yml`` for
every shipped config (``--check``: only say which files are stale; a test runs it). Use::

    python -m rl_zoo3.train --algo sac --env DualArmCarry-v0 --gym-packages dualarm_env \\
        -conf "$(python -m dualarm_env.learning.zoo --path sac_lowpass)"

The algorithm is the config name's first part (``sac_lowpass`` -> ``sac``); zoo takes it from
``--algo``. Only the algorithms rl_zoo3 has (:data:`ZOO_ALGOS`) export: a ``caps_*`` config
(:mod:`dualarm_env.learning.algos.caps`, SAC with a regularised actor, ours alone) is refused by :func:`to_zoo`
and skipped when every file is written or checked (:func:`exportable`); so is a config with
``noise_type: pink`` (:mod:`dualarm_env.learning.algos.pink`), a noise rl_zoo3 does not have. Key by key (ours -> zoo's):

| our key | in the zoo file |
|---|---|
| algorithm arguments (``learning_rate``, ``lin_<x>`` schedules, ``train_freq``, ``ent_coef``, ...) | the same (zoo reads the same ``lin_<x>`` and ``auto`` strings) |
| ``policy``, ``n_timesteps``, ``n_envs`` | the same |
| ``policy_kwargs: {net_arch: [256, 256], activation_fn: relu}`` | ``"dict(net_arch=[256, 256], activation_fn=nn.ReLU)"`` (zoo ``eval``\\ s it with ``nn`` = ``torch.nn``, ``th`` = ``torch``) |
| ``normalize: {norm_obs: true, norm_reward: false}`` / ``true`` / ``false`` | ``"dict(norm_obs=True, norm_reward=False, gamma=0.98)"`` / the same with both true / omitted; ``gamma`` is the algorithm's, as in dualarm-train |
| ``env_kwargs`` | ``env_kwargs`` (always present, ``{}`` if empty: then a ``--env-kwargs`` given to zoo's train is recorded in its ``config.yml``, where the benchmark reads it; zoo's ``--env-kwargs`` replaces the whole mapping) |
| ``max_episode_steps: N`` | ``env_kwargs: {max_episode_steps: N}`` (zoo passes env_kwargs to ``gym.make``, whose TimeLimit it sets; the benchmark reads it back as the horizon) |
| ``noise_type``, ``noise_std`` | the same when ``noise_type`` is set; both omitted when it is null (zoo would hand a null ``noise_type`` to the algorithm) |
| ``vec_env: subproc`` | not in the file (zoo has no such key): the header says to pass ``--vec-env subproc`` |

Everything is validated first by the trainer's own loader
(:func:`dualarm_env.learning.schema.load_config`), so a config dualarm-train refuses is refused here too.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from dualarm_env.common.cli import run_command
from dualarm_env.common.config import CONFIG_DIR, available, resolve
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.exceptions import ConfigError

__all__ = [
    "ENV_ID",
    "ZOO_ALGOS",
    "ZOO_DIR",
    "algo_of",
    "check",
    "cli",
    "exportable",
    "main",
    "render",
    "to_zoo",
    "write_all",
    "zoo_file",
]

ENV_ID = "DualArmCarry-v0"
ZOO_DIR = CONFIG_DIR / "zoo"
COMMAND = "python -m dualarm_env.learning.zoo"
#: The trainer's algorithms that rl_zoo3 2.9 has (not ``caps``).
ZOO_ALGOS = ("sac", "td3", "ppo")


def algo_of(name: str) -> str:
    """The algorithm of a shipped config's name: its first ``_``-separated part (``sac_lowpass`` -> ``sac``)."""
    from dualarm_env.learning.schema import ALGOS

    algo = Path(name).stem.split("_")[0]
    if algo not in ALGOS:
        raise ConfigError(
            f"cannot tell the algorithm of config {name!r}: its name must start with one of {sorted(ALGOS)} "
            "(e.g. sac_lowpass), or pass algo="
        )
    return algo


#: The trainer's exploration noises that rl_zoo3 2.9 has (not ``pink``, :mod:`dualarm_env.learning.algos.pink`).
ZOO_NOISES = (None, "normal", "ornstein-uhlenbeck")


def _zoo_noise(name: str, algo: str) -> str | None:
    from dualarm_env.learning.schema import load_config

    return load_config(name, algo, ENV_ID)["noise_type"]


def _trains_the_carry(name: str) -> bool:
    """Whether a shipped config has an entry for ``DualArmCarry-v0`` (``ppo_primitive`` trains only
    ``DualArmCarryPrimitive-v0``)."""
    data = yaml.safe_load(resolve(name, "train").read_text())
    return isinstance(data, dict) and ENV_ID in data


def exportable() -> list[str]:
    """The shipped training configs that have a zoo file: those of ``DualArmCarry-v0`` whose algorithm
    (:data:`ZOO_ALGOS`) and exploration noise (:data:`ZOO_NOISES`) rl_zoo3 has."""
    names = [name for name in available("train") if algo_of(name) in ZOO_ALGOS and _trains_the_carry(name)]
    return [name for name in names if _zoo_noise(name, algo_of(name)) in ZOO_NOISES]


def _zoo_algo(name_or_path: str | Path, algo: str | None = None) -> str:
    """The config's algorithm (``algo``, else :func:`algo_of`); ConfigError if rl_zoo3 does not have it."""
    algo = algo or algo_of(str(name_or_path))
    if algo not in ZOO_ALGOS:
        raise ConfigError(
            f"config {str(name_or_path)!r} is for {algo}, which rl_zoo3 does not have (it has {list(ZOO_ALGOS)}): "
            f"no zoo file; train it with dualarm-train --algo {algo} --config {name_or_path}"
        )
    return algo


def _py(value: Any) -> str:
    """A Python expression for a YAML value, as zoo ``eval``\\ s it (mappings as ``dict(k=v)``)."""
    if isinstance(value, dict):
        return "dict(" + ", ".join(f"{k}={_py(v)}" for k, v in value.items()) + ")"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_py(v) for v in value) + "]"
    return repr(value)  # bool, None, int, float, str


def _policy_kwargs(pk: dict) -> str:
    from dualarm_env.learning.schema import ACTIVATIONS, OPTIMIZERS

    parts = []
    for key, value in pk.items():
        if key == "activation_fn":
            parts.append(f"activation_fn=nn.{ACTIVATIONS[value].__name__}")
        elif key == "optimizer_class":
            parts.append(f"optimizer_class=th.optim.{OPTIMIZERS[value].__name__}")
        else:
            parts.append(f"{key}={_py(value)}")
    return "dict(" + ", ".join(parts) + ")"


def to_zoo(name_or_path: str | Path, algo: str | None = None, env_id: str = ENV_ID) -> tuple[dict, list[str]]:
    """One training config (a shipped name or a YAML path) in zoo's format.

    Returns ``({env_id: hyperparameters}, flags)``: the mapping to write to a zoo ``-conf`` file
    and the command-line flags zoo needs besides it: ``--vec-env subproc`` for a ``vec_env:
    subproc`` config, and ``--env-kwargs`` repeating the file's ``env_kwargs`` (rl_zoo3 2.9 gives
    the file's ``env_kwargs`` to the training env only; its evaluation env, ``record_video`` and
    ``enjoy`` read ``--env-kwargs``, saved in the run's ``args.yml``). Raises
    :class:`~dualarm_env.exceptions.ConfigError` for a config dualarm-train refuses.
    """
    from dualarm_env.learning.schema import load_config

    algo = _zoo_algo(name_or_path, algo)
    cfg = load_config(name_or_path, algo, env_id)  # validated: reserved keys + "hyperparams"
    if cfg["noise_type"] not in ZOO_NOISES:
        raise ConfigError(
            f"config {str(name_or_path)!r} explores with noise_type={cfg['noise_type']!r}, which rl_zoo3 does not "
            f"have (it has {list(ZOO_NOISES[1:])}): no zoo file; train it with dualarm-train --algo {algo} "
            f"--config {name_or_path}"
        )
    hyper = dict(cfg["hyperparams"])
    entry: dict[str, Any] = {"policy": cfg["policy"], "n_timesteps": cfg["n_timesteps"], "n_envs": cfg["n_envs"]}
    pk = hyper.pop("policy_kwargs", None)
    entry.update(hyper)
    if pk:
        entry["policy_kwargs"] = _policy_kwargs(pk)
    if cfg["normalize"] is not False:
        norm = {"norm_obs": True, "norm_reward": True, **cfg["normalize"]}  # VecNormalize's defaults, explicit
        entry["normalize"] = _py(norm)
    env_kwargs = dict(cfg["env_kwargs"])
    if cfg["max_episode_steps"] is not None:
        env_kwargs["max_episode_steps"] = cfg["max_episode_steps"]
    entry["env_kwargs"] = env_kwargs
    if cfg["noise_type"] is not None:
        entry["noise_type"], entry["noise_std"] = cfg["noise_type"], cfg["noise_std"]
    flags = [] if cfg["vec_env"] == "dummy" else [f"--vec-env {cfg['vec_env']}"]
    if env_kwargs:
        flags.append("--env-kwargs " + " ".join(_store_dict_arg(k, v) for k, v in env_kwargs.items()))
    return {env_id: entry}, flags


def _store_dict_arg(key: str, value: Any) -> str:
    """``key:value`` as zoo's ``--env-kwargs`` parses it (the value is ``eval``\\ ed), quoted for a shell."""
    arg = f"{key}:{_py(value)}"
    return f'"{arg}"' if any(c in arg for c in " '\"$`()") else arg


def render(name: str, algo: str | None = None, env_id: str = ENV_ID) -> str:
    """The text of ``configs/zoo/<name>.yml``: a header saying how it was made and how to use it, then YAML."""
    algo = _zoo_algo(name, algo)
    zoo, flag_list = to_zoo(name, algo, env_id)
    flags = " ".join(flag_list)
    source = resolve(name, "train")
    rel = f"dualarm_env/configs/{source.name}" if source.parent == CONFIG_DIR else str(source)
    header = [
        f"# GENERATED by `{COMMAND}` from {rel}: do not edit; edit that file and re-run the command.",
        f"# rl-baselines3-zoo hyperparameters (--algo {algo}), from any directory:",
        f"#   python -m rl_zoo3.train --algo {algo} --env {env_id} --gym-packages dualarm_env \\",
        f'#     -conf "$({COMMAND} --path {name})"' + (f" {flags}" if flags else ""),
    ]
    if any(f.startswith("--vec-env") for f in flag_list):
        header.append("# --vec-env: dualarm-train reads vec_env from the config; zoo takes it on the command line.")
    if any(f.startswith("--env-kwargs") for f in flag_list):
        header.append(
            "# --env-kwargs repeats env_kwargs below: zoo applies the file's to the training env only, while its eval"
        )
        header.append("# env, rl_zoo3.record_video and rl_zoo3.enjoy read the command line's (saved in args.yml).")
    body = yaml.safe_dump(zoo, sort_keys=False, default_flow_style=None, width=120)
    return "\n".join(header) + "\n" + body


def zoo_file(name: str, folder: Path = ZOO_DIR) -> Path:
    """The generated zoo file of a shipped config: ``configs/zoo/<name>.yml``."""
    return Path(folder) / f"{name}.yml"


def check(folder: Path = ZOO_DIR) -> list[str]:
    """What differs between the shipped configs and the zoo files in ``folder`` (empty: all current)."""
    folder = Path(folder)
    names = exportable()
    problems = []
    for name in names:
        path = zoo_file(name, folder)
        if not path.is_file():
            problems.append(f"{path} is missing")
        elif path.read_text() != render(name):
            problems.append(f"{path} is out of date")
    for p in sorted(folder.glob("*.yml")):
        if p.stem in available("train") and p.stem not in names:
            problems.append(
                f"{p} should not exist: its config's algorithm or noise is not one of {list(ZOO_ALGOS)}, "
                f"{list(ZOO_NOISES)}"
            )
        elif p.stem not in names:
            problems.append(f"{p} has no source config")
    return problems


def write_all(folder: Path = ZOO_DIR) -> list[Path]:
    """Write ``<folder>/<name>.yml`` for every :func:`exportable` shipped config; all are converted before any is written."""
    ensure_writable(folder, "--out")
    texts = {name: render(name) for name in exportable()}
    return [atomic_write_text(zoo_file(name, folder), text) for name, text in texts.items()]


def main(argv: list[str] | None = None) -> dict:
    """The command: write every zoo file (default), ``--check`` them, or print one's ``--path``.

    Returns a dict: ``written`` (paths), ``problems`` (``--check``'s findings), ``path`` (``--path``'s file).
    """
    ap = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ZOO_DIR, help=f"folder of the zoo files (default: {ZOO_DIR})")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file is missing or stale")
    ap.add_argument("--path", metavar="NAME", help="print the zoo file of shipped config NAME")
    opts = ap.parse_args(sys.argv[1:] if argv is None else list(argv))
    result: dict[str, Any] = {"written": [], "problems": [], "path": None}
    if opts.path is not None:
        path = zoo_file(opts.path, opts.out)
        if not path.is_file():
            if opts.path in available("train"):
                to_zoo(opts.path)  # a caps or pink-noise config: say why it has no zoo file
            raise ConfigError(f"no zoo file {str(path)!r}; configs with a zoo file: {exportable()}")
        print(path)
        result["path"] = path
    elif opts.check:
        result["problems"] = check(opts.out)
        for p in result["problems"]:
            print(p)
        print(f"stale: regenerate with `{COMMAND}`" if result["problems"] else "zoo files are current")
    else:
        result["written"] = write_all(opts.out)
        print("Wrote " + ", ".join(str(p) for p in result["written"]))
    return result


def cli(argv: list[str] | None = None) -> int:
    """``python -m dualarm_env.learning.zoo``: :func:`main`; exit code 1 for an error or a stale file (``--check``)."""
    return run_command(main, argv, exit_code=lambda result: 1 if result["problems"] else 0)


if __name__ == "__main__":
    raise SystemExit(cli())
