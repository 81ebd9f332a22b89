"""Seed statistics over configs whose defined episodes differ, and pooled successes near a whole number.

Written for the mutations of 2026-12-19 (``results/mutation.md``) that no other test caught:

* ``dualarm-seeds``: two configs each with a different episode undefined (an empty jerk ratio):
  each config's IQM uses its own remaining episodes, the probability of improvement the
  episodes both kept, matched by episode seed, not by column position; a pair with no common
  episode gets a note instead. References: the IQM and the Mann-Whitney probability by hand;
* ``dualarm-sweep``: pooled successes from per-seed rates, ``round(p n)``, where ``p n`` is
  just below a whole number in floating point (15/22 * 22 = 14.999999999999998); the Wilson
  interval from scipy's ``binomtest``.
"""

import pytest
import scipy.stats

from dualarm_env import seed_stats as S
from dualarm_env.sweep import command as SW

# jerk ratios per run and episode seed (None: undefined); success and time are defined everywhere
JERK = {
    "a_s0": [1.0, None, 5.0, 2.0, 3.0],
    "a_s1": [1.5, 9.0, 5.0, 2.5, 3.5],
    "b_s0": [2.0, 0.1, 4.0, 0.5, 3.0],
    "b_s1": [3.0, 0.1, 6.0, None, 1.0],
    "c": [None, 2.0, None, None, None],
}


def _records():
    """Every episode a success in 1 s, but b_s1's episode 0: a failure (time: the 5 s limit)."""
    out = {
        run: {seed: {"success": 1.0, "time_to_rest": 1.0, "jerk_ratio": j} for seed, j in enumerate(values)}
        for run, values in JERK.items()
    }
    out["b_s1"][0].update(success=0.0, time_to_rest=5.0)
    return out


@pytest.fixture
def report():  # per test, not per module: mutmut attributes a module fixture's calls to one test only
    records = _records()
    configs = S.group_policies(list(records))
    assert [(c.name, c.runs, c.single_run) for c in configs] == [
        ("a", ("a_s0", "a_s1"), False),
        ("b", ("b_s0", "b_s1"), False),
        ("c", ("c",), True),
    ]
    return S.analyse(records, configs, reps=20, seed=0, backend="own")


def test_each_config_aggregates_the_episodes_it_kept(report):
    """a keeps seeds 0, 2, 3, 4: sorted 1, 1.5, | 2, 2.5, 3, 3.5, | 5, 5 -> IQM 2.75;
    b keeps 0, 1, 2, 4: 0.1, 0.1, | 1, 2, 3, 3, | 4, 6 -> 2.25; c keeps seed 1 only: 2."""
    res = {r.config.name: r for r in report.results if r.metric.name == "jerk_ratio"}
    assert (res["a"].n_tasks, res["a"].dropped_tasks, res["a"].iqm.point) == (4, 1, pytest.approx(2.75))
    assert (res["b"].n_tasks, res["b"].dropped_tasks, res["b"].iqm.point) == (4, 1, pytest.approx(2.25))
    assert (res["c"].n_tasks, res["c"].dropped_tasks, res["c"].iqm.point) == (1, 4, pytest.approx(2.0))
    # per run: the median of its own defined episodes
    assert res["a"].per_run == pytest.approx((2.5, 3.0)) and res["b"].per_run == pytest.approx((2.5, 2.0))
    for name in "abc":  # the other metrics are defined everywhere
        other = [r for r in report.results if r.config.name == name and r.metric.name != "jerk_ratio"]
        assert [r.n_tasks for r in other] == [5, 5]
    notes = "\n".join(report.notes)
    assert "config 'a' has 1 of 5 episodes undefined" in notes and "config 'b' has 1 of 5" in notes
    assert "config 'c' has 4 of 5" in notes
    assert len(report.notes) == 4 and all(n.startswith("jerk_ratio: ") for n in report.notes)  # 3 + no common
    assert (report.reps, report.seed) == (20, 0) and report.backend.startswith("own IQM")


def test_the_summary_is_the_mean_of_run_rates_or_the_median_of_run_medians():
    """Three runs (two would make mean and median agree): success rates 1, 1, 0.2 -> mean 0.733;
    time medians 1, 1, 5 -> median 1 (their mean would be 2.33)."""
    records = {f"r_s{i}": {seed: {"success": 1.0, "time_to_rest": 1.0} for seed in range(5)} for i in range(3)}
    for seed in range(4):
        records["r_s2"][seed].update(success=0.0, time_to_rest=5.0)
    report = S.analyse(records, S.group_policies(list(records)), S.METRICS[:2], reps=10, backend="own")
    success, time = report.results
    assert success.per_run == pytest.approx((1.0, 1.0, 0.2)) and success.summary == pytest.approx(2.2 / 3)
    assert time.per_run == pytest.approx((1.0, 1.0, 5.0)) and time.summary == 1.0


