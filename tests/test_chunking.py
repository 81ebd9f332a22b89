"""Action chunking with temporal ensembling (ACT's execution, dualarm-imitate --chunk): the
targets and the running-sum executor against a direct transcription of ACT's rule, and a chunked
run that loads and acts in the env's space through SB3's own evaluator."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_env.learning.chunking import ActionChunker, check_chunking, chunk_targets


def test_targets_are_the_next_actions_padded_with_the_last_and_masked():
    a = np.arange(10, dtype=np.float32).reshape(5, 2)  # one episode, 5 steps, 2-d actions
    b = -np.arange(4, dtype=np.float32).reshape(2, 2)
    y, mask = chunk_targets([a, b], 3)
    assert y.shape == (7, 6) and mask.shape == (7, 3)
    np.testing.assert_array_equal(y[0], np.r_[a[0], a[1], a[2]])
    np.testing.assert_array_equal(y[3], np.r_[a[3], a[4], a[4]])
    np.testing.assert_array_equal(mask[3], [1, 1, 0])
    np.testing.assert_array_equal(y[4], np.r_[a[4], a[4], a[4]])
    np.testing.assert_array_equal(mask[4], [1, 0, 0])
    np.testing.assert_array_equal(y[5], np.r_[b[0], b[1], b[1]])  # no step crosses into the next episode
    np.testing.assert_array_equal(mask[6], [1, 0, 0])


def _act_reference(chunks: list[np.ndarray], starts: list[bool], horizon: int, k: float) -> np.ndarray:
    """ACT's temporal ensembling as its paper writes it: at step t, every chunk predicted at
    t' in (t - horizon, t] of this episode contributes its entry t - t', weights exp(-k i) with
    i = 0 the oldest, normalised."""
    out, episode_start = [], 0
    for t, start in enumerate(starts):
        if start:
            episode_start = t
        cands = [chunks[s][t - s] for s in range(max(episode_start, t - horizon + 1), t + 1)]
        w = np.exp(-k * np.arange(len(cands)))
        out.append(np.sum(w[:, None] * np.asarray(cands), axis=0) / w.sum())
    return np.asarray(out)


@pytest.mark.parametrize("horizon, k", [(1, 0.01), (4, 0.0), (5, 0.01), (6, 0.5)])
def test_the_executor_is_acts_temporal_ensemble(horizon, k):
    rng = np.random.default_rng(0)
    m, steps = 3, 30
    starts = [t in (0, 11, 12, 25) for t in range(steps)]
    chunks = [rng.uniform(-1, 1, (horizon, m)) for _ in range(steps)]
    ex = ActionChunker(horizon, m, k)
    got = np.asarray([ex.execute(c.reshape(-1), np.array([s])) for c, s in zip(chunks, starts)])
    np.testing.assert_allclose(got, _act_reference(chunks, starts, horizon, k), rtol=1e-6, atol=1e-6)


def test_parallel_envs_are_ensembled_apart():
    rng = np.random.default_rng(1)
    h, m, steps = 4, 2, 12
    c = rng.uniform(-1, 1, (steps, 2, h, m))
    starts = np.zeros((steps, 2), dtype=bool)
    starts[0] = True
    starts[5, 1] = True  # env 1 starts a new episode at step 5, env 0 does not
    ex = ActionChunker(h, m, 0.01, n_envs=2)
    got = np.asarray([ex.step(c[t].reshape(2, -1), starts[t]) for t in range(steps)])
    for e in range(2):
        want = _act_reference([c[t, e] for t in range(steps)], list(starts[:, e]), h, 0.01)
        np.testing.assert_allclose(got[:, e], want, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize(
    "horizon, k, message",
    [
        (0, 0.01, "integer >= 1"),
        (2.5, 0.01, "integer >= 1"),
        (4, -1.0, ">= 0"),
        (4, float("nan"), "finite"),
        (100, 1.0, r"k \* horizon must be <= 50"),
    ],
)
def test_bad_chunking_is_refused(horizon, k, message):
    with pytest.raises(ValueError, match=message):
        check_chunking(horizon, k)


def test_a_wrong_chunk_shape_is_refused():
    with pytest.raises(ValueError, match=r"expected chunks of shape \(n_envs, 6\)"):
        ActionChunker(3, 2).step(np.zeros((1, 5)))


def test_a_chunked_run_loads_and_acts_in_the_envs_space(tmp_path):
    pytest.importorskip("minari")
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy

    from dualarm_env.datasets import demos
    from dualarm_env.learning import imitation
    from dualarm_env.learning.chunking import ChunkedModel
    from dualarm_env.learning.loading import load_policy

    out = tmp_path / "demos"
    result = demos.main(
        ["--episodes", "2", "--seed-base", "7", "--formats", "minari", "--no-progress", "--out", str(out)]
    )
    run = tmp_path / "act"
    dataset = str(out / "minari/dualarm/default-cartesian-v0")
    imitation.main(["--dataset", dataset, "--epochs", "40", "--batch-size", "64", "--chunk", "4", "--out", str(run)])
    assert not (run / "replay_buffer.pkl").exists()  # an empty buffer is not saved
    p = load_policy(run)
    assert isinstance(p.model, ChunkedModel) and p.config["chunk"] == {"horizon": 4, "ensemble_k": 0.01}
    env = gym.make("DualArmCarry-v0", action_mode="object")
    assert p.model.action_space == env.action_space and p.model.observation_space == env.observation_space
    assert p.model.model.action_space.shape == (4 * 6,)
    ep = result["episodes"][0]
    chunks, _ = p.model.model.predict(p.obs_rms.normalize_obs(ep.obs[:-1]), deterministic=True)
    targets, mask = chunk_targets([ep.actions], 4)
    err = np.mean(((chunks - targets) ** 2).reshape(len(mask), 4, 6) * mask[:, :, None])
    assert err < 0.2 * float(np.mean(ep.actions**2)), err  # it learned the chunks, not their mean
    action, _ = p.predict(ep.obs[0], episode_start=np.array([True]))
    assert action.shape == (6,)
    loaded = load_policy(run, env=env)
    mean, _ = evaluate_policy(loaded.model, loaded.env, n_eval_episodes=1)  # SB3's own evaluator
    assert np.isfinite(mean)


def test_masked_steps_do_not_move_the_fit():
    """Targets past an episode's end are padding: changing them leaves the fitted weights bitwise equal."""
    import gymnasium as gym

    from dualarm_env.learning.imitation import _model, train_bc

    rng = np.random.default_rng(2)
    obs = rng.normal(size=(64, gym.spec("DualArmCarry-v0").make().observation_space.shape[0])).astype(np.float32)
    y, mask = chunk_targets([rng.uniform(-1, 1, (32, 6)), rng.uniform(-1, 1, (32, 6))], 3)
    garbage = y.copy()
    garbage[np.repeat(mask, 6, axis=1) == 0] = 0.9  # only the padded entries differ
    fitted = []
    for targets in (y, garbage):
        model, venv = _model(gym.spec("DualArmCarry-v0"), obs, 0, [16], chunk=3)
        train_bc(model, venv, obs, targets, 3, 16, 1e-3, 0, mask)
        fitted.append([p.detach().numpy().copy() for p in model.actor.parameters()])
    assert all(np.array_equal(a, b) for a, b in zip(*fitted))
