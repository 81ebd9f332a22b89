"""SAC training throughput on DualArmCarry-v0: SB3 (PyTorch) against SBX (sbx-rl, JAX), one core each.

    pip install sbx-rl   # optional: not a dependency of dualarm_env
    python tools/sbx_throughput.py --out results/smoothness/sbx_throughput.md --conditions "..."

Both run the from-scratch config (configs/sac_lowpass.yaml, read and built as dualarm-train
builds it: ``--algo sac`` or ``--algo sbx_sac``, its env stack with VecNormalize) at several
gradient_steps. The rate is env steps per second
of ``learn()`` after the config's random warm-up steps (learning_starts) (the first call to ``learn``, which also jits
SBX's update, is not timed), gradient updates included. One thread per process: torch
``set_num_threads(1)``, XLA ``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1``,
each run pinned to one core. Throughput only: whether the two learn alike is not measured here.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from dualarm_env.common.io import atomic_write_text
from dualarm_env.learning.algos.sbx import XLA_ONE_THREAD
from dualarm_env.learning.schema import ALGOS, build_hyperparams


def _one(backend: str, gradient_steps: int, steps: int, seed: int) -> float:
    """Runs in a child process: the learning rate of one backend [env steps/s], on the trainer's own
    config, hyperparameters and env stack (dualarm-train's resolve_config, build_hyperparams, build_envs)."""
    import tempfile

    import torch

    from dualarm_env.learning.config import parse_args, resolve_config
    from dualarm_env.learning.train import build_envs

    algo = "sbx_sac" if backend == "sbx" else "sac"
    argv = ["--algo", algo, "--config", "sac_lowpass", "--hyperparams", f"gradient_steps={gradient_steps}"]
    cfg = resolve_config(parse_args(argv), "sbx_throughput")
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        env, _ = build_envs(cfg, Path(tmp), seed)
        model = ALGOS[algo](cfg["policy"], env, seed=seed, device="cpu", **build_hyperparams(algo, cfg["hyperparams"]))
        model.learn(cfg["hyperparams"]["learning_starts"] + 200)  # warm-up and the first updates (SBX compiles here)
        t = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - t)


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("stable_baselines3", "torch", "sbx-rl", "jax", "flax"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=4000, help="timed env steps per run (default 4000)")
    ap.add_argument("--gradient-steps", default="1,2,4", help="comma-separated (default 1,2,4)")
    ap.add_argument("--conditions", default="")
    ap.add_argument("--child", nargs=3, metavar=("BACKEND", "GRADIENT_STEPS", "STEPS"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        backend, gs, steps = args.child
        print(json.dumps({"rate": _one(backend, int(gs), int(steps), 0)}))
        return 0
    if _versions()["sbx-rl"] == "not installed":
        print("error: sbx-rl is not installed: pip install sbx-rl", file=sys.stderr)
        return 2
    try:
        grads = [int(g) for g in args.gradient_steps.split(",")]
    except ValueError:
        print(f"error: --gradient-steps={args.gradient_steps!r}: expected comma-separated ints", file=sys.stderr)
        return 2
    rows = []
    for gs in grads:
        procs = {}
        for core, backend in enumerate(("sb3", "sbx")):  # side by side, one core each
            env = {**os.environ, "XLA_FLAGS": XLA_ONE_THREAD, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
            cmd = ["taskset", "-c", str(core % (os.cpu_count() or 1)), sys.executable, __file__, "--out", "-"]
            procs[backend] = subprocess.Popen(
                [*cmd, "--child", backend, str(gs), str(args.steps)], env=env, stdout=subprocess.PIPE, text=True
            )
        rates = {}
        for backend, p in procs.items():
            out, _ = p.communicate()
            if p.returncode != 0:
                print(f"error: the {backend} run (gradient_steps={gs}) exited {p.returncode}", file=sys.stderr)
                return 1
            rates[backend] = json.loads(out.strip().splitlines()[-1])["rate"]
        rows.append((gs, rates["sb3"], rates["sbx"]))
        print(f"gradient_steps={gs}: SB3 {rates['sb3']:.0f}, SBX {rates['sbx']:.0f} env steps/s", flush=True)
    v = _versions()
    lines = [
        "# SAC training throughput: SB3 against SBX (from-scratch config)",
        "",
        __doc__.split("\n\n")[2].replace("\n", " ").strip(),
        "",
        f"{args.conditions} Versions: "
        + ", ".join(f"{k} {val}" for k, val in v.items())
        + f"; {args.steps} timed steps.",
        "",
        "| gradient_steps (per 8 env steps) | updates per env step | SB3 env steps/s | SBX env steps/s | SBX / SB3 |",
        "|---|---|---|---|---|",
    ]
    for gs, a, b in rows:
        lines.append(f"| {gs} | {gs / 8:.3f} | {a:.0f} | {b:.0f} | {b / a:.2f} |")
    atomic_write_text(args.out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
