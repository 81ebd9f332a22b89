"""A goal-conditioned view of ``DualArmCarry-v0`` for hindsight experience replay (HER).

:class:`GoalConditionedCarry` wraps the env (made with ``gymnasium.make``, any action mode) and
gives the ``Dict`` observation Gymnasium-Robotics' goal envs use, with the
``compute_reward(achieved_goal, desired_goal, info)`` that SB3's ``HerReplayBuffer`` calls to
relabel stored transitions; :func:`make_goal_env` makes both in one call. Quaternions are
(w, x, y, z), MuJoCo's order; everything is in the world frame.

## Observation
``Dict`` with three entries:

| key | shape | dtype | meaning |
|---|---|---|---|
| ``observation`` | (45,) or (51,) | float32 | the env's flat observation without its goal entries (below) |
| ``achieved_goal`` | (7,) | float64 | the bar's pose: position [m] in +-5, quaternion, entries in +-1 |
| ``desired_goal`` | (7,) | float64 | the goal pose, same layout |

``observation`` keeps every field of :data:`dualarm_env.envs.carry.layout.OBS_FIELDS` except
:data:`GOAL_FIELDS` (``goal_pos``, ``goal_quat``, ``pos_error``, ``rot_error``), in the same
order: under HER a relabelled transition gets a new ``desired_goal`` but its ``observation``
is stored as it was, so any goal entry left in it would contradict the new goal. The policy
sees the goal through ``desired_goal`` only. :attr:`GoalConditionedCarry.observation_layout`
maps each kept field's name to its slice in ``observation`` (the bar's pose stays in it too).

The two goal entries are float64 and read from the simulator (the bar's qpos, the env's goal),
not from the float32 observation, so that ``compute_reward`` reproduces the env's reward to
round-off (the float32 position alone would be off by ~1e-7 m, i.e. ~5e-7 in reward). They are
clipped to the ranges of the env's ``object_pos`` and ``object_quat`` fields; no pose within the
arms' reach (under 1 m from the origin) meets the clip.
SB3's buffers store each ``Dict`` entry in its space's dtype, so they keep the float64.

## Reward and what HER can relabel
The reward is the env's, unchanged: ``sum of info["reward_<term>"]`` (see
:class:`~dualarm_env.envs.carry.env.DualArmCarryEnv`). ``compute_reward`` splits it in two:

* :data:`GOAL_TERMS` ``pos``, ``rot``, ``success``: functions of (achieved, desired), recomputed:
  ``pos = -pos_weight |p_d - p_a|``, ``rot = -rot_weight angle(q_d q_a^*)`` (the angle between
  the orientations, in [0, pi], the same for q and -q), ``success = success_weight`` when the
  position error is below ``success_pos_tol``, the angle below ``success_rot_tol_deg``, both
  grasps are intact after the step and (``success_criterion="rest"``) the bar is at rest on that
  step. The grasp state and the bar's speeds are the transition's: ``info["grasp_broken"]``,
  ``info["object_speed"]``, ``info["object_angular_speed"]``. A dwell over several steps in
  tolerance of the *relabelled* goal is history, not a function of one transition, so this view
  needs ``rest_dwell`` of at most one control step: :func:`make_goal_env` sets ``rest_dwell=0``
  (in tolerance and at rest on the step), and wrapping an env with a longer dwell is refused.
* :data:`TRANSITION_TERMS` ``action_rate``, ``joint_jerk``, ``internal_force``, ``drop``,
  ``collision``, ``command_jerk``: they depend on the actions, the joints and the contacts, not on the goal, and
  are taken from the stored ``info["reward_<term>"]`` as they were.

HER's assumption holds: the goal is a collision-free ghost (a mocap body), so the dynamics do
not depend on it, and a transition is as valid under any goal. What HER does not relabel: the
``done`` flag (SB3 keeps the stored one: an episode that ended on success stays ended, and a
relabelled success does not end its episode), ``info["is_success"]`` and the other info entries,
and the stored ``observation`` (goal-free, so nothing in it is stale).

``compute_reward`` takes one transition (goals of shape (7,) and one info dict: returns a
float) or a batch (goals of shape (..., 7), broadcast against each other, and infos as a
sequence or object array of dicts of the batch's shape, or one dict for all: returns an array).
SB3's ``HerReplayBuffer`` passes ``next_obs["achieved_goal"]`` (n, 7), the new goals (n, 7) and
a 1-D object array of the stored info dicts; it stores those infos only with
``replay_buffer_kwargs=dict(copy_info_dict=True)``, without which it passes empty dicts and
``compute_reward`` raises ``InvalidInput`` saying so.

Wrappers between the env and this one must leave the flat observation, the reward and the
step's info as the env returns them (``gymnasium.make``'s TimeLimit, order enforcing and
passive checker do); wrappers outside it are free (SB3's Monitor, DummyVecEnv). Example::

    from stable_baselines3 import SAC, HerReplayBuffer
    env = make_goal_env(max_episode_steps=100)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(copy_info_dict=True, n_sampled_goal=4, goal_selection_strategy="future"))
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.carry.layout import OBS, OBS_FIELDS
from dualarm_env.envs.carry.reward import at_rest, goal_terms, in_tolerance
from dualarm_env.exceptions import InvalidInput

__all__ = [
    "GoalConditionedCarry",
    "make_goal_env",
    "pose_errors",
    "GOAL_FIELDS",
    "OBSERVATION_FIELDS",
    "GOAL_TERMS",
    "TRANSITION_TERMS",
]

#: fields of the flat observation that depend on the goal: left out of ``observation``
GOAL_FIELDS = ("goal_pos", "goal_quat", "pos_error", "rot_error")
#: fields of the flat observation kept in ``observation``, in order
OBSERVATION_FIELDS = tuple(f.name for f in OBS_FIELDS if f.name not in GOAL_FIELDS)
#: reward terms recomputed from (achieved_goal, desired_goal) and the grasp state
GOAL_TERMS = ("pos", "rot", "success")
#: reward terms taken from the stored transition's info
TRANSITION_TERMS = ("action_rate", "joint_jerk", "internal_force", "drop", "collision", "command_jerk")

_INFO_KEYS = tuple(f"reward_{t}" for t in TRANSITION_TERMS) + ("grasp_broken", "object_speed", "object_angular_speed")
_GOAL_SIZE = 7  # position (3) [m] + quaternion (4) (w, x, y, z)


def pose_errors(achieved_goal, desired_goal) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and rotation angle [rad] from the achieved to the desired pose.

    Args:
        achieved_goal, desired_goal: (..., 7) poses, position [m] + quaternion (w, x, y, z);
            broadcast against each other.

    Returns ``(|p_d - p_a|, angle(q_d q_a^*))`` of the broadcast batch shape, the angle in
    [0, pi]: what the env computes (``info["pos_error"]``, ``info["rot_error"]``).
    """
    a = np.asarray(achieved_goal, dtype=np.float64)
    d = np.asarray(desired_goal, dtype=np.float64)
    pos_err = np.linalg.norm(d[..., :3] - a[..., :3], axis=-1)
    # q_d q_a^*: scalar part w, vector part v = w_a v_d - w_d v_a - v_d x v_a
    w_a, v_a = a[..., 3], a[..., 4:7]
    w_d, v_d = d[..., 3], d[..., 4:7]
    w = w_a * w_d + np.sum(v_a * v_d, axis=-1)
    v = w_a[..., None] * v_d - w_d[..., None] * v_a - np.cross(v_d, v_a)
    rot_err = 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))
    return pos_err, rot_err


