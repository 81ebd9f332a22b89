"""Success, the goal-orientation error and the servo targets, pinned against independent references.

Written for the mutations of 2026-12-19 (``results/mutation.md``) that no other test caught:

* the rest criterion's dwell must be *consecutive* steps in tolerance at rest: reference = a
  run-length counter over MuJoCo's own bar velocity (``data.qvel`` of the free joint);
* the HER view's at-rest test reads the bar's *angular* speed too, against its own threshold;
* the goal-orientation error is wrapped into (-pi, pi] when the bar's and the goal's quaternions
  lie in opposite hemispheres: reference = scipy's rotation vector of ``R_goal R_obj^T``, the
  matrices from the quaternions (the same rotation whatever the quaternion's sign);
* the servo targets carry the velocity feed-forward ``ctrl = q_ref + (kv/kp) qd``, with kv and kp
  read from a freshly compiled model (the nominal ratio, also under an actuator gain spread).
"""

import mujoco
import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv
from dualarm_env.goal_env import TRANSITION_TERMS, make_goal_env
from dualarm_env.layout import OBS
from dualarm_env.tasks import pose_table
from scipy.spatial.transform import Rotation

from dualarm_env import model as M


def _pose(i):
    return pose_table("default")[0][i].copy()


def _bar_speeds(env):
    """(linear [m/s], angular [rad/s]) speed of the bar's free joint, read from MuJoCo's qvel."""
    dof = env.model.joint("object").dofadr[0]
    v = env.data.qvel[dof : dof + 6]
    return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))


# ---------------------------------------------------------------------------------- the dwell
def test_an_interrupted_dwell_starts_again():
    """The bar held at its goal (start = goal), nudged on steps 3 (linear 1.2 cm/s, angular 0.12
    rad/s) and 12 (angular 0.058 rad/s only, linear 0.6 cm/s): each nudge breaks the rest, and a
    success needs 5 (= ceil(0.1 s / 0.02 s)) consecutive steps in tolerance at rest after it.
    A counter that was not reset would succeed on step 6 (five at-rest steps: 1, 2, 4, 5, 6)."""
    env = DualArmCarryEnv(terminate_on_success=False)
    p = env.params
    env.reset(seed=0, options={"start_pose": _pose(0), "goal_pose": _pose(0)})
    run, expected, got, rest = 0, [], [], []
    for k in range(1, 25):
        a = np.zeros(6)
        a[0] = {3: 0.1, 12: 0.05}.get(k, 0.0)
        _, _, terminated, _, info = env.step(a)
        v, w = _bar_speeds(env)
        at_rest = v < p.rest_linear_speed and w < p.rest_angular_speed
        rest.append(at_rest)
        run = run + 1 if info["in_tolerance"] and at_rest else 0
        expected.append(run >= 5)
        got.append(info["is_success"])
        assert info["dwell"] == pytest.approx(run * env.dt)
        assert terminated is False
    # the scenario is what the docstring says: in tolerance throughout, the rest broken twice,
    # on step 12 by the angular speed alone
    assert [k for k, r in enumerate(rest, 1) if not r] == [3, 12]
    assert got == expected
    assert [k for k, s in enumerate(got, 1) if s] == list(range(8, 12)) + list(range(17, 25))


def test_an_interrupted_dwell_terminates_only_after_five_more_steps():
    env = DualArmCarryEnv()
    env.reset(seed=0, options={"start_pose": _pose(0), "goal_pose": _pose(0)})
    for k in range(1, 9):
        a = np.zeros(6)
        a[0] = 0.1 if k == 3 else 0.0
        _, reward, terminated, _, info = env.step(a)
        assert terminated is (k == 8) and info["is_success"] is (k == 8)
        assert info["reward_success"] == (10.0 if k == 8 else 0.0)


def test_the_angular_rest_speed_alone_breaks_the_rest():
    """A bar below the linear rest speed but above rest_angular_speed is not at rest: with a
    larger threshold the same nudge no longer interrupts the dwell."""
    for threshold, first in ((0.05, 17), (0.2, 12)):
        env = DualArmCarryEnv(terminate_on_success=False, rest_angular_speed=threshold)
        env.reset(seed=0, options={"start_pose": _pose(0), "goal_pose": _pose(0)})
        successes = []
        for k in range(1, 20):
            a = np.zeros(6)
            a[0] = 0.1 if k == 3 else (0.05 if k == 12 else 0.0)
            successes.append(env.step(a)[4]["is_success"])
        # with 0.2 rad/s the step-3 nudge (0.12 rad/s, but 1.2 cm/s) still breaks the rest
        assert successes.index(True) + 1 == 8
        assert successes[11:].index(True) + 12 == first


# ---------------------------------------------------------------------------------- the HER view
def _info(v_lin, v_ang, broken=False):
    info = {f"reward_{t}": 0.0 for t in TRANSITION_TERMS}
    info.update(grasp_broken=broken, object_speed=v_lin, object_angular_speed=v_ang)
    return info


@pytest.fixture(scope="module")
def goal_env():
    return make_goal_env()


def test_her_at_rest_needs_the_angular_speed_below_its_own_threshold(goal_env):
    """rest_linear_speed 0.01 m/s, rest_angular_speed 0.05 rad/s: 0.03 rad/s is at rest (though
    above the linear threshold's number), 0.06 rad/s is not, whatever the linear speed."""
    p = goal_env.unwrapped.params
    assert (p.rest_linear_speed, p.rest_angular_speed) == (0.01, 0.05)
    g = np.array([0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])
    cases = [(0.0, 0.03, 10.0), (0.0, 0.06, 0.0), (0.009, 0.049, 10.0), (0.011, 0.0, 0.0), (0.0, 0.051, 0.0)]
    for v_lin, v_ang, bonus in cases:
        assert goal_env.compute_reward(g, g, _info(v_lin, v_ang)) == bonus, (v_lin, v_ang)
    batch = goal_env.compute_reward(np.tile(g, (5, 1)), g, np.array([_info(v, w) for v, w, _ in cases], dtype=object))
    np.testing.assert_array_equal(batch, [b for _, _, b in cases])


