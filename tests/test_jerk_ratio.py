"""dualarm_env.metrics: jerk ratio, quintic RMS jerk and joint accelerations against closed forms.

The ratio's numerator and denominator are measured by the same stencil on the same samples, so a
sampled quintic gives 1 exactly; the closed form is the stencil's limit (first-order error, about
-3.4 dt / duration).
"""

import math

import numpy as np
import pytest
from dualarm_env.metrics import (
    first_step_acceleration,
    jerk_ratio,
    peak_joint_acceleration,
    quintic_rms_jerk,
    rms_joint_jerk,
    sampled_quintic,
)

from dualarm_env.exceptions import InvalidInput

RNG_SEED = 20261213


def s5(u):
    """The rest-to-rest quintic time scaling 10u^3 - 15u^4 + 6u^5."""
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def quintic_path(q0, dq, T, dt, total=None):
    """Samples every dt on [0, total] (default T) of q0 + dq s(t / T), held at q0 + dq after T."""
    total = T if total is None else total
    t = np.arange(int(round(total / dt)) + 1) * dt
    return q0 + s5(np.minimum(t / T, 1.0))[:, None] * dq


def bang_bang(t, T, D):
    """Jerk +J, -J, -J, +J on four quarters of [0, T] (rest to rest, displacement D): J = 32 D / T^3.

    Acceleration: triangles of height J T / 4; the first half moves J (T/4)^3 = D / 2, the second
    half mirrors it (x(T - t) = D - x(t)).
    """
    J, h = 32 * D / T**3, T / 4
    s = np.minimum(t, T - t)
    r = np.maximum(s - h, 0.0)
    y = np.where(s <= h, J * s**3 / 6, J * h**3 / 6 + J * h**2 / 2 * r + J * h / 2 * r**2 - J * r**3 / 6)
    return np.where(t <= T / 2, y, D - y)


# ------------------------------------------------------------------------------ quintic_rms_jerk
def test_quintic_rms_jerk_closed_form():
    # per joint |dq| sqrt(720) / T^3; over joints sqrt(720 mean(dq^2)) / T^3
    assert quintic_rms_jerk([1.0], 1.0) == pytest.approx(math.sqrt(720))
    assert quintic_rms_jerk([-2.0], 2.0) == pytest.approx(2 * math.sqrt(720) / 8)
    assert quintic_rms_jerk([3.0, 4.0], 1.0) == pytest.approx(math.sqrt(720 * 12.5))
    assert quintic_rms_jerk([0.0, 0.0], 1.0) == 0.0


def test_quintic_rms_jerk_is_the_limit_of_the_sampled_quintic():
    rng = np.random.default_rng(RNG_SEED)
    dq, T = rng.normal(size=5), 1.3
    exact = quintic_rms_jerk(dq, T)
    sampled = rms_joint_jerk(quintic_path(0.0, dq, T, T / 4000), T / 4000)
    assert sampled == pytest.approx(exact, rel=2e-3)


# ------------------------------------------------------------------------------ jerk_ratio
def test_sampled_quintic_gives_one_and_the_stencil_error_cancels():
    rng = np.random.default_rng(RNG_SEED)
    q0, dq, T = rng.uniform(-1, 1, 12), rng.uniform(-1, 1, 12), 1.5
    for dt in (0.02, 0.01, 0.001):
        q = quintic_path(q0, dq, T, dt)
        assert jerk_ratio(q, dt) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(sampled_quintic(q0, q0 + dq, len(q)), q, atol=1e-12)
    # the closed form instead would be off by the stencil's first-order error: -5 % at 50 Hz
    errors = {dt: rms_joint_jerk(quintic_path(q0, dq, T, dt), dt) / quintic_rms_jerk(dq, T) - 1 for dt in (0.02, 0.01)}
    assert abs(errors[0.02] - 3.4 * -0.02 / T) < 0.01
    assert abs(errors[0.01]) < 0.55 * abs(errors[0.02])


def test_quintic_then_hold_gives_the_five_halves_power_of_the_durations():
    # quintic over T, held at rest until D: numerator rms(T) sqrt(T / D), denominator rms(T) (T / D)^3
    rng = np.random.default_rng(RNG_SEED + 1)
    dq, T, D = rng.normal(size=6), 1.0, 2.5
    expected = (D / T) ** 2.5  # 9.882
    dt = 0.001
    assert jerk_ratio(quintic_path(0.0, dq, T, dt, total=D), dt) == pytest.approx(expected, rel=5e-3)
    errs = [abs(jerk_ratio(quintic_path(0.0, dq, T, h, total=D), h) / expected - 1) for h in (0.02, 0.01, 0.005)]
    assert errs[0] > errs[1] > errs[2] and errs[0] < 0.03


def test_ratio_is_invariant_to_scale_and_offset():
    rng = np.random.default_rng(RNG_SEED + 2)
    q = np.cumsum(np.cumsum(rng.normal(size=(80, 4)), axis=0), axis=0) * 1e-3  # some wiggly motion
    base = jerk_ratio(q, 0.02)
    assert base > 1.5
    for scale, offset in ((3.0, 0.0), (-0.01, 0.0), (1.0, 2.5), (7.0, -1.0)):
        assert jerk_ratio(scale * q + offset, 0.02) == pytest.approx(base, rel=1e-9)
    # a common period change rescales time: jerk and the reference both go as 1 / dt^3
    assert jerk_ratio(q, 0.005) == pytest.approx(base, rel=1e-9)


