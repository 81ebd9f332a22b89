"""The Ruckig baseline (:mod:`dualarm_env.envs.carry.ruckig_carry`), against independent references:
the closed-form time-optimal jerk-limited profile, the limits by finite differences of the
commanded twists, Ruckig's offline trajectory from the measured state, and the env's success test."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dualarm_env  # noqa: F401  (registers DualArmCarry-v0)
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.exceptions import InvalidInput

ruckig = pytest.importorskip("ruckig")

from dualarm_env.envs.carry.ruckig_carry import DEFAULT_LIMITS, RuckigCarryPolicy  # noqa: E402

SEEDS = [1_000_000, 1_000_001, 1_000_002]  # the benchmark's first held-out episodes
DT = 0.02


@pytest.fixture(scope="module")
def env():
    e = gym.make("DualArmCarry-v0", action_mode="object", disable_env_checker=True)
    yield e
    e.close()


def closed_form_duration(d: float, v: float, a: float, j: float) -> float:
    """Rest-to-rest time-optimal duration of a 1-D move of length d under |v|, |a|, |j| limits.

    The velocity ramps are symmetric: a ramp to speed u takes T(u) = u/a + a/j if u >= a^2/j
    (acceleration saturates), else 2 sqrt(u/j), and covers u T(u) / 2.
    """
    d = abs(d)
    ramp = lambda u: u / a + a / j if u >= a * a / j else 2.0 * math.sqrt(u / j)
    if d >= v * ramp(v):  # cruise at v
        return d / v + ramp(v)
    u = 0.5 * a * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * d / a))  # peak speed, acceleration saturated
    if u >= a * a / j:
        return 2.0 * ramp(u)
    return 4.0 * (d / (2.0 * j)) ** (1.0 / 3.0)  # jerk only


@pytest.mark.parametrize(
    "d, v, a, j",
    [
        (0.08, 0.04, 0.25, 2.5),  # cruise, acceleration saturated
        (0.08, 0.04, 1.0, 2.5),  # cruise, acceleration not reached
        (0.005, 0.04, 0.25, 2.5),  # no cruise, acceleration saturated
        (0.0005, 0.04, 0.25, 2.5),  # jerk only
        (-0.3, 0.15, 1.0, 10.0),  # a rotation, backwards
        (1.0, 1.0, 1.0, 1.0),
    ],
)
def test_ruckig_duration_is_the_closed_form_time_optimum(d, v, a, j):
    otg, inp, out = ruckig.Ruckig(1, DT), ruckig.InputParameter(1), ruckig.OutputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    assert otg.update(inp, out) == ruckig.Result.Working
    assert out.trajectory.duration == pytest.approx(closed_form_duration(d, v, a, j), rel=1e-9, abs=1e-12)


def test_closed_form_reference_checks_itself():
    # the three cases meet continuously at their boundaries
    v, a, j = 0.04, 0.25, 2.5
    d_cruise = v * (v / a + a / j)
    assert closed_form_duration(d_cruise * (1 - 1e-9), v, a, j) == pytest.approx(
        closed_form_duration(d_cruise, v, a, j)
    )
    d_sat = 2 * a**3 / j**2  # the peak speed a^2/j: the acceleration just saturates
    assert closed_form_duration(d_sat * (1 - 1e-9), v, a, j) == pytest.approx(4 * a / j, rel=1e-6)


def run(env, policy, seed):
    """Commanded twists [m/s, rad/s] (steps, 6), the last info, and the observations."""
    obs, _ = env.reset(seed=seed)
    twists, observations, start = [], [obs], True
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        twists.append(policy.last_twist[0].copy())
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        if terminated or truncated:
            return np.asarray(twists), info, observations


@pytest.mark.parametrize("seed", SEEDS)
def test_reaches_success_at_rest_within_tolerance(env, seed):
    twists, info, _ = run(env, RuckigCarryPolicy(env), seed)
    assert info["is_success"] and not info["grasp_broken"]
    assert info["pos_error"] < 0.01 and math.degrees(info["rot_error"]) < 5.0
    assert info["object_speed"] < 0.01 and info["object_angular_speed"] < 0.05
    assert len(twists) < 150  # well before the 250-step limit (about 1.3 s here)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_commanded_twists_keep_the_limits(env, scale):
    """Finite differences of the commanded twists (from rest: two zero samples first)."""
    kw = {k: v * scale for k, v in DEFAULT_LIMITS.items() if "jerk" in k} if scale != 1 else {}
    policy = RuckigCarryPolicy(env, **kw)
    lim = {**DEFAULT_LIMITS, **kw}
    for seed in SEEDS[:2]:
        twists, info, _ = run(env, policy, seed)
        V = np.vstack([np.zeros((2, 6)), twists])
        A, J = np.diff(V, axis=0) / DT, np.diff(V, n=2, axis=0) / DT**2
        for sl, kind in ((slice(0, 3), "linear"), (slice(3, 6), "angular")):
            for arr, what in ((V, "velocity"), (A, "acceleration"), (J, "jerk")):
                peak = np.abs(arr[:, sl]).max()
                bound = lim[f"max_{kind}_{what}"]
                assert peak <= bound * (1 + 1e-9) + 1e-12, (seed, kind, what, peak, bound)
        # and the limits are used: the move is time-optimal, so the linear velocity or jerk limit is reached
        assert (
            np.abs(V[:, :3]).max() > 0.9 * lim["max_linear_velocity"]
            or np.abs(J[:, :3]).max() > 0.9 * lim["max_linear_jerk"]
        )
        assert info["is_success"]


def _offline(p, r, v, a, target, limits):
    """Ruckig's offline trajectory (calculate) from one state, the same parametrisation and limits."""
    inp = ruckig.InputParameter(6)
    inp.current_position = np.concatenate([p, r]).tolist()
    inp.current_velocity, inp.current_acceleration = list(v), list(a)
    inp.target_position = list(target)
    lin, ang = "max_linear_", "max_angular_"
    inp.max_velocity = [limits[lin + "velocity"]] * 3 + [limits[ang + "velocity"]] * 3
    inp.max_acceleration = [limits[lin + "acceleration"]] * 3 + [limits[ang + "acceleration"]] * 3
    inp.max_jerk = [limits[lin + "jerk"]] * 3 + [limits[ang + "jerk"]] * 3
    inp.synchronization = ruckig.Synchronization.Phase
    traj = ruckig.Trajectory(6)
    assert ruckig.Ruckig(6).calculate(inp, traj) == ruckig.Result.Working
    return traj


