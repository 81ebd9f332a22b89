"""Refactors keep behaviour: seeded rollouts of every action mode match the recorded ones bitwise.

The recording (``tests/data/golden_rollouts.npz``, made by ``tests/golden_rollouts.py``) is of
the code before the packaging refactor; bitwise equality holds for the same MuJoCo, numpy and
numba builds on the same CPU, which is how CI runs.
"""

import numpy as np
import pytest
from golden_rollouts import CASES, GOLDEN, rollout


@pytest.mark.parametrize("name", list(CASES))
def test_rollout_is_bitwise_identical_to_the_recording(name):
    golden = np.load(GOLDEN)
    got = rollout(CASES[name])
    for key, value in got.items():
        want = golden[f"{name}/{key}"]
        assert value.shape == want.shape, f"{name}/{key}: shape {value.shape} != {want.shape}"
        assert np.array_equal(value, want), (
            f"{name}/{key}: max abs difference {np.max(np.abs(value.astype(float) - want)):.3g}"
        )
