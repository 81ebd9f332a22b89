"""DualArmCarryParallel against PettingZoo's API and seed tests, the single-agent env it wraps
(same seed, concatenated actions), MuJoCo's joint names, and the projection ablation;
JointActionEnv against Gymnasium's and SB3's checkers; the training example in a subprocess."""

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from dualarm_env.layout import OBS
from dualarm_env.multiagent import AGENT_OBS, AGENTS, SHARED_FIELDS, DualArmCarryParallel, JointActionEnv
from dualarm_env.tasks import pose_table

import dualarm_env
from dualarm_env.exceptions import InvalidInput, ResetNeeded

ARM_PREFIX = {"master": "left/", "slave": "right/"}  # MuJoCo's names of each agent's arm
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_multiagent.py"


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, 6).astype(np.float32) for a in env.agents}


def arm_addresses(model, agent):
    """qpos and qvel addresses and actuator ids of the agent's arm, by MuJoCo name."""
    names = [f"{ARM_PREFIX[agent]}joint{i}" for i in range(1, 7)]
    return (
        np.array([model.joint(n).qposadr[0] for n in names]),
        np.array([model.joint(n).dofadr[0] for n in names]),
        np.array([model.actuator(n).id for n in names]),
    )


def test_parallel_api_test_passes_through_truncation():
    from pettingzoo.test import parallel_api_test

    env = DualArmCarryParallel()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=300)  # > 250: the TimeLimit ends the episodes
    # the API test resets once with options={"options": 1}, which reset ignores with a warning
    messages = [str(w.message) for w in caught if "ignores the option(s) ['options']" not in str(w.message)]
    assert messages == []


@pytest.mark.parametrize("projection", [True, False])
def test_parallel_seed_test_passes(projection):
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: DualArmCarryParallel(projection=projection), num_cycles=50)


def test_deterministic_under_a_seed_and_seeds_differ():
    def run(seed):
        env = DualArmCarryParallel()
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs["master"], obs["slave"]]
        for _ in range(30):
            obs, *_ = env.step(random_actions(env, rng))
            out += [obs["master"], obs["slave"]]
        return np.array(out)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_layout_table_in_the_docstring_matches_agent_obs():
    import dualarm_env.multiagent as ma

    table = ma.__doc__.split("## Observation Space")[1].split("##")[0]
    rows = re.findall(r"^\| (\d+)(?:-(\d+))? \| (\w+) \|", table, re.M)
    assert [name for *_, name in rows] == list(AGENT_OBS)
    for first, last, name in rows:
        s = AGENT_OBS[name]
        assert (int(first), int(last or first)) == (s.start, s.stop - 1), name
    env = DualArmCarryParallel()
    for agent in AGENTS:
        assert env.observation_space(agent).shape == (list(AGENT_OBS.values())[-1].stop,)


@pytest.mark.parametrize("projection", [True, False])
def test_each_agent_sees_its_own_arm_and_the_shared_task(projection):
    """Joint state against MuJoCo's qpos/qvel by joint name; the task part against the env's
    flat observation (state()); the command part against the agent's own previous action."""
    env = DualArmCarryParallel(projection=projection, terminate_on_grasp_break=False)
    obs, _ = env.reset(seed=1)
    model, data = env.gym_env.unwrapped.model, env.gym_env.unwrapped.data
    rng = np.random.default_rng(1)
    previous = {a: np.zeros(6) for a in AGENTS}
    for _ in range(10):
        flat = env.state()
        for agent in AGENTS:
            qpos_adr, dof_adr, _ = arm_addresses(model, agent)
            o = obs[agent]
            np.testing.assert_allclose(o[AGENT_OBS["q"]], data.qpos[qpos_adr], atol=1e-6)
            np.testing.assert_allclose(o[AGENT_OBS["qd"]], np.clip(data.qvel[dof_adr], -50, 50), atol=1e-4)
            for name in SHARED_FIELDS:
                np.testing.assert_array_equal(o[AGENT_OBS[name]], flat[OBS[name]], err_msg=name)
            np.testing.assert_allclose(o[AGENT_OBS["command"]], previous[agent], atol=1e-7)
        actions = random_actions(env, rng)
        obs, *_ = env.step(actions)
        previous = actions


@pytest.mark.parametrize("projection", [True, False])
def test_matches_the_single_agent_env_with_concatenated_actions(projection):
    """Same seed, actions (master, slave) concatenated into the gym env's 12-D action: the same
    team reward for both agents, terminations, truncations, infos and state."""
    mode = "projected" if projection else "free"
    ref = gym.make("DualArmCarry-v0", action_mode=mode)
    env = DualArmCarryParallel(projection=projection)
    flat, _ = ref.reset(seed=2)
    env.reset(seed=2)
    np.testing.assert_array_equal(env.state(), flat)
    rng = np.random.default_rng(2)
    steps = 0
    while env.agents:
        actions = random_actions(env, rng)
        flat, reward, terminated, truncated, info = ref.step(np.concatenate([actions["master"], actions["slave"]]))
        _, rewards, terminations, truncations, infos = env.step(actions)
        np.testing.assert_array_equal(env.state(), flat)
        for agent in AGENTS:
            assert rewards[agent] == reward
            assert terminations[agent] == terminated and truncations[agent] == truncated
            assert infos[agent] == info and infos[agent] is not infos["slave" if agent == "master" else "master"]
        steps += 1
    assert steps > 0 and (terminated or truncated)


