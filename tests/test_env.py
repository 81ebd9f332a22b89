"""DualArmCarry-v0 against Gymnasium's and SB3's checkers and the issue's robustness invariants."""

import inspect
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from dualarm_env.env import ACTION_MODES, DualArmCarryEnv

import dualarm_env  # noqa: F401  (registers the env)
from dualarm_env.exceptions import ConfigError


def make(**kw):
    return gym.make("DualArmCarry-v0", **kw)


def rollout(env, seed, n, action_seed=0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
        if term or trunc:
            break
    return np.array(out)


def test_registered_both_ways_with_time_limit():
    env = make()
    assert env.spec.max_episode_steps == 250
    assert env.unwrapped.dt == pytest.approx(0.02)
    assert env.unwrapped.frame_skip == 20
    assert env.unwrapped.model.opt.timestep == pytest.approx(0.001)
    env2 = gym.make("dualarm_env:DualArmCarry-v0")
    assert isinstance(env2.unwrapped, DualArmCarryEnv)
    assert "mujoco_version" in env.unwrapped.metadata


@pytest.mark.parametrize("mode", ACTION_MODES)
def test_gymnasium_env_checker_passes_without_warnings(mode):
    from gymnasium.utils.env_checker import check_env

    env = make(action_mode=mode).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_sb3_env_checker_passes_without_warnings():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make().unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(env, warn=True)


def test_docstring_argument_table_matches_signature_and_params():
    """The Arguments table lists every EnvParams field and explicit constructor argument, with
    its default (Reacher's docstring once drifted from its code)."""
    import dataclasses

    from dualarm_env.params import EnvParams

    doc = DualArmCarryEnv.__doc__
    table = doc.split("## Arguments")[1].split("##")[0]
    rows = re.findall(r"^\s*\| (\w+) \| (.+?) \|", table, re.M)
    documented = {name: default for name, default in rows if name != "argument"}
    sig = inspect.signature(DualArmCarryEnv.__init__).parameters
    params = {k: v.default for k, v in sig.items() if k != "self" and v.kind is not v.VAR_KEYWORD}
    params.update({f.name: f.default for f in dataclasses.fields(EnvParams)})
    assert set(documented) == set(params)
    for name, default in params.items():
        text = documented[name]
        value = None if text == "None" else eval(text)  # literals only (table of defaults)
        assert value == default, f"docstring says {name}={text}, the code says {default!r}"


def _parse_range(text):
    text = text.replace("2 pi", str(2 * np.pi)).replace("pi", str(np.pi))
    if text.startswith("+-"):
        v = float(text[2:])
        return -v, v
    lo, hi = text.split(" to ")
    return float(lo), float(hi)


@pytest.mark.parametrize("mode", ["master", "free"])
def test_observation_table_matches_the_space(mode):
    """Every index is documented once, in order, with the bounds the space really has."""
    space = make(action_mode=mode).unwrapped.observation_space
    doc = DualArmCarryEnv.__doc__.split("## Observation Space")[1].split("## Rewards")[0]
    rows = re.findall(r"^\s*\| (\d+)(-(\d*))? \| (.+?) \| (.+?) \| (.+?) \|$", doc, re.M)
    nxt = 0
    for first, dash, last, _meaning, _unit, rng in rows:
        first = int(first)
        last = first if not dash else (int(last) if last else space.shape[0] - 1)
        assert first == nxt, f"row starting at {first} leaves a gap after {nxt - 1}"
        lo, hi = _parse_range(rng)
        np.testing.assert_allclose(space.low[first : last + 1], lo, rtol=1e-6)
        np.testing.assert_allclose(space.high[first : last + 1], hi, rtol=1e-6)
        nxt = last + 1
    assert nxt == space.shape[0] == (58 if mode == "master" else 64)


@pytest.mark.parametrize("mode", ACTION_MODES)
def test_reward_terms_sum_to_reward_and_info_has_required_keys(mode):
    env = make(action_mode=mode)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(30):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) == {
            "reward_pos",
            "reward_rot",
            "reward_success",
            "reward_action_rate",
            "reward_joint_jerk",
            "reward_internal_force",
            "reward_drop",
            "reward_collision",
            "reward_command_jerk",
        }
        assert r == pytest.approx(sum(terms.values()), abs=1e-12)
        for key in (
            "is_success", "grasp_error_pos", "grasp_error_rot", "internal_force", "grasp_broken", "in_tolerance",
            "object_speed", "object_angular_speed", "dwell", "collision_count", "collision_depth",
        ):  # fmt: skip
            assert key in info
        assert isinstance(info["is_success"], bool) and isinstance(info["grasp_broken"], bool)
        if term or trunc:
            break


def test_nan_inf_and_bad_shape_actions_raise():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"non-finite entries at indices \[1, 4\]"):
        env.step(np.array([0, np.nan, 0, 0, np.inf, 0]))
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(12))
    with pytest.raises(ValueError, match="numeric"):
        env.step(["a"] * 6)


