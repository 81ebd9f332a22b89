"""Videos of any policy on the benchmark's seeds: an MP4 or a GIF, one policy or several side by side.

Usage (``dualarm-video`` or ``python -m dualarm_env.evaluation.video``; needs the ``video`` extra,
``pip install "dualarm-env[video]"``, and, without a display, ``MUJOCO_GL=egl``)::

    dualarm-video --policy joint                                  # seed 1000000 -> out/video/joint.mp4
    dualarm-video --policy sac_master_lowpass --seeds 1000000,1000001 --camera overview
    dualarm-video --policy runs/my_run --out out/video/my_run.mp4 out/video/my_run.gif
    dualarm-video --compare joint,sac_master_lowpass --seeds 1000000 --camera overview \\
        --width 320 --height 200 --fps 25 --out docs/carry.gif

Policies are named as in the benchmark (:mod:`dualarm_env.evaluation.benchmark`): ``joint``, ``cartesian``,
``random``, a shipped learned policy (``sac_master_lowpass``, ...), or a path to an SB3 model zip
or to a run folder of dualarm-train or rl-baselines3-zoo. They are resolved, and their envs
built, by the benchmark's own code (:func:`~dualarm_env.evaluation.episodes.resolve_policies`),
so a learned policy runs in the env it was trained in -- action mode, ``action_smoothing`` and
every other ``env_kwargs`` of its run config, its horizon, its VecNormalize statistics -- with
the benchmark's task and payload distribution; a scripted one in its benchmark action mode
(``--action-mode`` changes it). The episodes are the benchmark's:
``env.reset(seed=seed)`` for each ``--seeds`` entry (the benchmark's episode i is seed
1_000_000 + i) and :func:`~dualarm_env.evaluation.episodes.run_episode`, so an episode ends where
the benchmark's does (success, a broken grasp, the time limit).

Frames: one of the reset state and one after each env step, rendered with the env's renderer
(``--camera``: ``front`` or ``overview``; ``--width`` x ``--height`` px per policy). The clip
plays in real time: ``--fps`` defaults to the env's ``metadata["render_fps"]`` (50, one frame per
control step); a lower rate keeps the step closest after each frame time (``--fps 25``: every
second step), and only those steps are rendered. Each frame carries a label in its top-left
corner (``--no-labels`` removes it; panels under 160 x 100 px get none): the policy's name, the
seed and the episode time, and once the episode has ended its outcome (``success``, ``grasp
broken``, ``time limit``). Several seeds play one after another.

``--compare A,B[,...]``: the policies side by side on the same seed, frames concatenated
horizontally in the order given (so ``joint,sac_master_lowpass`` puts ``joint`` on the left); a
policy whose episode ends earlier holds its last frame until the longest one ends.

Output (``--out``, one or more files; default ``out/video/<name>.mp4`` relative to the working
directory, ``<name>`` the policies joined by ``_vs_``): the file's suffix picks the format,
``.mp4`` (H.264 through imageio-ffmpeg, yuv420p, so the clip's width and height must be even) or
``.gif`` (looping, through Pillow, which merges identical consecutive frames into one
shown as long: the timing is kept, the file's frame count can be lower); the frames are rendered once and encoded for each file. Each
file is written atomically (:func:`~dualarm_env.common.io.atomic_write_bytes`), and every output folder
is checked writable before anything is rendered.

Errors (:class:`VideoError`, a ValueError; the command exits with ``error: ...``), raised before
any frame is rendered: an unknown policy (listing the valid names), a model that cannot be
loaded, an unknown camera (listing the scene's), a bad seed, size, fps or output suffix, an
output folder that cannot be written (:class:`~dualarm_env.exceptions.OutputError`), and the
``video`` extra missing (:class:`VideoDependencyError`, naming it).

In-process use: :func:`open_policy` (a policy and its rendering env), :func:`record_episode`,
:func:`side_by_side`, :func:`encode`, :func:`main` (``argv`` list; returns a dict) and
:func:`cli` (the command; returns the exit code).
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.io import atomic_write_bytes, ensure_writable
from dualarm_env.envs.carry.params import ACTION_MODES
from dualarm_env.evaluation.episodes import (
    SCRIPTED,
    BenchmarkError,
    build_policy,
    payload_options,
    run_episode,
)
from dualarm_env.evaluation.episodes import resolve_policies as _resolve_policies
from dualarm_env.evaluation.task_choice import add_task_argument, task_kwargs
from dualarm_env.exceptions import DualArmError, InvalidInput
from dualarm_env.learning import loading as learned

__all__ = [
    "DEFAULT_OUT_DIR",
    "FORMATS",
    "SEED_BASE",
    "Episode",
    "PolicyEnv",
    "VideoDependencyError",
    "VideoError",
    "cli",
    "encode",
    "main",
    "open_policy",
    "record_episode",
    "side_by_side",
]

SEED_BASE = 1_000_000  # the benchmark's first episode seed
DEFAULT_OUT_DIR = Path("out") / "video"  # relative to the working directory (git ignores /out/ in a clone)
FORMATS = (".mp4", ".gif")
CAMERAS = ("front", "overview")
PROG = "dualarm-video"
LABEL_MIN_SIZE = (160, 100)  # [px] (width, height): smaller panels get no label (it would cover them)
_EXTRA = "pip install 'dualarm-env[video]'"


class VideoError(DualArmError, ValueError):
    """Bad video input (policy, seed, size, fps, output file); raised before any frame is rendered."""


class VideoDependencyError(DualArmError, ImportError):
    """The ``video`` extra (imageio, imageio-ffmpeg) is not installed; the message says how to install it."""


def _imageio(suffixes) -> Any:
    """``imageio.v3``, checked to encode every suffix; VideoDependencyError naming the extra if not."""
    missing = []
    iio: Any = None
    try:
        import imageio.v3 as iio
    except ImportError:
        missing.append("imageio")
    if ".mp4" in suffixes:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            missing.append("imageio-ffmpeg")
    if missing:
        raise VideoDependencyError(
            f"recording videos needs the 'video' extra ({', '.join(missing)} not installed): {_EXTRA}"
        )
    return iio


# ---------------------------------------------------------------------------------------------
# A policy with its rendering env, and one recorded episode
# ---------------------------------------------------------------------------------------------
@dataclass
class PolicyEnv:
    """A policy and the env it runs in, as the benchmark builds them, rendering ``rgb_array`` frames.

    Attributes:
        name: the policy's name (the benchmark's: ``joint``, a shipped name, a run folder's name).
        spec: the benchmark's policy spec (``env_kwargs`` with the render arguments, ``time_limit``, ...).
        env: ``gym.make("DualArmCarry-v0", ...)`` of that spec.
        policy: SB3-style ``predict``; None for ``random`` (seeded per episode by ``run_episode``).
    """

    name: str
    spec: dict
    env: gym.Env
    policy: Any

    def close(self) -> None:
        self.env.close()
        # Free the closed renderer's GL context now: left to the garbage collector, its deletes
        # can land in the next env's context while that one renders, which then renders black
        # (seen with envs opened one after another in one process).
        gc.collect()


def _resolve(names: list[str], flag: str, task: str, action_mode: str | None) -> list[dict]:
    """The benchmark's specs for ``names`` (its task and payload distribution); VideoError if bad."""
    opts = argparse.Namespace(action_mode=action_mode, task=task)
    base_kwargs = task_kwargs(opts)  # as dualarm_env.evaluation.benchmark.main sets them for every policy
    try:
        return _resolve_policies(names, opts, base_kwargs)
    except BenchmarkError as exc:
        raise VideoError(str(exc).replace("--policies", flag)) from exc


