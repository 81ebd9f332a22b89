"""A two-agent view of ``DualArmCarry-v0``: PettingZoo ``ParallelEnv`` with a master and a slave arm.

:class:`DualArmCarryParallel` makes ``DualArmCarry-v0`` (``gymnasium.make``, so with its
TimeLimit) in a 12-D joint-rate action mode and hands each arm to one agent;
:class:`JointActionEnv` turns it back into one Gymnasium env (both agents' observations and
actions concatenated) for single-agent learners such as SB3's SAC
(``examples/train_multiagent.py``). Needs ``pettingzoo`` (tested with 1.27).

## Agents
``possible_agents = ["master", "slave"]``: ``"master"`` drives the left arm, ``"slave"`` the
right arm. Both are live from ``reset`` until the episode ends, and leave together.

## Action Space
Per agent ``Box(-1, 1, (6,), float32)``: its own arm's joint rates, ``max_joint_speed * a``
[rad/s]. The env's action is the two concatenated, master first, ``(a_master, a_slave)``:

| projection | action_mode | what the joint-rate command becomes |
|---|---|---|
| True (default) | ``"projected"`` | projected onto the closest rates that keep the closed chain (the grasp) |
| False | ``"free"`` | applied as given, no constraint: the grasp usually breaks within a few steps (the ablation) |

## Observation Space
Per agent ``Box(low, high, (46,), float32)``: the agent's own arm's joint state, the shared task
part, and its own half of the previous command; built by name from
:data:`dualarm_env.envs.carry.layout.OBS` (``"q"`` is ``q_left`` for the master, ``q_right`` for the
slave). :data:`AGENT_OBS` maps each name to its slice (``obs["slave"][AGENT_OBS["q"]]``); a test
holds this table to it:

| index | name | meaning | unit |
|---|---|---|---|
| 0-5 | q | own arm's joint angles | rad |
| 6-11 | qd | own arm's joint velocities | rad/s |
| 12-14 | object_pos | object position | m |
| 15-18 | object_quat | object orientation quaternion (w, x, y, z) | - |
| 19-21 | goal_pos | goal position | m |
| 22-25 | goal_quat | goal orientation quaternion (w, x, y, z) | - |
| 26-28 | pos_error | position error, goal - object | m |
| 29-31 | rot_error | orientation error, rotation vector from object to goal | rad |
| 32-33 | grasp_force | left, right grasp force magnitude | N |
| 34-35 | grasp_torque | left, right grasp torque magnitude | N m |
| 36 | internal_force | internal force between the hands (+ stretch, - squeeze) | N |
| 37 | grasp_error_pos | grasp position error (hands' relative pose vs. at reset) | m |
| 38 | grasp_error_rot | grasp rotation error | rad |
| 39 | elapsed | fraction of the episode elapsed, step / max_episode_steps | - |
| 40-45 | command | own half of the previous command (the agent's clipped action when action_smoothing = 0) | - |

Ranges are the env's (its docstring's table). Neither agent sees the other arm's joints: it
feels the teammate through the bar (grasp forces, internal force, grasp error). ``state()`` is
the env's full flat observation (64 entries, ``state_space``), for centralised critics.

## Rewards, Episode End, Info
Both agents get the env's reward (a shared team reward: ``sum of info["reward_<term>"]``).
``terminations[agent]`` and ``truncations[agent]`` are the env's ``terminated`` and
``truncated`` for both: termination on success or a broken grasp, truncation on a physics error
and at the TimeLimit, ``max_episode_steps`` (default 250, the registered one). Every agent's info
is a copy of the env's step info (reset: reset's info). After the end ``agents`` is empty and
``step`` raises ``ResetNeeded`` until ``reset``.

## Arguments
| argument | default | meaning |
|---|---|---|
| projection | True | True: ``action_mode="projected"``; False: ``action_mode="free"`` |
| max_episode_steps | None | the TimeLimit [steps]; None: the registered 250 |
| render_mode | None | "human", "rgb_array" or "depth_array" |
| env_kwargs | | any other :class:`~dualarm_env.envs.carry.env.DualArmCarryEnv` argument except ``action_mode`` |

``reset(seed, options)`` passes the env's reset options (``start_pose``, ``goal_pose``,
``object_mass``, ``com_offset``) on; it ignores any other key with a ``UserWarning`` (PettingZoo's
API test resets with an arbitrary option).
"""

