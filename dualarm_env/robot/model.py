"""MJCF generation for the dual-arm robot, from the D-H tables in :mod:`dualarm_env.robot.kinematics`.

The checked-in files under ``dualarm_env/assets/`` follow MuJoCo Menagerie's layout and are the
output of this module (``python -m dualarm_env.robot.model`` rewrites them; a test checks that they are
current):

* ``dualarm.xml``: the robot alone: torso, two 6R arms (names prefixed ``left/`` and ``right/``),
  default classes carrying joint damping, armature and actuator gains, position actuators, an
  end-effector site ``left/ee`` / ``right/ee`` at each D-H tool frame.
* ``scene.xml``: includes the robot and adds floor, lights, camera, the carried bar ``object``
  with a free joint, the two grasp welds ``left/grasp`` and ``right/grasp`` (site-to-site weld
  constraints; release one at run time with ``data.eq_active[i] = 0``) and the ``home`` keyframe
  (the bar at :data:`HOME_OBJECT_POS`, level, held by both hands).

Body layout for standard D-H: body ``link{i}`` sits at D-H frame {i-1} and carries joint ``i``
about its local z axis; its child ``link{i+1}`` is placed at ``(a_i, 0, d_i)`` rotated by
``Rot(x, alpha_i)``, which is frame {i}. The ``ee`` site is frame {6}.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.transforms import mat_to_quat
from dualarm_env.robot import kinematics as K

__all__ = [
    "ASSETS_DIR",
    "SCENE_PATH",
    "ROBOT_PATH",
    "GRASP",
    "LINK_MASSES",
    "LINK_RADII",
    "JOINT_CLASSES",
    "ACTUATOR_GAINS",
    "OBJECT",
    "HOME_OBJECT_POS",
    "object_T_hand",
    "home_configuration",
    "robot_xml",
    "scene_xml",
    "write_assets",
]

ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"
ROBOT_PATH = ASSETS_DIR / "dualarm.xml"
SCENE_PATH = ASSETS_DIR / "scene.xml"

# How the left hand holds the bar (chosen by docs/workspace_analysis.py): the tool axis x6 and
# joint 6's axis z6 of the left hand, in the object frame (x forward, y right hand -> left hand,
# z up). The right hand's grasp is the mirror image.
GRASP: dict[str, Any] = dict(x6=(1.0, 0.0, 0.0), z6=(0.0, 0.0, 1.0))  # "forward_z_up": tool points forward

# Links: mass [kg] and capsule radius [m]; the inertia follows from the capsule's shape.
LINK_MASSES = (0.60, 0.45, 0.55, 0.35, 0.40, 0.25)
LINK_RADII = (0.035, 0.032, 0.028, 0.026, 0.022, 0.018)

# Joint -> default class: shoulder (joints 1, 2), elbow (3, 4), wrist (5, 6).
JOINT_CLASSES = ("shoulder", "shoulder", "elbow", "elbow", "wrist", "wrist")
# Per class: position gain kp [N m/rad], velocity gain kv [N m s/rad], torque limit [N m],
# passive joint damping [N m s/rad], rotor armature [kg m^2].
ACTUATOR_GAINS = {
    "shoulder": dict(kp=150.0, kv=6.0, force=20.0, damping=0.05, armature=0.02),
    "elbow": dict(kp=100.0, kv=3.0, force=12.0, damping=0.05, armature=0.01),
    "wrist": dict(kp=50.0, kv=1.0, force=6.0, damping=0.02, armature=0.005),
}

# The carried bar: a box of half sizes [m] and mass [kg]; its grasp sites sit at the centres of
# its two end faces (y = +-half_width), where the tool tips touch it. The grasp points lie straight
# in front of the shoulders, so the bar is as long as the shoulders are apart.
OBJECT: dict[str, Any] = dict(half_size=(0.03, K.BASE_LAYOUT["shoulder_y"], 0.03), mass=0.4)
HOME_OBJECT_POS = (0.38, 0.0, 0.32)  # [m] world position of the bar's centre in the home pose


def _fmt(x) -> str:
    """Numbers with full float precision (repr), so the file encodes the D-H model exactly."""
    return " ".join(repr(float(v)) if v != 0 else "0" for v in np.ravel(x))


def object_T_hand(side: str) -> np.ndarray:
    """(4, 4) pose of the ``side`` hand's tool frame (and grasp site) in the object frame."""
    x6 = np.asarray(GRASP["x6"], float)
    z6 = np.asarray(GRASP["z6"], float)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x6, np.cross(z6, x6), z6])
    T[:3, 3] = (0.0, OBJECT["half_size"][1], 0.0)
    if side == "left":
        return T
    if side == "right":
        return K.MIRROR @ T @ K.MIRROR
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


