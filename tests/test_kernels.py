"""The compiled step kernels against independent numpy/MuJoCo references.

``dualarm_env.kernels`` re-implements, as compiled loops, what :mod:`dualarm_env.projection`
(numpy SVD, ``twist_transfer``, ``np.linalg.solve``) and the env's public measurement methods
compute; here each kernel output is checked against that reference on seeded random states,
including near-singular Jacobians (damped inverse, residual scaling) and saturated commands.
"""

import mujoco
import numpy as np
import pytest

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env import kernels
from dualarm_env import projection as P
from dualarm_env.env import DualArmCarryEnv

# Joints at which an arm's Jacobian is singular (q2 = 0, q4 = 0, q5 = +-pi/2; found by a scan of
# sigma_min at the home pose), by index into the 12 joint angles.
SINGULAR = [(1, 0.0), (3, 0.0), (4, np.pi / 2), (7, 0.0), (9, 0.0), (10, -np.pi / 2)]


def test_numba_compiles_the_kernels():
    """CI must exercise the compiled path, not the plain-Python fallback."""
    assert kernels.HAVE_NUMBA
    assert hasattr(kernels.joint_rates, "signatures") and hasattr(kernels.observe, "signatures")


def test_jacobi_svd_matches_lapack():
    rng = np.random.default_rng(0)
    W, V, S = np.empty((6, 6)), np.empty((6, 6)), np.empty(6)
    for k in range(200):
        A = rng.normal(size=(6, 6))
        if k % 4 == 1:  # rank-deficient
            A[:, 5] = A[:, 4]
        elif k % 4 == 2:  # nearly so
            A[:, 5] = A[:, 4] + 1e-7 * rng.normal(size=6)
        sweeps = kernels.jacobi_svd(A, W, S, V)
        assert sweeps < 40
        ref = np.linalg.svd(A, compute_uv=False)
        np.testing.assert_allclose(np.sort(S)[::-1], ref, rtol=0, atol=1e-13 * ref[0])
        np.testing.assert_allclose(V.T @ V, np.eye(6), atol=1e-13)
        np.testing.assert_allclose(A @ V, W, atol=1e-13)
        G = W.T @ W  # columns orthogonal
        np.testing.assert_allclose(G - np.diag(np.diag(G)), 0, atol=1e-12 * ref[0] ** 2)


def reference_joint_rates(env, a):
    """The numpy pipeline of :mod:`dualarm_env.projection` for the env's current ``q_ref``.

    Independent of the kernel's choices: Jacobians as MuJoCo's site Jacobians with
    ``twist_transfer`` (not the point Jacobian), numpy's SVD (not Jacobi), the closure rotation
    through ``mju_mat2Quat``/``mju_quat2Vel``, ``np.linalg.solve`` in the projection.
    """
    v = env.max_joint_speed
    lo = np.clip((env._q_lo - env._q_ref) / env.dt, -v, v)
    hi = np.clip((env._q_hi - env._q_ref) / env.dt, -v, v)
    env._ref_kinematics()
    p_l, R_l, p_r, R_r = (x.copy() for x in env._ref_poses)
    J_l, J_r = env._J_l.copy(), env._J_r.copy()
    cond_l, cond_r = P.condition_number(J_l), P.condition_number(J_r)
    if env.action_mode == "free":
        return np.clip(v * a, lo, hi), 1.0, cond_l, cond_r, False
    q, rv = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q, (R_l @ env._l_R_r @ R_r.T).ravel())
    mujoco.mju_quat2Vel(rv, q, 1.0)
    fb = env.closure_gain * np.concatenate([p_l + R_l @ env._l_p_r - p_r, rv])
    J_r_pinv, _, damped = P.damped_pinv_info(J_r)
    if env.action_mode == "master":
        u_ff, u_fb = P.master_slave(v * a, J_l, J_r_pinv, p_r - p_l, fb)
    elif env.action_mode == "object":
        J_l_pinv, _, damped_l = P.damped_pinv_info(J_l)
        damped = damped or damped_l
        twist = np.concatenate([env.max_object_speed * a[:3], env.max_object_angular_speed * a[3:]])
        p_o = p_l + R_l @ env._l_p_obj
        u_ff, u_fb = P.object_twist(twist, J_l_pinv, J_r_pinv, p_l - p_o, p_r - p_o, fb)
    else:
        u_ff, u_fb = P.project_joint_velocities(v * a, J_l, J_r, p_r - p_l, fb)
        damped = False
    s_max = 1.0
    if damped:
        s_max = P.residual_scale(P.constraint_residual(u_ff, J_l, J_r, p_r - p_l), 0.002, 0.02)
    s, qd = P.feasible_scale(u_ff, u_fb, lo, hi, s_max)
    return qd, s, cond_l, cond_r, damped