from __future__ import annotations

import warnings
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

try:
    from pettingzoo import ParallelEnv
except ImportError as exc:  # an optional dependency
    raise ImportError("dualarm_env.views.multiagent needs PettingZoo: pip install pettingzoo") from exc

from dualarm_env.envs.carry.layout import OBS, obs_size
from dualarm_env.exceptions import InvalidInput, ResetNeeded

__all__ = ["DualArmCarryParallel", "JointActionEnv", "AGENTS", "ARM_FIELDS", "SHARED_FIELDS", "AGENT_OBS"]

AGENTS = ("master", "slave")
#: the flat observation's fields an agent's "q" and "qd" come from
ARM_FIELDS = {"master": {"q": "q_left", "qd": "qd_left"}, "slave": {"q": "q_right", "qd": "qd_right"}}
#: the task part both agents see, in order
SHARED_FIELDS = (
    "object_pos",
    "object_quat",
    "goal_pos",
    "goal_quat",
    "pos_error",
    "rot_error",
    "grasp_force",
    "grasp_torque",
    "internal_force",
    "grasp_error_pos",
    "grasp_error_rot",
    "elapsed",
)
_ARM_DOF = 6
_RESET_OPTIONS = ("start_pose", "goal_pose", "object_mass", "com_offset")


def _agent_indices(agent: str, n_obs: int) -> dict[str, np.ndarray]:
    """name -> indices into the env's flat observation (of ``n_obs`` entries) for ``agent``."""
    index = np.arange(n_obs)
    out = {name: index[OBS[field]] for name, field in ARM_FIELDS[agent].items()}
    out.update({name: index[OBS[name]] for name in SHARED_FIELDS})
    command = index[OBS["command"]]  # both arms' command, master first (the env's action order)
    k = AGENTS.index(agent)
    out["command"] = command[k * _ARM_DOF : (k + 1) * _ARM_DOF]
    return out


def _layout() -> dict[str, slice]:
    out, start = {}, 0
    for name, idx in _agent_indices("master", obs_size(2 * _ARM_DOF)).items():
        out[name] = slice(start, start + len(idx))
        start += len(idx)
    return out


#: name -> slice of an agent's observation (the same for both agents)
AGENT_OBS: dict[str, slice] = _layout()


class DualArmCarryParallel(ParallelEnv):
    """``DualArmCarry-v0`` as a PettingZoo ParallelEnv of two arms: see the module docstring."""

    metadata = {
        "name": "dualarm_carry_parallel_v0",
        "render_modes": ["human", "rgb_array", "depth_array"],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        projection: bool = True,
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ):
        if not isinstance(projection, (bool, np.bool_)):
            raise InvalidInput(f"projection={projection!r} is invalid: expected a bool")
        if "action_mode" in env_kwargs:
            raise InvalidInput(
                "DualArmCarryParallel sets action_mode itself (projection=True: 'projected', False: 'free'); "
                f"got action_mode={env_kwargs['action_mode']!r}"
            )
        self.projection = bool(projection)
        self.gym_env = gym.make(
            "DualArmCarry-v0",
            action_mode="projected" if self.projection else "free",
            max_episode_steps=max_episode_steps,
            render_mode=render_mode,
            **env_kwargs,
        )
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.gym_env.metadata["render_fps"]}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.state_space = cast(spaces.Box, self.gym_env.observation_space)  # the env's flat Box
        low, high = self.state_space.low, self.state_space.high
        n_obs = self.state_space.shape[0]
        self._index = {a: np.concatenate(list(_agent_indices(a, n_obs).values())) for a in AGENTS}
        self._observation_spaces = {
            a: spaces.Box(low[self._index[a]], high[self._index[a]], dtype=np.float32) for a in AGENTS
        }
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(_ARM_DOF,), dtype=np.float32) for a in AGENTS}
        self._state: np.ndarray | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._action_spaces:
            raise InvalidInput(f"unknown agent {agent!r}; the agents are {list(AGENTS)}")
        return agent

    def reset(self, seed: int | None = None, options: dict | None = None):
        if options is not None:
            unknown = sorted(set(options) - set(_RESET_OPTIONS))
            if unknown:
                warnings.warn(
                    f"DualArmCarryParallel.reset ignores the option(s) {unknown}; the env's are {list(_RESET_OPTIONS)}",
                    stacklevel=2,
                )
            options = {k: v for k, v in options.items() if k in _RESET_OPTIONS}
        flat, info = self.gym_env.reset(seed=seed, options=options)
        self.agents = list(AGENTS)
        return self._split(flat), {a: dict(info) for a in AGENTS}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise ResetNeeded("the episode has ended (or not begun): call reset() before step()")
        if set(actions) != set(self.agents):
            raise InvalidInput(f"step needs one action per live agent {self.agents}, got actions for {sorted(actions)}")
        parts = []
        for agent in AGENTS:
            a = np.asarray(actions[agent], dtype=np.float64)
            if a.shape != (_ARM_DOF,):
                raise InvalidInput(f"the {agent}'s action must have shape ({_ARM_DOF},), got shape {a.shape}")
            parts.append(a)
        flat, reward, terminated, truncated, info = self.gym_env.step(np.concatenate(parts))  # master first
        observations = self._split(flat)
        rewards = {a: float(reward) for a in AGENTS}
        terminations = {a: bool(terminated) for a in AGENTS}
        truncations = {a: bool(truncated) for a in AGENTS}
        infos = {a: dict(info) for a in AGENTS}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        self._state = flat
        return {a: flat[self._index[a]] for a in AGENTS}  # fancy indexing: copies

    def state(self) -> np.ndarray:
        """The env's flat observation (a copy), for centralised critics."""
        if self._state is None:
            raise ResetNeeded("call reset() before state()")
        return self._state.copy()

    def render(self):
        return self.gym_env.render()

    def close(self):
        self.gym_env.close()


