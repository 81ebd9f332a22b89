"""dualarm-demos: Minari and LeRobot datasets of a policy's episodes, checked with Minari's own
loader (load, recover the env, replay the recorded actions from the recorded seed) and by
reading the LeRobot files back."""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest
from dualarm_env.lerobot_format import read_lerobot

from dualarm_env import demos

minari = pytest.importorskip("minari")
pytest.importorskip("pyarrow")

DATASET = "dualarm/default-cartesian-v0"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    result = demos.main(
        ["--policy", "cartesian", "--episodes", "3", "--seed-base", "5", "--out", str(out), "--no-progress"]
    )
    return out, result


def load(out, monkeypatch, dataset_id=DATASET):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out / "minari"))
    return minari.load_dataset(dataset_id)


def replay(env, seed, actions) -> np.ndarray:
    """The observations of ``actions`` played from ``reset(seed=seed)``, reset's included."""
    obs, _ = env.reset(seed=seed)
    replayed = [obs]
    for action in actions:
        obs, *_ = env.step(action)
        replayed.append(obs)
    return np.asarray(replayed)


def test_minari_round_trip_replays_bitwise(recorded, monkeypatch):
    out, result = recorded
    dataset = load(out, monkeypatch)
    assert dataset.total_episodes == 3
    assert dataset.total_steps == sum(len(ep.actions) for ep in result["episodes"])
    meta = json.loads(dataset.storage.metadata["dualarm_env"])
    assert meta["policy"] == "cartesian" and meta["seeds"] == [5, 6, 7] and meta["commit"]
    env = dataset.recover_environment()
    for stored, mine in zip(dataset.iterate_episodes(), result["episodes"]):
        seed = dataset.storage.get_episode_metadata([stored.id])
        assert next(iter(seed))["seed"] == mine.seed
        assert np.array_equal(replay(env, mine.seed, stored.actions), stored.observations)
        assert np.array_equal(stored.observations, mine.obs) and np.array_equal(stored.actions, mine.actions)
        assert stored.terminations[-1] and bool(stored.infos["is_success"][-1])
        assert stored.infos["grasp_force"].shape == (len(stored.actions) + 1, 2)
    env.close()


def test_same_seeds_same_dataset(recorded, tmp_path):
    _, first = recorded
    again = demos.main(
        [
            "--policy",
            "cartesian",
            "--episodes",
            "2",
            "--seed-base",
            "5",
            "--out",
            str(tmp_path),
            "--no-progress",
            "--formats",
            "minari",
        ]
    )
    for a, b in zip(first["episodes"], again["episodes"]):
        assert (
            np.array_equal(a.obs, b.obs)
            and np.array_equal(a.actions, b.actions)
            and np.array_equal(a.rewards, b.rewards)
        )


