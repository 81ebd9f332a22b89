"""Tests of dualarm_env.trajectory against closed forms, finite differences and scipy."""

import os
import re

import numpy as np
import pytest
from scipy.interpolate import Akima1DInterpolator
from scipy.spatial.transform import Rotation, Slerp

from dualarm_env import trajectory as tr
from dualarm_env.exceptions import InvalidInput, TrajectoryFileError

# The paper's case: 0:0.2:5 s, six joints.
T_PAPER = np.arange(0, 5.0001, 0.2)
Q1 = np.zeros(6)
Q2 = np.array([np.pi / 8, -np.pi / 8, np.pi / 6, -np.pi / 4, np.pi / 5, np.pi / 9])


def quintic_shape(tau):
    """Closed-form rest-to-rest quintic and its tau-derivatives."""
    return (
        10 * tau**3 - 15 * tau**4 + 6 * tau**5,
        30 * tau**2 - 60 * tau**3 + 30 * tau**4,
        60 * tau - 180 * tau**2 + 120 * tau**3,
    )


def central_diff(y, h):
    """Central difference of samples y (N, ...) spaced h; returns (N-2, ...) at interior points."""
    return (y[2:] - y[:-2]) / (2 * h)


def random_quats(n, rng):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def same_rotation(qa, qb, atol=1e-12):
    """q and -q are the same rotation."""
    qa, qb = np.atleast_2d(qa), np.atleast_2d(qb)
    sign = np.sign(np.sum(qa * qb, axis=1, keepdims=True))
    np.testing.assert_allclose(qa, sign * qb, atol=atol)


# ----------------------------------------------------------------------------------------------
# quintic
# ----------------------------------------------------------------------------------------------


def test_quintic_paper_case_matches_closed_form_samples():
    q, qd, qdd = tr.quintic(Q1, Q2, T_PAPER)
    assert T_PAPER.shape == (26,) and q.shape == qd.shape == qdd.shape == (26, 6)
    T = T_PAPER[-1]
    s, sd, sdd = quintic_shape(T_PAPER / T)
    d = Q2 - Q1
    np.testing.assert_allclose(q, Q1 + s[:, None] * d, atol=1e-14)
    np.testing.assert_allclose(qd, sd[:, None] * d / T, atol=1e-14)
    np.testing.assert_allclose(qdd, sdd[:, None] * d / T**2, atol=1e-14)


def test_quintic_paper_case_peaks_on_fine_grid():
    T = 5.0
    t = np.linspace(0, T, 10001)  # t[5000] == T/2 exactly
    q, qd, qdd = tr.quintic(Q1, Q2, t)
    d = Q2 - Q1
    np.testing.assert_allclose(qd[5000], 1.875 * d / T, rtol=1e-13)
    np.testing.assert_allclose(np.max(np.abs(qd), axis=0), 1.875 * np.abs(d) / T, rtol=1e-13)
    # peak |qdd| = 10/sqrt(3) d/T^2 at tau = (3 -+ sqrt(3))/6, between grid points: O(h^2) close
    np.testing.assert_allclose(np.max(np.abs(qdd), axis=0), 10 / np.sqrt(3) * np.abs(d) / T**2, rtol=1e-6)
    assert 10 / np.sqrt(3) == pytest.approx(5.7735, abs=1e-4)
    # on the paper's 0.2 s grid the sampled peaks are below the true peaks
    _, qd_c, qdd_c = tr.quintic(Q1, Q2, T_PAPER)
    assert np.all(np.max(np.abs(qd_c), axis=0) < 1.875 * np.abs(d) / T)
    assert np.all(np.max(np.abs(qdd_c), axis=0) <= 10 / np.sqrt(3) * np.abs(d) / T**2)


