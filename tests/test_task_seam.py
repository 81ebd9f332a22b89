"""The task seam (dualarm_env.envs.task): a new task, its own start and goal, reward, success
and observation entry, built here without touching the carry package, runs on the shared env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.carry.layout import ObsField
from dualarm_env.envs.carry.tasks import pose_table
from dualarm_env.envs.task import StepState, Task

LIFT = 0.03  # [m]


class LiftTask(Task):
    """Lift the bar 3 cm straight up from a table pose; any orientation counts."""

    obs_fields = (ObsField("height_to_go", 1, "m", -1.0, 1.0, "goal height - bar height"),)

    def sample_poses(self, rng, T_start, q_start):
        poses, qs = pose_table("default")
        i = int(rng.integers(len(poses)))
        T = np.eye(4)
        T[:3, 3] = poses[i, :3]
        T[:3, :3] = np.eye(3) if T_start is None else T_start[:3, :3]
        T_goal = T.copy()
        T_goal[2, 3] += LIFT
        return T, qs[i].copy(), T_goal

    def reward(self, s: StepState):
        dz = self.to_go()
        success = abs(dz) < 0.005 and s.both_grasps
        terms = {"reward_height": -10.0 * abs(dz), "reward_success": 5.0 if success else 0.0}
        return sum(terms.values()), {**terms, "is_success": success}, success

    def to_go(self) -> float:
        return float(self.env.goal_pose()[0][2] - self.env.object_pose()[0][2])

    def observe(self, out):
        out[0] = self.to_go()


class LiftEnv(DualArmCarryEnv):
    task_class = LiftTask


gym.register("DualArmLiftTest-v0", entry_point=LiftEnv, max_episode_steps=150)


def lift(env, seed):
    obs, _ = env.reset(seed=seed)
    for _ in range(150):
        obs, r, term, trunc, info = env.step(np.array([0, 0, np.clip(obs[-1] / 0.01, -1, 1), 0, 0, 0]))
        if term or trunc:
            return obs, r, term, info
    return obs, r, term, info


def test_a_new_task_runs_on_the_shared_env_with_its_own_rules():
    env = gym.make("DualArmLiftTest-v0", action_mode="object")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (59,) and env.observation_space.shape == (59,)  # 58 shared + its one entry
    assert obs[-1] == pytest.approx(LIFT, abs=3e-3)  # the bar sags a little while it settles
    assert obs[-1] == pytest.approx(env.unwrapped.goal_pose()[0][2] - obs[26], abs=1e-6)
    for seed in range(3):
        obs, r, term, info = lift(env, seed)
        assert term and info["is_success"] and abs(obs[-1]) < 0.005
        assert set(k for k in info if k.startswith("reward_")) == {"reward_height", "reward_success"}
        assert r == pytest.approx(info["reward_height"] + 5.0)
        assert not info["in_tolerance"] if "in_tolerance" in info else True  # the carry's rule is not used
        assert info["grasp_force"][0] > 0  # the shared measurements are still reported


def test_the_carry_task_is_the_default():
    env = gym.make("DualArmCarry-v0")
    from dualarm_env.envs.carry.task import CarryTask

    assert type(env.unwrapped.task_impl) is CarryTask and env.observation_space.shape == (58,)
