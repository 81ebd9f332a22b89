"""Named layouts of the observation and of the step kernels' measurement vector.

The observation is a flat ``Box`` (what SB3 expects), but its layout is defined once, here, by
name: :data:`OBS_FIELDS` is the table of the env docstring (name, size, unit, range, meaning);
:data:`OBS` maps each name to its slice. The env, the compiled kernels, the scripted policies,
the benchmark and the tools index observations through these names, never through literal
numbers. The last field, ``command``, has 6 or 12 entries (the action's size).

``MEAS_*`` are the indices of :func:`dualarm_env.envs.carry.measure.observe`'s measurement vector (float64,
:data:`MEAS_SIZE` entries). Numba reads these module constants when it compiles the kernels.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "ObsField",
    "OBS_FIELDS",
    "RESIDUAL_FIELDS",
    "OBS",
    "OBS_FIXED_SIZE",
    "OBS_GOAL_POSE",
    "obs_size",
    "obs_bounds",
    "residual_slices",
    "FILTER_FIELD",
    "INTEGRATOR_FIELD",
    "filter_slice",
    "MEAS_SIZE",
]


class ObsField(NamedTuple):
    name: str
    size: int  # -1: the action's size
    unit: str
    low: float
    high: float
    meaning: str


_2PI = 2 * math.pi
OBS_FIELDS: tuple[ObsField, ...] = (
    ObsField("q_left", 6, "rad", -_2PI, _2PI, "left (master) joint angles"),
    ObsField("q_right", 6, "rad", -_2PI, _2PI, "right (slave) joint angles"),
    ObsField("qd_left", 6, "rad/s", -50.0, 50.0, "left joint velocities"),
    ObsField("qd_right", 6, "rad/s", -50.0, 50.0, "right joint velocities"),
    ObsField("object_pos", 3, "m", -5.0, 5.0, "object position"),
    ObsField("object_quat", 4, "-", -1.0, 1.0, "object orientation quaternion (w, x, y, z)"),
    ObsField("goal_pos", 3, "m", -5.0, 5.0, "goal position"),
    ObsField("goal_quat", 4, "-", -1.0, 1.0, "goal orientation quaternion (w, x, y, z)"),
    ObsField("pos_error", 3, "m", -10.0, 10.0, "position error, goal - object"),
    ObsField("rot_error", 3, "rad", -math.pi, math.pi, "orientation error, rotation vector from object to goal"),
    ObsField("grasp_force", 2, "N", 0.0, 1e4, "left, right grasp force magnitude"),
    ObsField("grasp_torque", 2, "N m", 0.0, 1e4, "left, right grasp torque magnitude"),
    ObsField("internal_force", 1, "N", -1e4, 1e4, "internal force between the hands (+ stretch, - squeeze)"),
    ObsField("grasp_error_pos", 1, "m", 0.0, 10.0, "grasp position error (hands' relative pose vs. at reset)"),
    ObsField("grasp_error_rot", 1, "rad", 0.0, math.pi, "grasp rotation error"),
    ObsField("elapsed", 1, "-", 0.0, 1.0, "fraction of the episode elapsed, step / max_episode_steps"),
    ObsField("command", -1, "-", -1.0, 1.0, "previous command c_t (the clipped action when action_smoothing = 0)"),
)


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for f in OBS_FIELDS:
        out[f.name] = slice(start, None) if f.size < 0 else slice(start, start + f.size)
        start += max(f.size, 0)
    return out


#: name -> slice of the observation; scalars are 1-long slices (``obs[OBS["elapsed"]][0]``).
OBS: dict[str, slice] = _slices()
OBS["q"] = slice(OBS["q_left"].start, OBS["q_right"].stop)  # both arms' angles
OBS["qd"] = slice(OBS["qd_left"].start, OBS["qd_right"].stop)
OBS_FIXED_SIZE = OBS["command"].start  # entries before the command (52)
#: The goal pose's entries: position [m] then quaternion (7; an index array, ``obs[OBS_GOAL_POSE]``).
OBS_GOAL_POSE = np.r_[OBS["goal_pos"], OBS["goal_quat"]]


#: Appended after ``command`` when the action is a residual on a scripted carry (``residual_base``).
RESIDUAL_FIELDS: tuple[ObsField, ...] = (
    ObsField("base_action", -1, "-", -1.0, 1.0, "the scripted carry's action for the next step (action units)"),
    ObsField("plan_phase", 1, "-", 0.0, 1.0, "time since reset over the base plan's duration, clipped to 1"),
)


#: Appended last with a two-stage action low-pass (``action_filter_order=2``).
FILTER_FIELD = ObsField("filter_state", -1, "-", -1.0, 1.0, "the action low-pass's first stage d_t")


#: Appended last with the jerk integrator (``action_integrator="jerk"``), in the same place.
INTEGRATOR_FIELD = ObsField(
    "command_rate", -1, "-", -1.0, 1.0, "the integrator's command rate dc/dt over command_max_acceleration"
)


def obs_size(n_act: int, residual: bool = False, second_order: bool = False) -> int:
    return OBS_FIXED_SIZE + n_act + (n_act + 1 if residual else 0) + (n_act if second_order else 0)


def filter_slice(n_act: int, residual: bool = False) -> slice:
    """Slice of ``filter_state`` (the last field) for an action of ``n_act`` entries."""
    start = obs_size(n_act, residual)
    return slice(start, start + n_act)


def residual_slices(n_act: int) -> dict[str, slice]:
    """Slices of the residual fields for an action of ``n_act`` entries."""
    start = OBS_FIXED_SIZE + n_act
    return {"base_action": slice(start, start + n_act), "plan_phase": slice(start + n_act, start + n_act + 1)}


def obs_bounds(n_act: int, residual: bool = False, second_order: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of the observation for an action of ``n_act`` entries (``second_order``:
    with the trailing ``filter_state`` or ``command_rate`` field, which have the same bounds)."""
    fields = OBS_FIELDS + (RESIDUAL_FIELDS if residual else ()) + ((FILTER_FIELD,) if second_order else ())
    sizes = [n_act if f.size < 0 else f.size for f in fields]
    low = np.concatenate([np.full(n, f.low) for n, f in zip(sizes, fields)]).astype(np.float32)
    high = np.concatenate([np.full(n, f.high) for n, f in zip(sizes, fields)]).astype(np.float32)
    return low, high


