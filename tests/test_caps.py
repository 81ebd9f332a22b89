"""dualarm_env.caps (CAPSSAC, ``dualarm-train --algo caps``): SAC with CAPS smoothness terms in the actor's loss.

Algorithm-level tests run on gymnasium's Pendulum-v1 (a 3-d observation, a 1-d action, no
terminations) with small networks; the dual-arm env appears only where the project's config,
trainer and loader are tested. All seeded.
"""

import inspect
import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402
from dualarm_env.train_config import parse_args, resolve_config  # noqa: E402
from dualarm_env.train_schema import ALGOS, OFF_POLICY, algo_parameters, build_hyperparams, load_config  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from dualarm_env import caps as C  # noqa: E402
from dualarm_env import learned as L  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.exceptions import ConfigError  # noqa: E402

TINY = {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [32, 32]}}


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    old = th.get_num_threads()
    th.set_num_threads(1)  # as the trainer runs; also keeps the two runs of a comparison bit-identical
    yield
    th.set_num_threads(old)


def pendulum(cls, seed=0, **kw):
    return cls("MlpPolicy", "Pendulum-v1", seed=seed, device="cpu", **{**TINY, **kw})


def params(model) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


# ------------------------------------------------------------------------------ (a) weights 0 = SAC
def test_with_zero_weights_it_is_sac_parameter_for_parameter():
    sac = pendulum(SAC).learn(300)
    caps = pendulum(C.CAPSSAC, caps_temporal=0.0, caps_spatial=0.0).learn(300)
    a, b = params(sac), params(caps)
    assert a.keys() == b.keys() and any("actor" in k for k in a) and any("critic" in k for k in a)
    assert [k for k in a if not th.equal(a[k], b[k])] == []
    assert sac.num_timesteps == caps.num_timesteps and caps._n_updates == sac._n_updates > 100
    # the comparison can see a difference: a positive weight (one spatial draw per step) changes the run
    moved = params(pendulum(C.CAPSSAC, caps_spatial=1e-3).learn(300))
    assert any(not th.equal(a[k], moved[k]) for k in a if k.startswith("actor."))


# ------------------------------------------------------------------------------ (b) the terms by hand
def mlp_mu(actor, obs: np.ndarray) -> np.ndarray:
    """The actor's deterministic action in numpy from its weights: tanh(mu(relu(...relu(obs)))) (net_arch 32x32)."""
    sd = {k: v.detach().double().numpy() for k, v in actor.state_dict().items()}
    h = obs.astype(np.float64)
    for i in (0, 2):  # latent_pi: Linear, ReLU, Linear, ReLU
        h = np.maximum(h @ sd[f"latent_pi.{i}.weight"].T + sd[f"latent_pi.{i}.bias"], 0.0)
    return np.tanh(h @ sd["mu.weight"].T + sd["mu.bias"])


def batch(n=16, seed=1):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 3)).astype(np.float32)
    next_obs = (obs + 0.3 * rng.normal(size=(n, 3))).astype(np.float32)
    dones = np.zeros((n, 1), np.float32)
    dones[[2, 5, 11]] = 1.0  # terminal transitions: their pairs do not count
    return obs, next_obs, dones


