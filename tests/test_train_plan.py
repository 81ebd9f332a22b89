"""dualarm-train says what a run will do before it does it: how long it trains, whether it learns
at all, how big its run folder gets, and a --help for users. Also: the replay buffer is one file.

The references are SB3's own behaviour and the files on disk: the timesteps a real run ends at,
its gradient-step count, the size of the replay buffer and model files it wrote.
"""

import contextlib
import io
import json
import re
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env import train_config as TC  # noqa: E402
from dualarm_env.learning import folder_size as FS  # noqa: E402
from dualarm_env.learning import models as M  # noqa: E402
from dualarm_env.learning import run_folder as RF  # noqa: E402

SMALL = ["--hyperparams", "max_episode_steps=50", "--hyperparams", "policy_kwargs.net_arch=[64, 64]", "--no-progress"]
# the shipped sac config: train_freq 8, gradient_steps 4
SAC = ["--algo", "sac", "--hyperparams", "batch_size=32", "--eval-freq", "0", *SMALL]


def train(argv: list[str]) -> tuple[Path, str]:
    """T.main in-process; (run folder, what it printed)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        run = T.main(argv)
    return run, out.getvalue()


def n_updates(model_zip: Path) -> int:
    with zipfile.ZipFile(model_zip) as z:
        return json.loads(z.read("data"))["_n_updates"]


def timesteps(model_zip: Path) -> int:
    return L.zip_timesteps(model_zip)


def size(text: str) -> float:
    """'1.5 MB' -> 1.5e6 (the trainer's sizes)."""
    value, unit = text.split()
    return float(value) * {"B": 1, "kB": 1e3, "MB": 1e6, "GB": 1e9}[unit]


def manifest(model_zip: Path) -> dict:
    return json.loads(model_zip.with_suffix(".json").read_text())


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, str]:
    """100 SAC steps asked (ends at 104: train_freq 8), learning_starts 40, a 300-row buffer, checkpoints every 50."""
    parent = tmp_path_factory.mktemp("plan")
    argv = [*SAC, "--total-timesteps", "100", "--run-dir", str(parent), "--run-name", "tiny"]
    argv += ["--hyperparams", "learning_starts=40", "--hyperparams", "buffer_size=300", "--checkpoint-freq", "50"]
    return train(argv)


@pytest.fixture
def run(tiny, tmp_path) -> Path:
    dst = tmp_path / "tiny"
    shutil.copytree(tiny[0], dst)
    return dst


# ------------------------------------------------------------------------------ how long a run trains
def test_the_run_ends_where_it_says_and_says_why_that_is_past_the_total(tiny):
    run, out = tiny
    assert timesteps(run / "model.zip") == 104  # SB3 itself: whole rollouts of 8 steps
    assert "Training from 0 to 104 timesteps (not the 100 asked: SB3 trains in whole rollouts" in out
    why = "not the 100 asked: SB3 trains in whole rollouts (train_freq=8 steps x 1 env = 8 timesteps)"
    assert re.search(rf"Trained 104 timesteps in .* total 104, {re.escape(why)} and stops after the first", out), out


def test_a_run_that_ends_at_its_total_says_nothing_more(run):
    _, out = train(["--resume", str(run), "--total-timesteps", "120", "--checkpoint-freq", "0", "--no-progress"])
    assert timesteps(run / "model.zip") == 120
    assert "Training from 104 to 120 timesteps (Ctrl-C" in out
    assert re.search(r"Trained 16 timesteps in .*; total 120\n", out) and "asked" not in out


def test_plans_match_what_sb3_runs(tiny):
    cfg = RF.resume_config(T.parse_args(["--resume", str(tiny[0])]))[0]
    assert TC.timestep_plan({**cfg, "n_timesteps": 100}).end == timesteps(tiny[0] / "model.zip") == 104
    assert TC.timestep_plan({**cfg, "n_timesteps": 120}, start=104).end == 120
    assert TC.timestep_plan({**cfg, "n_timesteps": 121}, start=104).end == 128
    assert TC.timestep_plan({**cfg, "n_timesteps": 100, "n_envs": 3}).end == 120  # rollouts of 8 x 3
    episodes = {**cfg, "hyperparams": {**cfg["hyperparams"], "train_freq": [1, "episode"]}}
    assert TC.timestep_plan(episodes).end is None
    ppo = TC.resolve_config(T.parse_args(["--algo", "ppo", "--total-timesteps", "5000"]), "cmd")
    assert TC.timestep_plan(ppo).end == 6144  # the shipped ppo config: n_steps 1024 x 2 envs


