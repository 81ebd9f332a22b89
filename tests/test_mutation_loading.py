"""Which algorithm ``load_policy`` loads, and which layer of env arguments the trainer keeps.

Written for the mutations of 2026-12-19 (``results/mutation.md``) that no other test caught:

* ``load_policy``'s documented order, the run's config.yaml, else ``algo=``, else the zip's
  policy class: an ``algo`` that disagrees with the config is overruled by it (and wins where
  no config names one);
* env arguments merged "later wins": the config file's ``env_kwargs`` < ``--env-config`` <
  ``--env-kwargs`` < ``--env-arg``, checked with one key per depth of overriding, so that every
  pair of layers is compared; an error blames the layer whose value is in force.

No training: the model is an untrained SB3 SAC, saved once (its weights are what is compared).
"""

import shutil

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import train_config as TC  # noqa: E402
from dualarm_env.exceptions import ConfigError, ModelLoadError  # noqa: E402

ENV_ID = "DualArmCarry-v0"


@pytest.fixture(scope="module")
def sac_zip(tmp_path_factory):
    """(an untrained seeded SAC, its saved zip)."""
    import gymnasium as gym
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", gym.make(ENV_ID), policy_kwargs={"net_arch": [8, 8]}, buffer_size=10, seed=0)
    path = tmp_path_factory.mktemp("sac") / "model.zip"
    model.save(path)
    return model, path


def _run(parent, sac_zip, algo):
    run = parent / "run"
    run.mkdir()
    shutil.copy(sac_zip[1], run / "model.zip")
    (run / "config.yaml").write_text(
        yaml.safe_dump({"algo": algo, "env_id": ENV_ID, "normalize": False, "env_kwargs": {}, "max_episode_steps": 50})
    )
    return run


def _same_actions(loaded, model):
    obs = np.random.default_rng(0).uniform(-1, 1, (4,) + model.observation_space.shape).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs, deterministic=True)[0])


def test_the_runs_config_overrules_a_disagreeing_algo_argument(sac_zip, tmp_path):
    from stable_baselines3 import SAC

    run = _run(tmp_path, sac_zip, "sac")
    for algo in ("td3", "ppo", None):
        loaded = L.load_policy(run, algo=algo)
        assert type(loaded.model) is SAC and loaded.config["algo"] == "sac", algo
        _same_actions(loaded, sac_zip[0])


def test_a_config_naming_another_algorithm_is_what_is_tried(sac_zip, tmp_path):
    """The config's algo is used even against the zip: loading the SAC zip as TD3 fails (naming
    td3), though the argument and the zip both say sac."""
    run = _run(tmp_path, sac_zip, "td3")
    with pytest.raises(ModelLoadError, match="cannot load td3 model"):
        L.load_policy(run, algo="sac")


def test_without_a_config_the_algo_argument_wins_over_the_zip(sac_zip, tmp_path):
    """A bare zip: ``algo=`` is tried (td3 on a SAC zip fails); without it the zip's policy class."""
    from stable_baselines3 import SAC

    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(sac_zip[1], bare / "model.zip")
    with pytest.warns(UserWarning, match="RAW observations"):
        loaded = L.load_policy(bare / "model.zip")
    assert type(loaded.model) is SAC and loaded.config_path is None
    _same_actions(loaded, sac_zip[0])
    with pytest.raises(ModelLoadError, match="cannot load td3 model"):
        L.load_policy(bare / "model.zip", algo="td3")


# ---------------------------------------------------------------------------------- env arguments


def _resolve(tmp_path, file_kw, preset, kwargs, args):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({ENV_ID: {"env_kwargs": file_kw}}))
    preset_path = tmp_path / "preset.yaml"
    preset_path.write_text(yaml.safe_dump(preset))
    argv = ["--algo", "sac", "--config", str(cfg), "--env-config", str(preset_path)]
    argv += ["--env-kwargs", yaml.safe_dump(kwargs, default_flow_style=True).strip()]
    for item in args:
        argv += ["--env-arg", item]
    return TC.resolve_config(TC.parse_args(argv), "cmd")


def test_every_later_env_argument_layer_overrides_every_earlier_one(tmp_path):
    """pos_weight is set by all four layers, rot_weight by the first three, drop_weight by the
    first two, collision_weight by the file only: each key keeps its last layer's value, and a
    repeated --env-arg keeps its last value."""
    file_kw = {"pos_weight": 1.0, "rot_weight": 1.0, "drop_weight": 1.0, "collision_weight": 1.0}
    preset = {"pos_weight": 2.0, "rot_weight": 2.0, "drop_weight": 2.0}
    kwargs = {"pos_weight": 3.0, "rot_weight": 3.0}
    cfg = _resolve(tmp_path, file_kw, preset, kwargs, ["pos_weight=5.0", "pos_weight=4.0"])
    expected = {"pos_weight": 4.0, "rot_weight": 3.0, "drop_weight": 2.0, "collision_weight": 1.0}
    assert cfg["env_kwargs"] == expected
    assert {k: cfg["env_kwargs_effective"][k] for k in expected} == expected
    # the defaults stay below every layer
    assert cfg["env_kwargs_effective"]["success_weight"] == 10.0


def test_an_env_arg_error_blames_the_layer_whose_value_is_in_force(tmp_path):
    """frame_skip set validly by the lower layers and to 0 by --env-arg: --env-arg is blamed;
    set to 0 by --env-kwargs and fixed by --env-arg: no error."""
    ok = {"frame_skip": 10}
    with pytest.raises(ConfigError, match=r"^--env-arg: .*frame_skip=0"):
        _resolve(tmp_path, ok, ok, ok, ["frame_skip=0"])
    cfg = _resolve(tmp_path, ok, ok, {"frame_skip": 0}, ["frame_skip=20"])
    assert cfg["env_kwargs"]["frame_skip"] == 20
    with pytest.raises(ConfigError, match=r"^--env-kwargs: .*frame_skip=0"):
        _resolve(tmp_path, {"frame_skip": 0}, ok, {"frame_skip": 0}, [])