@pytest.mark.parametrize("with_vel", [False, True])
def test_quintic_boundary_conditions(with_vel):
    rng = np.random.default_rng(0)
    q0, qf = rng.normal(size=4), rng.normal(size=4)
    qd0, qd1 = (rng.normal(size=4), rng.normal(size=4)) if with_vel else (np.zeros(4), np.zeros(4))
    t = np.linspace(0, 2.5, 11)
    q, qd, qdd = tr.quintic(q0, qf, t, qd0=qd0 if with_vel else None, qd1=qd1 if with_vel else None)
    np.testing.assert_allclose(q[0], q0, atol=1e-14)
    np.testing.assert_allclose(q[-1], qf, atol=1e-13)
    np.testing.assert_allclose(qd[0], qd0, atol=1e-13)
    np.testing.assert_allclose(qd[-1], qd1, atol=1e-13)
    np.testing.assert_allclose(qdd[0], 0, atol=1e-13)
    np.testing.assert_allclose(qdd[-1], 0, atol=1e-12)


def test_quintic_matches_boundary_value_linear_system():
    """Independent reference: solve the 6x6 boundary-condition system per joint."""
    rng = np.random.default_rng(0)
    q0, qf, qd0, qd1 = (rng.normal(size=3) for _ in range(4))
    T = 1.7
    M = np.array(
        [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, T, T**2, T**3, T**4, T**5],
            [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
            [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
        ]
    )
    t = np.linspace(0, T, 37)
    q, qd, qdd = tr.quintic(q0, qf, t, qd0, qd1)
    for j in range(3):
        c = np.linalg.solve(M, [q0[j], qd0[j], 0, qf[j], qd1[j], 0])  # q = sum c_i t^i
        poly = np.polynomial.Polynomial(c)
        np.testing.assert_allclose(q[:, j], poly(t), atol=1e-12)
        np.testing.assert_allclose(qd[:, j], poly.deriv(1)(t), atol=1e-11)
        np.testing.assert_allclose(qdd[:, j], poly.deriv(2)(t), atol=1e-10)


def test_quintic_derivatives_match_finite_differences():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 3.0, 30001)
    h = t[1] - t[0]
    q, qd, qdd = tr.quintic(rng.normal(size=2), rng.normal(size=2), t, rng.normal(size=2), rng.normal(size=2))
    np.testing.assert_allclose(central_diff(q, h), qd[1:-1], atol=1e-7)
    np.testing.assert_allclose(central_diff(qd, h), qdd[1:-1], atol=1e-6)


def test_quintic_int_steps_is_normalised_time():
    q, qd, qdd = tr.quintic(Q1, Q2, 26)
    assert q.shape == (26, 6)
    q_t, qd_t, qdd_t = tr.quintic(Q1, Q2, np.linspace(0, 1, 26))
    np.testing.assert_allclose(q, q_t, atol=1e-15)
    np.testing.assert_allclose(qd, qd_t, atol=1e-14)
    # real-time outputs over T scale as 1/T and 1/T^2 relative to normalised time
    q5, qd5, qdd5 = tr.quintic(Q1, Q2, np.linspace(0, 5, 26))
    np.testing.assert_allclose(q5, q, atol=1e-15)
    np.testing.assert_allclose(qd5, qd / 5, atol=1e-14)
    np.testing.assert_allclose(qdd5, qdd / 25, atol=1e-14)


def test_quintic_given_velocities_are_per_second():
    # qd0 = qd1 = d/T with T = 4 s: the linear ramp q0 + d t/T solves all boundary conditions.
    d, T = np.array([1.0, -2.0]), 4.0
    t = np.linspace(0, T, 9)
    q, qd, qdd = tr.quintic([0, 0], d, t, qd0=d / T, qd1=d / T)
    np.testing.assert_allclose(q, t[:, None] * d / T, atol=1e-14)
    np.testing.assert_allclose(qd, np.broadcast_to(d / T, qd.shape), atol=1e-14)
    np.testing.assert_allclose(qdd, 0, atol=1e-14)


