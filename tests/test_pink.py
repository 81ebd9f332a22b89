"""dualarm_env.pink (config ``noise_type: pink``): 1/f exploration noise for SAC, CAPS and TD3.

The noise's spectrum is checked against its definition (log-log slope of the power spectrum: -1
for pink, 0 for white); the updates' draws against SB3's squashed Gaussian; the trainer's use
through a real run's replay buffer. All seeded.
"""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("pink")

import torch as th  # noqa: E402
from dualarm_env.train_config import parse_args, resolve_config  # noqa: E402
from pink import PinkActionNoise  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution  # noqa: E402

from dualarm_env import pink as P  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.exceptions import ConfigError  # noqa: E402
from dualarm_env.learning import models as M  # noqa: E402


def spectral_slope(x: np.ndarray, seg: int = 500) -> float:
    """Least-squares slope of log power vs log frequency (0.004-0.25 cycles/step), averaged over segments."""
    segs = x[: len(x) // seg * seg].reshape(-1, seg)
    power = (np.abs(np.fft.rfft(segs - segs.mean(1, keepdims=True), axis=1)) ** 2).mean(0)
    f = np.fft.rfftfreq(seg)
    keep = (f >= 2 / seg) & (f <= 0.25)
    return float(np.polyfit(np.log(f[keep]), np.log(power[keep]), 1)[0])


def rollout_noise(dist, n: int, batch: int = 1) -> np.ndarray:
    """n rollout draws of a 2-d action at mean 0, std 1: the Gaussian (pre-tanh) values, shape (n, batch, 2)."""
    mean, log_std = th.zeros(batch, 2), th.zeros(2)
    out = []
    for _ in range(n):
        dist.actions_from_params(mean, log_std)
        out.append(dist.gaussian_actions.numpy().copy())
    return np.array(out)


def pink_dist(seed=0, n_envs=1, seq_len=500):
    return P.PinkRolloutDist(2, n_envs, seq_len, np.random.default_rng(seed))


# ------------------------------------------------------------------------------ the spectrum
def test_rollout_noise_has_a_1_over_f_spectrum_and_unit_variance():
    x = rollout_noise(pink_dist(), 10_000)[:, 0, :]
    white = rollout_noise(SquashedDiagGaussianDistribution(2), 10_000)[:, 0, :]
    th.manual_seed(0)
    for d in range(2):
        assert -1.25 < spectral_slope(x[:, d]) < -0.75
        assert abs(spectral_slope(white[:, d])) < 0.15
    assert np.allclose(x.var(0), 1.0, atol=0.3)
    lag1 = [np.corrcoef(x[1:, d], x[:-1, d])[0, 1] for d in range(2)]
    assert min(lag1) > 0.5  # correlated from step to step (white: ~0)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.2  # one independent process per dimension


def test_each_env_gets_its_own_process():
    x = rollout_noise(pink_dist(n_envs=3), 3000, batch=3)
    c = np.corrcoef(x[:, :, 0].T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.3)


def test_the_noise_scales_with_the_policys_std_and_is_squashed():
    dist = pink_dist(seed=4)
    twin = pink_dist(seed=4)
    mean, log_std = th.full((1, 2), 0.3), th.log(th.tensor([0.5, 2.0]))
    a = dist.actions_from_params(mean, log_std)
    n = th.as_tensor(twin.gen.sample(), dtype=th.float32).reshape(1, 2)
    assert th.allclose(dist.gaussian_actions, mean + th.tensor([0.5, 2.0]) * n)
    assert th.allclose(a, th.tanh(dist.gaussian_actions))
    assert th.equal(dist.actions_from_params(mean, log_std, deterministic=True), th.tanh(mean))


# ------------------------------------------------------------------------------ the updates stay SAC's
def test_updates_draw_white_noise_per_sample_and_leave_the_process_alone():
    th.manual_seed(1)
    n = 1024  # a batch as large as the rollouts' n_envs: the update path must still not draw pink noise
    dist, twin = pink_dist(seed=7, n_envs=n), pink_dist(seed=7, n_envs=n)
    rollout_noise(dist, 5, batch=n)
    rollout_noise(twin, 5, batch=n)
    mean = th.zeros(n, 2, requires_grad=True)
    action, logp = dist.log_prob_from_params(mean, th.zeros(2))
    z = dist.gaussian_actions.detach().numpy()
    assert abs(z.std() - 1) < 0.05 and abs(z.mean()) < 0.07  # independent N(0, 1) draws ...
    assert len(np.unique(z[:, 0])) == len(z)  # ... not one vector broadcast over the batch (pink's PinkNoiseDist)
    ref = SquashedDiagGaussianDistribution(2).proba_distribution(mean, th.zeros(2))
    assert th.allclose(logp, ref.log_prob(action, dist.gaussian_actions))
    action.sum().backward()
    assert mean.grad is not None and th.all(mean.grad > 0)  # reparametrised: gradients reach the mean
    assert np.array_equal(rollout_noise(dist, 3, batch=n), rollout_noise(twin, 3, batch=n))  # it did not advance


def test_a_batch_that_is_not_the_rollouts_falls_back_to_white_noise():
    dist, twin = pink_dist(seed=2), pink_dist(seed=2)
    th.manual_seed(0)
    dist.actions_from_params(th.zeros(5, 2), th.zeros(2))  # e.g. a user's predict on 5 observations
    assert np.array_equal(rollout_noise(dist, 4), rollout_noise(twin, 4))


@pytest.mark.parametrize("kw, pattern", [({"n_envs": 0}, r"n_envs=0 is invalid"), ({"seq_len": 2.5}, "seq_len=2.5")])
def test_bad_sizes_raise_naming_them(kw, pattern):
    with pytest.raises(ConfigError, match=pattern):
        P.PinkRolloutDist(2, kw.get("n_envs", 1), kw.get("seq_len", 10), np.random.default_rng(0))


def test_attach_refuses_a_gsde_model():
    model = SAC("MlpPolicy", "Pendulum-v1", use_sde=True, device="cpu", learning_starts=10, seed=0)
    with pytest.raises(ConfigError, match="use_sde: true both replace"):
        P.attach_pink(model, 1, 200, 0)


def test_td3_gets_the_packages_additive_pink_noise():
    cfg = {"noise_type": "pink", "noise_std": 0.3, "algo": "td3", "seed": 0, "env_kwargs": {},
           "max_episode_steps": 80, "env_id": "DualArmCarry-v0"}  # fmt: skip

    class Space:
        action_space = type("B", (), {"shape": (6,)})()

    noise = M.action_noise(cfg, Space())
    assert isinstance(noise, PinkActionNoise) and np.allclose(noise.sigma, 0.3) and noise()[0].shape == ()
    assert noise.gen.time_steps == 80 and noise().shape == (6,)
    assert M.action_noise({**cfg, "algo": "sac"}, Space()) is None  # SAC's pink is its sampling, not added


# ------------------------------------------------------------------------------ config, zoo
def test_sac_residual_pink_is_sac_residual_plus_pink_noise():
    pink = resolve_config(parse_args(["--algo", "sac", "--config", "sac_residual_pink"]), "x")
    base = resolve_config(parse_args(["--algo", "sac", "--config", "sac_residual"]), "x")
    assert pink["noise_type"] == "pink" and base["noise_type"] is None
    same = ("hyperparams", "env_kwargs", "normalize", "n_timesteps", "n_envs", "max_episode_steps", "policy")
    assert {k: pink[k] for k in same} == {k: base[k] for k in same}


# ------------------------------------------------------------------------------ the trainer
def lag1(actions: np.ndarray) -> float:
    x = np.arctanh(np.clip(actions, -0.999, 0.999))
    x = x - x.mean(0)
    return float(np.mean([np.corrcoef(x[1:, d], x[:-1, d])[0, 1] for d in range(x.shape[1])]))


def buffer_actions(run, start, stop):
    model = SAC.load(run / "model.zip", device="cpu")
    model.load_replay_buffer(run / "replay_buffer.pkl")
    return model.replay_buffer.actions[start:stop, 0]


def test_a_pink_run_collects_correlated_actions_and_keeps_them_after_resume(tmp_path):
    common = ["--total-timesteps", "400", "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "0",
              "--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=32", "--seed", "3",
              "--hyperparams", "policy_kwargs.net_arch=[32, 32]", "--hyperparams", "gradient_steps=1"]  # fmt: skip
    runs = {}
    for name, cfg in (("pink", "sac_residual_pink"), ("white", "sac_residual")):
        runs[name] = T.main(["--algo", "sac", "--config", cfg, "--run-dir", str(tmp_path), "--run-name", name, *common])
    pink, white = lag1(buffer_actions(runs["pink"], 100, 400)), lag1(buffer_actions(runs["white"], 100, 400))
    assert pink > 0.4 and white < 0.2, (pink, white)
    T.main(["--resume", str(runs["pink"]), "--total-timesteps", "700", "--no-progress"])
    assert lag1(buffer_actions(runs["pink"], 400, 700)) > 0.4  # re-attached: a save does not carry it
