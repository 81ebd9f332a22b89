"""The compiled step kernels against independent numpy/MuJoCo references.

``dualarm_env.kernels`` re-implements, as compiled loops, what :mod:`dualarm_env.projection`
(numpy SVD, ``twist_transfer``, ``np.linalg.solve``) and the env's public measurement methods
compute; here each kernel output is checked against that reference on seeded random states,
including near-singular Jacobians (damped inverse, residual scaling) and saturated commands.
"""

import mujoco
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env import kernels
from dualarm_env import layout as L
from dualarm_env import projection as P
from dualarm_env.envs.carry import measure

# Joints at which an arm's Jacobian is singular (q2 = 0, q4 = 0, q5 = +-pi/2; found by a scan of
# sigma_min at the home pose), by index into the 12 joint angles.
SINGULAR = [(1, 0.0), (3, 0.0), (4, np.pi / 2), (7, 0.0), (9, 0.0), (10, -np.pi / 2)]


def test_numba_compiles_the_kernels():
    """CI must exercise the compiled path, not the plain-Python fallback."""
    assert kernels.HAVE_NUMBA
    assert hasattr(kernels.joint_rates, "signatures") and hasattr(measure.observe, "signatures")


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


@pytest.mark.parametrize("mode", ["master", "object", "projected", "free"])
def test_joint_rate_kernel_matches_the_numpy_reference(mode):
    """kernels.project against projection.joint_rates on the same public ProjectionInputs.

    The reference is independent of the kernel's choices: ``twist_transfer(r) @ J_l`` (not the
    point Jacobian), numpy's SVD (not Jacobi), the closure rotation through MuJoCo's
    ``mju_mat2Quat``/``mju_quat2Vel``, ``np.linalg.solve`` in the projection.
    """
    env = DualArmCarryEnv(action_mode=mode)
    env.reset(seed=3)
    start = env.projection_inputs(np.zeros(env.action_space.shape))
    q0, q_lo, q_hi = start.q_ref, start.q_lo, start.q_hi
    rng = np.random.default_rng(4)
    n_damped = n_scaled = 0
    for k in range(300):
        q = q0 + rng.uniform(-0.4, 0.4, 12)
        if k % 3 == 0:  # close to a singularity: the damped inverse and residual scaling
            j, val = SINGULAR[rng.integers(len(SINGULAR))]
            q[j] = val + rng.uniform(-0.02, 0.02)
        a = rng.uniform(-1, 1, env.action_space.shape) * (3 if k % 5 == 0 else 1)  # some saturate
        inp = env.projection_inputs(np.clip(a, -1, 1), q_ref=np.clip(q, q_lo, q_hi))
        qd_ref, s_ref, cl_ref, cr_ref, damped = P.joint_rates(inp)
        qd, s, cl, cr = kernels.project(inp)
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


@pytest.mark.parametrize("mode", ["master", "object", "projected", "free"])
def test_the_step_runs_the_kernel_on_its_projection_inputs(mode):
    """What step() integrates is kernels.project of env.projection_inputs, bitwise: the joint
    reference advances by qd dt."""
    env = DualArmCarryEnv(action_mode=mode, terminate_on_grasp_break=False)  # free mode breaks it
    env.reset(seed=5)
    rng = np.random.default_rng(6)
    for _ in range(20):
        a = rng.uniform(-1, 1, env.action_space.shape)
        inp = env.projection_inputs(a)
        qd, *_ = kernels.project(inp)
        env.step(a)
        after = env.projection_inputs(a).q_ref
        np.testing.assert_array_equal(after, inp.q_ref + qd * env.dt)


def reference_measurements(env):
    """The env's public numpy methods and MuJoCo's quaternion functions for the goal error."""
    w = env.grasp_wrenches()
    gp, gr = env.grasp_error()
    p_obj, q_obj = env.object_pose()
    goal_pos, goal_quat = env.goal_pose()
    R_goal = np.empty(9)
    mujoco.mju_quat2Mat(R_goal, goal_quat)
    R_obj = np.empty(9)
    mujoco.mju_quat2Mat(R_obj, q_obj / np.linalg.norm(q_obj))
    q, dr = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q, (R_goal.reshape(3, 3) @ R_obj.reshape(3, 3).T).ravel())
    mujoco.mju_quat2Vel(dr, q, 1.0)
    dp = goal_pos - p_obj
    both_ok = bool(env.data.eq_active.all())  # MuJoCo's own record of the welds in force
    return np.concatenate(
        [
            dp,
            dr,
            np.linalg.norm(w[:, :3], axis=1),
            np.linalg.norm(w[:, 3:], axis=1),
            [
                env.internal_force(w),
                gp if both_ok else 0.0,
                gr if both_ok else 0.0,
                np.linalg.norm(dp),
                np.linalg.norm(dr),
            ],
        ]
    )


def test_observe_kernel_matches_the_public_measurements():
    rng = np.random.default_rng(5)
    checked = after_break = 0
    for ep in range(12):
        # every other episode with a low grip limit: random actions then break grasps
        env = DualArmCarryEnv(grip_force_limit=4.0 if ep % 2 else 30.0, terminate_on_grasp_break=False)
        env.reset(seed=10 + ep)
        since_break = -1
        for _ in range(80):
            was = env.data.eq_active.copy()  # the grasp welds in force before the step
            obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 6))
            ref = reference_measurements(env)
            m = env._meas  # the kernel's output, laid out as dualarm_env.layout's MEAS_*
            if (was == env.data.eq_active).all():  # (a break during the step releases the weld after it)
                np.testing.assert_allclose(m[: L.MEAS_GRASP_ROT], ref[: L.MEAS_GRASP_ROT], rtol=1e-9, atol=1e-10)
                # the grasp rotation error is near zero, where acos amplifies rounding to 1e-8 rad
                assert m[L.MEAS_GRASP_ROT] == pytest.approx(ref[L.MEAS_GRASP_ROT], abs=3e-8)
                after_break += not was.all()
            errors = slice(L.MEAS_POS_ERR, L.MEAS_ROT_ERR + 1)
            np.testing.assert_allclose(m[errors], ref[errors], rtol=1e-9, atol=1e-12)
            observed = obs[L.OBS["pos_error"].start : L.OBS["elapsed"].start]
            np.testing.assert_array_equal(observed, m[: L.MEAS_OBSERVED].astype(np.float32))
            assert info["internal_force"] == m[L.MEAS_F_INT] and info["grasp_error_pos"] == m[L.MEAS_GRASP_POS]
            checked += 1
            if trunc:
                break
            if info["grasp_broken"] and since_break < 0:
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