@pytest.mark.parametrize(
    "args, kwargs, pattern",
    [
        ((np.zeros(3), np.zeros(4), 5), {}, r"qf must have shape \(3,\); got shape \(4,\)"),
        ((np.zeros((3, 1)), np.zeros(3), 5), {}, r"q0 must be 1-D; got shape \(3, 1\)"),
        (([0, np.nan], [1, 1], 5), {}, r"q0 must be finite; got nan at index \(1,\)"),
        (([0, 0], [1, 1], 5), {"qd1": [0, 0, 0]}, r"qd1 must have shape \(2,\)"),
        (([0], [1], [0, 1, 1, 2]), {}, r"t must be strictly increasing; got t\[1\]=1.0, t\[2\]=1.0"),
        (([0], [1], [0, 2, 1]), {}, r"strictly increasing"),
        (([0], [1], [0.5, 1, 2]), {}, r"t must start at 0 \[s\]; got t\[0\]=0.5"),
        (([0], [1], [0, np.inf]), {}, r"t must be finite; got inf"),
        (([0], [1], [0.0]), {}, r"at least 2 entries"),
        (([0], [1], 1), {}, r"steps must be >= 2; got 1"),
        (([0], [1], 5.0), {}, r"t must be 1-D; got shape \(\)"),
        (([0], [1], True), {}, r"t must be 1-D"),
    ],
)
def test_quintic_bad_input(args, kwargs, pattern):
    with pytest.raises(InvalidInput, match=pattern):
        tr.quintic(*args, **kwargs)


# ----------------------------------------------------------------------------------------------
# time scaling
# ----------------------------------------------------------------------------------------------


def test_time_scaling_closed_form_and_clamping():
    T = 2.5
    t = np.linspace(-1, 3.5, 451)
    s, sd, sdd = tr.quintic_time_scaling(T, t)
    tau = np.clip(t / T, 0, 1)
    ref = quintic_shape(tau)
    np.testing.assert_allclose(s, ref[0], atol=1e-15)
    np.testing.assert_allclose(sd, ref[1] / T, atol=1e-14)
    np.testing.assert_allclose(sdd, ref[2] / T**2, atol=1e-14)
    assert np.all(s[t < 0] == 0) and np.all(s[t > T] == 1)
    assert np.all(sd[(t < 0) | (t > T)] == 0) and np.all(sdd[(t < 0) | (t > T)] == 0)
    assert tr.quintic_time_scaling(T, T) == (1.0, 0.0, 0.0)
    s_mid, sd_mid, _ = tr.quintic_time_scaling(T, T / 2)
    assert isinstance(s_mid, float) and s_mid == pytest.approx(0.5) and sd_mid == pytest.approx(1.875 / T)


def test_time_scaling_derivatives_match_finite_differences():
    t = np.linspace(0, 1.3, 13001)
    h = t[1] - t[0]
    s, sd, sdd = tr.quintic_time_scaling(1.3, t)
    np.testing.assert_allclose(central_diff(s, h), sd[1:-1], atol=1e-7)
    np.testing.assert_allclose(central_diff(sd, h), sdd[1:-1], atol=1e-6)


@pytest.mark.parametrize("T", [0.0, -1.0, np.nan, np.inf, [1.0, 2.0], True])
def test_time_scaling_bad_duration(T):
    with pytest.raises(InvalidInput, match="T must"):
        tr.quintic_time_scaling(T, 0.5)


def test_time_scaling_bad_time():
    with pytest.raises(InvalidInput, match=r"t must be finite; got nan"):
        tr.quintic_time_scaling(1.0, [0.1, np.nan])


# ----------------------------------------------------------------------------------------------
# quaternions vs scipy (scipy is scalar-last by default; use scalar_first=True)
# ----------------------------------------------------------------------------------------------


def test_quat_mul_and_conj_vs_scipy():
    rng = np.random.default_rng(0)
    a, b = random_quats(50, rng), random_quats(50, rng)
    ab = tr.quat_mul(a, b)
    ref = (Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)).as_quat(
        scalar_first=True
    )
    same_rotation(ab, ref)
    np.testing.assert_allclose(np.linalg.norm(ab, axis=1), 1, atol=1e-14)
    # Hamilton product of basis quaternions: i * j = k
    np.testing.assert_array_equal(tr.quat_mul([0, 1, 0, 0], [0, 0, 1, 0]), [0, 0, 0, 1])
    # broadcasting (4,) x (N, 4)
    np.testing.assert_allclose(tr.quat_mul(a[0], b), tr.quat_mul(np.broadcast_to(a[0], b.shape), b))
    inv = Rotation.from_quat(a, scalar_first=True).inv().as_quat(scalar_first=True)
    same_rotation(tr.quat_conj(a), inv)
    np.testing.assert_allclose(tr.quat_mul(a, tr.quat_conj(a)), np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-15)