def _open_spec(spec: dict, camera: str, width: int, height: int) -> PolicyEnv:
    spec = dict(
        spec,
        env_kwargs={**spec["env_kwargs"], "render_mode": "rgb_array", "width": width, "height": height},
    )
    spec["env_kwargs"]["camera_name"] = camera
    try:
        env, policy = build_policy(spec)
    except InvalidInput as exc:  # an unknown camera, a bad size
        raise VideoError(f"policy {spec['name']!r}: cannot build its rendering env: {exc}") from exc
    return PolicyEnv(name=spec["name"], spec=spec, env=env, policy=policy)


def open_policy(
    name: str,
    camera: str = "front",
    width: int = 480,
    height: int = 480,
    task: str = "default",
    action_mode: str | None = None,
) -> PolicyEnv:
    """A policy (benchmark name, shipped name, model zip or run folder) and its rendering env.

    The env is the benchmark's for that policy (a learned one: its run's ``env_kwargs`` and
    horizon) plus ``render_mode="rgb_array"``, ``width``, ``height`` [px] and ``camera_name``.
    ``action_mode`` applies to scripted policies only, as ``--action-mode`` in the benchmark.
    Raises :class:`VideoError` for an unknown name, a model that cannot be loaded, a bad camera.
    """
    (spec,) = _resolve([name], "--policy", task, action_mode)
    return _open_spec(spec, camera, width, height)


