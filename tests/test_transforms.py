"""dualarm_env.common.transforms, the one rotation convention, against independent references:
MuJoCo's own quaternion functions (mju_mat2Quat, mju_quat2Mat, mju_rotVecQuat, mju_mulQuat,
mju_quat2Vel) and scipy's Rotation, on seeded random rotations, half turns (where w ~ 0 and
Shepperd's branches switch) and the sign rule; and the places that use it (the env's
converters, the compiled goal error, the shipped task tables) bitwise."""

import ast
import inspect

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dualarm_env.common import transforms as tf
from dualarm_env.envs.carry import checks, measure, tasks
from dualarm_env.exceptions import InvalidInput
from dualarm_env.planning import trajectory

N = 2000


def random_quats(n=N, seed=0):
    return Rotation.random(n, random_state=seed).as_quat(scalar_first=True)


def mju_mat2quat(R):
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def mju_quat2mat(q):
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=float))
    return R.reshape(3, 3)


def half_turns():
    """Rotations by pi - eps about assorted axes (w ~ eps / 2), and matrices on the ties of
    Shepperd's case split (trace = R_ii, R_ii = R_jj), each with neighbours either side."""
    rng = np.random.default_rng(5)
    axes = np.concatenate([np.eye(3), [[1, 1, 0], [1, -2, 3], [1, 1, 1], [0, 1, -1]], rng.normal(size=(20, 3))])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.pi - np.array([0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3, -1e-9, -1e-6])
    rotvecs = (axes[:, None, :] * angles[None, :, None]).reshape(-1, 3)
    # (1, 1, 1) by 120 deg: trace = R_00 = R_11 = R_22 = 0, all four branches tie; about x by 90
    # deg: trace = R_00 = 1; about z by 180 deg then nudged: R_00 = R_11.
    ties = [np.ones(3) / np.sqrt(3) * 2 * np.pi / 3, [np.pi / 2, 0, 0], [0, 0, np.pi]]
    nudges = [np.zeros(3)] + [d * e for d in np.eye(3) for e in (1e-12, -1e-12, 1e-7, -1e-7)]
    tied = [Rotation.from_rotvec(n) * Rotation.from_rotvec(t) for t in ties for n in nudges]
    return np.concatenate([Rotation.from_rotvec(rotvecs).as_matrix(), [r.as_matrix() for r in tied]])


def same_rotation(q, ref, atol):
    """q and ref (..., 4) are the same rotation: equal up to the sign."""
    dot = np.abs(np.sum(q * ref, axis=-1))
    np.testing.assert_allclose(dot, 1.0, atol=atol)


# ----------------------------------------------------------------------------------------------
# the convention
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["numpy", "mujoco"])
def test_quat_to_mat_is_mujocos_world_R_body_on_column_vectors(backend):
    q = random_quats()
    R = tf.quat_to_mat(q, backend=backend)
    ref = np.array([mju_quat2mat(x) for x in q])
    if backend == "mujoco":  # MuJoCo's bits, given the same (here: not re-normalised) quaternion
        assert tf.quat_to_mat(q, normalise=False, backend=backend).tobytes() == ref.tobytes()
    np.testing.assert_allclose(R, ref, rtol=0, atol=1e-15)
    # v_world = world_R_body @ v_body, as MuJoCo rotates a vector by a quaternion
    v = np.random.default_rng(1).normal(size=(len(q), 3))
    rot = np.empty((len(q), 3))
    for i in range(len(q)):
        mujoco.mju_rotVecQuat(rot[i], v[i], q[i])
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, v), rot, rtol=0, atol=1e-14)
    np.testing.assert_allclose(R, Rotation.from_quat(q, scalar_first=True).as_matrix(), rtol=0, atol=1e-15)
    # a body's xmat is quat_to_mat of its xquat (the columns are its axes in the world)
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
    )
    d = mujoco.MjData(m)
    d.qpos[3:7] = q[0]
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(tf.quat_to_mat(d.xquat[1], backend=backend), d.xmat[1].reshape(3, 3), atol=1e-15)