def test_quat_to_mat_and_back_vs_scipy():
    rng = np.random.default_rng(0)
    q = random_quats(200, rng)
    R = tr.quat_to_mat(q)
    np.testing.assert_allclose(R, Rotation.from_quat(q, scalar_first=True).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(tr.quat_to_mat(3.0 * q[0]), R[0], atol=1e-14)  # normalised first
    back = tr.mat_to_quat(R)
    ref = Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True)
    np.testing.assert_allclose(back, ref, atol=1e-14)
    assert np.all(back[:, 0] >= 0)
    assert tr.mat_to_quat(R[0]).shape == (4,)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
def test_mat_to_quat_robust_near_180_degrees(axis):
    for angle in [np.pi, np.pi - 1e-9, 1e-9, 0.0]:
        rot = Rotation.from_rotvec(angle * np.asarray(axis, float) / np.linalg.norm(axis))
        q = tr.mat_to_quat(rot.as_matrix())
        np.testing.assert_allclose(tr.quat_to_mat(q), rot.as_matrix(), atol=1e-14)
        same_rotation(q, rot.as_quat(scalar_first=True), atol=1e-14)
        assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1, abs=1e-15)


def test_mat_to_quat_rejects_non_rotations():
    with pytest.raises(InvalidInput, match="R must be a rotation matrix"):
        tr.mat_to_quat(np.diag([1.0, 1.0, -1.0]))  # reflection
    with pytest.raises(InvalidInput, match="R must be a rotation matrix"):
        tr.mat_to_quat(2 * np.eye(3))
    with pytest.raises(InvalidInput, match=r"R must have shape \(\.\.\., 3, 3\); got shape \(3, 4\)"):
        tr.mat_to_quat(np.zeros((3, 4)))


def test_quat_log_vs_scipy_rotvec():
    rng = np.random.default_rng(0)
    q = random_quats(200, rng)
    rv = tr.quat_log(q)
    np.testing.assert_allclose(rv, Rotation.from_quat(q, scalar_first=True).as_rotvec(), atol=1e-13)
    np.testing.assert_allclose(tr.quat_log(-q), rv, atol=1e-13)  # sign independent
    assert np.all(np.linalg.norm(rv, axis=1) <= np.pi + 1e-15)
    np.testing.assert_array_equal(tr.quat_log([1, 0, 0, 0]), [0, 0, 0])
    tiny = Rotation.from_rotvec([1e-10, -2e-10, 3e-10])
    np.testing.assert_allclose(tr.quat_log(tiny.as_quat(scalar_first=True)), [1e-10, -2e-10, 3e-10], rtol=1e-9)


def test_quat_slerp_vs_scipy():
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, 21)
    for q0, q1 in zip(random_quats(20, rng), random_quats(20, rng)):
        out = tr.quat_slerp(q0, q1, s)
        ref = Slerp([0, 1], Rotation.from_quat([q0, q1], scalar_first=True))(s).as_quat(scalar_first=True)
        same_rotation(out, ref, atol=1e-13)
        np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1, atol=1e-15)
        # shortest path: the angle travelled is the rotation angle between q0 and q1 (<= pi)
        total = np.linalg.norm(tr.quat_log(tr.quat_mul(q1, tr.quat_conj(q0))))
        step = np.linalg.norm(tr.quat_log(tr.quat_mul(out[1:], tr.quat_conj(out[:-1]))), axis=1)
        np.testing.assert_allclose(step, total / 20, atol=1e-12)
        np.testing.assert_allclose(tr.quat_slerp(q0, q1, 0.0), q0, rtol=0, atol=2e-16)  # ends (to rounding)
        same_rotation(tr.quat_slerp(q0, q1, 1.0), q1, atol=2e-16)