class GoalConditionedCarry(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """``DualArmCarry-v0`` with a ``Dict`` observation and ``compute_reward``: see the module docstring.

    Args:
        env: a ``DualArmCarry-v0`` (``gymnasium.make``), possibly inside wrappers that leave its
            observation, reward and info as they are.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)  # lets env.spec remake it (Gymnasium's check_env does)
        gym.ObservationWrapper.__init__(self, env)
        base = env.unwrapped
        if not isinstance(base, DualArmCarryEnv):
            raise InvalidInput(f"GoalConditionedCarry wraps a DualArmCarryEnv, got {type(base).__name__}")
        flat = base.observation_space
        if not isinstance(flat, spaces.Box) or env.observation_space != flat:
            raise InvalidInput(
                "GoalConditionedCarry needs the env's flat observation: a wrapper between the env and it "
                f"changed the observation space to {env.observation_space}"
            )
        self._base = base
        index = np.arange(flat.shape[0])
        self._keep = np.concatenate([index[OBS[name]] for name in OBSERVATION_FIELDS])
        self.observation_layout: dict[str, slice] = {}
        start = 0
        for name in OBSERVATION_FIELDS:
            size = len(index[OBS[name]])
            self.observation_layout[name] = slice(start, start + size)
            start += size
        p = base.params
        if p.success_criterion == "rest" and base.dwell_steps > 1:
            raise InvalidInput(
                f"GoalConditionedCarry needs a success HER can relabel from one transition, but rest_dwell="
                f"{p.rest_dwell} s spans {base.dwell_steps} control steps: make the env with rest_dwell=0 "
                "(make_goal_env does) or success_criterion='pass_through'"
            )
        self._rest = p.success_criterion == "rest"
        self._rest_speeds = (p.rest_linear_speed, p.rest_angular_speed)
        self._params = p
        self._pos_tol, self._rot_tol = p.success_pos_tol, math.radians(p.success_rot_tol_deg)
        low, high = flat.low, flat.high
        pose = np.concatenate([index[OBS["object_pos"]], index[OBS["object_quat"]]])
        self._goal_low, self._goal_high = low[pose].astype(np.float64), high[pose].astype(np.float64)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(low[self._keep], high[self._keep], dtype=np.float32),
                "achieved_goal": spaces.Box(self._goal_low, self._goal_high, dtype=np.float64),
                "desired_goal": spaces.Box(self._goal_low, self._goal_high, dtype=np.float64),
            }
        )

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        obj_pos, obj_quat = self._base.object_pose()
        goal_pos, goal_quat = self._base.goal_pose()
        # Clipped to the env's own observation ranges, which a bar in the arms' reach (< 1 m) and a
        # unit quaternion never leave: the clip only removes a quaternion's last-bit overshoot.
        lo, hi = self._goal_low, self._goal_high
        return {
            "observation": observation[self._keep],
            "achieved_goal": np.clip(np.concatenate([obj_pos, obj_quat]), lo, hi),
            "desired_goal": np.clip(np.concatenate([goal_pos, goal_quat]), lo, hi),
        }

    def goal_terms(self, achieved_goal, desired_goal, grasp_intact, at_rest=True) -> dict[str, np.ndarray]:
        """The :data:`GOAL_TERMS` as ``{"reward_<term>": array}`` for (..., 7) goals and
        (broadcastable) booleans ``grasp_intact`` (both grasps held after the step) and
        ``at_rest`` (the bar below the rest speeds on the step; ignored for "pass_through")."""
        pos_err, rot_err = pose_errors(achieved_goal, desired_goal)
        success = in_tolerance(pos_err, rot_err, np.asarray(grasp_intact, dtype=bool), self._pos_tol, self._rot_tol)
        if self._rest:
            success = success & np.asarray(at_rest, dtype=bool)
        r_pos, r_rot, r_success = goal_terms(pos_err, rot_err, np.asarray(success), self._params)
        return {"reward_pos": r_pos, "reward_rot": r_rot, "reward_success": r_success}

    def compute_reward(self, achieved_goal, desired_goal, info) -> float | np.ndarray:
        """The env's reward for goals (7,) or (..., 7) and the step's info (a dict, or dicts of
        the batch's shape): the goal terms recomputed, the transition terms from ``info``.

        Returns a float for one transition, else an array of the broadcast batch shape.
        """
        a = _goals("achieved_goal", achieved_goal)
        d = _goals("desired_goal", desired_goal)
        kept, intact, speeds = _transition_part(info)
        rest = at_rest(speeds[..., 0], speeds[..., 1], *self._rest_speeds)
        try:
            shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1], kept.shape)
        except ValueError as exc:
            raise InvalidInput(
                f"compute_reward: achieved_goal {a.shape}, desired_goal {d.shape} and info {kept.shape} "
                "do not broadcast to one batch"
            ) from exc
        terms = self.goal_terms(a, d, intact, rest)
        reward = terms["reward_pos"] + terms["reward_rot"] + terms["reward_success"] + kept
        return float(reward) if shape == () else np.broadcast_to(reward, shape).copy()


def _goals(name: str, x) -> np.ndarray:
    g = np.asarray(x, dtype=np.float64)
    if g.ndim == 0 or g.shape[-1] != _GOAL_SIZE:
        raise InvalidInput(
            f"compute_reward: {name} must have shape (7,) or (..., 7) (position [m], quaternion), got {g.shape}"
        )
    return g


def _transition_part(info) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sum of the transition terms, both grasps intact, (linear, angular) bar speed) from one
    info dict or a batch of them."""
    if isinstance(info, Mapping):
        one_kept, one_intact, one_speeds = _one_info(info)
        return np.asarray(one_kept), np.asarray(one_intact), np.asarray(one_speeds)
    infos = np.asarray(info, dtype=object)  # a list or an object array of dicts (SB3: 1-D)
    rows = [_one_info(i) for i in infos.flat]
    kept = np.array([k for k, _, _ in rows], dtype=np.float64).reshape(infos.shape)
    intact = np.array([ok for _, ok, _ in rows], dtype=bool).reshape(infos.shape)
    speeds = np.array([v for _, _, v in rows], dtype=np.float64).reshape(infos.shape + (2,))
    return kept, intact, speeds


def _one_info(info: Any) -> tuple[float, bool, tuple[float, float]]:
    if not isinstance(info, Mapping):
        raise InvalidInput(f"compute_reward: info must be a dict or a batch of dicts, got {type(info).__name__}")
    missing = [k for k in _INFO_KEYS if k not in info]
    if missing:
        raise InvalidInput(
            f"compute_reward needs the step's info, which has {list(_INFO_KEYS)}; this one lacks {missing}. "
            "With SB3's HerReplayBuffer pass replay_buffer_kwargs=dict(copy_info_dict=True)"
        )
    kept = sum(info[f"reward_{t}"] for t in TRANSITION_TERMS)
    return (
        float(kept),
        not bool(info["grasp_broken"]),
        (float(info["object_speed"]), float(info["object_angular_speed"])),
    )


def make_goal_env(*, max_episode_steps: int | None = None, **env_kwargs: Any) -> GoalConditionedCarry:
    """``GoalConditionedCarry(gymnasium.make("DualArmCarry-v0", max_episode_steps=..., **env_kwargs))``.

    Args:
        max_episode_steps: the TimeLimit [steps] (None: the registered 250); the env's
            elapsed-time observation follows it.
        env_kwargs: arguments of :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` (``action_mode``,
            ``config``, the weights, ``render_mode`` ...).
    """
    env_kwargs.setdefault("rest_dwell", 0.0)  # a per-transition success (see the module docstring)
    return GoalConditionedCarry(gym.make("DualArmCarry-v0", max_episode_steps=max_episode_steps, **env_kwargs))
