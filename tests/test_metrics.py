"""Tests of dualarm_env.metrics against closed-form values of a minimum-jerk (quintic) movement."""

import math

import numpy as np
import pytest
from dualarm_env.metrics import (
    log_dimensionless_jerk,
    mean_squared_action_change,
    rms_joint_jerk,
    smoothness_report,
)

from dualarm_env.exceptions import InvalidInput

LDLJ_MIN_JERK = -math.log(720 / 1.875**2)  # = -ln(204.8) ~ -5.322


def min_jerk(delta, T, N):
    """Samples (N,) of x(t) = delta (10 tau^3 - 15 tau^4 + 6 tau^5) on [0, T], and dt."""
    t = np.linspace(0, T, N)
    tau = t / T
    return delta * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), t[1] - t[0]


def straight_line(x, direction=(1.0, 2.0, -2.0), start=(0.3, -0.1, 0.5)):
    u = np.asarray(direction) / np.linalg.norm(direction)
    return np.asarray(start) + x[:, None] * u


def test_closed_form_constants():
    # jerk of the unit quintic: 60 - 360 tau + 360 tau^2; integral of its square over [0, 1] is 720
    tau = np.linspace(0, 1, 200001)
    assert np.trapezoid((60 - 360 * tau + 360 * tau**2) ** 2, tau) == pytest.approx(720, rel=1e-9)
    assert LDLJ_MIN_JERK == pytest.approx(-5.3220, abs=1e-4)


def test_rms_jerk_of_quintic_converges_to_closed_form():
    delta, T = np.array([0.7, -1.3]), 2.0
    exact = math.sqrt(720) * np.abs(delta) / T**3  # per joint
    exact_rms = math.sqrt(np.mean(exact**2))
    errors = []
    for N in (201, 401, 801, 1601, 3201):
        x, dt = min_jerk(1.0, T, N)
        errors.append(abs(rms_joint_jerk(x[:, None] * delta, dt) - exact_rms))
    assert errors[-1] < 2e-3 * exact_rms
    assert all(e2 < 0.6 * e1 for e1, e2 in zip(errors, errors[1:]))  # first-order convergence
    x, dt = min_jerk(0.7, T, 3201)
    assert rms_joint_jerk(x[:, None], dt) == pytest.approx(exact[0], rel=2e-3)


def test_rms_jerk_stencil_on_cubic_is_exact():
    # the 4-point stencil is exact for cubics: q = c t^3 has jerk 6c everywhere
    t = np.arange(10) * 0.05
    q = np.c_[2.0 * t**3, -1.0 * t**3 + t]
    assert rms_joint_jerk(q, 0.05) == pytest.approx(math.sqrt((12.0**2 + 6.0**2) / 2), rel=1e-9)


def test_ramp_with_kinks_has_much_larger_jerk_than_quintic():
    T, N, delta = 2.0, 401, 1.0
    x_quintic, dt = min_jerk(delta, T, N)
    t = np.linspace(0, T, N)
    x_ramp = np.clip((t - 0.5) / (T - 1.0), 0, 1) * delta  # linear ramp with kinks at 0.5 s and 1.5 s
    j_quintic = rms_joint_jerk(x_quintic[:, None], dt)
    j_ramp = rms_joint_jerk(x_ramp[:, None], dt)
    assert j_ramp > 20 * j_quintic
    assert log_dimensionless_jerk(straight_line(x_ramp), dt) < LDLJ_MIN_JERK - 5


def test_ldlj_of_min_jerk_converges_to_analytic_value():
    errors = []
    for N in (251, 1001, 4001):
        x, dt = min_jerk(0.4, 3.0, N)
        errors.append(abs(log_dimensionless_jerk(straight_line(x), dt) - LDLJ_MIN_JERK))
    assert errors[-1] < 3e-3
    assert errors[0] > errors[1] > errors[2]


