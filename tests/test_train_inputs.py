"""dualarm-train's bad inputs point at their source: the config file and key, the flag, the run folder.

No training here: every case fails before any env is built (``build_envs`` is replaced by a
function that fails the test if called).
"""

import contextlib
import os
import shutil
import subprocess

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_env import train as T  # noqa: E402
from dualarm_env import train_config as TC  # noqa: E402
from dualarm_env.exceptions import ConfigError, OutputError  # noqa: E402
from dualarm_env.learning import models as M  # noqa: E402
from dualarm_env.learning import run_folder as RF  # noqa: E402

ENV = "DualArmCarry-v0"
TINY = ["--total-timesteps", "10", "--hyperparams", "learning_starts=0", "--no-progress"]  # a run that would learn


@pytest.fixture
def no_envs(monkeypatch):
    def build_envs(*a, **k):
        raise AssertionError("an env was built")

    monkeypatch.setattr(M, "build_envs", build_envs)


def cfg_file(tmp_path, entry, name="cfg.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump({ENV: entry}))
    return p


def resolve(argv):
    return TC.resolve_config(TC.parse_args(argv), "cmd")


# ------------------------------------------------------------------------------ config files: which file, which key
@pytest.mark.parametrize(
    "entry, key",
    [
        ({"vec_env": "ray"}, "vec_env='ray'"),
        ({"normalize": {"clip_obs": -1}}, "normalize.clip_obs=-1"),
        ({"policy": "BigPolicy"}, "policy='BigPolicy'"),
        ({"noise_type": "brown"}, "noise_type='brown'"),
        ({"gamma": 3}, "gamma=3"),
        ({"env_kwargs": {"action_mode": "sideways"}}, "action_mode='sideways'"),
        ({"env_kwargs": {"bogus": 1}}, r"unknown env argument\(s\) \['bogus'\]"),
        ({"env_kwargs": {"max_episode_steps": 80}, "max_episode_steps": 50}, "max_episode_steps=80 contradicts"),
    ],
)
def test_a_bad_value_in_a_config_file_names_the_file_and_the_key(tmp_path, entry, key):
    path = cfg_file(tmp_path, entry)
    with pytest.raises(ConfigError, match=key) as e:
        resolve(["--algo", "sac", "--config", str(path)])
    assert str(path) in str(e.value)


def test_a_bad_value_given_on_the_command_line_blames_the_flag_not_the_file(tmp_path):
    path = cfg_file(tmp_path, {"gamma": 0.9, "policy_kwargs": {"net_arch": [64, 64], "activation_fn": "relu"}})
    with pytest.raises(ConfigError) as e:
        resolve(["--algo", "sac", "--config", str(path), "--hyperparams", "gamma=3"])
    assert str(e.value).startswith("--hyperparams gamma: gamma=3 is invalid") and str(path) not in str(e.value)
    with pytest.raises(ConfigError, match=r"^--hyperparams policy_kwargs.net_arch \(merged into .*cfg.yaml"):
        resolve(["--algo", "sac", "--config", str(path), "--hyperparams", "policy_kwargs.net_arch=[-1]"])
    with pytest.raises(ConfigError, match="^--env-arg: .*action_mode='sideways'"):
        resolve(["--algo", "sac", "--config", str(path), "--env-arg", "action_mode=sideways"])
    with pytest.raises(ConfigError, match="^--env-kwargs: .*frame_skip=0"):
        resolve(["--algo", "sac", "--config", str(path), "--env-kwargs", "{frame_skip: 0}"])


def test_a_bad_value_in_an_env_preset_names_the_preset_file(tmp_path):
    preset = tmp_path / "preset.yaml"
    preset.write_text("task: hard\naction_mode: sideways\n")
    with pytest.raises(ConfigError, match=f"^--env-config '{preset}': .*action_mode='sideways' is invalid"):
        resolve(["--algo", "sac", "--env-config", str(preset)])
    preset.write_text("bogus: 1\n")
    with pytest.raises(ConfigError, match=rf"\['bogus'\] for {ENV} \(bogus by --env-config '{preset}'\)"):
        resolve(["--algo", "sac", "--env-config", str(preset)])


def run_config(tmp_path, **changes):
    """A run folder holding only a config.yaml (as dualarm-train writes it), with ``changes`` made by hand."""
    run = tmp_path / "run"
    run.mkdir()
    cfg = resolve(["--algo", "sac"])
    for key, value in changes.items():
        head, _, sub = key.partition(".")
        if sub:
            cfg[head][sub] = value
        else:
            cfg[key] = value
    RF.write_run_config(cfg, run)
    return run


@pytest.mark.parametrize(
    "changes, pattern",
    [
        ({"eval.freq": -1}, "eval.freq=-1 is invalid: expected an int >= 0"),
        ({"eval.episodes": "ten"}, "eval.episodes='ten' is invalid"),
        ({"seed": "abc"}, "seed='abc' is invalid: expected an int"),
        ({"checkpoint_freq": 1.5}, "checkpoint_freq=1.5 is invalid"),
        ({"hyperparams.gamma": 3}, "gamma=3 is invalid"),
        ({"vec_env": "ray"}, "vec_env='ray' is invalid"),
        ({"hyperparams": None}, "hyperparams=None is invalid: expected a dict"),
        ({"env_id": "Nope-v0"}, "env id 'Nope-v0' is not registered"),
        ({"algo": "dqn"}, "unknown algo 'dqn'"),
    ],
)
def test_a_hand_edited_run_config_names_the_file_and_the_key(tmp_path, no_envs, changes, pattern):
    run = run_config(tmp_path, **changes)
    with pytest.raises(ConfigError, match=pattern) as e:
        T.main(["--resume", str(run), "--no-progress"])
    assert str(run / "config.yaml") in str(e.value)


# ------------------------------------------------------------------------------ run folders that cannot be written
def test_a_run_dir_that_is_a_file_is_a_clear_error_before_any_env(tmp_path, no_envs, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for run_dir in (afile, afile / "runs"):
        with pytest.raises(OutputError, match=f"--run-dir '{run_dir}' is invalid: '{afile}' is a file, not a folder"):
            T.main(["--algo", "sac", "--run-dir", str(run_dir), *TINY])
    assert T.cli(["--algo", "sac", "--run-dir", str(afile), *TINY]) == 1
    assert capsys.readouterr().err.startswith(f"error: --run-dir '{afile}' is invalid")


@contextlib.contextmanager
def unwritable(folder):
    """``folder`` made unwritable for real: mode 0555, or for root (who ignores modes) immutable (chattr +i)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)
        return
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)]).returncode != 0:
        pytest.skip("running as root and chattr +i is not available: no folder can be made unwritable")
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_an_unwritable_run_dir_is_a_clear_error_before_any_env(tmp_path, no_envs):
    runs = tmp_path / "runs"
    runs.mkdir()
    with unwritable(runs):
        with pytest.raises(OutputError, match=f"--run-dir '{runs}' is not writable"):
            T.main(["--algo", "sac", "--run-dir", str(runs), *TINY])
    assert list(runs.iterdir()) == []


def test_resuming_an_unwritable_run_folder_is_a_clear_error_before_any_env(tmp_path, no_envs):
    run = run_config(tmp_path)
    with unwritable(run):
        with pytest.raises(OutputError, match=f"run folder '{run}' is not writable"):
            T.main(["--resume", str(run), "--no-progress"])
