"""dualarm-video: clips read back with imageio, the policy's own env, the benchmark's episodes, errors."""

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("imageio")
pytest.importorskip("imageio_ffmpeg")
import imageio.v3 as iio  # noqa: E402
from dualarm_env.benchmark_episodes import make_env, run_episode  # noqa: E402

from dualarm_env import video as V  # noqa: E402
from dualarm_env.exceptions import OutputError  # noqa: E402

SEED = 1_000_000  # the benchmark's first episode
SMALL = ["--width", "64", "--height", "48", "--fps", "10"]


def expected_frames(steps: int, fps: float, env_fps: float = 50.0) -> int:
    """Frames of a real-time clip: the reset frame, then one each 1/fps s of the steps' 1/env_fps s."""
    return math.floor(steps * fps / env_fps + 1e-9) + 1


def read(path):
    return iio.imread(path, index=None)


def test_a_scripted_clip_is_a_valid_mp4_and_gif_of_the_benchmark_episode(tmp_path):
    mp4, gif = tmp_path / "joint.mp4", tmp_path / "joint.gif"
    res = V.main(["--policy", "joint", "--seeds", str(SEED), *SMALL, "--out", str(mp4), str(gif)])
    (rec,) = res["episodes"]
    n = expected_frames(rec["steps"], 10)
    assert res["frames"] == n and res["size"] == (64, 48) and res["fps"] == 10
    for path in (mp4, gif):
        frames = read(path)
        assert frames.shape[0] == n and frames.shape[1:3] == (48, 64), path
        assert frames.std() > 5  # a rendered scene, not a blank frame
    assert iio.immeta(mp4)["fps"] == pytest.approx(10)
    assert iio.immeta(gif, index=0)["duration"] == pytest.approx(100)  # ms per frame
    # the same episode as the benchmark's (its env without rendering, its policy)
    bench = make_env({"action_mode": "master"}, 250)
    ref, _ = run_episode(bench, V.SCRIPTED["joint"][0](bench), SEED)
    assert {k: rec[k] for k in ("steps", "success", "return")} == {k: ref[k] for k in ("steps", "success", "return")}


def test_fps_defaults_to_the_envs_render_fps(tmp_path):
    out = tmp_path / "r.gif"
    res = V.main(["--policy", "random", "--seeds", "7", "--width", "32", "--height", "32", "--out", str(out)])
    assert res["fps"] == 50
    assert read(out).shape[0] == res["episodes"][0]["steps"] + 1  # every step and the reset


def test_a_shipped_policy_runs_in_its_training_env(tmp_path):
    penv = V.open_policy("sac_master_lowpass", camera="overview", width=48, height=32)
    try:
        u = penv.env.unwrapped
        assert u.action_smoothing == 0.8 and u.action_mode == "master"  # from its run's config.yaml
        assert u.render_mode == "rgb_array" and penv.env.metadata["render_fps"] == 50
        ep = V.record_episode(penv, SEED, fps=5)
    finally:
        penv.close()
    assert len(ep.frames) == expected_frames(ep.record["steps"], 5) and ep.frames[0].shape == (32, 48, 3)
    scripted = V.open_policy("joint", width=48, height=32)
    try:
        assert scripted.env.unwrapped.action_smoothing == 0.0  # the env default
    finally:
        scripted.close()
    out = tmp_path / "sac.gif"
    res = V.main(["--policy", "sac_master_lowpass", "--seeds", str(SEED), *SMALL, "--out", str(out)])
    assert read(out).shape == (res["frames"], 48, 64, 3)
    assert res["episodes"][0]["steps"] == ep.record["steps"]  # the same deterministic episode


def test_compare_puts_the_policies_side_by_side_in_order(tmp_path):
    out = tmp_path / "cmp.mp4"
    res = V.main(["--compare", "random,joint", "--seeds", "3", *SMALL, "--no-labels", "--out", str(out)])
    steps = [r["steps"] for r in res["episodes"]]
    assert [r["policy"] for r in res["episodes"]] == ["random", "joint"]
    frames = read(out)
    assert frames.shape == (expected_frames(max(steps), 10), 48, 128, 3) and res["size"] == (128, 48)