def home_configuration() -> tuple[np.ndarray, np.ndarray]:
    """Joint angles [rad] (left (6,), right (6,)) holding the bar level at HOME_OBJECT_POS.

    Solved by IK from a fixed non-singular seed; the right arm is the mirror (q_r = -q_l).
    """
    world_T_obj = np.eye(4)
    world_T_obj[:3, 3] = HOME_OBJECT_POS
    target = np.linalg.inv(K.LEFT_ARM.world_T_base) @ world_T_obj @ object_T_hand("left")
    seed = np.deg2rad([0.0, 30.0, 0.0, 60.0, 0.0, 30.0])
    res = K.ik(K.LEFT_ARM, target, seed, pos_tol=1e-12, rot_tol=1e-7, max_iter=500, raise_on_failure=True)
    q_left = np.round(res.q, 12)
    return q_left, -q_left


def _link_xml(arm: K.DHArm, i: int, indent: str) -> str:
    """Body ``link{i+1}`` (D-H frame {i}, joint i+1) and, nested in it, the rest of the chain."""
    p, n, r = arm.name, i + 1, LINK_RADII[i]
    tip = np.array([arm.a[i], 0.0, arm.d[i]])  # origin of D-H frame {n} in this body [m]
    fromto = tip if np.linalg.norm(tip) > 0 else None
    # A link with no length (links 2 and 4) is a joint housing: a short capsule along its axis.
    geom_fromto = f"0 0 0 {_fmt(tip)}" if fromto is not None else f"0 0 {-r!r} 0 0 {r!r}"
    quat = _fmt([math.cos(arm.alpha[i] / 2), math.sin(arm.alpha[i] / 2), 0.0, 0.0])  # Rot(x, alpha)
    rng = _fmt([arm.q_min[i], arm.q_max[i]])
    lines = [
        f'{indent}<body name="{p}/link{n}" gravcomp="1">',
        f'{indent}  <joint name="{p}/joint{n}" class="{JOINT_CLASSES[i]}" range="{rng}"/>',
        f'{indent}  <geom class="link" fromto="{geom_fromto}" size="{r!r}" mass="{LINK_MASSES[i]!r}"/>',
    ]
    if n < 6:  # the child body is D-H frame {n} = Trans(z, d) Trans(x, a) Rot(x, alpha)
        lines.append(f'{indent}  <frame pos="{_fmt(tip)}" quat="{quat}">')
        lines.append(_link_xml(arm, i + 1, indent + "    "))
        lines.append(f"{indent}  </frame>")
    else:  # the tool frame {6}
        lines.append(f'{indent}  <site name="{p}/ee" class="ee" pos="{_fmt(tip)}" quat="{quat}"/>')
    lines.append(f"{indent}</body>")
    return "\n".join(lines)


def _arm_xml(arm: K.DHArm, indent: str) -> str:
    pos = arm.world_T_base[:3, 3]
    quat = mat_to_quat(arm.world_T_base[:3, :3], backend="mujoco")
    return "\n".join(
        [
            f'{indent}<body name="{arm.name}/base" pos="{_fmt(pos)}" quat="{_fmt(quat)}">',
            f'{indent}  <geom class="visual" type="cylinder" size="0.04 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.35 1"/>',
            _link_xml(arm, 0, indent + "  "),
            f"{indent}</body>",
        ]
    )