def test_her_pass_through_ignores_both_speeds():
    env = make_goal_env(success_criterion="pass_through")
    g = np.array([0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])
    assert env.compute_reward(g, g, _info(1.0, 1.0)) == 10.0
    assert env.compute_reward(g, g, _info(0.0, 0.0, broken=True)) == 0.0


# ---------------------------------------------------------------------------------- orientation error
def _rotvec_to_goal(env):
    """scipy's rotation vector of R_goal R_obj^T, R_obj from the bar's qpos quaternion (scipy
    normalises it; q and -q give the same matrix)."""
    _, obj_quat = env.object_pose()
    R_obj = Rotation.from_quat(obj_quat, scalar_first=True).as_matrix()
    _, goal_quat = env.goal_pose()
    R_goal = Rotation.from_quat(goal_quat, scalar_first=True).as_matrix()
    return Rotation.from_matrix(R_goal @ R_obj.T).as_rotvec()


@pytest.mark.parametrize("goal_index", [0, 300, 1124])
def test_orientation_error_is_the_same_rotation_for_either_quaternion_sign(goal_index):
    """The bar's quaternion negated in qpos (the same orientation, the other hemisphere from the
    goal's): the observed rotation vector and info's rot_error are still those of R_goal R_obj^T,
    of norm <= pi; the observation equals the unflipped twin's."""
    start, goal = _pose(0), _pose(goal_index)
    envs = [DualArmCarryEnv(terminate_on_success=False) for _ in range(2)]
    for env in envs:
        env.reset(seed=3, options={"start_pose": start, "goal_pose": goal})
    flipped, twin = envs
    adr = flipped.model.joint("object").qposadr[0] + 3
    flipped.data.qpos[adr : adr + 4] *= -1
    checked = 0
    for k in range(6):
        a = np.full(6, 0.2 if k < 3 else 0.0)
        obs, _, _, _, info = flipped.step(a)
        obs_twin, *_ = twin.step(a)
        quat = flipped.data.qpos[adr : adr + 4]
        assert np.dot(quat, flipped.goal_pose()[1]) < 0  # opposite hemispheres throughout
        ref = _rotvec_to_goal(flipped)
        np.testing.assert_allclose(obs[OBS["rot_error"]], ref, atol=2e-6)
        assert info["rot_error"] == pytest.approx(np.linalg.norm(ref), abs=1e-9)
        assert info["rot_error"] <= np.pi
        np.testing.assert_allclose(obs[OBS["rot_error"]], obs_twin[OBS["rot_error"]], atol=1e-6)
        checked += 1
    assert checked == 6
    if goal_index:
        assert info["rot_error"] > 0.1  # a real rotation to the goal (table poses 300, 1124: 11, 12 deg)


def test_flipped_bar_at_its_goal_succeeds():
    """Start = goal with the bar's quaternion negated: still in tolerance, still a success."""
    env = DualArmCarryEnv()
    env.reset(seed=0, options={"start_pose": _pose(0), "goal_pose": _pose(0)})
    adr = env.model.joint("object").qposadr[0] + 3
    env.data.qpos[adr : adr + 4] *= -1
    for _ in range(5):
        _, _, terminated, _, info = env.step(np.zeros(6))
        assert info["in_tolerance"] and info["rot_error"] < 0.02
    assert terminated and info["is_success"]


# ---------------------------------------------------------------------------------- feed-forward
def _nominal_gains():
    """(kp, kv) of the 12 position servos of a freshly compiled scene."""
    m = mujoco.MjModel.from_xml_path(str(M.SCENE_PATH))
    kp = m.actuator_gainprm[:12, 0].copy()
    kv = -m.actuator_biasprm[:12, 2]  # the position servo's bias is (0, -kp, -kv)
    np.testing.assert_array_equal(m.actuator_biasprm[:12, 1], -kp)
    return kp, kv


@pytest.mark.parametrize("spread", [0.0, 0.3])
def test_servo_targets_are_the_reference_plus_velocity_feed_forward(spread):
    """In "free" mode qd = v a per joint (no projection); after k steps the servo targets are
    ctrl = q0 + k dt qd + (kv/kp) qd, kv/kp the nominal model's (a gain spread keeps it)."""
    kp, kv = _nominal_gains()
    ratio = kv / kp
    assert np.all(ratio > 0.005)  # the shift is large enough to see: 6/150 .. 1/50 s
    v = 0.5
    env = DualArmCarryEnv(action_mode="free", max_joint_speed=v, actuator_gain_spread=spread)
    env.reset(seed=0)
    if spread:
        assert np.abs(env.model.actuator_gainprm[:12, 0] / kp - 1).max() > 0.1  # this episode's gains differ
    q0 = env.data.ctrl[:12].copy()  # reset holds the start angles
    a = np.linspace(-0.4, 0.4, 12)
    for k in range(1, 4):
        env.step(a)
        np.testing.assert_allclose(env.data.ctrl[:12], q0 + k * env.dt * v * a + ratio * v * a, rtol=0, atol=1e-12)
    env.step(np.zeros(12))  # at rest the target is the reference itself
    np.testing.assert_allclose(env.data.ctrl[:12], q0 + 3 * env.dt * v * a, rtol=0, atol=1e-12)