def _episode(name, colours):
    frames = [np.full((8, 6, 3), c, np.uint8) for c in colours]
    rec = {"success": True, "grasp_broken": False, "steps": len(colours) - 1}
    return V.Episode(name=name, seed=0, frames=frames, times=[0.02 * i for i in range(len(colours))], record=rec)


def test_side_by_side_pads_the_shorter_episode_with_its_last_frame():
    short, long = _episode("a", [10, 20, 30]), _episode("b", [100, 110, 120, 130, 140])
    frames = V.side_by_side([short, long], labels=False)
    assert len(frames) == 5 and frames[0].shape == (8, 12, 3)
    np.testing.assert_array_equal([f[0, 0, 0] for f in frames], [10, 20, 30, 30, 30])  # left: held
    np.testing.assert_array_equal([f[0, 6, 0] for f in frames], [100, 110, 120, 130, 140])  # right
    with pytest.raises(V.VideoError, match="one frame height"):
        V.side_by_side([short, V.Episode("c", 0, [np.zeros((4, 6, 3), np.uint8)], [0.0], short.record)])


def test_labels_are_drawn():
    ep = _episode("joint", [128] * 2)
    ep.frames = [np.full((100, 160, 3), 128, np.uint8)] * 2
    plain, labelled = V.side_by_side([ep], labels=False)[0], V.side_by_side([ep], labels=True)[0]
    assert (plain != labelled).any(axis=2)[:20, :60].mean() > 0.2  # text box top-left
    np.testing.assert_array_equal(plain[40:], labelled[40:])  # the rest untouched
    np.testing.assert_array_equal(plain[:, 140:], labelled[:, 140:])
    small = [np.full((99, 160, 3), 128, np.uint8)] * 2
    ep.frames = small
    np.testing.assert_array_equal(V.side_by_side([ep], labels=True)[0], small[0])  # too small to label


def test_unknown_policy_is_an_error_listing_the_names(tmp_path):
    with pytest.raises(
        V.VideoError,
        match=r"unknown policy 'nope'.*joint, cartesian, via, random, ruckig, toppra, ppo_primitive, sac_master",
    ):
        V.main(["--policy", "nope", "--out", str(tmp_path / "x.mp4")])
    with pytest.raises(V.VideoError, match=r"listed twice in --compare"):
        V.main(["--compare", "joint,joint", "--out", str(tmp_path / "x.mp4")])
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_out_fails_before_rendering(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "record_episode", lambda *a, **k: pytest.fail("rendered"))
    (tmp_path / "taken").write_text("a file, not a folder")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        V.main(["--policy", "joint", "--out", str(tmp_path / "taken" / "clip.mp4")])


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--policy", "joint", "--out", "x.avi"], "suffix must be one of .mp4, .gif"),
        (["--policy", "joint", "--seeds", "1,a"], "--seeds='1,a' is invalid"),
        (["--policy", "joint", "--height", "47"], "even number"),
        (["--policy", "joint", "--fps", "0"], "--fps=0.0 is invalid"),
        (["--policy", "joint", "--fps", "60", "--out", "{tmp}/x.gif"], r"fps=60.0 is invalid.*\(0, 50\]"),
        (
            ["--policy", "joint", "--camera", "top", "--out", "{tmp}/x.gif"],
            r"camera_name='top'.*\['front', 'overview'\]",
        ),
    ],
)
def test_bad_options_are_errors(args, pattern, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    with pytest.raises(V.VideoError, match=pattern):
        V.main([*args, "--width", "32"])
    assert list(tmp_path.iterdir()) == []


def test_missing_video_extra_names_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(V.VideoDependencyError, match=r"'video' extra \(imageio-ffmpeg.*dualarm-env\[video\]"):
        V.main(["--policy", "joint", "--out", str(tmp_path / "x.mp4")])
    monkeypatch.setitem(sys.modules, "imageio", None)
    with pytest.raises(ImportError, match=r"imageio, imageio-ffmpeg not installed"):
        V.main(["--policy", "joint", "--out", str(tmp_path / "x.mp4")])
    assert list(tmp_path.iterdir()) == []


def test_the_command_reports_errors_without_a_traceback(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_env.video", "--policy", "nope"],
        cwd=tmp_path, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert r.returncode == 1 and "error: unknown policy 'nope'" in r.stderr and "Traceback" not in r.stderr
    assert V.cli(["--help"]) == 0
    assert list(tmp_path.iterdir()) == []