def test_quat_to_mat_normalises_unless_told_not_to():
    q = random_quats(10)
    np.testing.assert_allclose(tf.quat_to_mat(3.0 * q), tf.quat_to_mat(q), atol=1e-15)
    np.testing.assert_allclose(
        tf.quat_to_mat(3.0 * q, backend="mujoco"), tf.quat_to_mat(q, backend="mujoco"), atol=1e-15
    )
    assert tf.quat_to_mat(q[0], normalise=False, backend="mujoco").tobytes() == mju_quat2mat(q[0]).tobytes()
    for backend in ("numpy", "mujoco"):  # normalise=False takes q as given: a non-unit q is no rotation
        R = tf.quat_to_mat(2.0 * q, normalise=False, backend=backend)
        assert np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() > 1
        np.testing.assert_allclose(tf.quat_to_mat(q, normalise=False, backend=backend), tf.quat_to_mat(q), atol=1e-15)


def test_quat_mul_and_conj_are_mujocos():
    a, b = random_quats(500, 1), random_quats(500, 2)
    ab = tf.quat_mul(a, b)
    ref = np.empty_like(ab)
    for i in range(len(a)):
        mujoco.mju_mulQuat(ref[i], a[i], b[i])
    np.testing.assert_allclose(ab, ref, rtol=0, atol=1e-15)
    neg = np.empty_like(a)
    for i in range(len(a)):
        mujoco.mju_negQuat(neg[i], a[i])
    np.testing.assert_array_equal(tf.quat_conj(a), neg)
    # a * b rotates by b first: R(a * b) = R(a) R(b)
    np.testing.assert_allclose(tf.quat_to_mat(ab), tf.quat_to_mat(a) @ tf.quat_to_mat(b), atol=1e-14)


# ----------------------------------------------------------------------------------------------
# matrix -> quaternion, both backends, and the sign rule
# ----------------------------------------------------------------------------------------------


def test_mujoco_backend_is_mju_mat2quat_bitwise_raw_or_canonical():
    R = Rotation.random(N, random_state=3).as_matrix()
    raw = np.array([mju_mat2quat(r) for r in R])
    assert (raw[:, 0] < 0).any()  # beyond 120 deg MuJoCo's raw quaternion can have w < 0
    assert tf.mat_to_quat(R, canonical=False, backend="mujoco").tobytes() == raw.tobytes()
    canon = tf.mat_to_quat(R, backend="mujoco")
    assert canon.tobytes() == np.where(raw[:, :1] < 0, -raw, raw).tobytes()
    assert tf.mat_to_quat(R[0], backend="mujoco").shape == (4,)
    assert tf.mat_to_quat(R.reshape(40, 50, 3, 3), backend="mujoco").tobytes() == canon.tobytes()


@pytest.mark.parametrize("backend", ["numpy", "mujoco"])
def test_mat_to_quat_agrees_with_mujoco_and_scipy_and_round_trips(backend):
    R = Rotation.random(N, random_state=4).as_matrix()
    q = tf.mat_to_quat(R, backend=backend)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=5e-16)
    ref = np.array([mju_mat2quat(r) for r in R])
    np.testing.assert_allclose(q, np.where(ref[:, :1] < 0, -ref, ref), rtol=0, atol=1e-15)
    np.testing.assert_allclose(q, Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True), atol=1e-15)
    np.testing.assert_allclose(tf.quat_to_mat(q, backend=backend), R, rtol=0, atol=1e-15)  # R -> q -> R
    q0 = random_quats(seed=6)
    back = tf.mat_to_quat(tf.quat_to_mat(q0, backend=backend), backend=backend)  # q -> R -> q, up to the sign rule
    np.testing.assert_allclose(back, tf.canonical_quat(q0), rtol=0, atol=1e-15)


@pytest.mark.parametrize("backend", ["numpy", "mujoco"])
def test_mat_to_quat_near_half_turns_and_shepperds_branch_ties(backend):
    R = half_turns()
    q = tf.mat_to_quat(R, backend=backend)
    assert np.all(q[:, 0] >= 0)  # the sign rule holds where w ~ 0 too
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=5e-16)
    np.testing.assert_allclose(tf.quat_to_mat(q), R, rtol=0, atol=2e-15)
    ref = np.array([mju_mat2quat(r) for r in R])
    same_rotation(q, ref, atol=1e-15)
    same_rotation(q, Rotation.from_matrix(R).as_quat(scalar_first=True), atol=1e-15)
    w = np.abs(Rotation.from_matrix(R).as_quat(scalar_first=True)[:, 0])
    np.testing.assert_allclose(q[:, 0], w, rtol=0, atol=1e-15)  # |w| right even at w ~ 1e-16


