"""The shipped task tables: every pose is from its preset's distribution and really holdable."""

import numpy as np
import pytest
from dualarm_env.trajectory import quat_to_mat

from dualarm_env import kinematics as K
from dualarm_env import model as M
from dualarm_env import tasks


@pytest.mark.parametrize("preset", sorted(tasks.TASK_PRESETS))
def test_table_poses_lie_in_the_preset_box_and_tilt(preset):
    pose, q = tasks.pose_table(preset)
    spec = tasks.TASK_PRESETS[preset]
    assert pose.shape == (tasks.TABLE_SIZE, 7) and q.shape == (tasks.TABLE_SIZE, 12)
    off = np.abs(pose[:, :3] - np.asarray(spec["center"]))
    assert np.all(off <= np.asarray(spec["pos_half_range"]) + 1e-12)
    tilt = 2 * np.arccos(np.clip(np.abs(pose[:, 3]), 0, 1))
    assert np.all(tilt <= np.deg2rad(spec["max_tilt_deg"]) + 1e-9)
    assert len(np.unique(pose[:, 0])) == len(pose)  # no duplicates


@pytest.mark.parametrize("preset", sorted(tasks.TASK_PRESETS))
def test_table_joint_angles_hold_the_pose(preset):
    pose, q = tasks.pose_table(preset)
    idx = np.random.default_rng(0).choice(len(pose), 64, replace=False)
    for i in idx:
        world_T_obj = np.eye(4)
        world_T_obj[:3, :3] = quat_to_mat(pose[i, 3:])
        world_T_obj[:3, 3] = pose[i, :3]
        for k, arm in enumerate((K.LEFT_ARM, K.RIGHT_ARM)):
            qa = q[i, 6 * k : 6 * k + 6]
            np.testing.assert_allclose(K.fk_world(arm, qa), world_T_obj @ M.object_T_hand(arm.name), atol=1e-7)
            assert np.all(qa > arm.q_min + tasks.JOINT_MARGIN) and np.all(qa < arm.q_max - tasks.JOINT_MARGIN)
            assert K.manipulability(arm, qa) >= tasks.MIN_MANIPULABILITY


def test_hold_rejects_unreachable_and_accepts_home():
    T = np.eye(4)
    T[:3, 3] = M.HOME_OBJECT_POS
    q, ok = tasks.hold(T)
    assert ok
    np.testing.assert_allclose(q, np.concatenate(M.home_configuration()), atol=1e-6)
    T[:3, 3] = (1.5, 0.0, 0.3)
    q, ok = tasks.hold(T)
    assert not ok and np.all(np.isfinite(q))


def test_build_pose_table_is_deterministic_and_valid():
    a = tasks.build_pose_table("default", size=16, seed=3)
    b = tasks.build_pose_table("default", size=16, seed=3)
    np.testing.assert_array_equal(a["pose"], b["pose"])
    assert 0.5 < float(a["acceptance"]) <= 1.0