def collision_exclusions() -> list[tuple[str, str, str]]:
    """Body pairs that touch by design, as ``(body1, body2, reason)``; every other pair of robot
    bodies and the bar collides.

    MuJoCo already skips a body and its parent (adjacent links). Beyond those: each shoulder's
    first link sits in the torso; a link of zero length in the D-H table (a = d = 0: links 2 and 4,
    the joint housings) lets its two neighbours meet inside it; each hand holds an end of the bar.
    The first two kinds are in ``dualarm.xml`` (the robot alone), the hands and the bar in
    ``scene.xml``.
    """
    pairs = []
    for arm in (K.LEFT_ARM, K.RIGHT_ARM):
        p = arm.name
        pairs.append(("torso", f"{p}/link1", "the shoulder is mounted in the torso"))
        for i in range(1, 5):  # link i+1 (D-H row i) of zero length: links i and i+2 meet in it
            if arm.a[i] == 0 and arm.d[i] == 0:
                pairs.append((f"{p}/link{i}", f"{p}/link{i + 2}", f"they meet inside the joint housing link{i + 1}"))
    for arm in (K.LEFT_ARM, K.RIGHT_ARM):
        pairs.append((f"{arm.name}/link6", "object", "the hand holds this end of the bar"))
    return pairs


def _excludes_xml(robot: bool) -> str:
    rows = [
        f'    <exclude body1="{b1}" body2="{b2}"/>  <!-- {why} -->'
        for b1, b2, why in collision_exclusions()
        if (b2 != "object") == robot
    ]
    return "  <contact>\n" + "\n".join(rows) + "\n  </contact>\n"


def robot_xml() -> str:
    """The robot file (``dualarm.xml``) as text."""
    defaults = []
    for cls, g in ACTUATOR_GAINS.items():
        defaults.append(
            f'      <default class="{cls}">\n'
            f'        <joint damping="{g["damping"]!r}" armature="{g["armature"]!r}"/>\n'
            f'        <position kp="{g["kp"]!r}" kv="{g["kv"]!r}" forcerange="{-g["force"]!r} {g["force"]!r}"/>\n'
            f"      </default>"
        )
    actuators = []
    for arm in (K.LEFT_ARM, K.RIGHT_ARM):
        for i in range(6):
            j = f"{arm.name}/joint{i + 1}"
            actuators.append(
                f'    <position name="{j}" joint="{j}" class="{JOINT_CLASSES[i]}" ctrlrange="{_fmt([arm.q_min[i], arm.q_max[i]])}"/>'
            )
    arms = "\n".join(_arm_xml(arm, "      ") for arm in (K.LEFT_ARM, K.RIGHT_ARM))
    shoulder_z = K.LEFT_ARM.world_T_base[2, 3]
    torso_half_y = K.BASE_LAYOUT["shoulder_y"] - 0.02
    nl = "\n"
    return f"""<!-- Generated by `python -m dualarm_env.robot.model` from the D-H tables in dualarm_env/robot/kinematics.py.
     Do not edit by hand. Dual-arm robot of Zhuang et al., "Structure Design and Kinematic Analysis
     of Dual-arm Robot", Table 1 (left arm; the right arm is its mirror image). Units: m, kg, s, rad. -->
<mujoco model="dualarm">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="dualarm">
      <joint axis="0 0 1" limited="true"/>
      <position ctrlrange="-3.14159 3.14159"/>
      <default class="link">
        <geom type="capsule" contype="1" conaffinity="1" group="2" rgba="0.75 0.77 0.8 1"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="ee">
        <site size="0.008" group="3" rgba="1 0.4 0 1"/>
      </default>
{nl.join(defaults)}
    </default>
  </default>

  <worldbody>
    <body name="torso" childclass="dualarm">
      <geom name="torso" type="box" size="0.04 {_fmt(torso_half_y)} {_fmt(0.5 * shoulder_z)}" pos="0 0 {_fmt(0.5 * shoulder_z)}" mass="8" group="2" rgba="0.35 0.38 0.42 1"/>
{arms}
    </body>
  </worldbody>

  <!-- Links and torso collide with each other (and with the bar, in scene.xml), except: -->
{_excludes_xml(robot=True)}
  <actuator>
{nl.join(actuators)}
  </actuator>
</mujoco>
"""