def test_out_of_range_actions_are_clipped_to_the_box():
    a = np.array([3.0, -5.0, 0.5, 2.0, -0.2, 9.0])
    o1 = rollout_one(a)
    o2 = rollout_one(np.clip(a, -1, 1))
    np.testing.assert_array_equal(o1, o2)


def rollout_one(a):
    env = make()
    env.reset(seed=5)
    for _ in range(5):
        obs, *_ = env.step(a)
    return obs


def test_physics_error_truncates_and_next_reset_is_clean():
    env = make()
    env.reset(seed=0)
    env.unwrapped.data.qvel[0] = 1e12  # blows up the integration: MuJoCo warns and resets data
    _, _, term, trunc, info = env.step(np.zeros(6))
    assert trunc and info["physics_error"]
    obs, _ = env.reset(seed=0)
    fresh, _ = make().reset(seed=0)
    np.testing.assert_array_equal(obs, fresh)
    _, _, term, trunc, info = env.step(np.zeros(6))
    assert not trunc and info["physics_error"] is None


def test_same_seed_same_actions_bitwise_identical():
    a = rollout(make(), seed=11, n=60)
    b = rollout(make(), seed=11, n=60)
    np.testing.assert_array_equal(a, b)
    c = rollout(make(), seed=12, n=0)
    assert not np.array_equal(a[0], c[0])  # the initial state is actually randomised


def test_reset_after_long_episode_equals_fresh_reset():
    env = make()
    rollout(env, seed=1, n=250)
    obs, _ = env.reset(seed=7)
    fresh, _ = make().reset(seed=7)
    np.testing.assert_array_equal(obs, fresh)


def test_observation_does_not_alias_simulator():
    env = make()
    obs, _ = env.reset(seed=0)
    q0 = env.unwrapped.data.qpos[:12].copy()
    obs[:] = 123.0
    np.testing.assert_array_equal(env.unwrapped.data.qpos[:12], q0)
    obs1, *_ = env.step(np.ones(6))
    keep = obs1.copy()
    env.step(-np.ones(6))
    np.testing.assert_array_equal(obs1, keep)


def test_env_pickles_and_continues_identically():
    env = make()
    env.reset(seed=4)
    env.step(np.full(6, 0.3))
    clone = pickle.loads(pickle.dumps(env))
    a, *_ = env.step(np.full(6, -0.2))
    b, *_ = clone.step(np.full(6, -0.2))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_match_single_envs(mode):
    venv = gym.make_vec("DualArmCarry-v0", num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = venv.reset(seed=[21, 22])
        rng = np.random.default_rng(0)
        acts = rng.uniform(-1, 1, (20, 2, 6))
        traj = [obs]
        for a in acts:
            obs, *_ = venv.step(a)
            traj.append(obs)
    finally:
        venv.close()
    for i, seed in enumerate((21, 22)):
        env = make()
        o, _ = env.reset(seed=seed)
        ref = [o]
        for a in acts:
            o, *_ = env.step(a[i])
            ref.append(o)
        np.testing.assert_array_equal(np.array(traj)[:, i], np.array(ref))


def test_reset_options_fix_start_goal_and_payload():
    env = make()
    _, info0 = env.reset(seed=0)
    u = env.unwrapped
    start = np.concatenate(u.object_pose())
    goal = np.concatenate(u.goal_pose())
    obs, info = env.reset(
        seed=99, options=dict(start_pose=start, goal_pose=goal, object_mass=0.45, com_offset=[0.01, 0, 0])
    )
    # the object starts at start_pose and then settles for 0.1 s under the payload (~2 mm sag)
    pos, quat = u.object_pose()
    np.testing.assert_allclose(pos, start[:3], atol=3e-3)
    assert abs(abs(quat @ start[3:]) - 1.0) < 1e-4  # within ~1.6 deg
    np.testing.assert_allclose(np.concatenate(u.goal_pose()), goal, atol=1e-9)
    assert info["object_mass"] == pytest.approx(0.45)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options=dict(mass=1.0))
    with pytest.raises(ValueError, match="object_mass"):
        env.reset(options=dict(object_mass=-1.0))
    far = start.copy()
    far[:3] += [1.0, 0, 0]
    with pytest.raises(ValueError, match="cannot be held"):
        env.reset(options=dict(start_pose=far))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(action_mode="teleport"), "action_mode"),
        (dict(task="impossible"), "task"),
        (dict(pos_weight=-1.0), "pos_weight"),
        (dict(object_mass_range=(0.5, 0.1)), "object_mass_range"),
        (dict(grip_force_limit=float("nan")), "grip_force_limit"),
        (dict(action_smoothing=1.0), r"action_smoothing=1.0 is invalid: expected a number in \[0, 1\)"),
    ],
)
def test_invalid_constructor_arguments_name_the_key(kw, match):
    with pytest.raises(ValueError, match=match):
        make(**kw)


