"""Camera images in the observation: CameraObservation against Gymnasium's AddRenderObservation
(MuJoCo's renderer through Gymnasium's own wrapper), its spaces by Gymnasium's env checker."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import AddRenderObservation

import dualarm_env  # noqa: F401
from dualarm_env.exceptions import InvalidInput
from dualarm_env.views.pixels import CameraObservation


def test_images_are_gymnasiums_render_of_the_same_state():
    mine = CameraObservation(gym.make("DualArmCarry-v0"), cameras=("overview", "front"), width=64, height=48)
    ref = {
        cam: AddRenderObservation(
            gym.make("DualArmCarry-v0", render_mode="rgb_array", width=64, height=48, camera_name=cam),
            render_only=False,
        )
        for cam in ("overview", "front")
    }
    rng = np.random.default_rng(3)
    obs = mine.reset(seed=5)[0]
    refs = {cam: env.reset(seed=5)[0] for cam, env in ref.items()}
    first = obs["front"].copy()
    for t in range(15):
        for cam in ref:
            assert obs[cam].shape == (48, 64, 3) and obs[cam].dtype == np.uint8
            assert np.array_equal(obs[cam], refs[cam]["pixels"]), (cam, t)
            assert np.array_equal(obs["state"], refs[cam]["state"])
        action = rng.uniform(-1, 1, 6)
        obs = mine.step(action)[0]
        refs = {cam: env.step(action)[0] for cam, env in ref.items()}
    assert not np.array_equal(first, obs["front"])  # the arms moved: the picture did too
    assert not np.array_equal(obs["front"], obs["overview"])
    for env in (mine, *ref.values()):
        env.close()


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_passes_gymnasiums_env_checker():
    env = CameraObservation(gym.make("DualArmCarry-v0"), cameras=("front",), width=32, height=32)
    check_env(env, skip_render_check=True)
    assert env.observation_space.contains(env.reset(seed=0)[0])
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(cameras=("side",)), "expected one or more distinct names of"),
        (dict(cameras=()), "expected one or more distinct names of"),
        (dict(cameras=("front", "front")), "expected one or more distinct names of"),
        (dict(width=8), "width=8: expected an integer from 16 to 1024"),
        (dict(height=84.5), "height=84.5: expected an integer from 16 to 1024"),
    ],
)
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(InvalidInput, match=message):
        CameraObservation(gym.make("DualArmCarry-v0"), **kwargs)
