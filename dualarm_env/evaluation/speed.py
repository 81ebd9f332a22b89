"""Speed and memory benchmark: kinematics, env step, physics, vector envs, resident memory.

Run: ``dualarm-speed [--quick] [--out results/speed.md]`` (or ``python -m
dualarm_env.evaluation.speed``). Prints a Markdown table (also written to ``--out``) with the
date, commit and machine; ``results/speed.md``, linked from the README, is this output. ``--quick`` shortens every measurement (for a smoke test), so its numbers are noisy.

Measured, all in one run on one machine:
* D-H FK, Jacobian and an IK solve (pure numpy, :mod:`dualarm_env.robot.kinematics`) in microseconds
  per call, next to MuJoCo's ``mj_kinematics`` + ``mj_comPos`` + 2x ``mj_jacSite`` (what the
  env's projection uses) on the same model;
* ``DualArmCarry-v0`` steps per second in ``master`` mode, no rendering, random actions; the
  raw physics throughput of the same model at the same frame skip (``mj_step`` with
  ``nstep=20`` alone, replaying the controls the env produced, so both integrate the same
  motion) and the ratio; the projection's cost per step; reset time;
* Gymnasium's ``Pusher-v5`` steps per second, for reference;
* ``render()`` frames per second (rgb_array, 480 x 480) from both cameras, next to Pusher-v5's;
* env steps per second with 84 x 84 camera images in the observation (one camera, both);
* ``gymnasium.make_vec`` sync/async throughput for 1, 2 and 4 envs (total steps per second);
* resident memory growth over 200k env steps (``--quick``: 20k).
"""

from __future__ import annotations

import argparse
import datetime
import platform
import resource
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.common.provenance import git_commit
from dualarm_env.common.provenance import machine as bench_machine
from dualarm_env.robot import kinematics as K
from dualarm_env.robot import model as M


