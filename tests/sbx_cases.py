"""The SBX backend's cases that import JAX, run by tests/test_sbx.py in a child pytest (not collected
here: the file name does not match test_*.py), so the main test process never starts JAX's threads
before the tests that fork (SubprocVecEnv, Ray, the signal tests)."""

import os

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("sbx")

from dualarm_env.train_config import parse_args, resolve_config  # noqa: E402
from dualarm_env.train_schema import build_hyperparams  # noqa: E402

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import sbx_backend as B  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.exceptions import ConfigError  # noqa: E402

TINY = ["--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=32",
        "--hyperparams", "policy_kwargs.net_arch=[32, 32]", "--hyperparams", "max_episode_steps=50"]  # fmt: skip


def test_xla_runs_one_thread_unless_the_user_said_otherwise(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    B.sbx_sac()
    assert os.environ["XLA_FLAGS"] == B.XLA_ONE_THREAD
    monkeypatch.setenv("XLA_FLAGS", "--mine")
    B.sbx_sac()
    assert os.environ["XLA_FLAGS"] == "--mine"


def test_a_sac_config_is_an_sbx_config_with_flax_activations():
    import flax.linen as nn

    cfg = resolve_config(parse_args(["--algo", "sbx_sac", "--config", "sac_lowpass"]), "x")
    sac = resolve_config(parse_args(["--algo", "sac", "--config", "sac_lowpass"]), "x")
    assert cfg["hyperparams"] == sac["hyperparams"] and cfg["env_kwargs"] == sac["env_kwargs"]
    kw = build_hyperparams("sbx_sac", cfg["hyperparams"])
    assert kw["policy_kwargs"]["activation_fn"] is nn.relu and kw["policy_kwargs"]["net_arch"] == [256, 256]
    assert cfg["hyperparams"]["policy_kwargs"]["activation_fn"] == "relu"  # the validated config is not mutated


def test_every_activation_name_is_the_same_function_in_flax_as_in_torch():
    import torch
    from dualarm_env.train_schema import ACTIVATIONS

    x = np.linspace(-4, 4, 201, dtype=np.float32)
    for name, cls in ACTIVATIONS.items():
        ours = np.asarray(B.flax_activation(name)(x))
        assert np.allclose(ours, cls()(torch.from_numpy(x)).numpy(), atol=1e-6), name


@pytest.mark.parametrize(
    "extra, pattern",
    [
        (["--hyperparams", "noise_type=pink"], r"noise_type: pink is for SB3's sac, caps and td3, not sbx_sac"),
        (["--hyperparams", "policy_kwargs.optimizer_class=adamw"], r"optimizer_class names a torch optimizer"),
        (["--hyperparams", "caps_temporal=1"], r"unknown key\(s\) \['caps_temporal'\] for sbx_sac"),
    ],
)
def test_what_sbx_cannot_take_is_refused_by_name(tmp_path, extra, pattern):
    argv = ["--algo", "sbx_sac", "--config", "sac_lowpass", "--run-dir", str(tmp_path), "--no-progress", *extra]
    with pytest.raises(ConfigError, match=pattern):
        T.main([*argv, "--total-timesteps", "10"])
    assert not any(tmp_path.iterdir())  # refused before a run folder was made


def test_an_sbx_run_trains_resumes_and_loads_for_evaluation(tmp_path):
    from sbx import SAC as SBXSAC

    run = T.main(
        ["--algo", "sbx_sac", "--config", "sac_lowpass", "--seed", "1", "--total-timesteps", "300",
         "--run-dir", str(tmp_path), "--run-name", "t", "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "0",
         *TINY]
    )  # fmt: skip
    loaded = L.load_policy(run)
    model = loaded.model
    assert (
        type(model) is SBXSAC and loaded.config["algo"] == "sbx_sac" and L.algo_from_zip(run / "model.zip") == "sbx_sac"
    )
    assert model.num_timesteps == 304 and loaded.stats_path == run / "vecnormalize.pkl"  # whole train_freq chunks (8)
    env = gym.make("DualArmCarry-v0", **loaded.config["env_kwargs"])
    obs, _ = env.reset(seed=0)
    action, _ = loaded.predict(obs)
    expected, _ = model.predict(loaded.obs_rms.normalize_obs(obs), deterministic=True)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1) and np.array_equal(action, expected)
    env.close()
    T.main(["--resume", str(run), "--total-timesteps", "450", "--no-progress"])
    resumed = L.load_policy(run).model
    assert resumed.num_timesteps == 456 and type(resumed) is SBXSAC
    resumed.load_replay_buffer(run / "replay_buffer.pkl")
    assert resumed.replay_buffer.pos == 456  # the buffer went on from the save, not from empty
    assert not np.array_equal(resumed.predict(loaded.obs_rms.normalize_obs(obs), deterministic=True)[0], expected)