@pytest.mark.parametrize("projection", [True, False])
def test_master_action_drives_the_left_arm(projection):
    """A master-only command moves the left arm's servo targets; the right arm's follow only
    with projection on (the closed chain), and stay put with it off."""
    env = DualArmCarryParallel(projection=projection)
    env.reset(seed=3)
    model, data = env.gym_env.unwrapped.model, env.gym_env.unwrapped.data
    left, right = (arm_addresses(model, a)[2] for a in AGENTS)
    before = data.ctrl.copy()
    env.step({"master": np.full(6, 0.2, np.float32), "slave": np.zeros(6, np.float32)})
    moved = np.abs(data.ctrl - before)
    assert moved[left].max() > 1e-3
    if projection:
        assert moved[right].max() > 1e-3
    else:
        np.testing.assert_array_equal(moved[right], 0.0)


def test_projection_keeps_the_grasp_and_its_ablation_breaks_it():
    broken = {}
    for projection in (True, False):
        env = DualArmCarryParallel(projection=projection)
        env.reset(seed=6)
        rng = np.random.default_rng(6)
        broken[projection] = False
        for _ in range(50):
            _, _, terminations, _, infos = env.step(random_actions(env, rng))
            if terminations["master"]:
                broken[projection] = infos["master"]["grasp_broken"]
                break
    assert broken == {True: False, False: True}


def test_time_limit_truncates_both_agents():
    """250 steps by default (zero actions hold the bar: nothing else ends the episode)."""
    for horizon, env in ((250, DualArmCarryParallel()), (20, DualArmCarryParallel(max_episode_steps=20))):
        obs, _ = env.reset(seed=0)
        zero = {a: np.zeros(6, np.float32) for a in AGENTS}
        for t in range(1, horizon + 1):
            assert env.agents == list(AGENTS)
            obs, _, terminations, truncations, _ = env.step(zero)
            assert not any(terminations.values())
            assert all(truncations.values()) == (t == horizon)
        assert env.agents == []
        assert obs["master"][AGENT_OBS["elapsed"]][0] == pytest.approx(1.0)
        with pytest.raises(ResetNeeded):
            env.step(zero)


def test_reset_options_reach_the_env():
    p = pose_table("default")[0][9]
    env = DualArmCarryParallel()
    obs, infos = env.reset(seed=0, options={"start_pose": p, "goal_pose": p})
    np.testing.assert_allclose(obs["slave"][AGENT_OBS["goal_pos"]], p[:3], atol=1e-6)
    assert infos["master"]["pos_error"] < 0.01
    with pytest.warns(UserWarning, match="ignores the option"):
        env.reset(seed=0, options={"goal": p})


def test_bad_input_is_refused():
    env = DualArmCarryParallel()
    with pytest.raises(ResetNeeded):
        env.step({a: np.zeros(6) for a in AGENTS})
    env.reset(seed=0)
    with pytest.raises(InvalidInput, match="one action per live agent"):
        env.step({"master": np.zeros(6)})
    with pytest.raises(InvalidInput, match=r"slave's action must have shape \(6,\)"):
        env.step({"master": np.zeros(6), "slave": np.zeros(7)})
    with pytest.raises(InvalidInput, match="unknown agent"):
        env.action_space("left")
    with pytest.raises(InvalidInput, match="sets action_mode itself"):
        DualArmCarryParallel(action_mode="master")
    with pytest.raises(InvalidInput, match="projection"):
        DualArmCarryParallel(projection="no")


def test_joint_action_env_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env

    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(JointActionEnv(DualArmCarryParallel()), skip_render_check=True)
        sb3.check_env(JointActionEnv(DualArmCarryParallel()), warn=True)


def test_joint_action_env_is_the_parallel_env_concatenated():
    par = DualArmCarryParallel()
    joint = JointActionEnv(DualArmCarryParallel())
    obs, _ = par.reset(seed=8)
    jobs, _ = joint.reset(seed=8)
    rng = np.random.default_rng(8)
    for _ in range(20):
        np.testing.assert_array_equal(jobs, np.concatenate([obs["master"], obs["slave"]]))
        a = rng.uniform(-1, 1, 12).astype(np.float32)
        obs, rewards, *_ = par.step({"master": a[:6], "slave": a[6:]})
        jobs, reward, *_ = joint.step(a)
        assert reward == rewards["master"]


def test_training_example_runs_in_a_subprocess(tmp_path):
    pytest.importorskip("stable_baselines3")
    # the subprocess imports the package under test, wherever it is installed from
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(Path(dualarm_env.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]),
    )
    cmd = [sys.executable, str(EXAMPLE), "--steps", "300", "--seed", "3", "--out", "runs", "--eval-episodes", "1"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    [run] = (tmp_path / "runs").iterdir()
    assert run.name.startswith("DualArmCarryParallel__sac__3__")
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml", "eval.yaml", "model.zip"]
    import yaml
    from stable_baselines3 import SAC

    results = yaml.safe_load((run / "eval.yaml").read_text())
    assert results["episodes"] == 1 and 0.0 <= results["success_rate"] <= 1.0
    model = SAC.load(run / "model.zip", device="cpu")
    assert model.num_timesteps == 300 and model.action_space.shape == (12,)