def test_ldlj_invariant_to_amplitude_duration_and_rigid_motion():
    N = 501
    x, dt = min_jerk(1.0, 1.0, N)
    base = log_dimensionless_jerk(straight_line(x + 0.01 * np.sin(7 * np.linspace(0, 1, N))), dt)
    rng = np.random.default_rng(0)
    for delta, T in [(0.05, 0.5), (3.0, 10.0)]:
        y, dty = min_jerk(delta, T, N)
        wiggle = 0.01 * delta * np.sin(7 * np.linspace(0, 1, N))
        direction, start = rng.normal(size=3), rng.normal(size=3)
        value = log_dimensionless_jerk(straight_line(y + wiggle, direction, start), dty)
        assert value == pytest.approx(base, abs=1e-9)


def test_superposed_oscillation_lowers_ldlj():
    N, T = 1001, 2.0
    x, dt = min_jerk(0.5, T, N)
    t = np.linspace(0, T, N)
    smooth = log_dimensionless_jerk(straight_line(x), dt)
    values = [smooth]
    for amp in (0.002, 0.01, 0.05):
        pos = straight_line(x) + amp * np.sin(2 * np.pi * 3 * t)[:, None] * np.array([0, 0, 1.0])
        values.append(log_dimensionless_jerk(pos, dt))
    assert all(b < a for a, b in zip(values, values[1:]))  # more oscillation = more negative


def test_ldlj_edge_cases():
    with pytest.raises(InvalidInput, match="does not move"):
        log_dimensionless_jerk(np.ones((20, 3)), 0.01)
    # exact constant velocity: zero sampled jerk -> +inf (perfectly smooth), never nan
    t = np.arange(8, dtype=float)
    assert log_dimensionless_jerk(np.c_[t, 0 * t, 0 * t], 1.0) == math.inf


def test_mean_squared_action_change_known_sequences():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [-1.0, 2.0]])
    # steps: (1,0) -> 1, (0,2) -> 4, (-2,0) -> 4; mean over 3 steps
    assert mean_squared_action_change(a) == pytest.approx(3.0)
    assert mean_squared_action_change(np.tile([0.3, -0.2, 0.1], (10, 1))) == 0.0
    rng = np.random.default_rng(0)
    b = rng.normal(size=(50, 4))
    ref = sum(np.sum((b[k + 1] - b[k]) ** 2) for k in range(49)) / 49
    assert mean_squared_action_change(b) == pytest.approx(ref, rel=1e-12)


def test_smoothness_report():
    x, dt = min_jerk(0.4, 2.0, 201)
    q = np.c_[x, -x]
    actions = np.c_[x, 2 * x]
    report = smoothness_report(q, straight_line(x), actions, dt)
    assert report == {
        "rms_joint_jerk": rms_joint_jerk(q, dt),
        "ldlj": log_dimensionless_jerk(straight_line(x), dt),
        "mean_squared_action_change": mean_squared_action_change(actions),
    }
    assert all(math.isfinite(v) for v in report.values())


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: rms_joint_jerk(np.zeros((3, 2)), 0.1), r"q needs at least 4 samples .*got shape \(3, 2\)"),
        (lambda: rms_joint_jerk(np.zeros(10), 0.1), r"q must have shape \(T, d\).*got shape \(10,\)"),
        (lambda: rms_joint_jerk(np.zeros((10, 2)), 0.0), r"dt must be a finite scalar > 0 \[s\]; got 0.0"),
        (lambda: rms_joint_jerk(np.zeros((10, 2)), np.nan), r"dt must be a finite scalar > 0"),
        (lambda: rms_joint_jerk(np.zeros((10, 2)), [0.1]), r"dt must be a finite scalar > 0"),
        (lambda: rms_joint_jerk(np.zeros((10, 2)), "a"), r"dt must be a finite scalar > 0"),
        (
            lambda: rms_joint_jerk(np.where(np.eye(10, 2) > 0, np.inf, 0.0), 0.1),
            r"q must be finite; got inf at index \(0, 0\)",
        ),
        (lambda: log_dimensionless_jerk(np.zeros((3, 3)), 0.1), r"pos needs at least 4 samples"),
        (lambda: log_dimensionless_jerk([[0, 0, np.nan]] * 5, 0.1), r"pos must be finite; got nan at index \(0, 2\)"),
        (lambda: mean_squared_action_change(np.zeros((1, 3))), r"actions needs at least 2 samples"),
        (lambda: mean_squared_action_change([["a", "b"]] * 3), r"actions must be numeric"),
    ],
)
def test_bad_input(call, pattern):
    with pytest.raises(InvalidInput, match=pattern):
        call()