def test_sign_rule_and_the_raw_quaternion():
    q = random_quats(seed=7)
    c = tf.canonical_quat(q)
    assert np.all(c[:, 0] >= 0)
    np.testing.assert_array_equal(np.abs(c), np.abs(q))
    np.testing.assert_array_equal(tf.canonical_quat(-q), tf.canonical_quat(np.where(q[:, :1] == 0, -q, q)))
    np.testing.assert_array_equal(tf.canonical_quat([0.0, -1.0, 0.0, 0.0]), [0.0, -1.0, 0.0, 0.0])  # w == 0: kept
    # raw (canonical=False) differs from canonical only by the sign, where w < 0
    R = tf.quat_to_mat(q)
    for backend in ("numpy", "mujoco"):
        raw = tf.mat_to_quat(R, canonical=False, backend=backend)
        np.testing.assert_array_equal(np.where(raw[:, :1] < 0, -raw, raw), tf.mat_to_quat(R, backend=backend))
    # the module docstring's claim: below 120 deg (trace > 0) MuJoCo's raw w is already > 0
    ang = Rotation.from_quat(q, scalar_first=True).magnitude()
    raw = tf.mat_to_quat(R, canonical=False, backend="mujoco")
    assert np.all(raw[ang < np.radians(120), 0] > 0) and np.any(raw[ang > np.radians(120), 0] < 0)


def test_bad_inputs_are_rejected():
    with pytest.raises(InvalidInput, match="R must be a rotation matrix"):
        tf.mat_to_quat(np.diag([1.0, 1.0, -1.0]), backend="mujoco")
    with pytest.raises(InvalidInput, match=r"R must have shape \(\.\.\., 3, 3\)"):
        tf.mat_to_quat(np.eye(4))
    with pytest.raises(InvalidInput, match="R must be finite"):
        tf.mat_to_quat(np.full((3, 3), np.nan))
    with pytest.raises(InvalidInput, match="backend must be"):
        tf.mat_to_quat(np.eye(3), backend="scipy")
    with pytest.raises(InvalidInput, match="q must be a non-zero quaternion"):
        tf.quat_to_mat([0, 0, 0, 0], backend="mujoco")
    with pytest.raises(InvalidInput, match=r"q must have shape \(\.\.\., 4\)"):
        tf.quat_to_mat([1, 0, 0])


# ----------------------------------------------------------------------------------------------
# rotation vectors
# ----------------------------------------------------------------------------------------------


def test_quat_error_is_mujocos_quat2vel_of_a_times_conj_b_for_either_sign():
    a, b = random_quats(seed=8), random_quats(seed=9)
    ref = np.empty((len(a), 3))
    for i in range(len(a)):
        nb, q = np.empty(4), np.empty(4)
        mujoco.mju_negQuat(nb, b[i])
        mujoco.mju_mulQuat(q, a[i], nb)
        mujoco.mju_quat2Vel(ref[i], q, 1.0)
    e = tf.quat_error(a, b)
    np.testing.assert_allclose(e, ref, rtol=0, atol=5e-15)
    rel = Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True).inv()
    np.testing.assert_allclose(e, rel.as_rotvec(), rtol=0, atol=5e-15)
    for sa, sb in ((-1, 1), (1, -1), (-1, -1)):
        np.testing.assert_allclose(tf.quat_error(sa * a, sb * b), e, rtol=0, atol=5e-15)
    assert np.all(np.linalg.norm(e, axis=1) <= np.pi + 1e-15)
    np.testing.assert_allclose(tf.quat_log(tf.quat_mul(a, tf.quat_conj(b))), e, rtol=0, atol=5e-15)
    assert tf.quat_error(a[0], a[0]).tobytes() == np.zeros(3).tobytes()  # exactly 0, not -0