@dataclass
class Episode:
    """One recorded episode: the frames, their times and the benchmark's episode record.

    Attributes:
        name: the policy's name.
        seed: the reset seed.
        frames: (height, width, 3) uint8 arrays, the first one of the reset state.
        times: each frame's episode time [s].
        record: :func:`~dualarm_env.evaluation.episodes.run_episode`'s record (success, steps, ...).
    """

    name: str
    seed: int
    frames: list[np.ndarray] = field(repr=False)
    times: list[float]
    record: dict

    @property
    def outcome(self) -> str:
        if self.record["success"]:
            return "success"
        if self.record["grasp_broken"]:
            return "grasp broken"
        return "collision" if self.record["collided"] else "time limit"


class _FrameRecorder(gym.Wrapper):
    """Renders the reset state and the state after each step, at ``fps`` frames per simulated second."""

    def __init__(self, env: gym.Env, fps: float):
        super().__init__(env)
        self.dt = float(env.unwrapped.dt)  # type: ignore[attr-defined]
        self.ratio = fps * self.dt  # output frames per control step, in (0, 1]
        self.frames: list[np.ndarray] = []
        self.times: list[float] = []
        self._t = 0

    def _grab(self) -> None:
        # keep step t when a new output frame's time slot starts at it: floor(t * ratio) advances
        eps = 1e-9
        if self._t == 0 or math.floor(self._t * self.ratio + eps) > math.floor((self._t - 1) * self.ratio + eps):
            self.frames.append(np.asarray(self.env.render(), dtype=np.uint8))
            self.times.append(self._t * self.dt)

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.frames, self.times, self._t = [], [], 0
        self._grab()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._t += 1
        self._grab()
        return out


def render_fps(penv: PolicyEnv) -> float:
    """The env's ``metadata["render_fps"]`` (1 / dt: 50 for the default frame_skip)."""
    return float(penv.env.metadata.get("render_fps") or round(1.0 / penv.env.unwrapped.dt))  # type: ignore[attr-defined]


def record_episode(penv: PolicyEnv, seed: int, fps: float | None = None) -> Episode:
    """Run the benchmark's episode of ``seed`` and keep its frames (``fps`` default: the env's rate)."""
    native = render_fps(penv)
    fps = native if fps is None else float(fps)
    if not (math.isfinite(fps) and 0 < fps <= native):
        raise VideoError(f"fps={fps!r} is invalid: expected a number in (0, {native:g}] (the env's render_fps)")
    recorder = _FrameRecorder(penv.env, fps)
    options = payload_options(penv.spec.get("payload"), seed, penv.spec["env_kwargs"])
    record, _ = run_episode(recorder, penv.policy, int(seed), options)  # type: ignore[arg-type]
    return Episode(name=penv.name, seed=int(seed), frames=recorder.frames, times=recorder.times, record=record)