def test_quat_slerp_shortest_path_and_nearly_identical():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = Rotation.from_rotvec([0, 0, 0.4]).as_quat(scalar_first=True)
    np.testing.assert_allclose(tr.quat_slerp(q0, -q1, 0.5), tr.quat_slerp(q0, q1, 0.5), atol=1e-15)
    np.testing.assert_allclose(tr.quat_log(tr.quat_slerp(q0, -q1, 0.5)), [0, 0, 0.2], atol=1e-15)
    q_close = Rotation.from_rotvec([0, 0, 1e-12]).as_quat(scalar_first=True)
    mid = tr.quat_slerp(q0, q_close, 0.5)
    assert np.all(np.isfinite(mid)) and np.linalg.norm(mid) == pytest.approx(1, abs=1e-15)
    np.testing.assert_allclose(tr.quat_log(mid), [0, 0, 0.5e-12], rtol=1e-6, atol=1e-20)
    np.testing.assert_array_equal(tr.quat_slerp(q0, q0, 0.3), q0)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: tr.quat_mul([1, 0, 0], [1, 0, 0, 0]), r"a must have shape \(\.\.\., 4\); got shape \(3,\)"),
        (lambda: tr.quat_to_mat([0, 0, 0, 0]), r"q must be a non-zero quaternion"),
        (lambda: tr.quat_log([1, np.nan, 0, 0]), r"q must be finite; got nan at index \(1,\)"),
        (lambda: tr.quat_slerp(np.eye(4)[:2], [1, 0, 0, 0], 0.5), r"q0 must have shape \(4,\)"),
        (lambda: tr.quat_slerp([1, 0, 0, 0], [1, 0, 0, 0], [[0.5]]), r"s must be a scalar or 1-D"),
    ],
)
def test_quaternion_bad_input(call, pattern):
    with pytest.raises(InvalidInput, match=pattern):
        call()


# ----------------------------------------------------------------------------------------------
# PoseInterpolator
# ----------------------------------------------------------------------------------------------


def make_pose_interpolator():
    rng = np.random.default_rng(0)
    p0, p1 = rng.normal(size=3), rng.normal(size=3)
    q0, q1 = random_quats(2, rng)
    return tr.PoseInterpolator(p0, q0, p1, q1), p0, q0, p1, q1


def test_pose_interpolator_ends_exact():
    interp, p0, q0, p1, q1 = make_pose_interpolator()
    start, end = interp(0.0), interp(1.0)
    np.testing.assert_array_equal(start.pos, p0)
    np.testing.assert_array_equal(end.pos, p1)
    np.testing.assert_allclose(start.quat, q0, atol=1e-15)
    same_rotation(end.quat, q1, atol=1e-15)
    for v in (start.lin_vel, start.ang_vel, start.lin_acc, start.ang_acc):
        np.testing.assert_array_equal(v, np.zeros(3))  # sd = sdd = 0 by default


def test_pose_interpolator_matches_straight_line_and_scipy_slerp():
    interp, p0, q0, p1, q1 = make_pose_interpolator()
    slerp = Slerp([0, 1], Rotation.from_quat([q0, q1], scalar_first=True))
    for s in np.linspace(0, 1, 11):
        sample = interp(s, 0.3, -0.2)
        np.testing.assert_allclose(sample.pos, p0 + s * (p1 - p0), atol=1e-15)
        same_rotation(sample.quat, slerp([s]).as_quat(scalar_first=True), atol=1e-13)
        np.testing.assert_allclose(sample.lin_vel, 0.3 * (p1 - p0), atol=1e-15)
        np.testing.assert_allclose(sample.lin_acc, -0.2 * (p1 - p0), atol=1e-15)
    omega = (Rotation.from_quat(q1, scalar_first=True) * Rotation.from_quat(q0, scalar_first=True).inv()).as_rotvec()
    np.testing.assert_allclose(interp.omega_total, omega, atol=1e-13)
    np.testing.assert_allclose(interp(0.5, 0.3).ang_vel, 0.3 * omega, atol=1e-13)


