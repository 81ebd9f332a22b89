"""dualarm_env.metrics: the tests that mutation testing (tools/mutation.py) found missing.

Each test names the mutant it kills; tests/test_metrics.py holds the measures to closed forms.
"""

import numpy as np
import pytest
from dualarm_env.metrics import log_dimensionless_jerk, mean_squared_action_change, rms_joint_jerk

from dualarm_env.exceptions import InvalidInput


def test_the_minimum_number_of_samples_is_enough():
    # `a.shape[0] < min_len` -> `<=` refused exactly min_len samples: 4 for a jerk, 2 for a change
    dt = 0.1
    k = np.arange(4.0)
    q = (k**3)[:, None]  # one third difference: 6, so the jerk is 6 / dt^3
    assert rms_joint_jerk(q, dt) == pytest.approx(6 / dt**3)
    pos = np.column_stack([k**3, 0 * k, 0 * k])
    # v_peak = 19 / dt (the last step), D = 3 dt, integral = (6 / dt^3)^2 dt: LDLJ = -ln(27 * 36 / 361)
    assert log_dimensionless_jerk(pos, dt) == pytest.approx(-np.log(27 * 36 / 361))
    assert mean_squared_action_change([[0.0, 1.0], [1.0, 3.0]]) == pytest.approx(5.0)
    with pytest.raises(InvalidInput, match="needs at least 4 samples"):
        rms_joint_jerk(q[:3], dt)


@pytest.mark.parametrize("dt", [True, np.bool_(True), np.array([0.02]), np.array([[0.02]])], ids=repr)
def test_dt_must_be_a_number_not_a_bool_or_an_array(dt):
    # `and` -> `or`, `np.ndim(dt)` -> `np.ndim(None)`, `if ok` -> `if ok or True` let True (1 s)
    # or a one-element array through as a period
    with pytest.raises(InvalidInput, match=r"dt must be a finite scalar > 0 \[s\]"):
        rms_joint_jerk(np.zeros((10, 2)), dt)


@pytest.mark.parametrize("dt", [0.02, np.float64(0.02), np.array(0.02), 1], ids=repr)
def test_dt_accepts_scalars_of_any_numeric_type(dt):
    q = np.arange(10.0)[:, None] ** 3
    assert rms_joint_jerk(q, dt) == pytest.approx(6 / float(dt) ** 3)