def test_the_terms_match_a_hand_computation_on_a_fixed_batch():
    actor = pendulum(C.CAPSSAC).actor
    obs, next_obs, dones = batch()
    sigma = 0.2
    gen = th.Generator().manual_seed(123)
    loss_t, loss_s = C.caps_losses(
        actor, th.as_tensor(obs), th.as_tensor(next_obs), th.as_tensor(dones), sigma, generator=gen
    )
    # the same noise, drawn again from the same seed; the reference is numpy on the weights
    noise = th.randn(obs.shape, generator=th.Generator().manual_seed(123)).numpy()
    mu, mu_next, mu_noisy = mlp_mu(actor, obs), mlp_mu(actor, next_obs), mlp_mu(actor, obs + sigma * noise)
    assert mu.shape == (16, 1) and np.all(np.abs(mu) < 1)
    d_t = np.linalg.norm(mu - mu_next, axis=1)  # Euclidean, not squared
    expected_t = np.sum((1 - dones[:, 0]) * d_t) / len(obs)  # mean over the batch, terminal pairs as 0
    expected_s = np.mean(np.linalg.norm(mu - mu_noisy, axis=1))
    assert loss_t.item() == pytest.approx(expected_t, rel=1e-5, abs=1e-6)
    assert loss_s.item() == pytest.approx(expected_s, rel=1e-5, abs=1e-6)
    assert expected_t < np.mean(d_t)  # the mask matters on this batch
    # mu is the deterministic action the policy acts with
    with th.no_grad():
        assert np.allclose(actor(th.as_tensor(obs), deterministic=True).numpy(), mu, atol=1e-6)
    # a term not asked for is not computed, and draws nothing
    state = th.random.get_rng_state()
    tensors = (th.as_tensor(obs), th.as_tensor(next_obs), th.as_tensor(dones))
    assert C.caps_losses(actor, *tensors, sigma, spatial=False)[1] is None
    assert C.caps_losses(actor, *tensors, sigma, temporal=False, spatial=False) == (None, None)
    assert th.equal(th.random.get_rng_state(), state)


def test_the_norm_has_a_finite_gradient_where_two_actions_coincide():
    actor = pendulum(C.CAPSSAC).actor
    obs = th.as_tensor(batch()[0])
    loss_t, _ = C.caps_losses(actor, obs, obs.clone(), th.zeros(len(obs), 1), 0.1, spatial=False)
    assert loss_t.item() == pytest.approx(math.sqrt(C.NORM_EPS))
    loss_t.backward()
    grads = [p.grad for p in actor.parameters() if p.grad is not None]
    assert grads and all(th.isfinite(g).all() for g in grads)


def test_train_logs_the_unweighted_terms_it_added(monkeypatch):
    model = pendulum(C.CAPSSAC, caps_temporal=2.0, caps_spatial=0.5, learning_starts=200).learn(200)
    returned, original = [], C.caps_losses

    def recording(*args, **kwargs):
        out = original(*args, **kwargs)
        returned.append([None if x is None else x.item() for x in out])
        return out

    monkeypatch.setattr(C, "caps_losses", recording)
    logged = {}
    monkeypatch.setattr(model.logger, "record", lambda key, value, exclude=None: logged.__setitem__(key, value))
    model.train(gradient_steps=3, batch_size=32)
    assert len(returned) == 3
    assert logged["train/caps_temporal_loss"] == pytest.approx(np.mean([t for t, _ in returned]))
    assert logged["train/caps_spatial_loss"] == pytest.approx(np.mean([s for _, s in returned]))
    assert logged["train/caps_temporal_loss"] > 0 and logged["train/caps_spatial_loss"] > 0

    plain = pendulum(C.CAPSSAC, learning_starts=200).learn(200)
    logged.clear()
    monkeypatch.setattr(plain.logger, "record", lambda key, value, exclude=None: logged.__setitem__(key, value))
    plain.train(gradient_steps=1, batch_size=32)
    assert "train/actor_loss" in logged and not any(k.startswith("train/caps") for k in logged)


# ------------------------------------------------------------------------------ (c) it smooths
SMOOTHING = {"learning_starts": 200, "batch_size": 64, "policy_kwargs": {"net_arch": [64, 64]}}
BUDGET = 600  # 400 gradient steps


def distances(model, buffer) -> tuple[float, float]:
    """(temporal, spatial) distances of ``model``'s mu over every transition of a one-env replay buffer.

    temporal: mean (1 - done) ||mu(s_t) - mu(s_{t+1})||; spatial: mean ||mu(s) - mu(s + N(0, 0.05^2))||,
    with the same noise for every model.
    """
    n = buffer.pos
    obs, nxt = th.as_tensor(buffer.observations[:n, 0]), th.as_tensor(buffer.next_observations[:n, 0])
    dones = th.as_tensor(buffer.dones[:n, 0])
    noisy = obs + 0.05 * th.randn(obs.shape, generator=th.Generator().manual_seed(0))
    with th.no_grad():
        mu = model.actor(obs, deterministic=True)
        temporal = ((1 - dones) * C.action_distance(mu, model.actor(nxt, deterministic=True))).mean()
        spatial = C.action_distance(mu, model.actor(noisy, deterministic=True)).mean()
    return float(temporal), float(spatial)