@pytest.mark.parametrize("mode", ["master", "object", "projected", "free"])
def test_joint_rate_kernel_matches_the_numpy_reference(mode):
    env = DualArmCarryEnv(action_mode=mode)
    env.reset(seed=3)
    q0 = env._q_ref.copy()
    rng = np.random.default_rng(4)
    n_damped = n_scaled = 0
    for k in range(300):
        q = q0 + rng.uniform(-0.4, 0.4, 12)
        if k % 3 == 0:  # close to a singularity: the damped inverse and residual scaling
            j, val = SINGULAR[rng.integers(len(SINGULAR))]
            q[j] = val + rng.uniform(-0.02, 0.02)
        env._q_ref[:] = np.clip(q, env._q_lo, env._q_hi)
        a = rng.uniform(-1, 1, env._n_act) * (3 if k % 5 == 0 else 1)  # some saturate
        a = np.clip(a, -1, 1)
        qd_ref, s_ref, cl_ref, cr_ref, damped = reference_joint_rates(env, a)
        qd, s, cl, cr = env._joint_rates(a)
        np.testing.assert_allclose(qd, qd_ref, rtol=0, atol=1e-9)
        assert s == pytest.approx(s_ref, abs=1e-9)
        for c, c_ref in ((cl, cl_ref), (cr, cr_ref)):
            if c_ref < 1e6:
                assert c == pytest.approx(c_ref, rel=1e-8)
            else:  # the smallest singular value is then at rounding level in both SVDs
                assert c > 1e5
        n_damped += damped
        n_scaled += s_ref < 1.0
    if mode != "free":
        assert n_scaled > 20
    if mode in ("master", "object"):
        assert n_damped > 20


def reference_measurements(env):
    """The env's public numpy methods and MuJoCo's quaternion functions for the goal error."""
    w = env.grasp_wrenches()
    gp, gr = env.grasp_error()
    o = env._obj_qpos
    p_obj, q_obj = env.data.qpos[o : o + 3], env.data.qpos[o + 3 : o + 7]
    R_obj = np.empty(9)
    mujoco.mju_quat2Mat(R_obj, q_obj / np.linalg.norm(q_obj))
    q, dr = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q, (env._goal_R @ R_obj.reshape(3, 3).T).ravel())
    mujoco.mju_quat2Vel(dr, q, 1.0)
    dp = env._goal_pos - p_obj
    return np.concatenate([
        dp, dr, np.linalg.norm(w[:, :3], axis=1), np.linalg.norm(w[:, 3:], axis=1),
        [env.internal_force(w), gp if env._both_ok else 0.0, gr if env._both_ok else 0.0,
         np.linalg.norm(dp), np.linalg.norm(dr)],
    ])


def test_observe_kernel_matches_the_public_measurements():
    rng = np.random.default_rng(5)
    checked = after_break = 0
    for ep in range(12):
        # every other episode with a low grip limit: random actions then break grasps
        env = DualArmCarryEnv(grip_force_limit=4.0 if ep % 2 else 30.0)
        env.reset(seed=10 + ep)
        since_break = -1
        for _ in range(80):
            was = list(env._grasp_ok)
            obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 6))
            ref = reference_measurements(env)
            m = env._meas
            if was == env._grasp_ok:  # (a break during the step releases the weld after it)
                np.testing.assert_allclose(m[:12], ref[:12], rtol=1e-9, atol=1e-10)
                # the grasp rotation error is near zero, where acos amplifies rounding to 1e-8 rad
                assert m[12] == pytest.approx(ref[12], abs=3e-8)
                after_break += not all(was)
            np.testing.assert_allclose(m[13:15], ref[13:], rtol=1e-9, atol=1e-12)
            np.testing.assert_array_equal(obs[38:51], m[:13].astype(np.float32))
            assert info["internal_force"] == m[10] and info["grasp_error_pos"] == m[11]
            checked += 1
            if trunc:
                break
            if term and since_break < 0:
                since_break = 0  # keep stepping a few steps with a released grasp
            if since_break >= 0:
                since_break += 1
                if since_break > 5:
                    break
    assert checked > 150 and after_break > 10


def test_cholesky_solve_matches_numpy():
    rng = np.random.default_rng(6)
    for _ in range(50):
        A = rng.normal(size=(6, 12))
        M = A @ A.T + 1e-6 * np.eye(6)
        b = rng.normal(size=6)
        x = np.empty(6)
        kernels._cholesky_solve(M, b, x)
        np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-9, atol=1e-12)


def test_smoothness_terms_match_differences_of_the_recorded_trajectory():
    """``reward_joint_jerk`` and ``reward_action_rate`` against numpy differences of what the
    episode recorded (measured joint angles after each step, the clipped actions)."""
    env = DualArmCarryEnv(joint_jerk_weight=1e-6, action_rate_weight=0.3)
    env.reset(seed=7)
    rng = np.random.default_rng(8)
    q = [env.data.qpos[:12].copy()]
    actions = [np.zeros(6)]
    for _ in range(40):
        a = rng.uniform(-1.2, 1.2, 6)
        _, _, _, _, info = env.step(a)
        q.append(env.data.qpos[:12].copy())
        actions.append(np.clip(a, -1, 1))
        k = len(q) - 1  # steps taken
        da = actions[-1] - actions[-2]
        assert info["reward_action_rate"] == pytest.approx(-0.3 * da @ da, rel=1e-12, abs=1e-15)
        if k >= 3:
            jerk = np.diff(np.array(q[-4:]), 3, axis=0)[0] / env.dt**3
            assert info["reward_joint_jerk"] == pytest.approx(-1e-6 * np.mean(jerk**2), rel=1e-7)
        else:
            assert info["reward_joint_jerk"] == 0.0
