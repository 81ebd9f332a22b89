"""The closed-chain projection against finite differences of the D-H model."""

import numpy as np
import pytest

from dualarm_env import kinematics as K
from dualarm_env import model as M
from dualarm_env import projection as P


def configs(n, seed):
    """Random configurations near the home pose, where both Jacobians are well conditioned."""
    q_l, q_r = M.home_configuration()
    rng = np.random.default_rng(seed)
    return [(q_l + rng.uniform(-0.3, 0.3, 6), q_r + rng.uniform(-0.3, 0.3, 6)) for _ in range(n)]


def relative_pose(q_l, q_r):
    T_l = K.fk_world(K.LEFT_ARM, q_l)
    T_r = K.fk_world(K.RIGHT_ARM, q_r)
    return np.linalg.inv(T_l) @ T_r


def test_twist_transfer_moves_reference_point():
    rng = np.random.default_rng(0)
    r, v, w = rng.normal(size=(3, 3))
    out = P.twist_transfer(r) @ np.concatenate([v, w])
    np.testing.assert_allclose(out[:3], v + np.cross(w, r))
    np.testing.assert_allclose(out[3:], w)


def test_damped_pinv_is_exact_inverse_when_well_conditioned():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 6)) + 3 * np.eye(6)
    Jp, cond = P.damped_pinv(J)
    np.testing.assert_allclose(Jp @ J, np.eye(6), atol=1e-10)
    assert cond == pytest.approx(np.linalg.cond(J))
    Js = J.copy()
    Js[:, 5] = Js[:, 4]  # singular
    Jp, cond = P.damped_pinv(Js)
    assert np.all(np.isfinite(Jp)) and cond > 1e12


def test_master_slave_keeps_the_hands_relative_pose_to_second_order():
    """Moving both arms by (qd_l, qd_r) dt changes the relative pose by O(dt^2) only."""
    rng = np.random.default_rng(2)
    for q_l, q_r in configs(10, 2):
        J_l = K.jacobian_world(K.LEFT_ARM, q_l)
        J_r = K.jacobian_world(K.RIGHT_ARM, q_r)
        r = K.fk_world(K.RIGHT_ARM, q_r)[:3, 3] - K.fk_world(K.LEFT_ARM, q_l)[:3, 3]
        qd_l = rng.uniform(-1, 1, 6)
        u_ff, u_fb = P.master_slave(qd_l, J_l, P.damped_pinv(J_r)[0], r, np.zeros(6))
        np.testing.assert_array_equal(u_fb, 0)
        np.testing.assert_array_equal(u_ff[:6], qd_l)
        X0 = relative_pose(q_l, q_r)
        drift = []
        for dt in (1e-3, 1e-4):
            X = relative_pose(q_l + dt * u_ff[:6], q_r + dt * u_ff[6:])
            drift.append(np.max(np.abs(X - X0)))
        assert drift[1] < drift[0] / 50  # second order: 100x smaller for 10x smaller dt
        # without the slave's motion the relative pose moves to first order
        X_bad = relative_pose(q_l + 1e-4 * qd_l, q_r)
        assert np.max(np.abs(X_bad - X0)) > 100 * drift[1]


def test_object_twist_moves_both_hands_rigidly():
    rng = np.random.default_rng(3)
    for q_l, q_r in configs(5, 3):
        T_l, T_r = K.fk_world(K.LEFT_ARM, q_l), K.fk_world(K.RIGHT_ARM, q_r)
        p_o = 0.5 * (T_l[:3, 3] + T_r[:3, 3])
        J_l, J_r = K.jacobian_world(K.LEFT_ARM, q_l), K.jacobian_world(K.RIGHT_ARM, q_r)
        twist = rng.uniform(-1, 1, 6) * [0.1, 0.1, 0.1, 0.5, 0.5, 0.5]
        u_ff, _ = P.object_twist(
            twist, P.damped_pinv(J_l)[0], P.damped_pinv(J_r)[0], T_l[:3, 3] - p_o, T_r[:3, 3] - p_o, np.zeros(6)
        )
        v_l = J_l @ u_ff[:6]
        v_r = J_r @ u_ff[6:]
        np.testing.assert_allclose(v_l[3:], twist[3:], atol=1e-9)
        np.testing.assert_allclose(v_r[3:], twist[3:], atol=1e-9)
        np.testing.assert_allclose(v_l[:3], twist[:3] + np.cross(twist[3:], T_l[:3, 3] - p_o), atol=1e-9)
        np.testing.assert_allclose(v_r[:3], twist[:3] + np.cross(twist[3:], T_r[:3, 3] - p_o), atol=1e-9)


def test_projection_satisfies_constraint_and_is_closest():
    rng = np.random.default_rng(4)
    for q_l, q_r in configs(10, 4):
        J_l, J_r = K.jacobian_world(K.LEFT_ARM, q_l), K.jacobian_world(K.RIGHT_ARM, q_r)
        r = K.fk_world(K.RIGHT_ARM, q_r)[:3, 3] - K.fk_world(K.LEFT_ARM, q_l)[:3, 3]
        A = np.hstack([P.twist_transfer(r) @ J_l, -J_r])
        u = rng.uniform(-1, 1, 12)
        fb = rng.normal(size=6) * 0.01
        u_ff, u_fb = P.project_joint_velocities(u, J_l, J_r, r, fb, damping=1e-9)
        np.testing.assert_allclose(A @ u_ff, 0, atol=1e-8)
        np.testing.assert_allclose(A @ u_fb, -fb, atol=1e-8)
        # closest: the removed part is orthogonal to the constraint's null space
        null = np.linalg.svd(A)[2][6:]  # (6, 12) basis of A's null space
        np.testing.assert_allclose(null @ (u - u_ff), 0, atol=1e-8)
        # idempotent
        again, _ = P.project_joint_velocities(u_ff, J_l, J_r, r, np.zeros(6), damping=1e-9)
        np.testing.assert_allclose(again, u_ff, atol=1e-8)


def test_feasible_scale_keeps_bounds_and_direction():
    rng = np.random.default_rng(5)
    for _ in range(200):
        u_ff = rng.uniform(-3, 3, 12)
        u_fb = rng.uniform(-0.2, 0.2, 12)
        lo = -rng.uniform(0, 1, 12)
        hi = rng.uniform(0, 1, 12)
        s, u = P.feasible_scale(u_ff, u_fb, lo, hi)
        assert 0 <= s <= 1
        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
        fb = np.clip(u_fb, lo, hi)
        np.testing.assert_allclose(u, s * u_ff + fb)
        if s < 1:  # maximal: a slightly larger scale leaves the box
            v = (s + 1e-9) * u_ff + fb
            assert np.any(v > hi + 1e-15) or np.any(v < lo - 1e-15)
    s, u = P.feasible_scale(np.full(12, 0.5), np.zeros(12), -np.ones(12), np.ones(12))
    assert s == 1.0
