"""Kinematics against independent references: the paper's matrix, finite differences, MuJoCo."""

import mujoco
import numpy as np
import pytest

from dualarm_env import kinematics as K
from dualarm_env import model as M
from dualarm_env.exceptions import IKNotConverged, InvalidInput

PAPER_Q = np.array([np.pi / 8, -np.pi / 8, np.pi / 6, -np.pi / 4, np.pi / 5, np.pi / 9])
PAPER_T = np.array(
    [
        [-0.0963, 0.7134, -0.6941, -0.1283],
        [0.8997, 0.3608, 0.2459, 0.0382],
        [0.4258, -0.6008, -0.6765, 0.3196],
    ]
)
ARMS = [K.LEFT_ARM, K.RIGHT_ARM]


def random_q(arm, n, seed):
    return np.random.default_rng(seed).uniform(arm.q_min, arm.q_max, size=(n, 6))


def test_dh_table_is_papers_table_1():
    np.testing.assert_array_equal(K.DH_TABLE[:, 0], [0.085, 0, 0.145, 0, 0.100, 0])
    np.testing.assert_array_equal(K.DH_TABLE[:, 1], [0, 0, 0, 0, 0, 0.138])
    np.testing.assert_array_equal(K.DH_TABLE[:, 2], [-90, 90, -90, 90, -90, 0])
    np.testing.assert_allclose(K.LEFT_ARM.alpha, np.deg2rad(K.DH_TABLE[:, 2]))
    np.testing.assert_allclose(K.RIGHT_ARM.alpha, -K.LEFT_ARM.alpha)


def test_fk_matches_papers_pose_matrix():
    T = K.fk(K.LEFT_ARM, PAPER_Q)
    assert T.shape == (4, 4)
    assert np.max(np.abs(T[:3] - PAPER_T)) < 1e-4
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_fk_all_frames_and_batch():
    frames = K.fk(K.LEFT_ARM, PAPER_Q, all_frames=True)
    assert frames.shape == (7, 4, 4)
    np.testing.assert_array_equal(frames[0], np.eye(4))
    np.testing.assert_allclose(frames[6], K.fk(K.LEFT_ARM, PAPER_Q))
    q = random_q(K.LEFT_ARM, 5, 0)
    batch = K.fk(K.LEFT_ARM, q)
    for i in range(5):
        np.testing.assert_allclose(batch[i], K.fk(K.LEFT_ARM, q[i]), atol=1e-15)