def test_pose_interpolator_velocities_match_finite_differences():
    interp, *_ = make_pose_interpolator()
    T = 2.0
    t = np.linspace(0, T, 4001)
    h = t[1] - t[0]
    samples = [interp(*tr.quintic_time_scaling(T, tk)) for tk in t]
    pos = np.array([x.pos for x in samples])
    lin_vel = np.array([x.lin_vel for x in samples])
    ang_vel = np.array([x.ang_vel for x in samples])
    rot = Rotation.from_quat(np.array([x.quat for x in samples]), scalar_first=True)
    np.testing.assert_allclose(central_diff(pos, h), lin_vel[1:-1], atol=1e-6)
    np.testing.assert_allclose(central_diff(lin_vel, h), np.array([x.lin_acc for x in samples])[1:-1], atol=1e-5)
    # world-frame angular velocity: rotation vector of R(t+h) R(t-h)^-1 over 2h
    ang_fd = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * h)
    np.testing.assert_allclose(ang_fd, ang_vel[1:-1], atol=1e-6)
    np.testing.assert_allclose(central_diff(ang_vel, h), np.array([x.ang_acc for x in samples])[1:-1], atol=1e-5)


def test_pose_interpolator_shortest_path():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = Rotation.from_rotvec([0, 0, 0.5]).as_quat(scalar_first=True)
    a = tr.PoseInterpolator(np.zeros(3), q0, np.ones(3), q1)
    b = tr.PoseInterpolator(np.zeros(3), q0, np.ones(3), -q1)  # same rotation, other hemisphere
    np.testing.assert_allclose(b.omega_total, [0, 0, 0.5], atol=1e-15)
    np.testing.assert_allclose(b(0.4, 1.0).ang_vel, a(0.4, 1.0).ang_vel, atol=1e-15)
    same_rotation(b(0.4).quat, a(0.4).quat, atol=1e-15)


def test_pose_interpolator_bad_input():
    with pytest.raises(InvalidInput, match=r"p1 must have shape \(3,\); got shape \(2,\)"):
        tr.PoseInterpolator(np.zeros(3), [1, 0, 0, 0], np.zeros(2), [1, 0, 0, 0])
    with pytest.raises(InvalidInput, match=r"quat0 must have shape \(4,\)"):
        tr.PoseInterpolator(np.zeros(3), [1, 0, 0], np.zeros(3), [1, 0, 0, 0])
    interp, *_ = make_pose_interpolator()
    with pytest.raises(InvalidInput, match=r"s must be in \[0, 1\]; got 1.5"):
        interp(1.5)
    with pytest.raises(InvalidInput, match=r"sd must be finite"):
        interp(0.5, np.nan)


# ----------------------------------------------------------------------------------------------
# Akima joint driver and trajectory files
# ----------------------------------------------------------------------------------------------


def knots(K=12, n=3):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.1, 0.5, size=K)) - 0.1
    Q = np.cumsum(rng.normal(scale=0.2, size=(K, n)), axis=0)
    return t, Q


def test_akima_passes_through_knots_and_matches_scipy_per_column():
    t, Q = knots()
    drv = tr.AkimaJointDriver(t, Q)
    q, qd, qdd = drv(t)
    np.testing.assert_allclose(q, Q, rtol=0, atol=1e-14)
    for k in range(len(t)):
        np.testing.assert_allclose(drv(t[k])[0], Q[k], rtol=0, atol=1e-14)
    times = np.linspace(t[0], t[-1], 997)
    q, qd, qdd = drv(times)
    assert q.shape == qd.shape == qdd.shape == (997, 3)
    for j in range(3):
        ref = Akima1DInterpolator(t, Q[:, j])
        np.testing.assert_allclose(q[:, j], ref(times), atol=1e-14)
        np.testing.assert_allclose(qd[:, j], ref.derivative(1)(times), atol=1e-12)
        np.testing.assert_allclose(qdd[:, j], ref.derivative(2)(times), atol=1e-10)
    assert drv.n_joints == 3 and drv.t_range == (t[0], t[-1])
    assert drv(float(t[3]))[0].shape == (3,)