def test_yaml_presets_load_and_unknown_keys_are_rejected(tmp_path):
    from dualarm_env.config import CONFIG_DIR

    for path in sorted((CONFIG_DIR / "env").glob("*.yaml")):
        for config in (str(path), path.stem):  # a path and the shipped name
            env = make(config=config)
            env.reset(seed=0)
            env.step(env.action_space.sample())
    bad = tmp_path / "bad.yaml"
    bad.write_text("action_mode: master\npos_wieght: 3\n")
    with pytest.raises(ConfigError, match=r"pos_wieght.*allowed keys"):
        make(config=str(bad))
    bad.write_text("action_mode: sideways\n")
    with pytest.raises(ValueError, match=r"action_mode='sideways'.*bad\.yaml"):
        make(config=str(bad))


def _episode_stats(mode, seed):
    env = make(action_mode=mode)
    env.reset(seed=seed)
    rng = np.random.default_rng(1000 + seed)
    gp = gr = 0.0
    broken = False
    for _ in range(250):
        _, _, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        broken |= info["grasp_broken"]
        if not info["grasp_broken"]:
            gp, gr = max(gp, info["grasp_error_pos"]), max(gr, info["grasp_error_rot"])
        if term or trunc:
            break
    return broken, gp, gr


@pytest.mark.parametrize("mode", ["master", "object", "projected"])
def test_constraint_holds_under_random_actions(mode):
    for seed in range(20):
        broken, gp, gr = _episode_stats(mode, seed)
        assert not broken, f"{mode} seed {seed}: grasp broke"
        # results/constraint.md: at most 0.59 mm and 0.36 deg over these episodes
        assert gp < 0.001 and gr < np.deg2rad(0.5), f"{mode} seed {seed}: {gp} m, {gr} rad"


def test_free_mode_breaks_the_grasp_in_every_episode():
    broken = sum(_episode_stats("free", seed)[0] for seed in range(20))
    assert broken == 20  # results/constraint.md: 20 / 20


def test_rgb_render_shows_arms_and_object():
    import mujoco

    env = make(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10
    u = env.unwrapped
    with mujoco.Renderer(u.model, 120, 160) as r:
        r.enable_segmentation_rendering()
        r.update_scene(u.data, camera="front")
        seg = r.render()
    geoms_in_view = set(np.unique(seg[..., 0])) - {-1}
    names = {mujoco.mj_id2name(u.model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in geoms_in_view}
    assert "object" in names
    link_geoms = {
        g
        for g in geoms_in_view
        if u.model.geom_bodyid[g] != 0
        and "/link" in mujoco.mj_id2name(u.model, mujoco.mjtObj.mjOBJ_BODY, u.model.geom_bodyid[g])
    }
    sides = {
        mujoco.mj_id2name(u.model, mujoco.mjtObj.mjOBJ_BODY, u.model.geom_bodyid[g]).split("/")[0] for g in link_geoms
    }
    assert sides == {"left", "right"}
    depth = make(render_mode="depth_array", width=64, height=48)
    depth.reset(seed=0)
    d = depth.render()
    assert d.shape == (48, 64) and np.all(np.isfinite(d)) and d.std() > 0


def test_payload_mass_and_com_offset_take_effect():
    env = make()
    u = env.unwrapped
    env.reset(seed=0, options=dict(object_mass=0.6, com_offset=[0.03, -0.01, 0.0]))
    body = u._obj_body
    R = u.data.xmat[body].reshape(3, 3)
    np.testing.assert_allclose(u.data.xipos[body] - u.data.xpos[body], R @ [0.03, -0.01, 0.0], atol=1e-12)
    assert u.model.body_mass[body] == pytest.approx(0.6)
    # the hands now carry the heavier payload: vertical grasp forces add up to about its weight
    u.data.qvel[:] = 0
    for _ in range(25):
        env.step(np.zeros(6))
    w = u.grasp_wrenches()
    assert w[:, 2].sum() == pytest.approx(0.6 * 9.81, rel=0.05)


def test_action_smoothing_is_a_low_pass_on_the_command():
    """With b > 0 the env applies c_t = b c_{t-1} + (1 - b) a_t: the same rollout as an env without
    smoothing fed c_t, except the action-rate term, which stays on the agent's actions."""
    b = 0.8
    smooth = gym.make("DualArmCarry-v0", action_smoothing=b).unwrapped
    plain = gym.make("DualArmCarry-v0").unwrapped
    o1, _ = smooth.reset(seed=21)
    o2, _ = plain.reset(seed=21)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(22)
    c = np.zeros(6)
    a_prev = np.zeros(6)
    for _ in range(30):
        a = rng.uniform(-1.3, 1.3, 6)
        a_clip = np.clip(a, -1, 1)
        c = b * c + (1 - b) * a_clip
        o1, r1, *_, i1 = smooth.step(a)
        o2, r2, *_, i2 = plain.step(c)
        np.testing.assert_array_equal(o1, o2)  # the observation holds the command c_t
        np.testing.assert_allclose(o1[52:], c.astype(np.float32))
        assert i1["reward_action_rate"] == pytest.approx(-0.05 * np.sum((a_clip - a_prev) ** 2), rel=1e-12)
        assert r1 - i1["reward_action_rate"] == pytest.approx(r2 - i2["reward_action_rate"], abs=1e-12)
        a_prev = a_clip
