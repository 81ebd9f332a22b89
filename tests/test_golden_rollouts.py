"""Refactors keep behaviour: seeded rollouts of every action mode match the recordings.

Each recording in ``tests/data/golden_rollouts_mujoco-<version>.npz`` is compared bitwise when
the running stack is the one it was recorded on (``constraints.txt`` pins the stack CI runs, and
its recording is there), and to ``golden_rollouts.ATOL``/``RTOL`` otherwise (newer MuJoCo, numpy
or numba releases, another CPU); the end flags always match exactly. Same-stack determinism is
checked bitwise on any stack by rolling out twice.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from golden_rollouts import ATOL, CASES, RTOL, recorded_stack, recordings, rollout, stack

RECORDINGS = recordings()


@pytest.fixture(scope="module")
def rollouts():
    return {name: rollout(kwargs) for name, kwargs in CASES.items()}


def compare(name, got, golden, bitwise):
    for key, value in got.items():
        want = golden[f"{name}/{key}"]
        assert value.shape == want.shape, f"{name}/{key}: shape {value.shape} != {want.shape}"
        diff = np.max(np.abs(value.astype(float) - want), initial=0.0)
        if bitwise or key == "flags":
            assert np.array_equal(value, want), f"{name}/{key}: max abs difference {diff:.3g} (bitwise expected)"
        else:
            assert np.allclose(value, want, rtol=RTOL, atol=ATOL), f"{name}/{key}: max abs difference {diff:.3g}"


def test_the_pinned_stack_has_a_recording():
    pinned = re.search(r"^mujoco==(\S+)$", (Path(__file__).parents[1] / "constraints.txt").read_text(), re.M)
    assert pinned, "constraints.txt pins no mujoco release"
    assert any(recorded_stack(p, np.load(p)).get("mujoco") == pinned[1] for p in RECORDINGS), RECORDINGS


@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.stem.removeprefix("golden_rollouts_"))
@pytest.mark.parametrize("name", list(CASES))
def test_rollout_matches_the_recording(name, path, rollouts):
    golden = np.load(path)
    compare(name, rollouts[name], golden, bitwise=same_stack(recorded_stack(path, golden), stack()))


def same_stack(recorded, here):
    return all(here.get(k) == v for k, v in recorded.items())


def test_bitwise_only_on_the_recorded_stack():
    here = stack()
    assert same_stack(here, here) and same_stack({"mujoco": here["mujoco"]}, here)
    for key in here:
        assert not same_stack({**here, key: "other"}, here), key


@pytest.mark.parametrize("name", ["master", "free"])
def test_rollouts_are_bitwise_deterministic_on_one_stack(name, rollouts):
    again = rollout(CASES[name])
    for key, value in rollouts[name].items():
        assert np.array_equal(value, again[key]), f"{name}/{key} differs between two seeded rollouts"


def test_the_tolerance_catches_a_real_change(rollouts):
    # a change far below what a bug would do, far above the cross-release drift (2.2e-8 measured)
    golden = {f"master/{k}": v for k, v in rollouts["master"].items()}
    nudged = dict(rollouts["master"])
    nudged["obs"] = nudged["obs"].copy()
    nudged["obs"][60, 3] += 1e-4
    compare("master", rollouts["master"], golden, bitwise=True)
    with pytest.raises(AssertionError, match="master/obs"):
        compare("master", nudged, golden, bitwise=False)