def test_akima_derivatives_match_finite_differences_inside_intervals():
    t, Q = knots()
    drv = tr.AkimaJointDriver(t, Q)
    h = 1e-5
    for k in range(len(t) - 1):
        for frac in (0.2, 0.5, 0.8):  # away from knots: qdd jumps there (Akima is C1)
            x = t[k] + frac * (t[k + 1] - t[k])
            (qm, qdm, _), (_, qd, qdd), (qp, qdp, _) = drv(x - h), drv(x), drv(x + h)
            np.testing.assert_allclose((qp - qm) / (2 * h), qd, atol=1e-8)
            np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, atol=1e-6)
    # C1: velocity continuous across interior knots
    for k in range(1, len(t) - 1):
        np.testing.assert_allclose(drv(t[k] - 1e-9)[1], drv(t[k] + 1e-9)[1], atol=1e-6)


def test_akima_reproduces_linear_data_and_two_knots():
    t = np.array([0.0, 0.5, 1.5, 2.0, 3.5])
    Q = np.c_[2 * t - 1, -0.5 * t]
    q, qd, qdd = tr.AkimaJointDriver(t, Q)(np.linspace(0, 3.5, 50))
    np.testing.assert_allclose(q, np.c_[2 * np.linspace(0, 3.5, 50) - 1, -0.5 * np.linspace(0, 3.5, 50)], atol=1e-14)
    np.testing.assert_allclose(qd, np.broadcast_to([2.0, -0.5], qd.shape), atol=1e-14)
    np.testing.assert_allclose(qdd, 0, atol=1e-13)
    q, qd, _ = tr.AkimaJointDriver([0.0, 2.0], [[0.0], [1.0]])(0.5)  # 2 knots: linear interpolation
    np.testing.assert_allclose(q, [0.25], atol=1e-15)
    np.testing.assert_allclose(qd, [0.5], atol=1e-15)


def test_akima_outside_range_and_bad_knots():
    t, Q = knots()
    drv = tr.AkimaJointDriver(t, Q)
    with pytest.raises(InvalidInput, match=re.escape(f"time {float(t[-1] + 0.1)!r} [s] is outside the knot range")):
        drv(t[-1] + 0.1)
    with pytest.raises(InvalidInput, match=r"time -1.0 \[s\] is outside the knot range \["):
        drv([t[0], -1.0])
    with pytest.raises(InvalidInput, match=r"Q must have shape \(K, n\) with K = len\(t\) = 12; got shape \(11, 3\)"):
        tr.AkimaJointDriver(t, Q[:-1])
    with pytest.raises(InvalidInput, match=r"t must be strictly increasing"):
        tr.AkimaJointDriver(t[::-1], Q)
    with pytest.raises(InvalidInput, match=r"t must have at least 2 entries"):
        tr.AkimaJointDriver(t[:1], Q[:1])
    with pytest.raises(InvalidInput, match=r"Q must be finite; got nan at index \(2, 1\)"):
        tr.AkimaJointDriver(t, np.where(np.arange(36).reshape(12, 3) == 7, np.nan, Q))


def test_trajectory_file_round_trip_bit_exact(tmp_path):
    t, Q = knots(K=40, n=6)
    Q[0, 0], Q[1, 1], Q[2, 2] = -0.0, 1e-300, -123456789.123456789
    path = tmp_path / "guanjie.txt"
    tr.write_trajectory_file(path, t, Q, header="paper test data\nsecond line")
    t2, Q2 = tr.read_trajectory_file(path)
    assert t2.tobytes() == t.tobytes() and Q2.tobytes() == Q.tobytes()
    text = path.read_text()
    assert text.startswith("# paper test data\n# second line\n# time[s] q1[rad] q2[rad]")
    drv = tr.AkimaJointDriver.from_file(str(path))
    np.testing.assert_array_equal(drv.Q, Q)
    # overwriting replaces the file and leaves no temporary file behind
    tr.write_trajectory_file(path, t[:5], Q[:5])
    assert tr.read_trajectory_file(path)[0].tobytes() == t[:5].tobytes()
    assert os.listdir(tmp_path) == ["guanjie.txt"]