def test_lerobot_export_reads_back_with_the_recorded_counts(recorded):
    out, result = recorded
    data = read_lerobot(out / "lerobot")
    episodes = result["episodes"]
    lengths = [len(ep.actions) for ep in episodes]
    assert data["info"]["codebase_version"] == "v3.0" and data["info"]["fps"] == 50
    assert data["info"]["total_episodes"] == 3 and data["info"]["total_frames"] == sum(lengths)
    assert data["episodes"]["length"] == lengths and data["episodes"]["seed"] == [5, 6, 7]
    f = data["frames"]
    assert np.array_equal(f["episode_index"], np.repeat(np.arange(3), lengths))
    assert np.array_equal(f["frame_index"][: lengths[0]], np.arange(lengths[0]))
    np.testing.assert_allclose(f["timestamp"][: lengths[0]], np.arange(lengths[0]) * 0.02, rtol=1e-6)
    np.testing.assert_array_equal(
        f["observation.state"], np.concatenate([ep.obs[:-1] for ep in episodes]).astype(np.float32)
    )
    np.testing.assert_array_equal(f["action"], np.concatenate([ep.actions for ep in episodes]))
    assert f["next.done"].sum() == 3 and f["next.success"].sum() >= 3
    stats = json.loads((out / "lerobot" / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action/mean"], f["action"].astype(float).mean(0), rtol=1e-9)
    assert stats["action/count"] == [sum(lengths)]


def test_lerobot_camera_frames_are_the_images_of_the_recorded_states(tmp_path):
    pytest.importorskip("PIL")
    import gymnasium as gym

    from dualarm_env.views.pixels import CameraRenderer

    out = tmp_path / "cams"
    result = demos.main(
        ["--policy", "cartesian", "--episodes", "2", "--seed-base", "3", "--out", str(out), "--formats", "lerobot",
         "--cameras", "front,overview", "--camera-size", "32", "--no-progress"]
    )  # fmt: skip
    data = read_lerobot(out / "lerobot")
    lengths = [len(ep.actions) for ep in result["episodes"]]
    feats = data["info"]["features"]
    for cam in ("front", "overview"):
        key = f"observation.images.{cam}"
        assert feats[key] == {"dtype": "image", "shape": [32, 32, 3], "names": ["height", "width", "channels"]}
        assert data["frames"][key].shape == (sum(lengths), 32, 32, 3) and data["frames"][key].dtype == np.uint8
    # the first frame of episode 1 is what the camera sees after reset(seed=4), bitwise (PNG is lossless)
    env = gym.make("DualArmCarry-v0")
    env.reset(seed=4)
    cams = CameraRenderer(env.unwrapped.model, ("front",), 32, 32)
    expected = cams.render(env.unwrapped.data)["front"]
    cams.close()
    env.close()
    np.testing.assert_array_equal(data["frames"]["observation.images.front"][lengths[0]], expected)
    assert not np.array_equal(
        data["frames"]["observation.images.front"][0], data["frames"]["observation.images.front"][lengths[0] - 1]
    )
    stats = json.loads((out / "lerobot" / "meta" / "stats.json").read_text())
    mean = data["frames"]["observation.images.front"].reshape(-1, 3).mean(0) / 255.0
    np.testing.assert_allclose(np.ravel(stats["observation.images.front/mean"]), mean, rtol=1e-9)


def test_bad_cameras_are_refused_before_recording(tmp_path, capsys):
    assert demos.cli(["--episodes", "1", "--out", str(tmp_path / "o"), "--cameras", "nose", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "--cameras" in err and "expected one or more distinct names of ['front', 'overview']" in err
    assert not (tmp_path / "o" / "lerobot").exists() and not (tmp_path / "o" / "minari").exists()
    # images go only into the LeRobot dataset: asking for them without it is refused
    assert demos.cli(["--out", str(tmp_path / "p"), "--formats", "minari", "--cameras", "front", "--no-progress"]) == 1
    assert "--cameras needs the lerobot format" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--formats", "csv"], "expected a comma-separated list of minari, lerobot"),
        (["--dataset-id", "no version"], "expected namespace/name-vN"),
        (["--policy", "nope"], "unknown policy 'nope'"),
    ],
)
def test_bad_input_is_refused_before_recording(args, message, tmp_path, capsys):
    assert demos.cli([*args, "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o" / "minari").exists()


def test_an_existing_dataset_is_kept_unless_overwrite(recorded, capsys):
    out, _ = recorded
    before = (out / "lerobot" / "meta" / "info.json").read_text()
    assert demos.cli(["--episodes", "1", "--seed-base", "5", "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "already exist" in err and "--overwrite" in err
    assert (out / "lerobot" / "meta" / "info.json").read_text() == before


def test_ctrl_c_writes_the_finished_episodes(tmp_path, monkeypatch):
    # a real SIGINT once the first episode has finished (the progress bar says 1/...): far more
    # episodes are asked for than can run between that line and the signal
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "dualarm_env.demos",
        "--episodes",
        "400",
        "--out",
        str(out),
        "--formats",
        "minari,lerobot",
    ]
    # SIGINT's default disposition in the child, as a terminal's foreground job has it: a test
    # runner started as a background job of a script passes SIGINT on ignored, and Python then
    # installs no KeyboardInterrupt handler (the recording went on in such a CI run)
    default_sigint = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=0, preexec_fn=default_sigint
    )
    seen = ""
    while "| 1/400" not in seen and proc.poll() is None:
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, seen + stderr
    assert "Traceback" not in stderr and "the finished episodes were written" in stderr
    dataset = load(out, monkeypatch)
    assert 1 <= dataset.total_episodes < 400
    assert read_lerobot(out / "lerobot")["info"]["total_episodes"] == dataset.total_episodes


@pytest.mark.parametrize("task", ["DualArmCarryWaypoints-v0", "DualArmCarryObstacle-v0"])
def test_a_task_of_the_suite_records_and_replays_bitwise(task, tmp_path, monkeypatch):
    result = demos.main(
        [
            "--policy",
            "via",
            "--task",
            task,
            "--episodes",
            "1",
            "--seed-base",
            "3",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    dataset_id = f"dualarm/{task.replace('-', '_')}-via-v0"
    dataset = load(tmp_path, monkeypatch, dataset_id)
    env = dataset.recover_environment()
    try:
        assert env.spec.id == task and env.spec.max_episode_steps == 500
        (stored,) = list(dataset.iterate_episodes())
        (mine,) = result["episodes"]
        assert np.array_equal(replay(env, mine.seed, stored.actions), stored.observations)
        assert stored.observations.shape[1] == env.observation_space.shape[0]  # the task's own entries too
        assert bool(stored.infos["is_success"][-1])
    finally:
        env.close()
