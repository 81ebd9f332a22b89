"""dualarm-train --resume: damaged saves are skipped, and what continues is the saved training state itself.

One 200-step SAC run (in-process) is copied by each test, which damages it on disk (real files,
truncated or replaced) or resumes it. The reference for "the saved state" is the model zip read
with zipfile and torch.load, not with SB3's loader.
"""

import fcntl
import io
import json
import os
import re
import shutil
import signal
import zipfile
from operator import attrgetter
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.learning import models as M  # noqa: E402
from dualarm_env.learning import run_folder as RF  # noqa: E402

SMALL = ["--hyperparams", "max_episode_steps=50", "--hyperparams", "policy_kwargs.net_arch=[64, 64]", "--no-progress"]
QUIET = ["--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress"]
OPTIMIZERS = ("actor.optimizer", "critic.optimizer", "ent_coef_optimizer")


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """200 SAC steps (train_freq 8, gradient_steps 4, from the shipped config); checkpoints at 104 and 200."""
    parent = tmp_path_factory.mktemp("base")
    argv = ["--algo", "sac", "--total-timesteps", "200", "--run-dir", str(parent), "--run-name", "base"]
    argv += ["--eval-freq", "100", "--eval-episodes", "1", "--checkpoint-freq", "100"]
    argv += ["--hyperparams", "learning_starts=50", "--hyperparams", "batch_size=64", *SMALL]
    return T.main(argv)


@pytest.fixture
def run(base_run, tmp_path) -> Path:
    dst = tmp_path / base_run.name
    shutil.copytree(base_run, dst)
    return dst


def truncate(path: Path) -> None:
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size // 2)


def zip_state(path: Path) -> tuple[dict, dict]:
    """(every state dict SB3 saved in a model zip, its "data" record), read with zipfile and torch.load."""
    with zipfile.ZipFile(path) as z:
        tensors = {
            n[: -len(".pth")]: torch.load(io.BytesIO(z.read(n)), map_location="cpu", weights_only=True)
            for n in z.namelist()
            if n.endswith(".pth")
        }
        return tensors, json.loads(z.read("data"))


def same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.shape == b.shape and torch.equal(a.cpu(), b.cpu())
    return a == b


def resume(run: Path, *extra: str) -> Path:
    return T.main(["--resume", str(run), *extra])


# ------------------------------------------------------------------------------ what a resume continues
def test_resume_continues_the_saved_weights_and_optimiser_state(run):
    # the model --resume hands to model.learn, before any new update, against the zip read directly
    saved, data = zip_state(run / "model.zip")
    cfg, run_dir = RF.resume_config(T.parse_args(["--resume", str(run), "--no-progress"]))
    model, env, eval_env = M.resumed_model(cfg, run_dir, "test")
    try:
        assert model.num_timesteps == data["num_timesteps"] == 200
        assert model._n_updates == data["_n_updates"] > 0 and model._episode_num == data["_episode_num"] > 0
        assert same(model.policy.state_dict(), saved["policy"])
        for name in OPTIMIZERS:
            state = attrgetter(name)(model).state_dict()
            assert same(state, saved[name]), name
            assert all(s["step"] == model._n_updates for s in state["state"].values())  # Adam's own count
        assert torch.equal(model.log_ent_coef.detach(), saved["pytorch_variables"]["log_ent_coef"])
        assert model.replay_buffer.size() == 200  # the buffer too, one transition per timestep
    finally:
        M.close_envs(env, eval_env)