def test_the_forecast_counts_a_checkpoint_per_multiple_passed_and_the_last_save(tiny):
    cfg = RF.resume_config(T.parse_args(["--resume", str(tiny[0])]))[0]  # rollouts of 8, checkpoint_freq 50

    def saves(asked, start=0, **kw):
        return FS.checkpoints_ahead({**cfg, **kw}, TC.timestep_plan({**cfg, "n_timesteps": asked, **kw}, start))

    assert saves(100) == 2  # 56 (the first rollout end past 50) and 104 (past 100, also the last save)
    assert saves(130) == 3  # 56, 104 and the last save at 136
    assert saves(130, start=104) == 1 and saves(30) == 1  # no multiple of 50 passed: the last save only
    assert saves(130, checkpoint_freq=0) == 1 and saves(100, checkpoint_freq=8) == 13


# ------------------------------------------------------------------------------ runs that would learn nothing
def test_a_run_ending_before_learning_starts_is_refused_before_anything_is_written(tmp_path, capsys):
    # the command: sac_lowpass has learning_starts 2000; 1500 asked would end at 1504
    argv = [
        "--algo",
        "sac",
        "--config",
        "sac_lowpass",
        "--total-timesteps",
        "1500",
        "--run-dir",
        str(tmp_path / "runs"),
    ]
    assert T.cli(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: --total-timesteps 1500 trains nothing: sac makes no gradient step until more than ")
    for part in ("learning_starts=2000", "the run ends at 1504", "--total-timesteps above 2000", "learning_starts=N"):
        assert part in err, err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []  # not even --run-dir made
    short = tmp_path / "short.yaml"  # a total from a config file is named as such
    short.write_text("DualArmCarry-v0:\n  n_timesteps: 1000\n  learning_starts: 1000\n")
    assert T.cli(["--algo", "sac", "--config", str(short), "--run-dir", str(tmp_path / "runs")]) == 1
    assert capsys.readouterr().err.startswith(f"error: n_timesteps: 1000 in the config '{short}' trains nothing")


def test_where_no_gradient_step_is_taken_is_sb3s_boundary(tmp_path):
    # learning_starts 16, rollouts of 8 steps, 4 gradient steps each: SB3 trains after a rollout
    # only once more than learning_starts timesteps are collected
    base = [*SAC, "--run-dir", str(tmp_path), "--checkpoint-freq", "0", "--hyperparams", "learning_starts=16"]
    with pytest.raises(T.ConfigError, match=r"--total-timesteps 16 trains nothing.*learning_starts=16"):
        T.main([*base, "--total-timesteps", "16"])
    with pytest.raises(T.ConfigError, match=r"--total-timesteps 9 trains nothing.*ends at 16 \(whole rollouts"):
        T.main([*base, "--total-timesteps", "9"])
    assert list(tmp_path.iterdir()) == []
    run, _ = train([*base, "--total-timesteps", "17", "--run-name", "a"])
    assert timesteps(run / "model.zip") == 24 and n_updates(run / "model.zip") == 4  # one rollout past 16
    # 10 asked, learning_starts 15: the run ends at 16 > 15, so it learns and is not refused
    run, _ = train([*base[:-1], "learning_starts=15", "--total-timesteps", "10", "--run-name", "b"])
    assert timesteps(run / "model.zip") == 16 and n_updates(run / "model.zip") == 4


def test_a_resume_that_would_learn_nothing_is_refused_and_changes_nothing(run, capsys):
    before = {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in run.rglob("*")}
    assert T.cli(["--resume", str(run), "--total-timesteps", "32"]) == 1
    err = capsys.readouterr().err
    assert "--total-timesteps 32 trains nothing" in err and "learning_starts=40" in err
    assert "learning_starts is fixed by the run's config.yaml" in err  # --hyperparams is not allowed with --resume
    assert {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in run.rglob("*")} == before


def test_ppo_is_not_refused_it_updates_after_its_first_rollout_however_short(tmp_path):
    argv = ["--algo", "ppo", "--n-envs", "1", "--vec-env", "dummy", "--total-timesteps", "5", "--eval-freq", "0"]
    argv += ["--hyperparams", "n_steps=16", "--hyperparams", "batch_size=16", "--checkpoint-freq", "0"]
    argv += ["--run-dir", str(tmp_path), *SMALL]
    run, out = train(argv)
    assert timesteps(run / "model.zip") == 16 and n_updates(run / "model.zip") > 0
    assert "total 16, not the 5 asked: SB3 trains in whole rollouts (n_steps=16 x 1 env = 16 timesteps)" in out


# ------------------------------------------------------------------------------ one replay buffer per run folder
def test_the_replay_buffer_is_one_file_listed_by_the_newest_save_only(tiny):
    run = tiny[0]
    ckpts = sorted((run / "checkpoints").glob("model_*_steps.zip"), key=timesteps)
    assert [timesteps(p) for p in ckpts] == [56, 104]  # first rollout end past 50, and the last save
    assert not list(run.rglob("*replay_buffer*_steps.pkl"))  # no buffer in checkpoints/
    assert [p.name for p in run.rglob("*.pkl") if "replay" in p.name] == ["replay_buffer.pkl"]
    assert manifest(run / "model.zip")["files"]["replay_buffer"]["name"] == "replay_buffer.pkl"
    assert manifest(ckpts[1])["files"]["replay_buffer"]["name"] == "../replay_buffer.pkl"
    assert "replay_buffer" not in manifest(ckpts[0])["files"]  # its buffer was overwritten by the newer save
    for save in (run / "model.zip", *ckpts):
        assert L.save_problem(save) is None, save


def test_the_last_save_lists_the_checkpoints_buffer_instead_of_copying_it(run):
    buffer = run / "replay_buffer.pkl"
    inode = buffer.stat().st_ino
    (run / "model.json").unlink()
    L.copy_save(run / "checkpoints" / "model_104_steps.zip", run / "model.zip")  # what the last save does
    assert buffer.stat().st_ino == inode and L.save_problem(run / "model.zip") is None  # not rewritten (150 MB)


def test_after_a_resume_the_new_save_takes_the_buffer_over(run):
    train(["--resume", str(run), "--total-timesteps", "120", "--checkpoint-freq", "0", "--no-progress"])
    newest = run / "checkpoints" / "model_120_steps.zip"
    assert manifest(newest)["files"]["replay_buffer"]["name"] == "../replay_buffer.pkl"
    assert manifest(newest)["transitions"] == 120
    assert "replay_buffer" not in manifest(run / "checkpoints" / "model_104_steps.zip")["files"]
    assert L.save_problem(run / "checkpoints" / "model_104_steps.zip") is None  # still a save: model + statistics
    model = T.load_model("sac", run / "model.zip")
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert model.replay_buffer.size() == model.num_timesteps == 120


# ------------------------------------------------------------------------------ how big the run folder gets
def test_the_replay_buffer_estimate_is_the_size_of_the_file_sb3_writes(tiny, tmp_path):
    # the estimate is taken on a fresh model, before any transition; the file is the trained run's
    cfg = RF.resume_config(T.parse_args(["--resume", str(tiny[0])]))[0]
    model, env, eval_env = M.new_model(cfg, tmp_path)
    try:
        estimate, model_estimate = T.replay_buffer_file_bytes(model), T.model_file_bytes(model)
    finally:
        M.close_envs(env, eval_env)
    actual = (tiny[0] / "replay_buffer.pkl").stat().st_size
    assert abs(estimate - actual) <= 0.001 * actual, (estimate, actual)  # stated tolerance: 0.1 %
    trained = (tiny[0] / "model.zip").stat().st_size  # with Adam's moments, which the fresh model lacks
    assert abs(model_estimate - trained) <= 0.02 * trained, (model_estimate, trained)
    ppo = PPO("MlpPolicy", gym.make("DualArmCarry-v0"), n_steps=16, batch_size=16)
    assert T.replay_buffer_file_bytes(ppo) is None  # no replay buffer: nothing to estimate


def test_the_run_folder_forecast_matches_its_size_at_the_end(tiny):
    run, out = tiny
    forecast = re.search(r"Run folder: about (\S+ \S+) when done: replay_buffer.pkl (\S+ \S+) \((.*)\)", out)
    final = re.search(r"Run folder size: (\S+ \S+) \(", out)
    assert forecast and final, out
    assert "all buffer_size=300 rows from the first save on; this run fills 104" in forecast.group(3)
    assert "3 model saves" in out  # checkpoints at 56 and 104, and model.zip
    actual = sum(p.stat().st_size for p in run.rglob("*") if p.is_file())
    assert size(final.group(1)) == pytest.approx(actual, rel=0.005)  # printed to 3 digits
    assert size(forecast.group(1)) == pytest.approx(actual, rel=0.05)
    assert size(forecast.group(2)) == pytest.approx((run / "replay_buffer.pkl").stat().st_size, rel=0.005)


# ------------------------------------------------------------------------------ --help
def test_help_is_for_users(capsys):
    assert T.cli(["--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: dualarm-train") and "dualarm-train --algo sac --config sac_lowpass" in text
    for dev in ("``", ":func:", ":class:", ":mod:", ":data:", "lines for now", "Developer"):
        assert dev not in text, dev
    assert "replay_buffer.pkl" in text and "learning_starts" in text