class JointActionEnv(gym.Env):
    """A team ParallelEnv seen as one Gymnasium env: one controller acts for every agent.

    Observation: the agents' observations concatenated in ``possible_agents`` order (a ``Box``);
    action: their actions concatenated in the same order. Reward: the team reward (every agent
    must get the same; otherwise ``InvalidInput``); ``terminated``/``truncated``: the agents' (they
    must end together); info: the first agent's. For :class:`DualArmCarryParallel` this is a
    centralised joint-action learner: the 12-D action is the env's ``projected``/``free`` action.

    Args:
        par_env: a ParallelEnv whose agents all have ``Box`` spaces and live for the whole episode.
    """

    def __init__(self, par_env: ParallelEnv):
        self.par_env = par_env
        self._agents = list(par_env.possible_agents)
        obs_spaces = [par_env.observation_space(a) for a in self._agents]
        act_spaces = [par_env.action_space(a) for a in self._agents]
        if not all(isinstance(s, spaces.Box) and len(s.shape) == 1 for s in obs_spaces + act_spaces):
            raise InvalidInput("JointActionEnv needs 1-D Box observation and action spaces for every agent")
        self._splits = np.cumsum([s.shape[0] for s in act_spaces])[:-1]
        self.observation_space = spaces.Box(
            np.concatenate([s.low for s in obs_spaces]), np.concatenate([s.high for s in obs_spaces]), dtype=np.float32
        )
        self.action_space = spaces.Box(
            np.concatenate([s.low for s in act_spaces]), np.concatenate([s.high for s in act_spaces]), dtype=np.float32
        )
        self.metadata = dict(par_env.metadata)
        self.render_mode = getattr(par_env, "render_mode", None)

    def _concat(self, observations: dict) -> np.ndarray:
        return np.concatenate([observations[a] for a in self._agents]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        observations, infos = self.par_env.reset(seed=seed, options=options)
        return self._concat(observations), infos[self._agents[0]]

    def step(self, action):
        parts = np.split(np.asarray(action), self._splits)
        observations, rewards, terminations, truncations, infos = self.par_env.step(dict(zip(self._agents, parts)))
        first = self._agents[0]
        for name, d in (("reward", rewards), ("termination", terminations), ("truncation", truncations)):
            if any(d[a] != d[first] for a in self._agents):
                raise InvalidInput(f"JointActionEnv needs one team {name} for all agents, got {d}")
        return self._concat(observations), rewards[first], terminations[first], truncations[first], infos[first]

    def render(self):
        return self.par_env.render()

    def close(self):
        self.par_env.close()
