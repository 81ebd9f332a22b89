"""dualarm_env.learned: loading trained policies without the trainer, and never on raw observations by accident.

One tiny SAC (16x16, 60 seeded steps with VecNormalize) is trained once and laid out on disk the
ways the loader knows: rl-baselines3-zoo's run folder (``<run>/<env_id>.zip``,
``<run>/<env_id>/{vecnormalize.pkl, config.yml}``, checkpoints ``rl_model_<N>_steps.zip`` +
``rl_model_vecnormalize_<N>_steps.pkl``) and dualarm-train's (``model.zip``, ``vecnormalize.pkl``,
``config.yaml``, ``checkpoints/``).
"""

import re
import shutil
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_env import learned as L  # noqa: E402
from dualarm_env.exceptions import ConfigError, ModelLoadError  # noqa: E402

ENV_ID = "DualArmCarry-v0"
STEPS = 60


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(model, its VecNormalize, a folder with the files saved once) -- a seeded 60-step SAC run."""
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID, max_episode_steps=50)]), norm_reward=False)
    venv.seed(0)
    model = SAC(
        "MlpPolicy",
        venv,
        policy_kwargs={"net_arch": [16, 16]},
        buffer_size=STEPS,
        learning_starts=30,
        batch_size=16,
        seed=0,
    )
    model.learn(STEPS)
    src = tmp_path_factory.mktemp("tiny")
    model.save(src / "model.zip")
    venv.save(str(src / "vecnormalize.pkl"))
    venv.close()
    return model, VecNormalize.load(str(src / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(ENV_ID)])), src


def zoo_run(tiny, parent: Path, normalize=True) -> Path:
    """rl-baselines3-zoo's layout, config.yml written the way zoo writes it (yaml.dump of an OrderedDict)."""
    _, _, src = tiny
    run = parent / "sac" / f"{ENV_ID}_1"
    params = run / ENV_ID
    params.mkdir(parents=True)
    shutil.copy(src / "model.zip", run / f"{ENV_ID}.zip")
    shutil.copy(src / "model.zip", run / f"rl_model_{STEPS}_steps.zip")
    if normalize:
        shutil.copy(src / "vecnormalize.pkl", params / "vecnormalize.pkl")
        shutil.copy(src / "vecnormalize.pkl", run / f"rl_model_vecnormalize_{STEPS}_steps.pkl")
    hyper = OrderedDict(
        [
            ("batch_size", 16),
            ("learning_starts", 30),
            ("n_timesteps", STEPS),
            ("normalize", normalize),
            ("policy", "MlpPolicy"),
            ("policy_kwargs", "dict(net_arch=[16, 16])"),
        ]
    )
    (params / "config.yml").write_text(yaml.dump(hyper))
    (params / "args.yml").write_text(yaml.dump(OrderedDict([("algo", "sac"), ("env", ENV_ID)])))
    return run


def train_run(tiny, parent: Path, normalize=True) -> Path:
    """dualarm-train's layout: model.zip, vecnormalize.pkl, config.yaml, checkpoints/."""
    _, _, src = tiny
    run = parent / "run"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(src / "model.zip", run / "model.zip")
    shutil.copy(src / "model.zip", run / "checkpoints" / f"model_{STEPS}_steps.zip")
    shutil.copy(src / "vecnormalize.pkl", run / "vecnormalize.pkl")
    shutil.copy(src / "vecnormalize.pkl", run / "checkpoints" / f"model_vecnormalize_{STEPS}_steps.pkl")
    norm = {"norm_obs": True, "norm_reward": False, "gamma": 0.99} if normalize else False
    (run / "config.yaml").write_text(
        yaml.safe_dump({"algo": "sac", "env_id": ENV_ID, "normalize": norm, "env_kwargs": {}, "max_episode_steps": 50})
    )
    return run


def an_obs(seed=3):
    import gymnasium as gym

    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    env.close()
    return obs


