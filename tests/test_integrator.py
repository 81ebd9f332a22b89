"""The jerk integrator (action_integrator="jerk"): closed forms for a constant jerk, the limits it
promises by construction, and what the env observes and rewards with it."""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env.control.integrator import JerkIntegrator, rate_bounds
from dualarm_env.envs.carry.layout import OBS
from dualarm_env.exceptions import InvalidInput

DT, A, J = 0.02, 3.0, 20.0


def test_constant_jerk_from_rest_follows_the_closed_form():
    integ = JerkIntegrator(2, DT, A, J)
    a = np.array([0.5, -0.25])
    for k in range(1, 11):  # before any limit binds: rate J a t, command J a t^2 / 2
        c = integ.step(a)
        t = k * DT
        np.testing.assert_allclose(integ.rate, J * a * t, rtol=1e-12)
        np.testing.assert_allclose(c, 0.5 * J * a * t * t, rtol=1e-12)
        np.testing.assert_allclose(integ.jerk, J * a, rtol=1e-12)
    assert integ.jerk_cost() == pytest.approx(np.mean(a**2))


def test_the_rate_limit_holds_and_the_command_brakes_onto_its_bound():
    integ = JerkIntegrator(1, DT, A, J)
    cs, rs = [], []
    for _ in range(200):  # full jerk forward: the rate saturates at A, then brakes so c stops at 1
        cs.append(integ.step(np.array([1.0]))[0])
        rs.append(integ.rate[0])
    cs, rs = np.array(cs), np.array(rs)
    assert rs.max() == pytest.approx(A) and np.all(rs <= A + 1e-12)
    assert (
        np.all(cs <= 1.0) and cs[-1] == pytest.approx(1.0, abs=1e-6) and abs(rs[-1]) < 0.01
    )  # at rest on it, to 0.3 % of A
    assert np.argmax(rs) < np.argmax(cs)  # it braked before reaching the bound, not clipped at it


def test_random_actions_keep_every_limit():
    rng = np.random.default_rng(7)
    integ = JerkIntegrator(6, DT, A, J)
    for _ in range(5000):
        a = rng.choice([-1.0, 1.0], 6) if rng.random() < 0.5 else rng.uniform(-1, 1, 6)
        c = integ.step(a)
        assert np.all(np.abs(c) <= 1.0) and np.all(np.abs(integ.rate) <= A + 1e-12)
        assert np.all(np.abs(integ.jerk) <= J * (1 + 1e-9))


def test_rate_bounds_are_the_braking_roots():
    c, r = np.array([0.7, -0.2]), np.array([1.0, -2.5])
    lo, hi = rate_bounds(c, r, DT, 10.0, J)
    # at the upper bound, the command after the step plus its braking distance is exactly 1
    np.testing.assert_allclose(c + 0.5 * DT * (r + hi) + hi * np.abs(hi) / (2 * J), 1.0, atol=1e-12)
    np.testing.assert_allclose(c + 0.5 * DT * (r + lo) + lo * np.abs(lo) / (2 * J), -1.0, atol=1e-12)


def test_the_env_observes_the_integrator_and_charges_its_jerk():
    env = gym.make(
        "DualArmCarry-v0", action_mode="object", action_integrator="jerk", command_jerk_weight=0.3,
        command_max_acceleration=A, command_max_jerk=J,
    )  # fmt: skip
    obs, _ = env.reset(seed=4)
    assert obs.shape == (64,) and np.all(obs[58:] == 0) and np.all(obs[OBS["command"]][:6] == 0)
    a = np.array([0.4, -0.2, 0.1, 0.0, 0.3, -0.5])
    for k in range(1, 6):
        obs, r, *_, info = env.step(a)
        t = k * env.unwrapped.dt
        np.testing.assert_allclose(obs[52:58], 0.5 * J * a * t * t, rtol=1e-5, atol=1e-7)  # the command
        np.testing.assert_allclose(obs[58:64], J * a * t / A, rtol=1e-5)  # its rate / A
        assert info["reward_command_jerk"] == pytest.approx(-0.3 * np.mean(a**2))
    # the bar moves as the integrated twist says (object mode: max_object_speed at command 1)
    p0 = env.reset(seed=4)[0][OBS["object_pos"]].copy()
    for _ in range(10):
        obs = env.step(np.array([1.0, 0, 0, 0, 0, 0]))[0]
    expected = 0.15 * sum(0.5 * J * (k * 0.02) ** 2 for k in range(1, 11)) * 0.02  # 10 steps of the twist
    assert obs[OBS["object_pos"]][0] - p0[0] == pytest.approx(expected, rel=0.1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(action_integrator="snap"), "action_integrator='snap' is invalid: expected None or \"jerk\""),
        (dict(action_integrator="jerk", action_smoothing=0.5), "expected 0 with action_integrator='jerk'"),
        (
            dict(action_integrator="jerk", residual_base="cartesian", action_mode="object"),
            "expected None with action_integrator='jerk'",
        ),
        (dict(command_max_jerk=0.0), "command_max_jerk=0.0 is invalid: expected a finite number > 0"),
        (dict(command_jerk_weight=-1.0), "command_jerk_weight=-1.0 is invalid"),
    ],
)
def test_bad_integrator_arguments_are_refused(kwargs, message):
    with pytest.raises(InvalidInput, match=message.replace("(", r"\(").replace(")", r"\)")):
        gym.make("DualArmCarry-v0", **kwargs)


def test_integrator_arguments_are_checked():
    with pytest.raises(InvalidInput, match="max_jerk=-1"):
        JerkIntegrator(6, DT, A, -1)
