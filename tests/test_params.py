"""One configuration path: presets by name or path, YAML 1.2 numbers, one precedence, frozen
parameters, frame_skip and the horizon taken from their one source."""

import dataclasses
import os

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.layout import OBS
from dualarm_env.params import PARAM_NAMES, EnvParams

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env import config as C
from dualarm_env.exceptions import ConfigError, InvalidInput


def test_shipped_presets_resolve_by_name_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing named configs/ here
    assert C.available("env") == ["default", "free", "hard", "heavy", "realistic"]
    assert C.resolve("hard", "env") == C.CONFIG_DIR / "env" / "hard.yaml"
    assert C.resolve("sac", "train") == C.CONFIG_DIR / "sac.yaml"
    env = DualArmCarryEnv(config="hard")
    assert env.params.task == "hard" and env.params.object_mass_range == (0.2, 0.8)
    with pytest.raises(
        ConfigError, match=r"'hrad'.*shipped env configs: \['default', 'free', 'hard', 'heavy', 'realistic'\]"
    ):
        DualArmCarryEnv(config="hrad")


def test_a_relative_path_is_read_against_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "mine.yaml").write_text("task: hard\n")
    monkeypatch.chdir(tmp_path)
    assert DualArmCarryEnv(config="mine.yaml").params.task == "hard"
    # a local file named like a shipped preset wins: the user's path is what they meant
    (tmp_path / "free").write_text("action_mode: object\n")
    assert DualArmCarryEnv(config="free").params.action_mode == "object"


def test_yaml_1_2_numbers_in_an_env_preset(tmp_path):
    """PyYAML alone reads 2e-8 as a string; every file goes through the one loader."""
    path = tmp_path / "p.yaml"
    path.write_text("joint_jerk_weight: 2e-8\nclosure_gain: 1E1\n")
    p = DualArmCarryEnv(config=str(path)).params
    assert p.joint_jerk_weight == 2e-8 and isinstance(p.joint_jerk_weight, float)
    assert p.closure_gain == 10.0
    assert C.parse_yaml("[3e-4, 1e5, .5, 7]", "x") == [3e-4, 1e5, 0.5, 7]


def test_precedence_defaults_then_preset_then_explicit():
    env = gym.make("DualArmCarry-v0", config="free", action_mode="object")
    assert env.unwrapped.action_mode == "object"  # explicit beats the preset
    assert env.action_space.shape == (6,)
    assert DualArmCarryEnv(config="free").action_mode == "free"  # the preset beats the default
    hard = DualArmCarryEnv(config="hard", com_offset_range=0.01).params
    assert (hard.task, hard.com_offset_range) == ("hard", 0.01)


def test_bad_preset_values_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("closure_gain: -1\n")
    with pytest.raises(InvalidInput, match=r"closure_gain=-1.*bad\.yaml"):
        DualArmCarryEnv(config=str(path))
    path.write_text("closure_gain: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*not valid YAML"):
        DualArmCarryEnv(config=str(path))
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a mapping"):
        DualArmCarryEnv(config=str(path))


def test_unknown_argument_lists_the_allowed_ones():
    with pytest.raises(InvalidInput, match=r"\['pos_wieght'\].*closure_gain"):
        DualArmCarryEnv(pos_wieght=3)


def test_parameters_are_frozen_and_every_attribute_reads_them():
    env = DualArmCarryEnv(closure_gain=4.0, success_rot_tol_deg=3.0)
    for name in PARAM_NAMES:
        if name != "max_episode_steps":
            assert getattr(env, name) == getattr(env.params, name)
    for name, value in (("closure_gain", 5.0), ("success_rot_tol_deg", 9.0), ("frame_skip", 10)):
        with pytest.raises(AttributeError, match=f"{name} is fixed at construction"):
            setattr(env, name, value)
    with pytest.raises(dataclasses.FrozenInstanceError):
        env.params.closure_gain = 5.0  # type: ignore[misc]
    assert env.closure_gain == 4.0 and env.params == EnvParams(closure_gain=4.0, success_rot_tol_deg=3.0)
    clone = DualArmCarryEnv(**{**dataclasses.asdict(env.params), "closure_gain": 5.0})
    assert clone.closure_gain == 5.0 and clone.success_rot_tol_deg == 3.0


def test_numpy_integers_are_accepted_and_bools_refused():
    assert DualArmCarryEnv(frame_skip=np.int64(10)).frame_skip == 10
    with pytest.raises(InvalidInput, match="frame_skip=True"):
        DualArmCarryEnv(frame_skip=True)


@pytest.mark.parametrize("frame_skip", [10, 20, 25])
def test_frame_skip_sets_dt_and_render_fps(frame_skip):
    env = gym.make("DualArmCarry-v0", frame_skip=frame_skip)
    u = env.unwrapped
    assert u.dt == pytest.approx(frame_skip * 1e-3)
    assert u.metadata["render_fps"] == round(1000 / frame_skip)
    env.reset(seed=0)
    _, _, _, trunc, info = env.step(np.zeros(6))
    assert not trunc and info["physics_error"] is None


def _elapsed_after(env, n):
    env.reset(seed=0)
    values = []
    for _ in range(n):
        obs, *_ = env.step(np.zeros(env.action_space.shape))
        values.append(float(obs[OBS["elapsed"]][0]))
    return values


def test_gym_make_max_episode_steps_is_the_horizon_of_the_elapsed_observation():
    env = gym.make("DualArmCarry-v0", max_episode_steps=500, terminate_on_success=False)
    assert env.unwrapped.max_episode_steps == 500
    e = _elapsed_after(env, 500)
    assert e[249] == pytest.approx(250 / 500) and e[499] == 1.0 and e[498] < 1.0
    default = gym.make("DualArmCarry-v0")
    assert default.unwrapped.max_episode_steps == 250
    assert DualArmCarryEnv().max_episode_steps == 250  # a raw env: the registered default
    assert DualArmCarryEnv(max_episode_steps=40).max_episode_steps == 40


def test_a_conflicting_horizon_is_an_error():
    spec = dataclasses.replace(gym.spec("DualArmCarry-v0"), kwargs={"max_episode_steps": 300})
    with pytest.raises(InvalidInput, match="max_episode_steps=300.*TimeLimit's 500"):
        gym.make(spec, max_episode_steps=500)
    assert gym.make(spec, max_episode_steps=300).unwrapped.max_episode_steps == 300


def test_horizon_survives_vector_envs_and_pickling():
    import pickle

    venv = gym.make_vec("DualArmCarry-v0", num_envs=2, vectorization_mode="sync", max_episode_steps=100)
    assert venv.get_attr("max_episode_steps") == (100, 100)
    venv.close()
    env = gym.make("DualArmCarry-v0", max_episode_steps=120).unwrapped
    assert pickle.loads(pickle.dumps(env)).max_episode_steps == 120


def test_config_dir_is_inside_the_package():
    assert C.CONFIG_DIR.parent.samefile(os.path.dirname(dualarm_env.__file__))