# The "overview" camera: from the front left, above the task region, looking at the point between
# the torso and the task centre so that both arms, the bar and the goal box fill the frame.
OVERVIEW_CAMERA = {"pos": (0.82, -0.52, 0.66), "target": (0.2, 0.0, 0.3)}


def _look_at(pos, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """MJCF ``xyaxes`` (camera x and y axes, 6 numbers) of a camera at ``pos`` looking at ``target``."""
    pos, target, up = (np.asarray(v, float) for v in (pos, target, up))
    forward = (target - pos) / np.linalg.norm(target - pos)
    x = np.cross(forward, up)
    x /= np.linalg.norm(x)
    return np.round(np.concatenate([x, np.cross(x, forward)]), 4)


def scene_xml() -> str:
    """The scene file (``scene.xml``) as text; it includes ``dualarm.xml``."""
    hs = OBJECT["half_size"]
    q_left, q_right = home_configuration()
    lT, rT = object_T_hand("left"), object_T_hand("right")
    obj_pos = np.asarray(HOME_OBJECT_POS, float)
    qpos = np.concatenate([q_left, q_right, obj_pos, [1.0, 0.0, 0.0, 0.0]])
    ctrl = np.concatenate([q_left, q_right])
    return f"""<!-- Generated by `python -m dualarm_env.robot.model`. Do not edit by hand. -->
<mujoco model="dualarm scene">
  <include file="dualarm.xml"/>

  <statistic center="0.2 0 0.4" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20" offwidth="640" offheight="480"/>
  </visual>

  <!-- Rendering cost: no shadows and no floor reflection (software OpenGL renders ~4x faster). -->
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.55 0.65 0.75" rgb2="0.15 0.2 0.25" width="32" height="512"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0"/>
  </asset>

  <worldbody>
    <light pos="0.3 0 1.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <camera name="front" pos="1.1 -0.6 0.8" xyaxes="0.48 0.88 0 -0.3 0.16 0.94"/>
    <camera name="overview" pos="{_fmt(OVERVIEW_CAMERA["pos"])}" xyaxes="{_fmt(_look_at(OVERVIEW_CAMERA["pos"], OVERVIEW_CAMERA["target"]))}"/>
    <body name="object" pos="{_fmt(obj_pos)}">
      <freejoint name="object"/>
      <geom name="object" type="box" size="{_fmt(hs)}" mass="{OBJECT["mass"]!r}" rgba="0.85 0.45 0.15 1"/>
      <site name="object/left_grasp" pos="{_fmt(lT[:3, 3])}" quat="{_fmt(mat_to_quat(lT[:3, :3], backend="mujoco"))}" size="0.006" group="3"/>
      <site name="object/right_grasp" pos="{_fmt(rT[:3, 3])}" quat="{_fmt(mat_to_quat(rT[:3, :3], backend="mujoco"))}" size="0.006" group="3"/>
    </body>
    <body name="goal" mocap="true" pos="{_fmt(obj_pos)}">
      <geom name="goal" type="box" size="{_fmt(hs)}" contype="0" conaffinity="0" group="1" rgba="0.2 0.8 0.3 0.3"/>
    </body>
  </worldbody>

  <!-- The bar collides with the robot, except with the hand holding each end: -->
{_excludes_xml(robot=False)}
  <equality>
    <weld name="left/grasp" site1="left/ee" site2="object/left_grasp" solref="0.006 1" solimp="0.95 0.99 0.001"/>
    <weld name="right/grasp" site1="right/ee" site2="object/right_grasp" solref="0.006 1" solimp="0.95 0.99 0.001"/>
  </equality>

  <keyframe>
    <key name="home" qpos="{_fmt(qpos)}" ctrl="{_fmt(ctrl)}" mpos="{_fmt(obj_pos)}" mquat="1 0 0 0"/>
  </keyframe>
</mujoco>
"""


def write_assets(directory: Path | str = ASSETS_DIR) -> list[Path]:
    """Write ``dualarm.xml`` and ``scene.xml`` into ``directory``; return their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in (("dualarm.xml", robot_xml()), ("scene.xml", scene_xml())):
        path = directory / name
        tmp = path.with_suffix(".xml.tmp")
        tmp.write_text(text)
        tmp.replace(path)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for path in write_assets():
        print(f"wrote {path}")