def test_training_after_a_resume_goes_on_from_the_saved_state(run):
    before, data0 = zip_state(run / "model.zip")
    resume(run, "--total-timesteps", "264", *QUIET)
    after, data1 = zip_state(run / "model.zip")
    new = data1["_n_updates"] - data0["_n_updates"]
    assert data1["num_timesteps"] == 264 and new == (264 - 200) // 8 * 4  # 8 rollouts of train_freq 8, 4 updates each
    for name in OPTIMIZERS:  # Adam went on counting from the saved state: not a fresh optimiser
        for k, s in after[name]["state"].items():
            assert s["step"] == before[name]["state"][k]["step"] + new
    # the weights moved a little from the saved ones (32 Adam steps), far less than a fresh init differs from them
    import gymnasium as gym
    from stable_baselines3 import SAC

    env = gym.make("DualArmCarry-v0", max_episode_steps=50)
    fresh = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [64, 64]}, buffer_size=1, seed=7).policy.state_dict()
    for key in ("actor.latent_pi.0.weight", "critic.qf0.2.weight"):
        w0, w1 = before["policy"][key], after["policy"][key]
        moved, far = (w1 - w0).abs().mean().item(), (fresh[key] - w0).abs().mean().item()
        assert 0 < moved < 0.3 * far, (key, moved, far)
    assert data1["_episode_num"] > data0["_episode_num"]


# ------------------------------------------------------------------------------ damaged saves
def test_a_truncated_model_zip_resumes_from_the_newest_intact_checkpoint(run, capsys):
    truncate(run / "model.zip")
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    resume(run, "--no-progress")  # at its total: loads, then saves again
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers  # in-process: given back
    err = capsys.readouterr().err
    assert "skipped the save" in err and "model.zip has" in err and "truncated" in err
    assert f"resuming from {run / 'checkpoints' / 'model_200_steps.zip'}, the newest intact save" in err
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["resumes"][-1]["model"] == str(run / "checkpoints" / "model_200_steps.zip")
    assert L.save_problem(run / "model.zip") is None  # the save rewrote it whole
    assert T.load_model("sac", run / "model.zip").num_timesteps == 200


def test_a_truncated_replay_buffer_is_not_loaded_the_newest_model_resumes_with_an_empty_one(run, capsys):
    # the run folder keeps one buffer, listed by model.zip and the newest checkpoint (both at 200);
    # the older checkpoint (104) is intact without one: the newer model wins, the damaged buffer is not loaded
    truncate(run / "replay_buffer.pkl")
    resume(run, "--total-timesteps", "216", *QUIET)
    err = capsys.readouterr().err
    assert f"warning: resuming {run / 'model.zip'} with an empty replay buffer: replay_buffer.pkl has" in err
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["resumes"][-1]["model"] == str(run / "model.zip") and cfg["resumes"][-1]["timesteps"] == 200
    model = T.load_model("sac", run / "model.zip")
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert (model.num_timesteps, model.replay_buffer.size()) == (216, 16)  # 16 new transitions, none of the damaged
    assert not list((run / "checkpoints").glob("unusable/*/*"))  # nothing newer than what was resumed


def test_a_damaged_newest_checkpoint_is_set_aside_and_an_older_one_resumed(run, capsys):
    truncate(run / "model.zip")
    ckpt = run / "checkpoints" / "model_200_steps.zip"
    ckpt.write_bytes(ckpt.read_bytes().replace(b"policy", b"POLICY", 1))  # same size, other bytes
    resume(run, "--total-timesteps", "208", *QUIET)
    err = capsys.readouterr().err
    assert "model_200_steps.zip is not the file that was saved (its SHA-256 differs)" in err
    moved = list((run / "checkpoints" / "unusable").glob("*/model_200_steps.zip"))
    assert len(moved) == 1 and not ckpt.exists()  # kept, but never taken for a save of this run again
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["resumes"][-1]["timesteps"] == 104
    # 104 lists no replay buffer (only the newest save does): said, and the run goes on
    assert "model_104_steps.zip with an empty replay buffer: it lists none" in err
    assert T.load_model("sac", run / "model.zip").num_timesteps == 208


def test_no_intact_save_is_a_clear_error_naming_each(run):
    for p in [run / "model.zip", *(run / "checkpoints").glob("*_steps.zip")]:
        truncate(p)
    with pytest.raises(T.ModelLoadError, match="no intact save to resume") as e:
        resume(run, "--no-progress")
    for name in ("model.zip", "model_200_steps.zip", "model_104_steps.zip"):
        assert f"{name} has" in str(e.value)


def test_a_save_cut_short_before_its_manifest_is_incomplete(run):
    # kill -9 after the files but before the manifest: the files look whole, the save is not complete
    (run / "model.json").unlink()
    assert "no manifest" in L.save_problem(run / "model.zip")
    assert T.latest_model(run) == run / "checkpoints" / "model_200_steps.zip"


