"""The generated MuJoCo model: up to date, well-formed, stable, and physically consistent."""

import mujoco
import numpy as np

from dualarm_env import kinematics as K
from dualarm_env import model as M


def load():
    m = mujoco.MjModel.from_xml_path(str(M.SCENE_PATH))
    return m, mujoco.MjData(m)


def test_checked_in_assets_are_regenerated_exactly(tmp_path):
    M.write_assets(tmp_path)
    for name in ("dualarm.xml", "scene.xml"):
        assert (tmp_path / name).read_text() == (M.ASSETS_DIR / name).read_text(), (
            f"{name} is stale: run `python -m dualarm_env.robot.model`"
        )


def test_robot_file_compiles_alone_with_prefixed_names():
    m = mujoco.MjModel.from_xml_path(str(M.ROBOT_PATH))
    assert m.nq == 12 and m.nu == 12
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
    assert names == [f"{s}/joint{i}" for s in ("left", "right") for i in range(1, 7)]
    for i in range(m.njnt):  # joint ranges equal the kinematic model's
        arm = K.LEFT_ARM if i < 6 else K.RIGHT_ARM
        np.testing.assert_allclose(m.jnt_range[i], [arm.q_min[i % 6], arm.q_max[i % 6]])


def test_link_masses_and_inertias_are_plausible():
    m, _ = load()
    for side in ("left", "right"):
        masses = [m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}/link{i}")] for i in range(1, 7)]
        np.testing.assert_allclose(masses, M.LINK_MASSES)
    arm_bodies = [i for i in range(m.nbody) if "/link" in mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i)]
    inertia = m.body_inertia[arm_bodies]
    assert np.all(inertia > 1e-6) and np.all(inertia < 1e-2)  # kg m^2, small capsules
    assert np.all(m.body_gravcomp[arm_bodies] == 1)


def test_home_keyframe_holds_the_object_at_both_grasp_sites():
    m, d = load()
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(m, d)
    for side in ("left", "right"):
        ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}/ee")
        grasp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"object/{side}_grasp")
        np.testing.assert_allclose(d.site_xpos[ee], d.site_xpos[grasp], atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[ee], d.site_xmat[grasp], atol=1e-9)


def test_static_hold_weld_forces_carry_the_weight():
    """Both hands' weld forces on the object add up to its weight once it settles."""
    m, d = load()
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_step(m, d, nstep=1500)
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert d.nefc >= 12
    assert np.all(d.efc_type[:12] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    f_on_object = -(d.efc_force[0:3] + d.efc_force[6:9])  # the env's sign convention
    weight = m.body_mass[obj] * -m.opt.gravity
    np.testing.assert_allclose(f_on_object, weight, atol=0.02 * np.linalg.norm(weight))


def test_scene_steps_two_seconds_of_random_controls_without_warnings():
    m, d = load()
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(0)
    lo, hi = m.actuator_ctrlrange.T
    home = d.ctrl.copy()
    steps = int(round(2.0 / m.opt.timestep))
    for k in range(steps):
        if k % 50 == 0:  # a new random in-range target every 50 ms, near home so the grasp holds
            d.ctrl[:] = np.clip(home + rng.uniform(-0.3, 0.3, m.nu), lo, hi)
        mujoco.mj_step(m, d)
    assert [int(n) for n in d.warning.number] == [0] * len(d.warning.number)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def test_releasing_a_grasp_at_run_time_drops_the_object():
    m, d = load()
    mujoco.mj_resetDataKeyframe(m, d, 0)
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    z0 = d.qpos[14]
    for name in ("left/grasp", "right/grasp"):
        d.eq_active[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, name)] = 0
    mujoco.mj_step(m, d, nstep=300)
    assert d.xpos[obj][2] < z0 - 0.2  # fell freely for 0.3 s (0.44 m unobstructed)
