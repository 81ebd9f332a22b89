"""The parameters of ``DualArmCarry-v0``: one frozen, validated dataclass.

Precedence, everywhere: the defaults below < an env preset (``config=``, a shipped name such as
``"hard"`` or a YAML path) < explicit keyword arguments. ``EnvParams.build(config, **overrides)``
applies it; the env keeps the result as ``env.params`` and exposes each field as a read-only
attribute (``env.closure_gain``): parameters are fixed at construction, and assigning one
raises ``AttributeError``. Make a new env, e.g. ``DualArmCarryEnv(**{**asdict(env.params), "closure_gain": 5})``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.control.modes import MODE_NAMES
from dualarm_env.exceptions import InvalidInput

__all__ = [
    "EnvParams",
    "ACTION_MODES",
    "ACTION_INTEGRATORS",
    "RESIDUAL_BASES",
    "SUCCESS_CRITERIA",
    "PARAM_NAMES",
    "PAYLOAD_MASS_LIMITS",
    "COM_OFFSET_LIMIT",
    "PHYSICS_TIMESTEP",
    "ReadOnlyParam",
]

ACTION_MODES = MODE_NAMES  # the registered action modes' names (dualarm_env.control.modes)
ACTION_INTEGRATORS = (None, "jerk")
# residual bases and the action modes each supports (the scripted planners' modes)
RESIDUAL_BASES = {"cartesian": ("object", "master"), "joint": ("master", "projected"), "via": ("object", "master")}
SUCCESS_CRITERIA = ("rest", "pass_through")
PHYSICS_TIMESTEP = 0.001  # [s], the scene's <option timestep> (a test holds the two together)
# The payloads the model supports [kg], and the largest centre-of-mass offset per axis [m]. Beyond
# them the servos (torque limits 20 / 12 / 6 N m) cannot hold the bar: from about 1 kg random
# actions break the grasp, and a break can then blow the simulation up; from about 2 kg the arms
# already sag out of control while settling at reset (measured: docs/details.md, "Payload range").
PAYLOAD_MASS_LIMITS = (0.01, 1.0)
COM_OFFSET_LIMIT = 0.04


def _p(default: Any, doc: str):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class EnvParams:
    """Every argument of :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` except rendering and ``config``."""

    action_mode: str = _p("master", "one of " + ", ".join(f'"{m}"' for m in ACTION_MODES))
    task: str = _p("default", 'task preset name ("default", "hard")')
    frame_skip: int = _p(20, "physics steps (1 ms each) per control step")
    max_joint_speed: float = _p(1.0, "joint rate at action 1 [rad/s]")
    max_object_speed: float = _p(0.15, 'object speed at action 1, "object" mode [m/s]')
    max_object_angular_speed: float = _p(0.5, 'object angular speed at action 1, "object" mode [rad/s]')
    closure_gain: float = _p(10.0, "grasp-error feedback gain k [1/s]")
    action_smoothing: float = _p(0.0, "low-pass coefficient b of the action, in [0, 1); 0 = off")
    action_filter_order: int = _p(
        1, "stages of the action low-pass (1 or 2, each with coefficient b); 2 observes the first"
    )
    action_integrator: str | None = _p(
        None, 'None, or "jerk": the action is the command\'s jerk, integrated (dualarm_env.control.integrator)'
    )
    command_max_acceleration: float = _p(3.0, 'with action_integrator="jerk": the command rate limit A [1/s]')
    command_max_jerk: float = _p(20.0, 'with action_integrator="jerk": the jerk at action 1, J [1/s^2]')
    pos_weight: float = _p(5.0, "weight of the position error term [per m]")
    rot_weight: float = _p(1.0, "weight of the orientation error term [per rad]")
    success_weight: float = _p(10.0, "success bonus")
    action_rate_weight: float = _p(0.05, "weight of the action-rate term")
    joint_jerk_weight: float = _p(2e-8, "weight of the joint-jerk term [per (rad/s^3)^2]")
    command_jerk_weight: float = _p(0.0, 'weight of the command-jerk term (action_integrator="jerk")')
    internal_force_weight: float = _p(0.01, "weight of the internal-force term [per N]")
    drop_weight: float = _p(50.0, "penalty when a grasp breaks")
    collision_weight: float = _p(50.0, "penalty on a step with a self-collision (robot-robot or robot-bar contact)")
    success_pos_tol: float = _p(0.01, "success position tolerance [m]")
    success_rot_tol_deg: float = _p(5.0, "success orientation tolerance [deg]")
    success_criterion: str = _p("rest", '"rest": in tolerance and at rest for rest_dwell; "pass_through": in tolerance')
    rest_linear_speed: float = _p(0.01, "the bar is at rest below this linear speed [m/s]")
    rest_angular_speed: float = _p(0.05, "the bar is at rest below this angular speed [rad/s]")
    rest_dwell: float = _p(0.1, "how long the bar must stay in tolerance and at rest [s]")
    terminate_on_success: bool = _p(True, "end the episode on success")
    terminate_on_grasp_break: bool = _p(True, "end the episode when a grasp breaks (off: carry on with the other hand)")
    terminate_on_collision: bool = _p(True, "end the episode on a self-collision")
    grip_force_limit: float = _p(30.0, "grasp force that breaks a hand's grasp [N]")
    grip_torque_limit: float = _p(3.0, "grasp torque that breaks a hand's grasp [N m]")
    object_mass_range: tuple[float, float] = _p((0.3, 0.5), "payload mass range [kg]")
    com_offset_range: float = _p(0.02, "payload centre-of-mass offset half range [m]")
    joint_noise_std: float = _p(0.0, "encoder noise on the observed joint angles, N(0, std) per step [rad]")
    joint_bias_std: float = _p(0.0, "encoder bias on the observed joint angles, N(0, std) per joint per episode [rad]")
    observation_delay: int = _p(0, "the observation is this many control steps old [steps]")
    action_latency: int = _p(0, "a command reaches the servos this many control steps late [steps]")
    actuator_gain_spread: float = _p(0.0, "servo gains kp, kv scaled by U(1 - s, 1 + s) per actuator per episode")
    damping_spread: float = _p(0.0, "joint damping scaled by U(1 - s, 1 + s) per joint per episode")
    object_friction_range: tuple[float, float] | None = _p(
        None, "bar's sliding friction U(low, high) per episode; None: the model's"
    )
    residual_base: str | None = _p(
        None,
        'None, or the scripted quintic carry the action corrects: "cartesian", "joint" or "via" (dualarm_env.envs.carry.residual)',
    )
    residual_scale: float = _p(0.2, "the agent's action spans base +- residual_scale (action units), in (0, 1]")
    residual_duration_scale: float = _p(1.0, "the base plan's duration, times the planner's default, in (0, 4]")
    max_episode_steps: int | None = _p(
        None,
        "horizon of the elapsed-time observation [steps]; None: the TimeLimit's under gymnasium.make, else 250",
    )

    def __post_init__(self) -> None:
        for key in ("object_mass_range", "object_friction_range"):  # YAML has no tuples
            if isinstance(getattr(self, key), list):
                object.__setattr__(self, key, tuple(getattr(self, key)))
        _validate(self)
        object.__setattr__(self, "object_mass_range", tuple(float(v) for v in self.object_mass_range))
        object.__setattr__(self, "frame_skip", int(self.frame_skip))
        object.__setattr__(self, "action_filter_order", int(self.action_filter_order))
        object.__setattr__(self, "observation_delay", int(self.observation_delay))
        object.__setattr__(self, "action_latency", int(self.action_latency))
        if self.object_friction_range is not None:
            object.__setattr__(self, "object_friction_range", tuple(float(v) for v in self.object_friction_range))
        if self.max_episode_steps is not None:
            object.__setattr__(self, "max_episode_steps", int(self.max_episode_steps))
        object.__setattr__(self, "terminate_on_success", bool(self.terminate_on_success))
        object.__setattr__(self, "terminate_on_grasp_break", bool(self.terminate_on_grasp_break))
        object.__setattr__(self, "terminate_on_collision", bool(self.terminate_on_collision))

    @classmethod
    def build(cls, config: str | Path | None = None, **overrides: Any) -> EnvParams:
        """Defaults < the preset ``config`` (shipped name or YAML path) < ``overrides``."""
        from dualarm_env.common.config import load_env_config

        unknown = sorted(set(overrides) - set(PARAM_NAMES))
        if unknown:
            raise InvalidInput(
                f"unknown DualArmCarryEnv argument(s) {unknown}; allowed: {sorted(PARAM_NAMES)} "
                "and config, render_mode, width, height, camera_name"
            )
        values: dict[str, Any] = {}
        source = None
        if config is not None:
            values, source = load_env_config(config, allowed=set(PARAM_NAMES))
        values.update(overrides)
        try:
            return cls(**values)
        except InvalidInput as exc:
            if source is not None and any(k in str(exc) for k in values if k not in overrides):
                raise InvalidInput(f"{exc} (from env config {str(source)!r})") from exc
            raise

    def as_dict(self) -> dict[str, Any]:
        """The parameters as plain YAML-able data (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EnvParams))


def _finite_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool) and math.isfinite(x)


def _need(p: EnvParams) -> Callable[[bool, str, str], None]:
    """``need(cond, key, expected)``: raise InvalidInput naming ``key``, its value and what was expected."""

    def need(cond: bool, key: str, expected: str) -> None:
        if not cond:
            raise InvalidInput(f"{key}={getattr(p, key)!r} is invalid: expected {expected}")

    return need


def _validate(p: EnvParams) -> None:
    """Every parameter's type and range, and the combinations and model limits they must respect."""
    _validate_action_and_reward(p)
    _validate_episode_and_robot(p)


def _validate_action_and_reward(p: EnvParams) -> None:
    from dualarm_env.envs.carry.tasks import TASK_PRESETS

    need = _need(p)
    need(p.action_mode in ACTION_MODES, "action_mode", f"one of {ACTION_MODES}")
    need(isinstance(p.task, str) and p.task in TASK_PRESETS, "task", f"one of {tuple(TASK_PRESETS)}")
    need(_is_int(p.frame_skip) and p.frame_skip >= 1, "frame_skip", "an int >= 1")
    for key in (
        "max_joint_speed",
        "max_object_speed",
        "max_object_angular_speed",
        "success_pos_tol",
        "success_rot_tol_deg",
        "grip_force_limit",
        "grip_torque_limit",
    ):
        need(_finite_number(getattr(p, key)) and getattr(p, key) > 0, key, "a finite number > 0")
    for key in (
        "closure_gain",
        "pos_weight",
        "rot_weight",
        "success_weight",
        "action_rate_weight",
        "joint_jerk_weight",
        "command_jerk_weight",
        "internal_force_weight",
        "drop_weight",
        "com_offset_range",
        "collision_weight",
        "joint_noise_std",
        "joint_bias_std",
    ):
        need(_finite_number(getattr(p, key)) and getattr(p, key) >= 0, key, "a finite number >= 0")
    need(_finite_number(p.action_smoothing) and 0 <= p.action_smoothing < 1, "action_smoothing", "a number in [0, 1)")
    need(_is_int(p.action_filter_order) and p.action_filter_order in (1, 2), "action_filter_order", "1 or 2 (an int)")
    need(p.action_integrator in ACTION_INTEGRATORS, "action_integrator", 'None or "jerk"')
    for key in ("command_max_acceleration", "command_max_jerk"):
        need(_finite_number(getattr(p, key)) and getattr(p, key) > 0, key, "a finite number > 0")
    if p.action_integrator is not None:
        need(p.action_smoothing == 0, "action_smoothing", f"0 with action_integrator={p.action_integrator!r}")
        need(p.residual_base is None, "residual_base", f"None with action_integrator={p.action_integrator!r}")
    mr = p.object_mass_range
    need(
        isinstance(mr, tuple) and len(mr) == 2 and all(_finite_number(v) for v in mr) and 0 < mr[0] <= mr[1],
        "object_mass_range",
        "(low, high) with 0 < low <= high [kg]",
    )
    need(
        p.max_episode_steps is None or (_is_int(p.max_episode_steps) and p.max_episode_steps >= 1),
        "max_episode_steps",
        "None or an int >= 1",
    )


def _validate_episode_and_robot(p: EnvParams) -> None:
    need, mr = _need(p), p.object_mass_range
    for key in ("terminate_on_success", "terminate_on_grasp_break", "terminate_on_collision"):
        need(isinstance(getattr(p, key), (bool, np.bool_)), key, "a bool")
    need(p.success_criterion in SUCCESS_CRITERIA, "success_criterion", f"one of {SUCCESS_CRITERIA}")
    for key in ("rest_linear_speed", "rest_angular_speed"):
        need(_finite_number(getattr(p, key)) and getattr(p, key) > 0, key, "a finite number > 0")
    need(_finite_number(p.rest_dwell) and 0 <= p.rest_dwell <= 2.0, "rest_dwell", "a number of seconds in [0, 2]")
    for key in ("observation_delay", "action_latency"):
        need(_is_int(getattr(p, key)) and 0 <= getattr(p, key) <= 25, key, "a whole number of control steps in [0, 25]")
    for key in ("actuator_gain_spread", "damping_spread"):
        need(_finite_number(getattr(p, key)) and 0 <= getattr(p, key) <= 0.5, key, "a fraction in [0, 0.5]")
    fr = p.object_friction_range
    need(
        fr is None
        or (isinstance(fr, tuple) and len(fr) == 2 and all(_finite_number(v) for v in fr) and 0 < fr[0] <= fr[1] <= 5),
        "object_friction_range",
        "None or (low, high) with 0 < low <= high <= 5",
    )
    need(
        p.residual_base is None or p.residual_base in RESIDUAL_BASES,
        "residual_base",
        f"None or one of {tuple(RESIDUAL_BASES)}",
    )
    if p.residual_base is not None:
        modes = RESIDUAL_BASES[p.residual_base]
        need(p.action_mode in modes, "action_mode", f"one of {modes} with residual_base={p.residual_base!r}")
    need(_finite_number(p.residual_scale) and 0 < p.residual_scale <= 1, "residual_scale", "a number in (0, 1]")
    need(
        _finite_number(p.residual_duration_scale) and 0 < p.residual_duration_scale <= 4,
        "residual_duration_scale",
        "a number in (0, 4]",
    )
    lo, hi = PAYLOAD_MASS_LIMITS
    need(lo <= mr[0] and mr[1] <= hi, "object_mass_range", f"a range within the supported payloads [{lo}, {hi}] kg")
    need(
        p.com_offset_range <= COM_OFFSET_LIMIT,
        "com_offset_range",
        f"at most {COM_OFFSET_LIMIT} m (the supported centre-of-mass offset per axis)",
    )
    dt = p.frame_skip * PHYSICS_TIMESTEP
    need(
        p.closure_gain * dt <= 1.0,
        "closure_gain",
        f"at most 1 / dt = {1.0 / dt:g} 1/s for frame_skip={p.frame_skip} (the feedback may remove at "
        "most the whole grasp error in one control step; beyond it the loop overshoots, beyond 2 / dt it diverges)",
    )


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


class ReadOnlyParam:
    """``env.<name>`` reads ``env.params.<name>``; assigning raises: parameters are fixed at
    construction, so no attribute can change without taking effect."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return getattr(obj.params, self.name)

    def __set__(self, obj, value) -> None:
        if self.name == "frame_skip" and value == obj.params.frame_skip:
            return  # MujocoEnv.__init__ stores the value it was given
        raise AttributeError(
            f"{type(obj).__name__}.{self.name} is fixed at construction (env.params is a frozen EnvParams); "
            f"make a new env with {self.name}={value!r}"
        )