def test_bang_bang_jerk_profile_gives_its_closed_form_ratio():
    # constant |jerk| J = 32 D / T^3 against the quintic's sqrt(720) D / T^3
    T, expected = 2.0, 32 / math.sqrt(720)
    assert expected == pytest.approx(1.1926, abs=1e-4)
    for dt, tol in ((0.001, 2e-3), (0.02, 0.04)):  # 50 Hz: +2.9 %, the jumps against the quintic
        t = np.arange(int(round(T / dt)) + 1) * dt
        x = bang_bang(t, T, 1.0)
        assert (x[0], x[-1]) == pytest.approx((0.0, 1.0))
        q = np.c_[0.4 * x, -1.1 * x, 0.0 * x + 0.3]  # joints moving in proportion, one at rest
        assert jerk_ratio(q, dt) == pytest.approx(expected, rel=tol)
        assert rms_joint_jerk(x[:, None], dt) < 32  # the stencil smooths the jerk's jumps from below


def test_ratio_of_no_displacement_is_undefined():
    t = np.linspace(0, 1, 51)
    q = np.c_[t * (1 - t), 0 * t]  # moves, but ends exactly where it starts
    with pytest.raises(InvalidInput, match=r"q ends where it starts.*undefined"):
        jerk_ratio(q, 0.02)


# ------------------------------------------------------------------------------ accelerations
def test_peak_and_first_step_acceleration_by_hand():
    dt = 0.02
    qd = np.array([[0.0, 0.0], [0.1, -0.3], [0.1, -0.3], [0.5, 0.2], [0.5, 0.2]])
    # steps: (0.1, -0.3), (0, 0), (0.4, 0.5), (0, 0) [rad/s]: peak |0.5| / dt, first max(0.1, 0.3) / dt
    assert peak_joint_acceleration(qd, dt) == pytest.approx(0.5 / dt)
    assert first_step_acceleration(qd, dt) == pytest.approx(0.3 / dt)
    assert peak_joint_acceleration(-qd, dt) == pytest.approx(0.5 / dt)  # magnitudes
    assert first_step_acceleration(qd[1:], dt) == 0.0
    assert peak_joint_acceleration(np.ones((2, 3)), dt) == 0.0
    assert first_step_acceleration([[0.0], [-1.0]], 0.5) == pytest.approx(2.0)  # exactly 2 samples


def test_peak_acceleration_of_a_sampled_quintic_velocity():
    # velocity D 30 u^2 (1 - u)^2 / T; acceleration D 60 u (1 - u)(1 - 2u) / T^2, peak at u = (3 -+ sqrt 3) / 6
    D, T, dt = 0.8, 1.5, 0.001
    u = np.arange(int(round(T / dt)) + 1) * dt / T
    qd = (D * 30 * u**2 * (1 - u) ** 2 / T)[:, None]
    x = (3 - math.sqrt(3)) / 6  # x (1 - x) = 1/6, 1 - 2x = sqrt(3) / 3: peak 10 D / (sqrt(3) T^2)
    peak = D * 60 / T**2 * x * (1 - x) * (1 - 2 * x)
    assert peak == pytest.approx(D * 10 / (math.sqrt(3) * T**2))
    assert peak_joint_acceleration(qd, dt) == pytest.approx(peak, rel=1e-3)


# ------------------------------------------------------------------------------ bad inputs
@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: quintic_rms_jerk([[1.0]], 1.0), r"dq must have shape \(n,\).*got shape \(1, 1\)"),
        (lambda: quintic_rms_jerk([], 1.0), r"dq must have shape \(n,\) with n >= 1"),
        (lambda: quintic_rms_jerk([1.0, np.nan], 1.0), r"dq must be finite; got nan at index 1"),
        (lambda: quintic_rms_jerk(["a"], 1.0), r"dq must be numeric"),
        (lambda: quintic_rms_jerk([1.0], 0.0), r"duration must be a finite scalar > 0 \[s\]; got 0.0"),
        (lambda: quintic_rms_jerk([1.0], True), r"duration must be a finite scalar > 0"),
        (lambda: quintic_rms_jerk([1.0], [1.0]), r"duration must be a finite scalar > 0"),
        (lambda: jerk_ratio(np.zeros((3, 2)), 0.02), r"q needs at least 4 samples"),
        (lambda: jerk_ratio(np.arange(10.0), 0.02), r"q must have shape \(T, d\)"),
        (lambda: jerk_ratio(np.arange(10.0)[:, None], -0.02), r"dt must be a finite scalar > 0"),
        (lambda: jerk_ratio([[0.0], [np.inf], [1.0], [2.0]], 0.02), r"q must be finite; got inf at index \(1, 0\)"),
        (lambda: peak_joint_acceleration(np.zeros((1, 3)), 0.02), r"qd needs at least 2 samples"),
        (lambda: peak_joint_acceleration(np.zeros((5, 3)), np.nan), r"dt must be a finite scalar > 0"),
        (lambda: first_step_acceleration(np.zeros(5), 0.02), r"qd must have shape \(T, d\)"),
        (lambda: first_step_acceleration([[0.0], [np.nan]], 0.02), r"qd must be finite; got nan"),
    ],
)
def test_bad_input_names_the_argument(call, pattern):
    with pytest.raises(InvalidInput, match=pattern):
        call()