def test_the_compiled_goal_error_is_quat_error_bitwise():
    """measure.observe's goal error is an njit copy of quat_error's arithmetic: the same bits."""
    a, b = random_quats(seed=10), random_quats(seed=11)
    tiny = tf.quat_mul(Rotation.from_rotvec([1e-16, 0, 0]).as_quat(scalar_first=True), b[:5])
    half = tf.quat_mul([0.0, 1.0, 0.0, 0.0], b[:5])
    a = np.concatenate([a, b[:5], tiny, -b[:5], half, -half])  # |v| < 1e-15 (either sign), half turns
    b = np.concatenate([b, b[:5], b[:5], b[:5], b[:5], b[:5]])
    b = np.concatenate([np.zeros((len(b), 2)), b, np.zeros((len(b), 1))], axis=1)  # at an offset, like qpos
    got = np.full((len(a), 5), np.nan)
    for i in range(len(a)):
        measure.quat_error_into(a[i], 0, b[i], 2, got[i], 1)
    assert np.isnan(got[:, [0, 4]]).all()  # writes 3 entries at the offset, nothing else
    assert got[:, 1:4].tobytes() == tf.quat_error(a, b[:, 2:6]).tobytes()


def test_quat_log_vs_scipy_near_half_turns():
    q = Rotation.from_matrix(half_turns()).as_quat(scalar_first=True)
    rv = tf.quat_log(q)
    assert np.all(np.linalg.norm(rv, axis=1) <= np.pi + 1e-15)
    np.testing.assert_allclose(
        tf.quat_to_mat(Rotation.from_rotvec(rv).as_quat(scalar_first=True)), half_turns(), atol=1e-14
    )


# ----------------------------------------------------------------------------------------------
# the callers: one module, the same bits as before
# ----------------------------------------------------------------------------------------------


def test_the_envs_converters_are_mujocos_raw_arithmetic():
    q = random_quats(200, 12)
    for x in q:
        R = mju_quat2mat(x)
        assert checks.mat2quat(R).tobytes() == mju_mat2quat(R).tobytes()  # raw: no sign rule
        T = checks.pose_from_7("p", np.concatenate([[0.1, 0.2, 0.3], 2.5 * x]))
        assert T[:3, :3].tobytes() == mju_quat2mat(2.5 * x / np.linalg.norm(2.5 * x)).tobytes()


def test_old_homes_re_export_the_one_module():
    for name in ("quat_mul", "quat_conj", "quat_slerp", "quat_to_mat", "mat_to_quat", "quat_log"):
        assert getattr(trajectory, name) is getattr(tf, name), name


@pytest.mark.parametrize("preset", sorted(tasks.TASK_PRESETS))
def test_shipped_task_tables_quaternions_are_mat_to_quat_of_their_draws(preset):
    """Each table pose's quaternion is this module's mat_to_quat (numpy, w >= 0) of the rotation
    the table builder drew for it, bit for bit (the draws replayed from the seed; no IK needed:
    the IK only decides which draws are kept, and a position identifies its draw)."""
    pose, _ = tasks.pose_table(preset)
    rng = np.random.default_rng(tasks._SEED)
    found = np.zeros(len(pose), bool)
    quat = np.empty((len(pose), 4))
    index = {tuple(p): i for i, p in enumerate(pose[:, :3])}
    for _ in range(50):
        T = tasks.draw_poses(preset, 4 * tasks.TABLE_SIZE, rng)
        for j, p in enumerate(T[:, :3, 3]):
            i = index.get(tuple(p))
            if i is not None and not found[i]:
                found[i] = True
                quat[i] = tf.mat_to_quat(T[j, :3, :3])
        if found.all():
            break
    assert found.all(), f"{(~found).sum()} table positions not among the seeded draws"
    assert quat.tobytes() == np.ascontiguousarray(pose[:, 3:]).tobytes()
    assert np.all(pose[:, 3] >= 0)


def test_the_module_imports_only_numpy_mujoco_stdlib_and_exceptions():
    tree = ast.parse(inspect.getsource(tf))
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert mods <= {"__future__", "typing", "numpy", "mujoco", "dualarm_env.exceptions"}, mods