# ---------------------------------------------------------------------------------------------
# Labels, side by side, encoding
# ---------------------------------------------------------------------------------------------
def _font(height: int):
    from PIL import ImageFont

    size = max(10, height // 22)
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType: a scalable font
    except TypeError:  # older Pillow: the fixed bitmap font
        return ImageFont.load_default()


def _label(frame: np.ndarray, lines: list[str], font) -> np.ndarray:
    """The frame with ``lines`` drawn top-left, white on a dark box (Pillow ships with imageio)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    text = "\n".join(lines)
    x0, y0, x1, y1 = draw.multiline_textbbox((4, 3), text, font=font)
    draw.rectangle((x0 - 3, y0 - 2, x1 + 3, y1 + 2), fill=(0, 0, 0))
    draw.multiline_text((4, 3), text, font=font, fill=(255, 255, 255))
    return np.asarray(img)


def _labelled(ep: Episode, n: int, labels: bool) -> list[np.ndarray]:
    """The episode's frames padded with its last one to ``n`` frames, labelled when asked and large enough."""
    frames = ep.frames + [ep.frames[-1]] * (n - len(ep.frames))
    h, w = frames[0].shape[:2]
    if not labels or w < LABEL_MIN_SIZE[0] or h < LABEL_MIN_SIZE[1]:
        return frames
    font = _font(frames[0].shape[0])
    out = []
    for i, f in enumerate(frames):
        t = ep.times[min(i, len(ep.times) - 1)]
        status = f"  {ep.outcome}" if i >= len(ep.frames) - 1 else ""
        out.append(_label(f, [ep.name, f"seed {ep.seed}  t={t:.2f} s{status}"], font))
    return out


def side_by_side(episodes: list[Episode], labels: bool = True) -> list[np.ndarray]:
    """The episodes' frames concatenated horizontally, left to right in the given order.

    Every episode is padded with its last frame to the longest one's length; all must have the
    same frame height. With ``labels``, each panel of at least :data:`LABEL_MIN_SIZE` shows its
    policy, seed, time and outcome.
    """
    if not episodes:
        raise VideoError("side_by_side needs at least one episode")
    heights = {ep.frames[0].shape[0] for ep in episodes}
    if len(heights) != 1:
        raise VideoError(f"episodes to put side by side must have one frame height, got {sorted(heights)}")
    n = max(len(ep.frames) for ep in episodes)
    panels = [_labelled(ep, n, labels) for ep in episodes]
    return [np.concatenate(row, axis=1) for row in zip(*panels)]


def encode(frames: list[np.ndarray], suffix: str, fps: float) -> bytes:
    """The frames as an MP4 (H.264, yuv420p: even sizes) or a looping GIF, as bytes."""
    iio = _imageio([suffix])
    h, w = frames[0].shape[:2]
    if suffix == ".mp4":
        if h % 2 or w % 2:
            raise VideoError(f"an MP4 (yuv420p) needs an even width and height, got {w}x{h} px")
        return iio.imwrite(
            "<bytes>",
            np.stack(frames),
            extension=".mp4",
            fps=fps,
            codec="libx264",
            macro_block_size=2,  # imageio's default 16 would resize 200 px to 208
            ffmpeg_log_level="error",
        )
    if suffix == ".gif":
        return iio.imwrite("<bytes>", np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    raise VideoError(f"output suffix {suffix!r} is invalid: expected one of {', '.join(FORMATS)}")


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:3]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    who = ap.add_mutually_exclusive_group(required=True)
    names = ", ".join([*SCRIPTED, *learned.shipped_policies()])
    who.add_argument("--policy", help=f"one policy: {names}, or a model zip / run folder")
    who.add_argument("--compare", help="comma-separated policies side by side, left to right (e.g. joint,sac_master)")
    ap.add_argument(
        "--seeds", default=str(SEED_BASE), help=f"comma-separated reset seeds, one episode each (default: {SEED_BASE})"
    )
    ap.add_argument("--camera", default="front", help=f"camera: {', '.join(CAMERAS)} (default: front)")
    ap.add_argument("--width", type=int, default=480, help="frame width per policy [px] (default: 480)")
    ap.add_argument("--height", type=int, default=480, help="frame height [px] (default: 480)")
    ap.add_argument("--fps", type=float, default=None, help="frames per second (default: the env's render_fps, 50)")
    add_task_argument(ap)
    ap.add_argument(
        "--action-mode", default=None, choices=ACTION_MODES, help="action mode of scripted policies (as the benchmark)"
    )
    ap.add_argument("--no-labels", action="store_true", help="no policy / seed / time label on the frames")
    ap.add_argument(
        "--out",
        type=Path,
        nargs="+",
        default=None,
        help=f"output file(s), .mp4 and/or .gif (default: {DEFAULT_OUT_DIR}/<name>.mp4)",
    )
    return ap


def _parse_seeds(text: str) -> list[int]:
    seeds = []
    for part in text.split(","):
        try:
            seed = int(part.strip())
        except ValueError:
            raise VideoError(f"--seeds={text!r} is invalid: expected comma-separated ints >= 0") from None
        if seed < 0:
            raise VideoError(f"--seeds={text!r} is invalid: seed {seed} < 0")
        seeds.append(seed)
    return seeds


def parse_args(argv: list[str]) -> argparse.Namespace:
    """Parse and check the command line; VideoError for a malformed option (no policy is loaded here)."""
    opts = _parser().parse_args(argv)
    opts.names = [opts.policy] if opts.policy is not None else opts.compare.split(",")
    opts.flag = "--policy" if opts.policy is not None else "--compare"
    opts.seed_list = _parse_seeds(opts.seeds)
    for key in ("width", "height"):
        if not 16 <= getattr(opts, key) <= 4096:
            raise VideoError(f"--{key}={getattr(opts, key)} is invalid: expected an int in [16, 4096] [px]")
    if opts.fps is not None and not (math.isfinite(opts.fps) and opts.fps > 0):
        raise VideoError(f"--fps={opts.fps} is invalid: expected a number > 0")
    for path in opts.out or []:
        if path.suffix.lower() not in FORMATS:
            raise VideoError(f"--out {str(path)!r}: the suffix must be one of {', '.join(FORMATS)}")
    mp4 = opts.out is None or any(p.suffix.lower() == ".mp4" for p in opts.out)
    if mp4 and opts.height % 2:
        raise VideoError(f"--height={opts.height} is invalid for an MP4 (yuv420p): expected an even number")
    if mp4 and (opts.width * len(opts.names)) % 2:
        raise VideoError(f"--width={opts.width} is invalid for an MP4 (yuv420p): expected an even number")
    return opts


def main(argv: list[str] | None = None) -> dict:
    """Record the clip(s) from command-line arguments; return a dict.

    Keys: ``files`` (written paths), ``episodes`` (the benchmark's records, policy and seed
    included), ``frames`` (frames in the clip), ``size`` ((width, height) of the clip [px]),
    ``fps``, ``wall_time_s``. Raises :class:`VideoError`, :class:`VideoDependencyError` or
    :class:`~dualarm_env.exceptions.OutputError` before anything is rendered.
    """
    t0 = time.perf_counter()
    opts = parse_args(sys.argv[1:] if argv is None else list(argv))
    _imageio({p.suffix.lower() for p in opts.out} if opts.out else {".mp4"})  # a missing extra fails before any work
    specs = _resolve(opts.names, opts.flag, opts.task, opts.action_mode)
    if opts.out is None:
        opts.out = [DEFAULT_OUT_DIR / ("_vs_".join(s["name"] for s in specs) + ".mp4")]
    for folder in dict.fromkeys(p.parent for p in opts.out):
        ensure_writable(folder, "--out folder")  # before rendering: a bad folder fails now
    penvs: list[PolicyEnv] = []
    try:
        for spec in specs:
            penvs.append(_open_spec(spec, opts.camera, opts.width, opts.height))
        fps = opts.fps if opts.fps is not None else render_fps(penvs[0])
        frames: list[np.ndarray] = []
        records = []
        for seed in opts.seed_list:
            episodes = [record_episode(p, seed, fps) for p in penvs]
            frames += side_by_side(episodes, labels=not opts.no_labels)
            records += [dict(policy=ep.name, **ep.record) for ep in episodes]
    finally:
        for p in penvs:
            p.close()
    files = [atomic_write_bytes(path, encode(frames, path.suffix.lower(), fps)) for path in opts.out]
    wall = time.perf_counter() - t0
    h, w = frames[0].shape[:2]
    for r in records:
        outcome = f"success at {r['time_to_success']:.2f} s" if r["success"] else f"no success ({r['steps']} steps)"
        print(f"{r['policy']} seed {r['seed']}: {outcome}")
    print(f"Wrote {', '.join(str(f) for f in files)} ({len(frames)} frames, {w}x{h} px, {fps:g} fps, {wall:.1f} s)")
    return dict(files=files, episodes=records, frames=len(frames), size=(w, h), fps=fps, wall_time_s=wall)


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-video`` command: :func:`main`, bad input reported as ``error: ...`` (exit code 1)."""
    return run_command(main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
