"""dualarm-imitate: behaviour cloning on a dualarm-demos dataset, saved as a run folder that the
loader and the benchmark take like any learned policy; DART-style noisy demonstrations."""

from pathlib import Path

import numpy as np
import pytest
from dualarm_env.learned import load_policy

from dualarm_env import demos, imitation

pytest.importorskip("minari")
pytest.importorskip("stable_baselines3")

DATASET = "minari/dualarm/default-cartesian-v0"


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    out = tmp_path_factory.mktemp("dart")
    args = ["--episodes", "2", "--seed-base", "3", "--action-noise", "0.2", "--formats", "minari", "--no-progress"]
    return out, demos.main([*args, "--out", str(out)])


def test_noisy_demonstrations_keep_the_expert_action_and_replay(noisy, monkeypatch):
    import minari

    out, result = noisy
    for ep in result["episodes"]:
        expert = ep.infos["expert_action"][1:]
        noise = ep.actions - expert
        assert np.all(np.abs(ep.actions) <= 1.0)
        assert 0.1 < np.std(noise[np.abs(ep.actions) < 1]) < 0.3  # the noise the env got, sigma 0.2
        assert not np.array_equal(ep.actions, expert)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out / "minari"))
    dataset = minari.load_dataset("dualarm/default-cartesian-v0")
    env = dataset.recover_environment()
    stored = next(iter(dataset.iterate_episodes()))
    obs, _ = env.reset(seed=3)
    for t, action in enumerate(stored.actions):
        obs, *_ = env.step(action)
        assert np.array_equal(obs, stored.observations[t + 1]), t  # the recorded (noisy) actions replay


def test_load_demos_takes_the_expert_labels(noisy):
    out, result = noisy
    _, obs, act = imitation.load_demos(out / DATASET)
    assert np.array_equal(obs, np.concatenate([ep.obs[:-1] for ep in result["episodes"]]).astype(np.float32))
    assert np.array_equal(act, np.concatenate([ep.infos["expert_action"][1:] for ep in result["episodes"]]))


def test_bc_fits_the_data_and_loads_as_a_policy(noisy, tmp_path):
    out, result = noisy
    run = tmp_path / "bc_s0"
    imitation.main(
        ["--dataset", str(out / DATASET), "--seed", "0", "--epochs", "30", "--batch-size", "64", "--out", str(run)]
    )
    policy = load_policy(run)
    assert policy.config["category"] == "from demonstrations" and policy.config["algo"] == "td3"
    assert policy.obs_rms is not None
    for a, b in zip(policy.model.actor.parameters(), policy.model.actor_target.parameters()):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())  # TD3 could fine-tune it
    ep = result["episodes"][0]
    mean_action_sq = float(np.mean(ep.infos["expert_action"][1:] ** 2))
    pred, _ = policy.predict(ep.obs[:-1], deterministic=True)
    mse = float(np.mean((pred - ep.infos["expert_action"][1:]) ** 2))
    assert mse < 0.2 * mean_action_sq, (mse, mean_action_sq)  # it learned the mapping, not the mean
    again = tmp_path / "bc_s0_again"
    imitation.main(
        ["--dataset", str(out / DATASET), "--seed", "0", "--epochs", "30", "--batch-size", "64", "--out", str(again)]
    )
    pred2, _ = load_policy(again).predict(ep.obs[:-1], deterministic=True)
    assert np.array_equal(pred, pred2)  # the same seed, the same policy


@pytest.mark.parametrize(
    "args, message",
    [
        (["--epochs", "0"], "--epochs must be >= 1"),
        (["--lr", "nan"], "--lr must be a finite number > 0"),
        (["--net", "256,x"], "expected comma-separated layer sizes"),
    ],
)
def test_bad_input_is_refused(noisy, tmp_path, args, message, capsys):
    out, _ = noisy
    assert imitation.cli(["--dataset", str(out / DATASET), *args, "--out", str(tmp_path / "r")]) == 1
    assert message in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_a_relative_dataset_path_works(noisy, tmp_path, monkeypatch):
    out, _ = noisy
    monkeypatch.chdir(out)
    _, obs, _ = imitation.load_demos(Path(DATASET))
    assert len(obs) > 0
    monkeypatch.chdir(tmp_path)
    demos.main(["--episodes", "1", "--formats", "minari", "--out", "rel", "--no-progress"])
    assert (tmp_path / "rel" / DATASET / "data" / "main_data.hdf5").is_file()


def test_a_folder_that_is_no_dataset_is_refused(tmp_path, capsys):
    assert imitation.cli(["--dataset", str(tmp_path), "--out", str(tmp_path / "r")]) == 1
    assert "is not a Minari dataset folder" in capsys.readouterr().err


def test_an_existing_model_is_not_overwritten(noisy, tmp_path, capsys):
    out, _ = noisy
    run = tmp_path / "r"
    run.mkdir()
    (run / "model.zip").write_bytes(b"mine")
    assert imitation.cli(["--dataset", str(out / DATASET), "--out", str(run)]) == 1
    assert "already holds a model.zip" in capsys.readouterr().err and (run / "model.zip").read_bytes() == b"mine"
