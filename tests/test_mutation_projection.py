"""dualarm_env.projection: the tests that mutation testing (tools/mutation.py projection) found missing.

Each test says which mutants it kills. The values are closed forms of the documented behaviour:
singularities give an infinite condition number (without a division by zero), the damping and its
flag follow the singular-value filter's definition, and the rate bounds follow the joint limits.
"""

import dataclasses
import warnings

import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv

from dualarm_env import projection as P

SINGULAR = np.diag([2.0, 1.0, 0.5, 0.3, 0.2, 0.0])
WELL = np.diag([2.0, 1.0, 0.5, 0.3, 0.2, 0.1])  # sigma_min 0.1 > eps 0.02: no damping, cond 20


@pytest.fixture(scope="module")
def inputs():
    """One step's projection inputs of the env (master mode) after a reset."""
    env = DualArmCarryEnv()
    env.reset(seed=0)
    return env.projection_inputs(np.full(6, 0.3))


def test_condition_number_is_infinite_at_a_singularity_without_dividing_by_zero():
    # mutants of `S[-1] > 0` (`S[+1]`, `S[-2]`, `>= 0`, `or True`: 1/0) and of float("inf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a division by zero warns
        assert P.condition_number(SINGULAR) == np.inf
        J_pinv, cond, damped = P.damped_pinv_info(SINGULAR)
        assert cond == np.inf and damped
    assert P.condition_number(WELL) == pytest.approx(20.0)


def test_damped_pinv_info_of_a_well_conditioned_jacobian():
    # mutants: `smin > 0` -> `smin > 1` (cond inf below 1), `lam2 > 0` -> `>= 0` (always "damped")
    J_pinv, cond, damped = P.damped_pinv_info(WELL)
    assert cond == pytest.approx(20.0) and not damped
    np.testing.assert_allclose(J_pinv, np.diag(1 / np.diag(WELL)), rtol=1e-12)


def test_damped_pinv_uses_the_given_damping():
    # mutant: damped_pinv dropped lam_max. At sigma = 0.01 = eps / 2: lam^2 = (1 - 1/4) lam_max^2
    J = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.01])
    for lam_max in (0.05, 0.5):
        J_pinv, _ = P.damped_pinv(J, lam_max=lam_max)
        assert J_pinv[5, 5] == pytest.approx(0.01 / (0.01**2 + 0.75 * lam_max**2))


def test_feasible_scale_ignores_joints_the_feed_forward_does_not_move():
    # mutant `u_ff < -1e-12` -> `< +1e-12`: a zero entry then divides by zero and stops everything
    u_ff = np.array([0.5, 0.0, -0.25] + [0.0] * 9)
    lo, hi = -np.ones(12), np.ones(12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s, u = P.feasible_scale(u_ff, np.zeros(12), lo, hi)
    assert s == 1.0
    np.testing.assert_array_equal(u, u_ff)
    s, _ = P.feasible_scale(u_ff, np.zeros(12), lo, hi, s_max=3.0)
    assert s == 2.0  # joint 0 reaches its bound 1 at s = 2


def test_residual_scale_closed_forms():
    # mutants: `s = 1.0` -> 2.0 / None, the angular norm over [4:], `max_angular / ang` -> `*`
    assert P.residual_scale(np.zeros(6), 0.002, 0.02) == 1.0
    assert P.residual_scale(np.array([0.001, 0, 0, 0.01, 0, 0]), 0.002, 0.02) == 1.0  # within both
    assert P.residual_scale(np.array([0, 0, 0, 0.1, 0, 0]), 0.002, 0.02) == pytest.approx(0.2)
    assert P.residual_scale(np.array([0.004, 0, 0, 0, 0, 0.05]), 0.002, 0.02) == pytest.approx(0.4)
    assert P.residual_scale(np.array([0.004, 0, 0, 0, 0, 0.01]), 0.002, 0.02) == pytest.approx(0.5)


def test_free_mode_reports_no_damping_and_respects_the_upper_joint_limit(inputs):
    # mutants: free mode's `False` -> `True`; `hi = clip(.., -v, v)` -> `clip(.., +v, v)`; the
    # command's upper clip dropped. 1 mm below joint 2's upper limit the rate is 1 mm / dt.
    q_ref = inputs.q_ref.copy()
    q_ref[2] = inputs.q_hi[2] - 0.001
    inp = dataclasses.replace(inputs, mode="free", action=np.ones(12), q_ref=q_ref)
    qd, scale, _, _, damped = P.joint_rates(inp)
    assert (scale, damped) == (1.0, False)
    assert qd[2] == pytest.approx(0.001 / inputs.dt)
    assert np.all(qd <= inputs.max_joint_speed)


def test_projected_mode_reports_no_damping_even_at_a_slave_singularity(inputs):
    # mutant `damped = False` -> True in projected mode: it uses no pseudo-inverse
    inp = dataclasses.replace(
        inputs, mode="projected", action=np.full(12, 0.2), J_r=inputs.J_r @ np.diag([1] * 5 + [0])
    )
    assert P.damped_pinv_info(inp.J_r)[2]  # the slave's inverse would be damped here
    _, _, _, _, damped = P.joint_rates(inp)
    assert damped is False


def test_an_unknown_mode_is_named(inputs):
    with pytest.raises(ValueError, match=r"^mode 'twist' is invalid: expected master, object, projected or free$"):
        P.joint_rates(dataclasses.replace(inputs, mode="twist"))