def test_tool_points_along_x6():
    """The 138 mm tool offset runs along x6: tool point = frame-5 origin + 0.138 x6."""
    frames = K.fk(K.LEFT_ARM, random_q(K.LEFT_ARM, 20, 1), all_frames=True)
    np.testing.assert_allclose(frames[:, 6, :3, 3], frames[:, 5, :3, 3] + 0.138 * frames[:, 6, :3, 0], atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_mirror_identity(seed):
    q = random_q(K.LEFT_ARM, 50, seed)
    lhs = K.MIRROR @ K.fk(K.LEFT_ARM, q) @ K.MIRROR
    np.testing.assert_allclose(lhs, K.fk(K.RIGHT_ARM, -q), atol=1e-12)
    np.testing.assert_allclose(K.MIRROR @ K.fk_world(K.LEFT_ARM, q) @ K.MIRROR, K.fk_world(K.RIGHT_ARM, -q), atol=1e-12)


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_jacobian_matches_central_differences(arm):
    h = 1e-6
    for q in random_q(arm, 20, 2):
        J = K.jacobian(arm, q)
        T = K.fk(arm, q)
        Jn = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Tp, Tm = K.fk(arm, q + dq), K.fk(arm, q - dq)
            Jn[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T[:3, :3].T  # = [w]x
            Jn[3:, j] = [dR[2, 1], dR[0, 2], dR[1, 0]]
        np.testing.assert_allclose(J, Jn, atol=1e-8)


def _mujoco():
    m = mujoco.MjModel.from_xml_path(str(M.SCENE_PATH))
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_mujoco_site_pose_and_jacobian_equal_dh(arm):
    m, d = _mujoco()
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{arm.name}/ee")
    off = 0 if arm.name == "left" else 6
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for q in random_q(arm, 100, 3):
        d.qpos[off : off + 6] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        T = K.fk_world(arm, q)
        np.testing.assert_allclose(d.site_xpos[site], T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[site].reshape(3, 3), T[:3, :3], atol=1e-9)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        Jw = K.jacobian_world(arm, q)
        np.testing.assert_allclose(jacp[:, off : off + 6], Jw[:3], atol=1e-9)
        np.testing.assert_allclose(jacr[:, off : off + 6], Jw[3:], atol=1e-9)


def test_ik_converges_on_reachable_targets():
    arm = K.LEFT_ARM
    q_true = random_q(arm, 400, 4)
    res = K.ik(arm, K.fk(arm, q_true))
    assert res.converged.mean() >= 0.99
    assert np.all(res.pos_error[res.converged] < 1e-6)
    assert np.all(res.rot_error[res.converged] < 1e-5)
    # verify the claim independently of the solver's own bookkeeping
    T = K.fk(arm, res.q[res.converged])
    np.testing.assert_allclose(T[:, :3, 3], K.fk(arm, q_true[res.converged])[:, :3, 3], atol=1e-6)
    assert np.all(res.q >= arm.q_min) and np.all(res.q <= arm.q_max)
    assert np.all(np.isfinite(res.q))


def test_ik_single_target_from_nearby_seed():
    q = np.array([0.3, 0.5, -0.2, 1.0, 0.4, -0.3])
    res = K.ik(K.RIGHT_ARM, K.fk(K.RIGHT_ARM, q), q + 0.05)
    assert res.converged and res.pos_error < 1e-6 and res.rot_error < 1e-5


def test_ik_unreachable_reports_cleanly():
    T = np.eye(4)
    T[:3, 3] = [1.0, 0.0, 0.0]  # 1 m away; reach is 0.468 m
    res = K.ik(K.LEFT_ARM, T, restarts=2)
    assert res.converged is False
    assert res.pos_error > 0.4
    assert np.all(np.isfinite(res.q))
    with pytest.raises(IKNotConverged) as info:
        K.ik(K.LEFT_ARM, T, restarts=1, raise_on_failure=True)
    assert info.value.pos_error > 0.4 and np.all(np.isfinite(info.value.q))


def test_manipulability_zero_at_singularity_and_positive_elsewhere():
    assert K.manipulability(K.LEFT_ARM, np.zeros(6)) < 1e-12  # joints 1, 3, 5 aligned
    q = np.deg2rad([10, 40, 10, 60, 20, 30])
    w = K.manipulability(K.LEFT_ARM, q)
    assert w > 1e-5
    assert w == pytest.approx(np.sqrt(np.linalg.det(K.jacobian(K.LEFT_ARM, q) @ K.jacobian(K.LEFT_ARM, q).T)))


@pytest.mark.parametrize(
    "q, match",
    [
        (np.zeros(5), "shape"),
        (np.zeros((2, 7)), "shape"),
        ([0, 0, np.nan, 0, 0, 0], "finite"),
        ([0, 0, 0, np.inf, 0, 0], "finite"),
        ("abc", "numeric"),
        (3.0, "shape"),
    ],
)
def test_bad_q_raises_value_error(q, match):
    for fn in (K.fk, K.jacobian, K.manipulability):
        with pytest.raises(ValueError, match=match):
            fn(K.LEFT_ARM, q)
    with pytest.raises(InvalidInput):
        K.fk(K.LEFT_ARM, q)


def test_bad_ik_target_raises():
    with pytest.raises(ValueError, match="4, 4"):
        K.ik(K.LEFT_ARM, np.eye(3))
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(ValueError, match="rotation"):
        K.ik(K.LEFT_ARM, T)