def test_ldlj_by_hand_on_a_cubic():
    """x = k^3 at dt = 0.1 s, 5 samples: v_peak = 37 / 0.1 = 370, jerk = 6 / dt^3 = 6000 at the 2
    stencil positions, integral = 2 * 6000^2 * 0.1, duration D = (5 - 1) * 0.1 = 0.4 s:
    LDLJ = -ln(0.4^3 / 370^2 * 7.2e6) = -1.2137... (with D = 5 * 0.1 it would be -1.883)."""
    pos = np.array([[0.0], [1.0], [8.0], [27.0], [64.0]])
    assert log_dimensionless_jerk(pos, 0.1) == pytest.approx(-math.log(0.064 / 136900 * 7.2e6), rel=1e-12)
    assert log_dimensionless_jerk(pos, 0.1) == pytest.approx(-1.2137, abs=1e-4)


def _caps_by_hand(a):
    """The CAPS score by an explicit DFT sum (no FFT), one dimension at a time, then the mean."""
    N, n = a.shape[0], a.shape[0] // 2
    t = np.arange(N)
    scores = []
    for j in range(a.shape[1]):
        amps = [2 / N * abs(sum(a[s, j] * np.exp(-2j * np.pi * k * s / N) for s in t)) for k in range(n)]
        scores.append(sum(m * k / (n - 1) for k, m in enumerate(amps)) / n)
    return float(np.mean(scores))


def test_caps_smoothness_closed_forms_and_explicit_dft():
    from dualarm_env.common.metrics import caps_smoothness

    N, k, A = 64, 5, 0.7
    n = N // 2
    t = np.arange(N)
    sine = A * np.sin(2 * np.pi * k * t / N)[:, None]
    # a sine of amplitude A in bin k: amplitude A at that bin only, at normalised frequency k/(n-1)
    assert caps_smoothness(sine) == pytest.approx(A * k / ((n - 1) * n), rel=1e-12)
    assert caps_smoothness(np.full((N, 3), 0.4)) == pytest.approx(0.0, abs=1e-15)  # DC has frequency 0
    # a higher frequency of the same amplitude scores higher; the score is the mean over dimensions
    fast = A * np.sin(2 * np.pi * 3 * k * t / N)[:, None]
    assert caps_smoothness(fast) == pytest.approx(3 * caps_smoothness(sine), rel=1e-12)
    both = np.hstack([sine, fast])
    assert caps_smoothness(both) == pytest.approx((caps_smoothness(sine) + caps_smoothness(fast)) / 2, rel=1e-12)
    rng = np.random.default_rng(3)
    for T in (7, 20, 33):  # odd and even lengths against an explicit DFT
        a = rng.uniform(-1, 1, (T, 2))
        assert caps_smoothness(a) == pytest.approx(_caps_by_hand(a), rel=1e-10)
    with pytest.raises(InvalidInput, match="actions needs at least 4"):
        caps_smoothness(np.zeros((3, 2)))


def test_caps_smoothness_in_the_benchmark_record():
    """Each benchmark record's caps_smoothness is the score of exactly the actions the env received."""
    import gymnasium as gym

    from dualarm_env.common.metrics import caps_smoothness
    from dualarm_env.evaluation.episodes import run_episode

    env = gym.make("DualArmCarry-v0", max_episode_steps=30)
    sent = []

    class Recorder:
        def __init__(self):
            self.rng = np.random.default_rng(0)

        def predict(self, obs, **_):
            a = self.rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            sent.append(a)
            return a, None

    record, _ = run_episode(env, Recorder(), seed=1)
    env.close()
    assert record["caps_smoothness"] == pytest.approx(caps_smoothness(np.array(sent)), rel=1e-12)