def test_write_is_atomic_when_interrupted(tmp_path, monkeypatch):
    t, Q = knots()
    path = tmp_path / "traj.txt"
    tr.write_trajectory_file(path, t, Q)
    before = path.read_bytes()

    def crash(src, dst):
        raise OSError("simulated crash")

    monkeypatch.setattr(tr.os, "replace", crash)
    with pytest.raises(OSError, match="simulated crash"):
        tr.write_trajectory_file(path, t[:3], Q[:3])
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["traj.txt"]
    with pytest.raises(InvalidInput):  # validated before anything is written
        tr.write_trajectory_file(path, t, Q[:-1])
    assert path.read_bytes() == before


def test_read_comma_separated_comments_and_blank_lines(tmp_path):
    path = tmp_path / "guanjie1.txt"
    path.write_text("# time angle\n\n0.0, 0.1\n  # indented comment\n0.2,0.15\r\n0.4 ,  -0.3e-1\n\n")
    t, Q = tr.read_trajectory_file(path)
    np.testing.assert_array_equal(t, [0.0, 0.2, 0.4])
    np.testing.assert_array_equal(Q, [[0.1], [0.15], [-0.03]])


def test_from_files_one_joint_per_file(tmp_path):
    t, Q = knots(n=3)
    paths = []
    for j in range(3):
        paths.append(tmp_path / f"guanjie{j + 1}.txt")
        tr.write_trajectory_file(paths[-1], t, Q[:, j : j + 1])
    drv = tr.AkimaJointDriver.from_files(paths)
    ref = tr.AkimaJointDriver(t, Q)
    x = np.linspace(t[0], t[-1], 50)
    for a, b in zip(drv(x), ref(x)):
        np.testing.assert_array_equal(a, b)
    tr.write_trajectory_file(paths[2], t + np.where(np.arange(len(t)) == 4, 1e-3, 0.0), Q[:, 2:])
    with pytest.raises(TrajectoryFileError, match=re.escape(f"{paths[2]}, line 6: time")):  # header + row 5
        tr.AkimaJointDriver.from_files(paths)
    with pytest.raises(InvalidInput, match="at least one"):
        tr.AkimaJointDriver.from_files([])


@pytest.mark.parametrize(
    "content, line, what",
    [
        ("# t q\n0 0.1\n0.1 abc\n", 3, "'abc' is not a number"),
        ("0 0.1 0.2\n\n0.1 0.2\n", 3, "2 columns, but the first data row (line 1) has 3"),
        ("0 0.1\n0.1 0.2\n0.2 nan\n", 3, "'nan' is not finite"),
        ("0 0.1\n0.1 inf\n", 2, "'inf' is not finite"),
        ("0 0.1\n0.2 0.2\n0.1 0.3\n", 3, "not greater than the previous time 0.2 (line 2)"),
        ("# c\n0 0.1\n0.2 0.2\n0.2 0.3\n", 4, "not greater than the previous time"),
        ("# only one row\n0 0.1\n", 2, "after 1 data row(s); need at least 2"),
        ("", 1, "after 0 data row(s)"),
        ("0\n1\n", 1, "need at least 2 columns"),
        ("0, 0.1\n0.1, , 0.2\n", 2, "'' is not a number"),
        ("0 0.1\n0.1 1_0\n", 2, "'1_0' is not a number"),
    ],
)
def test_malformed_file_reports_line(tmp_path, content, line, what):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(TrajectoryFileError) as info:
        tr.read_trajectory_file(path)
    msg = str(info.value)
    assert f"{path}, line {line}:" in msg and what in msg


def test_non_utf8_file_reports_line_and_missing_file(tmp_path):
    path = tmp_path / "bin.txt"
    path.write_bytes(b"0 0.1\n0.1 0.2\n\xff\xfe 1\n")
    with pytest.raises(TrajectoryFileError, match=re.escape(f"{path}, line 3: not UTF-8")):
        tr.read_trajectory_file(path)
    with pytest.raises(FileNotFoundError):
        tr.read_trajectory_file(tmp_path / "missing.txt")
