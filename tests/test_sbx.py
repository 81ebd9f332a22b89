"""dualarm_env.sbx_backend (``dualarm-train --algo sbx_sac``): SBX's SAC (JAX) as an optional trainer backend.

The run test goes through the real trainer, saves, resume and the policy loader; the rest checks
what the backend refuses and that SB3 users never import JAX. Seeded.
"""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import sbx_backend as B  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.exceptions import ConfigError  # noqa: E402
from dualarm_env.train_config import parse_args, resolve_config  # noqa: E402
from dualarm_env.train_schema import ALGOS, OFF_POLICY, SAC_FAMILY, build_hyperparams  # noqa: E402

TINY = ["--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=32",
        "--hyperparams", "policy_kwargs.net_arch=[32, 32]", "--hyperparams", "max_episode_steps=50"]  # fmt: skip


def test_the_trainer_lists_sbx_without_importing_jax():
    code = (
        "import sys; from dualarm_env import train_schema as S, learned as L; "
        "assert 'sbx_sac' in S.ALGOS and 'sbx_sac' in list(S.ALGOS) and 'sbx_sac' in L.ALGO_NAMES; "
        "S.load_config('sac_lowpass', 'sac'); "
        "assert 'jax' not in sys.modules and 'sbx' not in sys.modules, 'imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert "sbx_sac" in OFF_POLICY and "sbx_sac" in SAC_FAMILY and len(ALGOS) == len(list(ALGOS))


def test_a_missing_sbx_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "sbx", None)  # import sbx raises ImportError
    with pytest.raises(ConfigError, match=r"--algo sbx_sac needs the optional sbx-rl package.*dualarm-env\[sbx\]"):
        B.sbx_sac()
    with pytest.raises(ConfigError, match="sbx-rl"):
        L.algo_class("sbx_sac")


def test_xla_runs_one_thread_unless_the_user_said_otherwise(monkeypatch):
    pytest.importorskip("sbx")
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    B.sbx_sac()
    assert os.environ["XLA_FLAGS"] == B.XLA_ONE_THREAD
    monkeypatch.setenv("XLA_FLAGS", "--mine")
    B.sbx_sac()
    assert os.environ["XLA_FLAGS"] == "--mine"


def test_a_sac_config_is_an_sbx_config_with_flax_activations():
    pytest.importorskip("sbx")
    import flax.linen as nn

    cfg = resolve_config(parse_args(["--algo", "sbx_sac", "--config", "sac_lowpass"]), "x")
    sac = resolve_config(parse_args(["--algo", "sac", "--config", "sac_lowpass"]), "x")
    assert cfg["hyperparams"] == sac["hyperparams"] and cfg["env_kwargs"] == sac["env_kwargs"]
    kw = build_hyperparams("sbx_sac", cfg["hyperparams"])
    assert kw["policy_kwargs"]["activation_fn"] is nn.relu and kw["policy_kwargs"]["net_arch"] == [256, 256]
    assert cfg["hyperparams"]["policy_kwargs"]["activation_fn"] == "relu"  # the validated config is not mutated
    assert all(getattr(nn, v) is B.flax_activation(k) for k, v in B.FLAX_ACTIVATIONS.items())


@pytest.mark.parametrize(
    "extra, pattern",
    [
        (["--hyperparams", "noise_type=pink"], r"noise_type: pink is for SB3's sac, caps and td3, not sbx_sac"),
        (["--hyperparams", "policy_kwargs.optimizer_class=adamw"], r"optimizer_class names a torch optimizer"),
        (["--hyperparams", "caps_temporal=1"], r"unknown key\(s\) \['caps_temporal'\] for sbx_sac"),
    ],
)
def test_what_sbx_cannot_take_is_refused_by_name(tmp_path, extra, pattern):
    pytest.importorskip("sbx")
    argv = ["--algo", "sbx_sac", "--config", "sac_lowpass", "--run-dir", str(tmp_path), "--no-progress", *extra]
    with pytest.raises(ConfigError, match=pattern):
        T.main([*argv, "--total-timesteps", "10"])
    assert not any(tmp_path.iterdir())  # refused before a run folder was made


def test_an_sbx_run_trains_resumes_and_loads_for_evaluation(tmp_path):
    pytest.importorskip("sbx")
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