def test_a_save_cut_short_before_its_buffer_is_renamed_leaves_the_previous_save_with_its_buffer(run, monkeypatch):
    # kill -9 after the save's manifest, before the new replay_buffer.pkl replaced the old one: the
    # new save does not match its manifest, the previous one still matches the old buffer.
    # Simulated for real: the rename of the buffer raises, as a kill there would stop the trainer.
    class Killed(BaseException):
        pass

    replace = os.replace

    def kill_at_the_buffer(src, dst):
        if Path(dst).name == "replay_buffer.pkl":
            raise Killed
        replace(src, dst)

    monkeypatch.setattr(os, "replace", kill_at_the_buffer)
    with pytest.raises(Killed):
        resume(run, "--total-timesteps", "264", *QUIET)
    monkeypatch.setattr(os, "replace", replace)
    cut = run / "checkpoints" / "model_264_steps.zip"
    assert re.match(r"replay_buffer\.pkl (has \d+ bytes|is not the file that was saved)", L.save_problem(cut) or "")
    assert L.save_problem(run / "model.zip") is None and L.zip_timesteps(run / "model.zip") == 200
    resume(run, "--total-timesteps", "280", *QUIET)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["resumes"][-1]["model"] == str(run / "model.zip") and cfg["resumes"][-1]["timesteps"] == 200
    assert list((run / "checkpoints" / "unusable").glob("*/model_264_steps.zip"))  # set aside, not resumed
    model = T.load_model("sac", run / "model.zip")
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert model.num_timesteps == model.replay_buffer.size() == 280  # the 200 saved transitions went on


# ------------------------------------------------------------------------------ older run folders
def test_a_run_folder_from_before_manifests_resumes_and_gets_one(run, capsys):
    # as the trainer wrote it then: no manifests, the newest checkpoint's buffer beside it
    for p in [run / "model.json", *(run / "checkpoints").glob("*.json")]:
        p.unlink()
    legacy = run / "checkpoints" / "model_replay_buffer_200_steps.pkl"
    shutil.copy(run / "replay_buffer.pkl", legacy)
    truncate(run / "model.zip")  # found by reading the zip: no manifest to compare with
    resume(run, "--total-timesteps", "208", *QUIET)
    assert "not a readable SB3 model" in capsys.readouterr().err
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["resumes"][-1]["model"] == str(run / "checkpoints" / "model_200_steps.zip")
    assert L.has_manifests(run) and L.save_problem(run / "model.zip") is None
    model = T.load_model("sac", run / "model.zip")
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert model.num_timesteps == model.replay_buffer.size() == 208  # the checkpoint's own buffer was loaded
    assert not legacy.exists()  # from now on the run folder keeps one buffer


# ------------------------------------------------------------------------------ one trainer per run folder
def test_a_run_folder_in_use_by_another_trainer_is_refused(run):
    with open(run / ".lock", "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running trainer holds it
        f.truncate(0)
        f.write("4242\n")
        f.flush()
        with pytest.raises(T.OutputError, match=r"is in use by another dualarm-train \(pid 4242\)"):
            resume(run, "--no-progress")
    resume(run, "--no-progress")  # released: fine


def test_evaluations_after_the_save_resumed_from_are_dropped(run, capsys):
    # a run killed after an evaluation at 300 whose steps were never saved: that row is not kept
    log = run / "eval" / "log.csv"
    log.write_text(log.read_text() + "300,1.0,0.0,1.0000,50.0,9.9\r\n")
    npz = run / "eval" / "evaluations.npz"
    ev = dict(np.load(npz))
    np.savez(npz, **{k: np.concatenate([v, v[-1:] + (100 if k == "timesteps" else 0)]) for k, v in ev.items()})
    resume(run, "--no-progress")
    assert "Dropped 1 evaluation(s) logged after 200 timesteps" in capsys.readouterr().out
    assert [r.split(",")[0] for r in log.read_text().splitlines()[1:]] == ["100", "200"]
    assert list(np.load(npz)["timesteps"]) == [100, 200]