# ------------------------------------------------------------------------------ imports
def test_importing_learned_imports_neither_the_trainer_nor_sb3():
    code = (
        "import sys, dualarm_env.learned as L; assert L.shipped_policies(); "
        "bad = [m for m in sys.modules if m == 'dualarm_env.learning.train' "
        "or m.startswith(('stable_baselines3', 'torch'))]; "
        "assert not bad, bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


# ------------------------------------------------------------------------------ rl-baselines3-zoo layout
def test_zoo_run_folder_loads_with_its_statistics(tiny, tmp_path):
    model, vn, _ = tiny
    run = zoo_run(tiny, tmp_path)
    pol = L.load_policy(run)
    assert pol.path == run / f"{ENV_ID}.zip"
    assert pol.stats_path == run / ENV_ID / "vecnormalize.pkl"
    assert pol.config_path == run / ENV_ID / "config.yml" and pol.config["normalize"] is True
    assert type(pol.model).__name__ == "SAC"  # from the zip: zoo's config.yml names no algorithm
    assert pol.obs_rms.training is False and pol.obs_rms.norm_reward is False
    obs = an_obs()
    normalized = vn.normalize_obs(obs)
    assert not np.allclose(normalized, obs)  # the statistics matter for this observation
    action, _ = pol.predict(obs)
    np.testing.assert_array_equal(action, model.predict(normalized, deterministic=True)[0])
    assert not np.allclose(action, model.predict(obs, deterministic=True)[0])  # raw observations act differently
    # the zip itself, and a checkpoint with its own statistics file
    assert L.load_policy(run / f"{ENV_ID}.zip").stats_path == run / ENV_ID / "vecnormalize.pkl"
    ckpt = L.load_policy(run / f"rl_model_{STEPS}_steps.zip")
    assert ckpt.stats_path == run / f"rl_model_vecnormalize_{STEPS}_steps.pkl"


def test_zoo_run_without_its_statistics_raises_naming_every_path(tiny, tmp_path):
    run = zoo_run(tiny, tmp_path)
    (run / ENV_ID / "vecnormalize.pkl").unlink()
    with pytest.raises(ModelLoadError, match="normalised observations") as e:
        L.load_policy(run)
    assert str(run / "vecnormalize.pkl") in str(e.value) and str(run / ENV_ID / "vecnormalize.pkl") in str(e.value)
    (run / f"rl_model_vecnormalize_{STEPS}_steps.pkl").unlink()
    with pytest.raises(ModelLoadError, match=re.escape(f"rl_model_vecnormalize_{STEPS}_steps.pkl")):
        L.load_policy(run / f"rl_model_{STEPS}_steps.zip")


def test_zoo_run_that_did_not_normalise_loads_raw(tiny, tmp_path, recwarn):
    pol = L.load_policy(zoo_run(tiny, tmp_path, normalize=False))
    assert pol.obs_rms is None and pol.stats_path is None
    assert not [w for w in recwarn if "RAW" in str(w.message)]


def test_zoo_config_is_read_as_data_never_run(tmp_path):
    p = tmp_path / "config.yml"
    p.write_text(yaml.dump(OrderedDict([("normalize", "dict(norm_obs=False, norm_reward=True)"), ("gamma", 0.98)])))
    assert L.read_zoo_config(p) == {"normalize": "dict(norm_obs=False, norm_reward=True)", "gamma": 0.98}
    p.write_text('!!python/object/apply:os.system ["echo unsafe"]\n')
    with pytest.raises(ConfigError, match="not valid YAML"):
        L.read_zoo_config(p)


@pytest.mark.parametrize(
    "value, normalized",
    [
        (True, True),
        (False, False),
        (None, False),
        ({"norm_obs": False}, False),
        ({"norm_reward": True}, True),
        ("dict(norm_obs=False, norm_reward=True)", False),
        ("{'norm_obs': True, 'norm_reward': False}", True),
        ("not python (", True),  # unreadable: assume normalised, the safe side
    ],
)
def test_normalize_entries_ours_and_zoos(value, normalized):
    assert L.normalizes_observations({"normalize": value}) is normalized


# ------------------------------------------------------------------------------ dualarm-train layout
def test_train_run_deleted_statistics_raise(tiny, tmp_path):
    run = train_run(tiny, tmp_path)
    assert L.load_policy(run).stats_path == run / "vecnormalize.pkl"
    (run / "vecnormalize.pkl").unlink()
    with pytest.raises(ModelLoadError, match=re.escape(str(run / "vecnormalize.pkl"))) as e:
        L.load_policy(run)
    assert str(run / "config.yaml") in str(e.value)
    # a checkpoint: its own statistics file, the config one folder up
    ckpt = run / "checkpoints" / f"model_{STEPS}_steps.zip"
    assert L.load_policy(ckpt).stats_path == run / "checkpoints" / f"model_vecnormalize_{STEPS}_steps.pkl"
    (run / "checkpoints" / f"model_vecnormalize_{STEPS}_steps.pkl").unlink()
    with pytest.raises(ModelLoadError, match=f"model_vecnormalize_{STEPS}_steps.pkl"):
        L.load_policy(ckpt)


def test_train_run_without_normalisation_needs_no_statistics(tiny, tmp_path, recwarn):
    run = train_run(tiny, tmp_path, normalize=False)
    (run / "vecnormalize.pkl").unlink()
    pol = L.load_policy(run)
    assert pol.obs_rms is None and pol.config["algo"] == "sac" and pol.config_path == run / "config.yaml"
    assert not [w for w in recwarn if "RAW" in str(w.message)]


def test_a_bare_zip_warns_that_it_runs_on_raw_observations(tiny, tmp_path):
    _, _, src = tiny
    z = tmp_path / "alone.zip"
    shutil.copy(src / "model.zip", z)
    with pytest.warns(UserWarning, match="RAW observations") as w:
        pol = L.load_policy(z)
    assert pol.obs_rms is None and str(tmp_path / "vecnormalize.pkl") in str(w[0].message)


def test_load_policy_with_an_env_wraps_it_with_the_statistics(tiny, tmp_path):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecNormalize

    pol = L.load_policy(train_run(tiny, tmp_path), env=gym.make(ENV_ID, max_episode_steps=50))
    assert isinstance(pol.env, VecNormalize) and pol.env.training is False and pol.env.norm_reward is False
    obs = pol.env.reset()
    assert obs.shape == (1, 58)


def test_unknown_names_and_missing_files_are_named(tmp_path):
    with pytest.raises(
        ModelLoadError, match=rf"'nope' is neither .* shipped policies: {re.escape(str(sorted(L.shipped_policies())))}"
    ):
        L.load_policy("nope")
    with pytest.raises(ModelLoadError, match="does not exist"):
        L.load_policy(tmp_path / "missing.zip")
    (tmp_path / "empty_run").mkdir()
    with pytest.raises(ModelLoadError, match=r"no model in folder .*model\.zip"):
        L.load_policy(tmp_path / "empty_run")