def test_improvement_compares_the_common_episodes_by_seed(report):
    """a over b on seeds 0, 2, 4 (lower jerk is better), pairs of runs per seed:
    seed 0: a {1, 1.5} vs b {2, 3}: 4/4; seed 2: {5, 5} vs {4, 6}: 2/4; seed 4: {3, 3.5} vs
    {3, 1}: one tie, 0.5/4. P = (1 + 0.5 + 0.125) / 3. b over c on seed 1: {0.1, 0.1} vs {2}: 1."""
    imp = {(i.x, i.y): i for i in report.improvements if i.metric.name == "jerk_ratio"}
    assert set(imp) == {("a", "b"), ("b", "c")}
    assert imp[("a", "b")].n_tasks == 3 and imp[("a", "b")].estimate.point == pytest.approx(1.625 / 3)
    assert imp[("b", "c")].n_tasks == 1 and imp[("b", "c")].estimate.point == 1.0
    assert "jerk_ratio: 'a' and 'c' share no defined episode; no P(X > Y)" in report.notes
    # success (higher is better) and time (lower): every pair over all five episodes; on
    # episode 0, a {1, 1} vs b {1, 0}: 3/4 (two wins, two ties), b {1, 0} vs c {1}: 1/4
    for metric in ("success", "time_to_rest"):
        same = [i for i in report.improvements if i.metric.name == metric]
        assert [(i.x, i.y, i.n_tasks) for i in same] == [("a", "b", 5), ("a", "c", 5), ("b", "c", 5)]
        points = [i.estimate.point for i in same]
        assert points == pytest.approx([(0.75 + 4 * 0.5) / 5, 0.5, (0.25 + 4 * 0.5) / 5]), metric
    res = {(r.config.name, r.metric.name): r for r in report.results}
    assert res[("b", "success")].iqm.point == pytest.approx(0.9)  # the mean of 0/1 scores
    assert res[("b", "success")].per_run == pytest.approx((1.0, 0.8))


def test_the_same_seed_gives_the_same_intervals(report):
    again = S.analyse(_records(), report.configs, reps=20, seed=0, backend="own")
    assert [i.estimate for i in again.improvements] == [i.estimate for i in report.improvements]
    assert [r.iqm for r in again.results] == [r.iqm for r in report.results]


def test_improvement_is_the_same_with_the_configs_swapped():
    records = _records()
    configs = S.group_policies(["b_s0", "b_s1", "a_s0", "a_s1"])
    report = S.analyse(records, configs, [S.METRICS[2]], reps=20, seed=0, backend="own")
    (imp,) = report.improvements
    assert (imp.x, imp.y, imp.n_tasks) == ("b", "a", 3) and imp.estimate.point == pytest.approx(1 - 1.625 / 3)


# ---------------------------------------------------------------------------------- pooled successes
def _trial(group, seed, rate, episodes, bench_rate, bench_episodes):
    return dict(
        key=f"{group}__s{seed}",
        group=group,
        config=group,
        env_config=None,
        hyperparameters="{}",
        seed=seed,
        state="done",
        timesteps=300,
        success_rate=rate,
        mean_reward=-1.0,
        mean_ep_length=100.0,
        eval_episodes=episodes,
        benchmark_success_rate=bench_rate,
        benchmark_episodes=bench_episodes,
    )


def test_pooled_successes_round_rates_that_fall_just_below_a_whole_number():
    assert 15 / 22 * 22 < 15 and 57 / 100 * 100 < 57 and 29 / 100 * 100 < 29  # the floating-point premise
    rows = [_trial("g", 0, 15 / 22, 22, 29 / 100, 100), _trial("g", 1, 57 / 100, 100, 1 / 3, 30)]
    (s,) = SW.summarize_configs(rows, "success_rate")
    assert (s["eval_successes"], s["eval_episodes"]) == (72, 122)
    assert (s["benchmark_successes"], s["benchmark_episodes"]) == (39, 130)
    for prefix, k, n in (("eval", 72, 122), ("benchmark", 39, 130)):
        ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert s[f"{prefix}_ci_low"] == pytest.approx(ci.low, abs=1e-6)
        assert s[f"{prefix}_ci_high"] == pytest.approx(ci.high, abs=1e-6)


def test_pooled_successes_leave_out_a_trial_without_its_count_and_a_group_without_data():
    rows = [_trial("g", 0, 0.5, 10, 0.25, None), _trial("g", 1, 0.5, None, 0.5, 4), _trial("h", 0, 0.5, 2, None, None)]
    s = {r["group"]: r for r in SW.summarize_configs(rows, "success_rate")}
    assert (s["g"]["eval_successes"], s["g"]["eval_episodes"]) == (5, 10)
    assert (s["g"]["benchmark_successes"], s["g"]["benchmark_episodes"]) == (2, 4)
    h = s["h"]
    assert (h["benchmark_successes"], h["benchmark_episodes"], h["benchmark_ci_low"], h["benchmark_ci_high"]) == (
        None,
        None,
        None,
        None,
    )