def _twist(traj, t):
    """The twist the design commands: the state's velocity (linear [m/s]; angular = d/dt of the rotation vector)."""
    pos, vel, acc = traj.at_time(t)
    return np.asarray(vel), pos, vel, acc


def test_replans_from_the_measured_pose(env):
    """Step 1 follows Ruckig's trajectory from the start; step 2, after the bar is observed 1 cm and 1 deg
    off that trajectory, follows a new trajectory from the observed pose with the carried-over velocity
    and acceleration (not the old trajectory at 2 dt)."""
    policy = RuckigCarryPolicy(env)
    obs0, _ = env.reset(seed=SEEDS[0])
    q_start = obs0[OBS["object_quat"]][[1, 2, 3, 0]]  # scipy: (x, y, z, w)
    R_start, R_goal = Rotation.from_quat(q_start), Rotation.from_quat(obs0[OBS["goal_quat"]][[1, 2, 3, 0]])
    target = np.concatenate([obs0[OBS["goal_pos"]], (R_goal * R_start.inv()).as_rotvec()])
    traj0 = _offline(obs0[OBS["object_pos"]], np.zeros(3), [0] * 6, [0] * 6, target, DEFAULT_LIMITS)

    policy.predict(obs0, episode_start=np.array([True]))
    V1, _, v1, a1 = _twist(traj0, DT)
    np.testing.assert_allclose(policy.last_twist[0], V1, atol=1e-6)

    obs1 = obs0.copy()  # the bar observed off the plan: a jump in position and orientation
    obs1[OBS["elapsed"]] = 1 / 250
    p1 = obs0[OBS["object_pos"]] + np.array([0.01, -0.004, 0.002])
    dr = np.radians([1.0, 0.0, -0.5])
    obs1[OBS["object_pos"]] = p1
    obs1[OBS["object_quat"]] = (Rotation.from_rotvec(dr) * R_start).as_quat()[[3, 0, 1, 2]]
    policy.predict(obs1, episode_start=np.array([False]))
    V2, *_ = _twist(_offline(p1, dr, v1, a1, target, DEFAULT_LIMITS), DT)
    np.testing.assert_allclose(policy.last_twist[0], V2, atol=1e-6)
    V2_old, *_ = _twist(traj0, 2 * DT)
    assert np.abs(V2 - V2_old).max() > 1e-3  # the check can tell a replan from the old plan


def test_episode_start_resets_the_plan(env):
    policy = RuckigCarryPolicy(env)
    twists_a, _, _ = run(env, policy, SEEDS[1])
    twists_b, _, _ = run(env, policy, SEEDS[1])  # the same policy object again: the same episode
    np.testing.assert_array_equal(twists_a, twists_b)


def test_duration_and_scale_slow_it_down(env):
    base, _, _ = run(env, RuckigCarryPolicy(env), SEEDS[0])
    slow, info, _ = run(env, RuckigCarryPolicy(env, duration_scale=1.5), SEEDS[0])
    timed, info_t, _ = run(env, RuckigCarryPolicy(env, duration=2.0), SEEDS[0])
    assert info["is_success"] and info_t["is_success"]
    assert len(slow) > 1.3 * len(base)
    assert len(timed) * DT >= 2.0
    np.testing.assert_allclose(np.abs(slow).max(axis=0), np.abs(base).max(axis=0) / 1.5, rtol=0.1, atol=1e-4)


@pytest.mark.parametrize("name", sorted(DEFAULT_LIMITS))
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_bad_limits_raise_invalid_input_naming_the_argument(env, name, bad):
    with pytest.raises(InvalidInput, match=rf"{name} must be a finite number > 0"):
        RuckigCarryPolicy(env, **{name: bad})


@pytest.mark.parametrize("kw, match", [({"duration": 0.0}, "duration"), ({"duration_scale": -1}, "duration_scale")])
def test_bad_timing_raises(env, kw, match):
    with pytest.raises(InvalidInput, match=match):
        RuckigCarryPolicy(env, **kw)


def test_needs_object_mode():
    e = gym.make("DualArmCarry-v0", action_mode="master", disable_env_checker=True)
    with pytest.raises(InvalidInput, match="action_mode"):
        RuckigCarryPolicy(e)
    e.close()


def test_benchmark_knows_the_names():
    import argparse

    from dualarm_env.evaluation import episodes as E

    opts = argparse.Namespace(action_mode=None)
    specs = E.resolve_policies(["ruckig", "ruckig@x0.8", "ruckig@2s"], opts, {"task": "default"})
    assert [s["env_kwargs"]["action_mode"] for s in specs] == ["object"] * 3
    assert specs[1]["duration_scale"] == 0.8 and specs[2]["duration"] == 2.0
    env, policy = E.build_policy(specs[1])
    assert isinstance(policy, RuckigCarryPolicy) and policy.duration_scale == 0.8
    env.close()
