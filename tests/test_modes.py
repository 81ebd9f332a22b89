"""The action-mode registry (``dualarm_env.control.modes``) is the single source of the modes: the
env's action space, the kernel branch the env runs, the numpy reference and the documentation
all follow its entry, for every registered mode (a new one is checked here without a new test)."""

import dataclasses
import re

import numpy as np
import pytest

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.control import kernels
from dualarm_env.control import projection as P
from dualarm_env.control.modes import ACTION_MODES, MODE_NAMES, ActionMode
from dualarm_env.envs.carry import params
from dualarm_env.envs.carry.env import DualArmCarryEnv
from dualarm_env.envs.carry.scripted import RandomPolicy
from dualarm_env.exceptions import InvalidInput


def test_the_registry_is_what_the_package_lists():
    assert params.ACTION_MODES == MODE_NAMES == tuple(ACTION_MODES)
    assert all(isinstance(m, ActionMode) and m.name == name for name, m in ACTION_MODES.items())
    assert RandomPolicy.supported_modes == MODE_NAMES
    branches = {v for k, v in vars(kernels).items() if k.startswith("KERNEL_")}
    ids = [m.kernel_id for m in ACTION_MODES.values()]
    assert len(set(ids)) == len(ids) and set(ids) == branches  # one branch each, none unused
    fields = {f.name for f in dataclasses.fields(params.EnvParams)}
    for m in ACTION_MODES.values():
        assert m.reference.__module__ == P.__name__ and m.reference.__name__ == f"rates_{m.name}"
        assert m.size in (6, 12) and set(m.scaled_by) <= fields and m.scaled_by
    with pytest.raises(dataclasses.FrozenInstanceError):
        ACTION_MODES["master"].size = 12  # type: ignore[misc]


def test_the_env_docstring_table_is_the_registry():
    rows = re.findall(r'^\s*\| ``"(\w+)"``(?: \(default\))? \| (\d+) \| (.+) \|$', DualArmCarryEnv.__doc__, re.M)
    assert [(n, int(k), text) for n, k, text in rows] == [(m.name, m.size, m.meaning) for m in ACTION_MODES.values()]
    doc = {f.name: f.metadata["doc"] for f in dataclasses.fields(params.EnvParams)}["action_mode"]
    assert doc == "one of " + ", ".join(f'"{n}"' for n in MODE_NAMES)


def test_an_unregistered_mode_is_refused():
    with pytest.raises(InvalidInput, match="action_mode"):
        DualArmCarryEnv(action_mode="twist")


@pytest.mark.parametrize("name", MODE_NAMES)
def test_env_kernel_and_reference_follow_the_entry(name):
    mode = ACTION_MODES[name]
    env = DualArmCarryEnv(action_mode=name)
    assert env.action_space.shape == (mode.size,)
    env.reset(seed=5)
    rng = np.random.default_rng(6)
    q0 = env.projection_inputs(np.zeros(mode.size)).q_ref
    reads_gj = []
    for _ in range(20):
        a = rng.uniform(-1, 1, mode.size)
        # the step's own call (the env's kernel inputs) is kernels.project of the public inputs, bitwise
        inp = env.projection_inputs(a)
        assert np.array_equal(env.joint_rates(a)[0], kernels.project(inp)[0])
        inp = env.projection_inputs(a, q_ref=np.clip(q0 + rng.uniform(-0.3, 0.3, 12), inp.q_lo, inp.q_hi))
        assert inp.mode == name and kernels.rate_inputs(inp).mode == mode.kernel_id
        qd, s, *_ = kernels.project(inp)
        # the registry's reference, through the numpy pipeline
        u_ff, u_fb, damped = mode.reference(inp, inp.action)
        v = inp.max_joint_speed
        lo = np.clip((inp.q_lo - inp.q_ref) / inp.dt, -v, v)
        hi = np.clip((inp.q_hi - inp.q_ref) / inp.dt, -v, v)
        s_max = 1.0
        if damped:
            res = P.constraint_residual(u_ff, inp.J_l, inp.J_r, inp.p_r - inp.p_l)
            s_max = P.residual_scale(res, P.RESIDUAL_LINEAR, P.RESIDUAL_ANGULAR)
        s_ref, qd_ref = P.feasible_scale(u_ff, u_fb, lo, hi, s_max)
        np.testing.assert_allclose(qd, qd_ref, rtol=0, atol=1e-9)
        assert s == pytest.approx(s_ref, abs=1e-9)
        np.testing.assert_array_equal(P.joint_rates(inp)[0], qd_ref)
        junk = dataclasses.replace(inp, GJ_l=np.full((6, 6), 7.0))
        reads_gj.append(not np.array_equal(kernels.project(junk)[0], qd))
        # near a singularity too (a damped inverse: the residual bound reads G(r) J_l)
        sing = dataclasses.replace(inp, J_r=inp.J_r * np.array([1, 1, 1, 1, 1, 1e-9])[:, None])
        junk = dataclasses.replace(sing, GJ_l=np.full((6, 6), 7.0))
        reads_gj.append(not np.array_equal(kernels.project(junk)[0], kernels.project(sing)[0]))
    # the kernel reads G(r) J_l exactly when the entry says so (the env computes it only then)
    assert any(reads_gj) == mode.needs_left_jacobian_at_right_tool


def test_the_pipeline_names_the_registered_modes_when_refusing_one():
    env = DualArmCarryEnv()
    env.reset(seed=0)
    inp = dataclasses.replace(env.projection_inputs(np.zeros(6)), mode="twist")
    with pytest.raises(ValueError, match="expected " + ", ".join(MODE_NAMES[:-1]) + " or " + MODE_NAMES[-1]):
        P.joint_rates(inp)