@pytest.fixture(scope="module")
def plain_sac():
    return pendulum(SAC, **SMOOTHING).learn(BUDGET)


@pytest.mark.parametrize("term, weight", [(0, "caps_temporal"), (1, "caps_spatial")], ids=["temporal", "spatial"])
def test_a_large_weight_makes_its_distance_smaller_than_sacs(plain_sac, term, weight):
    caps = pendulum(C.CAPSSAC, **{weight: 10.0}, **SMOOTHING).learn(BUDGET)  # same seed and budget
    for data in (plain_sac.replay_buffer, caps.replay_buffer):  # the same states for both policies
        d_sac, d_caps = distances(plain_sac, data)[term], distances(caps, data)[term]
        assert d_caps < 0.5 * d_sac, (weight, d_caps, d_sac)


# ------------------------------------------------------------------------------ (d) bad arguments
@pytest.mark.parametrize(
    "kw, pattern",
    [
        ({"caps_temporal": -1.0}, r"caps_temporal=-1\.0 is invalid: expected a finite number >= 0"),
        ({"caps_temporal": math.nan}, r"caps_temporal=nan is invalid: expected a finite number >= 0"),
        ({"caps_spatial": math.inf}, r"caps_spatial=inf is invalid: expected a finite number >= 0"),
        ({"caps_spatial": "0.5"}, r"caps_spatial='0\.5' is invalid: expected a finite number >= 0"),
        ({"caps_temporal": True}, r"caps_temporal=True is invalid"),
        ({"caps_sigma": 0.0}, r"caps_sigma=0\.0 is invalid: expected a finite number > 0"),
        ({"caps_sigma": -0.05}, r"caps_sigma=-0\.05 is invalid: expected a finite number > 0"),
        ({"caps_temporal": 1.0, "n_steps": 3}, r"caps_temporal=1\.0 needs consecutive states.*n_steps=3"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        pendulum(C.CAPSSAC, **kw)


def test_the_config_checks_the_caps_keys():
    with pytest.raises(ConfigError, match=r"--hyperparams caps_sigma: caps_sigma=0 is invalid: expected .* > 0"):
        load_config(
            "caps_residual", "caps", overrides={"caps_sigma": 0}, origins={"caps_sigma": "--hyperparams caps_sigma"}
        )
    with pytest.raises(ConfigError, match=r"caps_temporal=-1 is invalid"):
        load_config("caps_residual", "caps", overrides={"caps_temporal": -1})
    with pytest.raises(
        ConfigError, match=r"unknown key\(s\) \['caps_sigma', 'caps_spatial', 'caps_temporal'\] for sac"
    ):
        load_config("caps_residual", "sac")  # plain SAC has no such arguments


# ------------------------------------------------------------------------------ (e) the project's machinery
def test_caps_is_registered_as_an_off_policy_sac():
    assert ALGOS["caps"] is C.CAPSSAC and "caps" in OFF_POLICY and L.algo_class("caps") is C.CAPSSAC
    # the copied signature is SAC's, plus the three weights: a config may set every SAC argument
    sac, caps = inspect.signature(SAC.__init__).parameters, inspect.signature(C.CAPSSAC.__init__).parameters
    assert list(caps)[: len(sac)] == list(sac) and all(caps[k].default == sac[k].default for k in sac)
    assert {k: caps[k].default for k in list(caps)[len(sac) :]} == {
        "caps_temporal": 0.0,
        "caps_spatial": 0.0,
        "caps_sigma": 0.05,
    }
    assert set(algo_parameters("caps")) == set(algo_parameters("sac")) | {"caps_temporal", "caps_spatial", "caps_sigma"}
    # SAC's string forms of ent_coef are CAPS's too
    cfg = load_config("caps_residual", "caps", overrides={"ent_coef": "auto_0.1"})
    assert cfg["hyperparams"]["ent_coef"] == "auto_0.1"


def test_caps_residual_is_b09_plus_the_caps_weights():
    args = ["--algo", "caps", "--config", "caps_residual", "--seed", "2"]
    caps = resolve_config(parse_args(args), "dualarm-train")
    base = resolve_config(parse_args(["--algo", "sac", "--config", "sac_residual_smooth2_b09", "--seed", "2"]), "x")
    assert caps["algo"] == "caps" and caps["config_file"] == "caps_residual"
    extra = {k: v for k, v in caps["hyperparams"].items() if k not in base["hyperparams"]}
    assert extra == {"caps_temporal": 1.0, "caps_spatial": 0.5, "caps_sigma": 0.05}
    assert {k: caps["hyperparams"][k] for k in base["hyperparams"]} == base["hyperparams"]
    same = ("env_kwargs", "env_kwargs_effective", "normalize", "n_timesteps", "n_envs", "max_episode_steps", "policy")
    assert {k: caps[k] for k in same} == {k: base[k] for k in same} and caps["n_timesteps"] == 50_000
    assert build_hyperparams("caps", caps["hyperparams"])["caps_temporal"] == 1.0


def test_a_caps_run_trains_saves_and_loads_for_evaluation(tmp_path):
    run = T.main(
        ["--algo", "caps", "--config", "caps_residual", "--total-timesteps", "160", "--run-dir", str(tmp_path),
         "--run-name", "t", "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "0",
         "--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=32",
         "--hyperparams", "policy_kwargs.net_arch=[32, 32]", "--hyperparams", "max_episode_steps=50"]
    )  # fmt: skip
    loaded = L.load_policy(run)
    model = loaded.model
    assert type(model) is C.CAPSSAC and loaded.config["algo"] == "caps"
    assert (model.caps_temporal, model.caps_spatial, model.caps_sigma) == (1.0, 0.5, 0.05)
    assert model._n_updates > 0 and loaded.stats_path == run / "vecnormalize.pkl"  # it trained, on normalised obs
    env = gym.make("DualArmCarry-v0", **loaded.config["env_kwargs"])
    obs, _ = env.reset(seed=0)
    action, _ = loaded.predict(obs)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1)
    expected, _ = model.predict(loaded.obs_rms.normalize_obs(obs), deterministic=True)
    assert np.array_equal(action, expected)
    env.close()
    # a bare zip, no config beside it: the algorithm comes from the zip
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "model.zip").write_bytes((run / "model.zip").read_bytes())
    assert L.algo_from_zip(bare / "model.zip") == "caps"
    with pytest.warns(UserWarning, match="RAW observations"):
        assert type(L.load_policy(bare / "model.zip").model) is C.CAPSSAC
    pendulum(SAC).save(tmp_path / "sac.zip")  # and a plain SAC zip stays sac
    assert L.algo_from_zip(tmp_path / "sac.zip") == "sac"


def test_the_train_body_is_sacs_of_the_installed_sb3_plus_caps_lines_only():
    """CAPSSAC.train is a copy of SAC.train with lines added: an SB3 release that changes SAC.train fails here
    (re-copy it, caps.py's docstring says how), instead of training with a stale body."""
    import difflib

    sac = inspect.getsource(SAC.train).splitlines()
    caps = inspect.getsource(C.CAPSSAC.train).splitlines()
    ops = difflib.SequenceMatcher(a=sac, b=caps, autojunk=False).get_opcodes()
    changed = [(tag, sac[i1:i2], caps[j1:j2]) for tag, i1, i2, j1, j2 in ops if tag != "equal"]
    assert changed and all(tag == "insert" for tag, _, _ in changed), changed  # SAC's lines kept, in order
    added = [line for _, _, lines in changed for line in lines]
    assert len(added) == 22 and sum("# CAPS" in line for line in added) == 6