def per_call_us(fn, n: int, repeat: int = 3) -> float:
    """Best of ``repeat`` runs of ``n`` calls, microseconds per call."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def kinematics_rows(n: int) -> list[tuple[str, float]]:
    rng = np.random.default_rng(0)
    arm = K.LEFT_ARM
    q = rng.uniform(arm.q_min, arm.q_max)
    q_home = M.home_configuration()[0]
    target = K.fk(arm, q_home + 0.1)
    m = mujoco.MjModel.from_xml_path(str(M.SCENE_PATH))
    d = mujoco.MjData(m)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    sl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left/ee")
    sr = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "right/ee")

    def mj_both():
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, sl)
        mujoco.mj_jacSite(m, d, jacp, jacr, sr)

    return [
        ("D-H FK, one arm (numpy) [us/call]", per_call_us(lambda: K.fk(arm, q), n)),
        ("D-H Jacobian, one arm (numpy) [us/call]", per_call_us(lambda: K.jacobian(arm, q), n)),
        (
            "D-H FK + Jacobian, both arms (numpy) [us/call]",
            per_call_us(
                lambda: (K.fk(arm, q), K.jacobian(arm, q), K.fk(K.RIGHT_ARM, -q), K.jacobian(K.RIGHT_ARM, -q)), n
            ),
        ),
        (
            "IK solve, one arm, target 0.1 rad from the seed [us/call]",
            per_call_us(lambda: K.ik(arm, target, q_home, restarts=0), max(n // 20, 10)),
        ),
        ("MuJoCo mj_kinematics + mj_comPos + 2x mj_jacSite (both arms) [us/call]", per_call_us(mj_both, n)),
    ]


def env_rows(n_steps: int) -> list[tuple[str, float]]:
    """Env throughput, and raw physics replaying the very controls the env produced.

    The raw loop starts from the same reset state and applies, step by step, the ``ctrl`` the env
    computed, so both integrate the same motion (a resting model would solve faster).
    """
    env: Any = gym.make("DualArmCarry-v0").unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n_steps, 6))
    ctrls = np.empty((n_steps, env.model.nu))

    def run_env():
        env.reset(seed=1)
        t = time.perf_counter()
        for k, a in enumerate(actions):
            _, _, term, trunc, _ = env.step(a)
            ctrls[k] = env.data.ctrl
            if term or trunc:
                env.reset()
        return n_steps / (time.perf_counter() - t)

    m, d = env.model, env.data

    def run_physics(contacts: bool = True):
        env.reset(seed=1)
        flags = m.opt.disableflags
        if not contacts:  # the cost of collision detection: the same steps without it
            m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
        t = time.perf_counter()
        for c in ctrls:
            d.ctrl[:] = c
            mujoco.mj_step(m, d, nstep=env.frame_skip)
        elapsed = time.perf_counter() - t
        m.opt.disableflags = flags
        return n_steps / elapsed

    # Interleaved, best of 5 each: this VM's speed drifts by tens of percent over minutes, and
    # interleaving keeps the drift out of the ratio. (Every env run records the same controls.)
    sps = raw = raw_nc = 0.0
    for _ in range(5):
        sps = max(sps, run_env())
        raw = max(raw, run_physics())
        raw_nc = max(raw_nc, run_physics(contacts=False))
    env.reset(seed=1)
    proj = per_call_us(lambda: env.joint_rates(actions[0]), 2000)
    reset_ms = per_call_us(lambda: env.reset(), 200) / 1e3
    return [
        ("DualArmCarry-v0 env steps/s (master mode, random actions, no rendering)", sps),
        ("raw physics: mj_step x frame_skip=20 replaying the env's controls, steps/s", raw),
        ("env / raw physics ratio (target >= 0.85)", sps / raw),
        ("raw physics with contact detection off (mjDSBL_CONTACT), steps/s", raw_nc),
        ("cost of self-collision detection on raw physics [% of its step time]", 100 * (1 - raw / raw_nc)),
        ("projection cost per step, master mode: kinematics at q_ref + projection kernel [us]", proj),
        ("reset time, including 0.1 s of simulated settling [ms]", reset_ms),
    ]


def pusher_row(n_steps: int) -> tuple[str, float]:
    env: Any = gym.make("Pusher-v5").unwrapped
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    t = time.perf_counter()
    for _ in range(n_steps):
        env.step(a)
    return ("Gymnasium Pusher-v5 steps/s (reference)", n_steps / (time.perf_counter() - t))


def render_rows(n_frames: int, size: int = 480) -> list[tuple[str, float]]:
    """Frames per second of ``render()`` (rgb_array, ``size`` x ``size``): both cameras of the
    scene and Pusher-v5 at the same size, alternated, best of three runs each."""

    def fps(env) -> float:
        env.reset(seed=0)
        env.render()  # the first frame creates the GL context and buffers
        t = time.perf_counter()
        for _ in range(n_frames):
            env.render()
        return n_frames / (time.perf_counter() - t)

    envs = {
        f"DualArmCarry-v0 render, camera {cam!r} ({size}x{size}) [frames/s]": gym.make(
            "DualArmCarry-v0", render_mode="rgb_array", width=size, height=size, camera_name=cam
        )
        for cam in ("front", "overview")
    }
    envs[f"Gymnasium Pusher-v5 render ({size}x{size}) [frames/s]"] = gym.make(
        "Pusher-v5", render_mode="rgb_array", width=size, height=size
    )
    best = dict.fromkeys(envs, 0.0)
    for _ in range(3):
        for name, env in envs.items():
            best[name] = max(best[name], fps(env))
    for env in envs.values():
        env.close()
    return list(best.items())


def pixel_rows(n_steps: int, size: int = 84) -> list[tuple[str, float]]:
    """Env steps per second with camera images in the observation (:class:`CameraObservation`,
    ``size`` x ``size``): one camera and both, random actions, best of three runs each."""
    from dualarm_env.views.pixels import CameraObservation

    def sps(env) -> float:
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        for _ in range(n_steps):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 6))
            if term or trunc:
                env.reset()
        return n_steps / (time.perf_counter() - t)

    envs = {
        f"DualArmCarry-v0 steps/s with {what} in the observation (CameraObservation, {size}x{size})": CameraObservation(
            gym.make("DualArmCarry-v0"), cameras=cams, width=size, height=size
        )
        for what, cams in (("camera 'front'", ("front",)), ("cameras 'front' + 'overview'", ("front", "overview")))
    }
    best = dict.fromkeys(envs, 0.0)
    for _ in range(3):
        for name, env in envs.items():
            best[name] = max(best[name], sps(env))
    for env in envs.values():
        env.close()
    return list(best.items())


def vector_rows(n_steps: int) -> list[tuple[str, float]]:
    rows = []
    for mode in ("sync", "async"):
        for n in (1, 2, 4):
            venv = gym.make_vec("DualArmCarry-v0", num_envs=n, vectorization_mode=mode)
            venv.reset(seed=0)
            rng = np.random.default_rng(0)
            acts = rng.uniform(-1, 1, (n_steps // n, n, 6))
            venv.step(acts[0])
            t = time.perf_counter()
            for a in acts:
                venv.step(a)
            rows.append((f"make_vec {mode}, {n} envs: total steps/s", len(acts) * n / (time.perf_counter() - t)))
            venv.close()
    return rows


def memory_row(n_steps: int) -> tuple[str, float]:
    env = gym.make("DualArmCarry-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(2000):  # warm up caches and allocator
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 6))
        if term or trunc:
            env.reset()
    before = rss_mb()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 6))
        if term or trunc:
            env.reset()
    return (f"resident memory growth over {n_steps // 1000}k steps [MB] (target < 20)", rss_mb() - before)


def machine() -> str:
    return f"{bench_machine()}, Python {platform.python_version()}, MuJoCo {mujoco.__version__}, Gymnasium {gym.__version__}"


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(prog="dualarm-speed", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (smoke test; noisy numbers)")
    ap.add_argument("--out", type=Path, default=None, help="also write the Markdown table here")
    args = ap.parse_args(argv)
    if args.out is not None:
        ensure_writable(args.out.parent, "--out")
    scale = 0.1 if args.quick else 1.0
    rows = kinematics_rows(int(5000 * scale))
    rows += env_rows(int(5000 * scale))
    rows.append(pusher_row(int(5000 * scale)))
    rows += render_rows(int(60 * scale) or 5)
    rows += pixel_rows(int(300 * scale) or 20)
    rows += vector_rows(int(4000 * scale))
    rows.append(memory_row(int(200_000 * scale)))
    lines = [
        f"Measured {datetime.date.today().isoformat()} at commit {git_commit()} on {machine()}"
        + (" (--quick: short runs)" if args.quick else "")
        + ".",
        "",
        "| measurement | value |",
        "|---|---|",
    ]
    lines += [f"| {name} | {value:,.3g} |" if value < 100 else f"| {name} | {value:,.0f} |" for name, value in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
    return text


def cli(argv: list[str] | None = None) -> int:
    """Console entry point ``dualarm-speed``."""
    return run_command(main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
