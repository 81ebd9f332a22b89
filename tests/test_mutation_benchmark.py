"""The benchmark's counting: episode -> record (run_episode) and records -> summary row (summarize).

Fast, in-process tests against hand-computed numbers, written for the mutation run
(tools/mutation.py benchmark_report / benchmark_episodes); tests/test_benchmark.py runs the command.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.benchmark_episodes import make_env, run_episode
from dualarm_env.benchmark_report import METRICS, markdown_table, summarize, wilson_interval
from dualarm_env.layout import OBS
from dualarm_env.policies import QuinticJointPolicy, RandomPolicy

from dualarm_env import metrics

SEED = 1_000_000  # the benchmark's first seed: the joint policy succeeds on it (tests/test_benchmark.py)


# ------------------------------------------------------------------------------ records -> summary
def _record(success, broken, t, steps, pos_error, jerk):
    rec = {key: 1.0 for key, _ in METRICS}
    rec.update(
        success=success,
        grasp_broken=broken,
        time_to_success=t,
        steps=steps,
        final_pos_error=pos_error,
        rms_joint_jerk=jerk,
    )
    return rec


RECORDS = [  # success, broken, time to success, steps, final pos error, jerk (None, NaN: undefined)
    _record(True, False, 1.0, 40, 0.001, 2.0),
    _record(False, True, None, 1, 0.2, None),  # a grasp break: terminated, not a success
    _record(False, False, None, 250, 0.05, math.nan),  # the time limit
    _record(np.bool_(True), np.bool_(False), 2.0, 109, 0.003, 4.0),  # numpy booleans count the same
]


def test_summary_counts_successes_and_breaks_separately():
    row = summarize(RECORDS, policy="p", action_mode="master")
    assert (row["policy"], row["action_mode"]) == ("p", "master")  # the extra columns come first
    assert list(row)[:2] == ["policy", "action_mode"]
    assert (row["episodes"], row["successes"], row["grasp_breaks"]) == (4, 2, 1)
    assert row["success_rate"] == 0.5
    assert (row["ci_low"], row["ci_high"]) == pytest.approx((0.150039, 0.849961), abs=1e-6)  # Wilson, 2 of 4


def test_summary_means_and_stds_over_the_defined_values():
    row = summarize(RECORDS)
    # time to success over the 2 successes: mean 1.5, sample std sqrt(0.5)
    assert (row["time_to_success_mean"], row["time_to_success_n"]) == (1.5, 2)
    assert row["time_to_success_std"] == pytest.approx(math.sqrt(0.5))
    # steps over all 4: mean 100, deviations -60, -99, 150, 9: sample variance 35982 / 3
    assert (row["steps_mean"], row["steps_n"]) == (100.0, 4)
    assert row["steps_std"] == pytest.approx(math.sqrt(35982 / 3))
    assert row["final_pos_error_mean"] == pytest.approx(0.254 / 4)
    # jerk defined in 2 episodes (None and NaN are left out): mean 3, std sqrt(2)
    assert (row["rms_joint_jerk_mean"], row["rms_joint_jerk_n"]) == (3.0, 2)
    assert row["rms_joint_jerk_std"] == pytest.approx(math.sqrt(2))
    # a constant column: std 0, not undefined
    assert (row["return_mean"], row["return_std"], row["return_n"]) == (1.0, 0.0, 4)


def test_summary_time_to_rest_median_and_p90_over_the_successes():
    # the 2 successes' times 1.0 and 2.0: median 1.5, p90 1 + 0.9 (2 - 1) = 1.9; the failures have
    # no time to rest (counted as the 5 s time limit, the median would be 3.5)
    row = summarize(RECORDS)
    assert (row["time_to_rest_median"], row["time_to_rest_n"]) == (1.5, 2)
    assert row["time_to_rest_p90"] == pytest.approx(1.9)
    # 1, 2 and 4 s: median 2 (the mean: 7/3), p90 2 + 0.8 (4 - 2) = 3.6
    odd = summarize([*RECORDS, _record(True, False, 4.0, 200, 0.001, 1.0)])
    assert (odd["time_to_rest_median"], odd["time_to_rest_n"]) == (2.0, 3)
    assert odd["time_to_rest_p90"] == pytest.approx(3.6)
    assert summarize(RECORDS[1:3])["time_to_rest_median"] is None  # no success, no time to rest
    lines = markdown_table([dict(row, policy="p")], [("policy", "policy")]).splitlines()
    heads = [c.strip() for c in lines[0].strip("|").split("|")]
    cells = dict(zip(heads, (c.strip() for c in lines[2].strip("|").split("|"))))
    assert cells["time to rest [s] median [p90]"] == "1.5 [1.9] (n=2)"  # 2 of the 4 episodes
    assert heads[-2:] == ["time to rest [s] median [p90]", "jerk ratio median [p90]"]


def test_summary_of_one_and_of_no_episode():
    one = summarize(RECORDS[:1])
    assert (one["episodes"], one["successes"], one["success_rate"]) == (1, 1, 1.0)
    assert (one["steps_mean"], one["steps_std"], one["steps_n"]) == (40.0, None, 1)  # no std of one value
    broken = summarize(RECORDS[1:2])
    assert (broken["successes"], broken["grasp_breaks"], broken["success_rate"]) == (0, 1, 0.0)
    assert (broken["time_to_success_mean"], broken["time_to_success_n"]) == (None, 0)
    assert (broken["rms_joint_jerk_mean"], broken["rms_joint_jerk_std"]) == (None, None)
    none = summarize([])
    assert (none["episodes"], none["successes"], none["grasp_breaks"], none["success_rate"]) == (0, 0, 0, None)
    assert (none["ci_low"], none["ci_high"]) == (0.0, 1.0)
    assert all(none[f"{k}_n"] == 0 and none[f"{k}_mean"] is None for k, _ in METRICS)


@pytest.mark.parametrize(
    "k, n, expected",
    [
        (2, 4, (0.150039, 0.849961)),
        (1, 3, (0.061492, 0.792340)),
        (3, 4, (0.300642, 0.954413)),
        (1, 1, (0.206549, 1.0)),
        (0, 1, (0.0, 0.793451)),
    ],
)
def test_wilson_interval_hand_computed(k, n, expected):
    # (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.959964
    assert wilson_interval(k, n) == pytest.approx(expected, abs=1e-6)


def test_wilson_interval_bounds():
    assert wilson_interval(0, -1) == (0.0, 1.0)
    with pytest.raises(ValueError, match=r"successes=-1 must be in \[0, n=3\]"):
        wilson_interval(-1, 3)
    with pytest.raises(ValueError, match=r"successes=4 must be in \[0, n=3\]"):
        wilson_interval(4, 3)
    lo, hi = wilson_interval(5, 10, z=1.0)  # another z: p +- 0.5/(1.1) * sqrt(0.025 + 0.0025)
    assert (lo, hi) == pytest.approx((0.5 - math.sqrt(0.0275) / 1.1, 0.5 + math.sqrt(0.0275) / 1.1))


# ------------------------------------------------------------------------------ episode -> record
class _Zero:
    """SB3-style policy: zero action (the arms hold still)."""

    def __init__(self, env):
        self.shape = env.action_space.shape

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(self.shape, dtype=np.float32), None


def _by_hand(env, policy, seed, options=None):
    """The episode stepped here: observations, actions, rewards, infos (``env.states``: the
    simulated joint angles and velocities, (steps + 1, 24))."""
    obs, _ = env.reset(seed=seed, options=options)
    hist, actions, rewards, infos = [obs], [], [], []
    d = env.unwrapped.data
    env.states = [np.concatenate([d.qpos[:12], d.qvel[:12]])]
    start = True
    while True:
        a, _ = policy.predict(obs, state=None, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        hist.append(obs)
        env.states.append(np.concatenate([d.qpos[:12], d.qvel[:12]]))
        actions.append(np.asarray(a, dtype=float))
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            return np.asarray(hist, dtype=float), np.asarray(actions), rewards, infos


def test_a_grasp_break_is_recorded_as_a_break_not_a_success():
    env = make_env({"grip_force_limit": 1e-3}, 250)  # breaks both grasps on the first step
    rec, trace = run_episode(env, _Zero(env), SEED)
    assert trace is None
    assert (rec["success"], rec["grasp_broken"], rec["steps"], rec["time_to_success"]) == (False, True, 1, None)
    hist, _, rewards, infos = _by_hand(env, _Zero(env), SEED)
    assert rec["seed"] == SEED and isinstance(rec["seed"], int)
    assert rec["return"] == pytest.approx(rewards[0]) and rewards[0] < -40  # the drop penalty (50)
    assert rec["final_pos_error"] == infos[0]["pos_error"]
    assert rec["final_rot_error"] == pytest.approx(math.degrees(infos[0]["rot_error"]))
    force = abs(infos[0]["internal_force"])
    assert rec["peak_internal_force"] == rec["mean_internal_force"] == pytest.approx(force) and force > 0
    # 2 samples: no jerk (needs 4), 1 action: no action change (needs 2); undefined, not NaN
    assert rec["rms_joint_jerk"] is None and rec["object_ldlj"] is None and rec["action_change"] is None
    assert rec["physics_error"] is None


def test_the_first_success_is_timed_and_the_record_matches_the_episode():
    # terminate_on_success off: the episode runs to its time limit, success is its first step in tolerance
    env = make_env({"terminate_on_success": False}, 150)
    rec, trace = run_episode(env, QuinticJointPolicy(env), SEED, keep_trace=True)
    hist, actions, rewards, infos = _by_hand(env, QuinticJointPolicy(env), SEED)
    first = next(i for i, info in enumerate(infos) if info["is_success"]) + 1  # steps until the success
    assert 1 < first < 150
    assert (rec["success"], rec["grasp_broken"], rec["steps"]) == (True, False, 150)
    assert rec["time_to_success"] == pytest.approx(first * 0.02)
    dt = 0.02
    p, states = hist[:, OBS["object_pos"]], np.asarray(env.states)
    q, qd = states[:, :12], states[:, 12:]  # the motion simulated, not the float32 observation
    forces = [abs(info["internal_force"]) for info in infos]
    path = np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))
    assert rec["final_pos_error"] == infos[-1]["pos_error"]
    assert rec["final_rot_error"] == pytest.approx(math.degrees(infos[-1]["rot_error"]))
    assert rec["peak_internal_force"] == pytest.approx(max(forces))
    assert rec["mean_internal_force"] == pytest.approx(np.mean(forces))
    assert rec["return"] == pytest.approx(sum(rewards))
    assert rec["rms_joint_jerk"] == pytest.approx(metrics.rms_joint_jerk(q, dt))
    assert rec["object_ldlj"] == pytest.approx(metrics.log_dimensionless_jerk(p, dt))
    assert rec["action_change"] == pytest.approx(metrics.mean_squared_action_change(actions))
    assert rec["path_length"] == pytest.approx(path)
    assert rec["path_ratio"] == pytest.approx(path / np.linalg.norm(hist[0, OBS["goal_pos"]] - p[0]))
    assert rec["joint_energy"] == pytest.approx(np.sum(qd[1:] ** 2) * dt)
    # the trace: the reset observation and every step, master arm and object
    assert (trace["seed"], trace["success"], trace["steps"], trace["grasp_broken"]) == (SEED, True, 150, False)
    np.testing.assert_allclose(trace["t"], np.arange(151) * dt)
    np.testing.assert_array_equal(trace["q_master"], hist[:, OBS["q_left"]])
    np.testing.assert_array_equal(trace["qd_master"], hist[:, OBS["qd_left"]])
    np.testing.assert_array_equal(trace["p"], p)


def test_a_time_limit_is_neither_a_success_nor_a_break():
    env = make_env({}, 5)
    rec, _ = run_episode(env, None, SEED)  # None: a RandomPolicy seeded with the episode's seed
    again, _ = run_episode(env, None, SEED)
    assert (rec["success"], rec["grasp_broken"], rec["steps"], rec["time_to_success"]) == (False, False, 5, None)
    assert rec == again  # the same seed draws the same actions
    assert rec["rms_joint_jerk"] is not None and rec["action_change"] > 0


def test_wilson_interval_of_all_or_no_successes_is_exactly_closed():
    # mutant: without the `successes == n` case, 10/10 gives 0.9999999999999999 (rounding), and a
    # success rate of 1 would show an interval that excludes it
    for n in (1, 3, 10, 13, 25, 100):
        assert wilson_interval(n, n)[1] == 1.0
        assert wilson_interval(0, n)[0] == 0.0


class _PhysicsErrorOnStep(gym.Wrapper):
    """Truncates the episode on step ``n`` with a physics error, as the env does on a MuJoCo warning."""

    def __init__(self, env, n):
        super().__init__(env)
        self.n, self.k = n, 0

    def reset(self, **kw):
        self.k = 0
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.k += 1
        if self.k == self.n:
            info = dict(info, physics_error="MuJoCo warning: mjWARN_BADQACC")
            trunc = True
        return obs, r, term, trunc, info


def test_a_physics_error_is_recorded():
    # mutants: physics_error=None / info.get(<another key>)
    env = _PhysicsErrorOnStep(make_env({}, 250), 3)
    rec, _ = run_episode(env, _Zero(env), SEED)
    assert (rec["steps"], rec["success"], rec["physics_error"]) == (3, False, "MuJoCo warning: mjWARN_BADQACC")


def test_the_reset_options_reach_the_env():
    # mutants: reset(options=None) / options dropped: the fixed payload of --mass / the sweep
    env = make_env({}, 3)
    heavy, _ = run_episode(env, _Zero(env), SEED, {"object_mass": 0.9, "com_offset": np.zeros(3)})
    u = env.unwrapped
    assert u.model.body_mass[u.model.body("object").id] == 0.9
    light, _ = run_episode(env, _Zero(env), SEED, {"object_mass": 0.1, "com_offset": np.zeros(3)})
    assert heavy["peak_internal_force"] != light["peak_internal_force"]


def test_random_actions_are_seeded_with_the_episode_seed():
    # mutant: RandomPolicy(env) without the seed (every episode would draw seed 0's actions)
    env = make_env({}, 5)
    rec, _ = run_episode(env, None, SEED)
    same, _ = run_episode(env, RandomPolicy(env, seed=SEED), SEED)
    other, _ = run_episode(env, RandomPolicy(env, seed=0), SEED)
    assert rec == same
    assert rec["action_change"] != other["action_change"]


def test_a_learned_policy_acts_deterministically():
    # mutants: predict(deterministic=None / False / default): SAC would sample its actions
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC

    env = make_env({}, 6)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, buffer_size=10, seed=0)
    first, _ = run_episode(env, model, SEED)
    second, _ = run_episode(env, model, SEED)
    assert first == second