# Integer offsets for the compiled kernels (numba freezes module constants at compile time).
OBS_Q = OBS["q_left"].start
OBS_QD = OBS["qd_left"].start
OBS_OBJECT = OBS["object_pos"].start  # object position then quaternion: 7 entries
OBS_GOAL = OBS["goal_pos"].start  # goal position then quaternion: 7 entries
OBS_MEAS = OBS["pos_error"].start  # the first MEAS_OBSERVED measurements, in order
OBS_ELAPSED = OBS["elapsed"].start
OBS_COMMAND = OBS["command"].start

# The measurement vector of measure.observe, by name.
MEAS_DP = 0  # 3: goal - object position [m]
MEAS_DR = 3  # 3: rotation vector object -> goal [rad]
MEAS_FORCE_L = 6  # left grasp force magnitude [N]
MEAS_FORCE_R = 7
MEAS_TORQUE_L = 8  # left grasp torque magnitude [N m]
MEAS_TORQUE_R = 9
MEAS_F_INT = 10  # internal force [N]
MEAS_GRASP_POS = 11  # grasp position error [m]
MEAS_GRASP_ROT = 12  # grasp rotation error [rad]
MEAS_OBSERVED = 13  # entries 0-12 are observed, at OBS_MEAS
MEAS_POS_ERR = 13  # |dp| [m]
MEAS_ROT_ERR = 14  # |dr| [rad]
MEAS_JERK_SQ = 15  # sum of squared joint jerks [rad^2/s^6]
MEAS_ACTION_RATE = 16  # |a - a_prev|^2
MEAS_SIZE = 17

assert OBS_ELAPSED - OBS_MEAS == MEAS_OBSERVED, "the observed measurements must be contiguous"
