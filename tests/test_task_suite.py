"""The task suite: ``DualArmCarryHard-v0`` and ``DualArmCarryHeavy-v0`` are ``DualArmCarry-v0`` made
with an env preset (``configs/env/hard.yaml``, ``heavy.yaml``), ``DualArmCarryMovingGoal-v0`` and
``DualArmCarryWaypoints-v0``, ``DualArmCarryObstacle-v0`` and ``DualArmCarryDisturbance-v0`` are tasks of their own (``envs/moving_goal``,
``envs/waypoints``, ``envs/obstacle``, ``envs/disturbance``;
docs/details.md, "Task suite"), and ``DualArmCarry-v0`` stays what it was."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dualarm_env
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.envs.carry.params import PAYLOAD_MASS_LIMITS, EnvParams
from dualarm_env.envs.carry.scripted import QuinticCartesianPolicy  # dualarm_env.policies.QuinticCartesianPolicy
from dualarm_env.envs.carry.tasks import TASK_PRESETS

PRESETS = ("DualArmCarryHard-v0", "DualArmCarryHeavy-v0")
SUITE = (
    *PRESETS,
    "DualArmCarryMovingGoal-v0",
    "DualArmCarryWaypoints-v0",
    "DualArmCarryObstacle-v0",
    "DualArmCarryDisturbance-v0",
)

#: What the presets' header comments and docs/details.md say each id changes from the defaults.
DOCUMENTED = {
    "DualArmCarry-v0": {},
    "DualArmCarryHard-v0": dict(task="hard", object_mass_range=(0.2, 0.8), com_offset_range=0.03),
    "DualArmCarryMovingGoal-v0": {},
    "DualArmCarryWaypoints-v0": {},
    "DualArmCarryObstacle-v0": {},
    "DualArmCarryDisturbance-v0": {},
    "DualArmCarryHeavy-v0": dict(
        object_mass_range=(0.9, 1.0),
        com_offset_range=0.01,
        grip_force_limit=7.2,
        grip_torque_limit=1.15,
        max_object_speed=0.3,
        max_object_angular_speed=1.0,
        max_joint_speed=2.0,
    ),
}


def _changed(params: EnvParams) -> dict:
    default = EnvParams()
    return {
        f.name: getattr(params, f.name)
        for f in dataclasses.fields(params)
        if getattr(params, f.name) != getattr(default, f.name)
    }


@pytest.mark.parametrize("env_id", ("DualArmCarry-v0", *SUITE))
def test_each_id_is_registered_with_its_entry_point_preset_and_horizon(env_id):
    spec, t = gym.spec(env_id), dualarm_env.TASK_SUITE[env_id]
    assert spec.entry_point == t.entry_point
    long = ("DualArmCarryWaypoints-v0", "DualArmCarryObstacle-v0")
    assert spec.max_episode_steps == t.max_episode_steps == (500 if env_id in long else 250)
    assert spec.kwargs == ({} if t.config is None else {"config": t.config})
    assert [w.name for w in spec.additional_wrappers] == ["sync_horizon"]
    env = gym.make(env_id)
    try:  # the TimeLimit's length reaches the env's elapsed-time observation
        assert env.unwrapped.max_episode_steps == t.max_episode_steps
    finally:
        env.close()
    # and an env built without the TimeLimit's marker (Minari's recover_environment) has it from its task
    module, name = t.entry_point.split(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    bare = cls(**spec.kwargs)
    try:
        assert bare.max_episode_steps == t.max_episode_steps
    finally:
        bare.close()


@pytest.mark.parametrize("env_id", ("DualArmCarry-v0", *SUITE))
def test_parameters_are_what_the_doc_says(env_id):
    env = gym.make(env_id)
    try:
        assert _changed(env.unwrapped.params) == DOCUMENTED[env_id]
    finally:
        env.close()


def test_the_default_id_is_unchanged():
    env = gym.make("DualArmCarry-v0")
    try:
        assert env.unwrapped.params == EnvParams()
        assert gym.spec("DualArmCarry-v0").kwargs == {}
    finally:
        env.close()
    # the bitwise check of its rollouts against the recorded ones is tests/test_golden_rollouts.py


def test_heavy_stays_inside_the_supported_payloads():
    p = gym.make("DualArmCarryHeavy-v0").unwrapped.params
    lo, hi = PAYLOAD_MASS_LIMITS
    assert lo <= p.object_mass_range[0] <= p.object_mass_range[1] <= hi
    assert p.grip_force_limit < EnvParams().grip_force_limit and p.grip_torque_limit < EnvParams().grip_torque_limit


@pytest.mark.parametrize("env_id", SUITE)
def test_check_env(env_id):
    env = gym.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", PRESETS)
def test_explicit_arguments_beat_the_preset(env_id):
    env = gym.make(env_id, action_mode="object", com_offset_range=0.0)
    try:
        assert env.unwrapped.params.action_mode == "object" and env.unwrapped.params.com_offset_range == 0.0
        assert env.unwrapped.params.task == DOCUMENTED[env_id].get("task", "default")
    finally:
        env.close()


def test_hard_draws_starts_and_goals_outside_the_default_box():
    env = gym.make("DualArmCarryHard-v0")
    u = env.unwrapped
    half_default = np.asarray(TASK_PRESETS["default"]["pos_half_range"])
    half_hard = np.asarray(TASK_PRESETS["hard"]["pos_half_range"])
    center = np.asarray(TASK_PRESETS["hard"]["center"])
    outside, tilted = 0, 0
    try:
        for seed in range(30):
            env.reset(seed=seed)
            for pos, quat in (u.object_pose(), u.goal_pose()):
                d = np.abs(np.asarray(pos) - center)
                assert np.all(d <= half_hard + 0.01)  # the bar sags a few mm under its payload at reset
                outside += bool(np.any(d > half_default + 0.01))
                tilted += 2 * math.degrees(math.acos(min(1.0, abs(float(quat[0]))))) > 10.0 + 1.0
    finally:
        env.close()
    assert outside >= 10 and tilted >= 10


def _carry(env_id: str, seed: int, duration_scale: float, **kwargs) -> tuple[dict, list[dict], np.ndarray]:
    """A Cartesian quintic carry in object mode: (last info, every info, last observation)."""
    env = gym.make(env_id, action_mode="object", **kwargs)
    try:
        policy = QuinticCartesianPolicy(env, duration_scale=duration_scale)
        obs, _ = env.reset(seed=seed)
        infos, start = [], True
        while True:
            action, _ = policy.predict(obs, episode_start=np.array([start]))
            start = False
            obs, _, terminated, truncated, info = env.step(action)
            infos.append(info)
            if terminated or truncated:
                return info, infos, obs
    finally:
        env.close()


def test_heavy_a_fast_plan_breaks_the_grasp_a_slow_one_carries():
    seed = 0
    fast, fast_infos, obs = _carry("DualArmCarryHeavy-v0", seed, 0.6)
    assert fast["grasp_broken"] and not fast["is_success"] and len(fast_infos) < 30
    assert fast["reward_drop"] < 0
    # the break is the grip limit's, and the agent observes the wrench that broke it
    p = gym.make("DualArmCarryHeavy-v0").unwrapped.params
    f, t = obs[OBS["grasp_force"]], obs[OBS["grasp_torque"]]
    assert np.max(f) > p.grip_force_limit or np.max(t) > p.grip_torque_limit
    np.testing.assert_allclose(f, np.asarray(fast["grasp_force"], dtype=np.float32), rtol=1e-6)
    slow, slow_infos, _ = _carry("DualArmCarryHeavy-v0", seed, 1.5)
    assert slow["is_success"] and not any(i["grasp_broken"] for i in slow_infos)
    # the same fast plan carries the default's light bar with the heavy task's grasp and speed limits
    light, _, _ = _carry("DualArmCarryHeavy-v0", seed, 0.6, object_mass_range=(0.3, 0.5), com_offset_range=0.02)
    assert light["is_success"] and not light["grasp_broken"]


@pytest.mark.parametrize("env_id", SUITE)
def test_a_training_run_records_the_tasks_own_parameters(env_id):
    """dualarm-train's run record (env_kwargs_effective) is what the env made with that id uses:
    a suite id's registered preset counts (heavy: the 7.2 N grip), explicit arguments beat it."""
    from dualarm_env.learning.config import effective_env_kwargs, env_arguments

    recorded = effective_env_kwargs(env_id, {"action_mode": "object"})
    env = gym.make(env_id, action_mode="object")
    made = env.unwrapped.params.as_dict()
    env.close()
    for k, v in made.items():
        if k != "max_episode_steps":
            assert recorded[k] == (list(v) if isinstance(v, tuple) else v), k
    assert recorded["max_episode_steps"] == gym.spec(env_id).max_episode_steps
    assert "grip_force_limit" in env_arguments(env_id)  # the env's parameters, checked before training
    assert effective_env_kwargs(env_id, {"grip_force_limit": 9.0})["grip_force_limit"] == 9.0
