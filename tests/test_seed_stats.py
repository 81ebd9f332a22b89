"""dualarm_env.seed_stats (dualarm-seeds): IQM, stratified bootstrap, probability of improvement, grouping, CLI.

Seeded and CI-sized (a few hundred bootstrap replicates). The comparison with rliable's bootstrap
needs ``rliable.library``, which rliable 1.2 cannot import with arch 7.2 and pandas 3; the
``rliable_library`` fixture imports it with pandas' old ``deprecate_kwarg`` signature for the
duration of the import, and skips if that fails too.
"""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
import pytest
from dualarm_env.benchmark_report import EPISODE_FIELDS

from dualarm_env import seed_stats as S
from dualarm_env.evaluation import stats as statistics
from dualarm_env.exceptions import InvalidInput

FIELDS = list(EPISODE_FIELDS) + [f for f in ("jerk_ratio", "collided") if f not in EPISODE_FIELDS]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SEEDS = list(range(1_000_000, 1_000_006))


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------
def episode(policy: str, seed: int, success: bool, t: float | None = None, jerk: float | None = 1.0) -> dict:
    """An episodes.csv row with the benchmark's column names (unused columns left empty)."""
    row = dict.fromkeys(FIELDS, "")
    steps = round(t / 0.02) if success and t is not None else 250
    row.update(policy=policy, seed=seed, success=success, steps=steps, grasp_broken=False, collided=False)
    row["time_to_success"] = "" if not success or t is None else t
    row["jerk_ratio"] = "" if jerk is None else jerk
    return row


def write_csv(path: Path, rows: list[dict], fields: list[str] = FIELDS) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


def config_rows(config: str, n_seeds: int, p_success: float, t_mean: float, rng: np.random.Generator) -> list[dict]:
    rows = []
    for s in range(n_seeds):
        for seed in SEEDS:
            ok = bool(rng.random() < p_success)
            rows.append(
                episode(f"{config}_s{s}", seed, ok, round(float(t_mean + rng.random()), 2), float(rng.random() + 1))
            )
    return rows


def read_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def md_rows(text: str) -> dict[str, list[str]]:
    """The first Markdown table's rows, by first cell."""
    rows = {}
    for line in text.split("\n\n", 3)[2].splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0]] = cells
    return rows


@functools.cache
def _import_rliable_library():
    try:
        import rliable.library as library

        return library
    except ImportError:
        pytest.skip("rliable not installed")
    except TypeError:  # arch 7.2 calls pandas' deprecate_kwarg without the klass pandas 3 added first
        import pandas.util._decorators as dec

        original = dec.deprecate_kwarg
        dec.deprecate_kwarg = lambda *a, **kw: (
            original(FutureWarning, *a, **kw) if isinstance(a[0], str) else original(*a, **kw)
        )
        try:
            import rliable.library as library

            return library
        except Exception as exc:
            pytest.skip(f"rliable.library not importable: {exc}")
        finally:
            dec.deprecate_kwarg = original


@pytest.fixture
def rliable_backend(monkeypatch):
    """seed_stats with rliable.library in use (imported through the pandas shim if needed)."""
    metrics = pytest.importorskip("rliable.metrics")
    library = _import_rliable_library()
    monkeypatch.setattr(statistics, "_rliable", lambda: (metrics, library, ""))
    return library


# ---------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------
def test_iqm_hand_computed():
    # 8 scores: floor(0.25 * 8) = 2 cut at each end of 1 2 3 4 5 6 7 100 -> mean(3, 4, 5, 6) = 4.5
    assert S.iqm(np.array([[1, 2, 3, 4], [5, 6, 7, 100.0]])) == pytest.approx(4.5)
    # 6 scores: floor(1.5) = 1 cut at each end of 0 1 1 2 9 50 -> mean(1, 1, 2, 9) = 3.25
    assert S.iqm(np.array([[9, 0, 1], [2, 50, 1.0]])) == pytest.approx(3.25)


def test_iqm_equals_rliable_point_estimate():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(1)
    for shape in [(5, 100), (3, 7), (1, 10), (10, 1)]:
        x = rng.normal(size=shape)
        assert S.iqm(x) == pytest.approx(float(metrics.aggregate_iqm(x)), rel=1e-12, abs=1e-15)


def test_stratified_bootstrap_resamples_within_tasks():
    rng = np.random.default_rng(2)
    # column m holds values in [10 m, 10 m + 1): disjoint ranges per task
    scores = 10 * np.arange(6)[None, :] + rng.random((5, 6))
    seen = []

    def record(x):
        seen.append(x.copy())
        return float(x.mean())

    S.stratified_bootstrap([scores], record, reps=200, seed=3)
    resamples = seen[:-1]  # the replicates; the point estimate is computed last
    assert len(seen) == 201
    for x in seen:
        assert x.shape == scores.shape
        for m in range(6):
            assert set(x[:, m]) <= set(scores[:, m])  # every value from its own task's column
    assert any(not np.array_equal(x, scores) for x in resamples)  # and it does resample
    # rows are drawn per entry, not per run: some resample mixes runs within a row
    assert any(len({int(np.flatnonzero(scores[:, m] == x[0, m])[0]) for m in range(6)}) > 1 for x in resamples)


def test_task_bootstrap_resamples_columns_of_one_run():
    scores = np.arange(8.0)[None, :]
    seen = []
    S.stratified_bootstrap(
        [scores], lambda x: seen.append(x.copy()) or float(x.mean()), reps=50, seed=0, task_bootstrap=True
    )
    est = S.stratified_bootstrap([scores], S.iqm, reps=500, seed=0, task_bootstrap=True)
    assert any(len(set(x[0])) < 8 for x in seen)  # columns drawn with replacement
    assert est.low < est.point < est.high  # a real interval, where a bootstrap over one run has none
    assert S.stratified_bootstrap([scores], S.iqm, reps=50, seed=0).low == S.iqm(scores)


def test_bootstrap_is_seeded():
    x = np.random.default_rng(4).random((4, 9))
    a = S.stratified_bootstrap([x], S.iqm, reps=300, seed=7)
    assert a == S.stratified_bootstrap([x], S.iqm, reps=300, seed=7)
    assert a != S.stratified_bootstrap([x], S.iqm, reps=300, seed=8)


def test_probability_of_improvement_dominates_identical_and_ties():
    rng = np.random.default_rng(5)
    y = rng.random((4, 10))
    assert S.probability_of_improvement(y + 2, y) == 1.0
    assert S.probability_of_improvement(y, y + 2) == 0.0
    assert S.probability_of_improvement(y, y.copy()) == 0.5
    # one task, X = (1, 0), Y = (1): P(X > Y) = 0, P(X = Y) = 1/2 -> 0.25
    assert S.probability_of_improvement(np.array([[1.0], [0.0]]), np.array([[1.0]])) == 0.25


def test_probability_of_improvement_equals_rliable():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(6)
    for nx, ny, m in [(5, 5, 20), (3, 7, 4), (1, 1, 5), (6, 2, 1)]:
        x, y = rng.integers(0, 3, (nx, m)).astype(float), rng.integers(0, 3, (ny, m)).astype(float)  # many ties
        assert S.probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)


def test_own_bootstrap_reproduces_rliable_library(rliable_backend):
    rng = np.random.default_rng(7)
    x, y = rng.random((5, 30)), rng.random((3, 30))
    cases = [([x], S.iqm, False), ([x[:1]], S.iqm, True), ([x, y], S.probability_of_improvement, False)]
    for samples, func, task in cases:
        ours = S.interval_estimate(samples, func, reps=300, seed=11, task_bootstrap=task, backend="own")
        theirs = S.interval_estimate(samples, func, reps=300, seed=11, task_bootstrap=task, backend="rliable")
        assert ours.point == theirs.point
        np.testing.assert_allclose([ours.low, ours.high], [theirs.low, theirs.high], rtol=1e-12)
    state = np.random.get_state()[1].copy()
    S.interval_estimate([x], S.iqm, reps=10, seed=1, backend="rliable")
    assert np.array_equal(np.random.get_state()[1], state)  # the global random state is restored


def test_lower_is_better_metrics_flip_direction():
    rows = []
    for s in range(3):
        for seed in SEEDS:
            rows.append(episode(f"fast_s{s}", seed, True, 1.0 + 0.01 * s, jerk=1.1))
            rows.append(episode(f"slow_s{s}", seed, True, 3.0 + 0.01 * s, jerk=2.0))
    records = {}
    for r in rows:
        records.setdefault(r["policy"], {})[r["seed"]] = {
            "success": 1.0,
            "time_to_rest": r["time_to_success"],
            "jerk_ratio": r["jerk_ratio"],
        }
    configs = S.group_policies(list(records))
    report = S.analyse(records, configs, reps=50, seed=0)
    imp = {(i.x, i.y, i.metric.name): i.estimate.point for i in report.improvements}
    assert imp[("fast", "slow", "time_to_rest")] == 1.0  # lower time = better
    assert imp[("fast", "slow", "jerk_ratio")] == 1.0
    assert imp[("fast", "slow", "success")] == 0.5
    res = {(r.config.name, r.metric.name): r for r in report.results}
    assert res[("fast", "time_to_rest")].iqm.point == pytest.approx(1.01)  # reported in seconds, not negated


# ---------------------------------------------------------------------------------------------
# Reading and grouping
# ---------------------------------------------------------------------------------------------
def test_group_by_seed_suffix():
    policies = [
        "joint",
        "res_50k_s3",
        "res_50k_s10",
        "cartesian",
        "res_50k_s1",
        "lp_s2",
        "plain",
        "random",
        "a_s1_s2",
        "b_s3x",
    ]
    configs = {c.name: c for c in S.group_policies(policies)}
    assert list(configs) == ["joint", "res_50k", "cartesian", "lp", "plain", "random", "a_s1", "b_s3x"]
    assert configs["a_s1"].runs == ("a_s1_s2",) and configs["b_s3x"].single_run  # the suffix ends the name
    assert configs["res_50k"].runs == ("res_50k_s1", "res_50k_s3", "res_50k_s10")  # seed order
    assert not configs["res_50k"].single_run and not configs["lp"].single_run
    assert configs["joint"].single_run and configs["plain"].single_run and configs["joint"].runs == ("joint",)


def test_group_override_and_exclude():
    policies = ["joint", "random", "run_a", "run_b", "x_s0", "x_s1"]
    configs = S.group_policies(policies, {"mine": ["run_b", "run_a"]}, exclude=["random", "x_s1"])
    assert [(c.name, c.runs, c.single_run) for c in configs] == [
        ("mine", ("run_b", "run_a"), False),
        ("joint", ("joint",), True),
        ("x", ("x_s0",), False),
    ]
    assert [c.name for c in S.group_policies(policies, exclude=["x"])] == ["joint", "random", "run_a", "run_b"]


def test_read_episodes_scores(tmp_path):
    rows = [
        episode("a_s0", 1, True, 1.5, jerk=None),
        episode("a_s0", 2, False, jerk=3.0),
        episode("a_s1", 1, True, 2.0),
        episode("a_s1", 2, True, 2.5),
    ]
    records, metrics, notes = S.read_episodes([write_csv(tmp_path / "e.csv", rows)], time_limit=4.0, dt=0.1)
    assert [m.name for m in metrics] == ["success", "time_to_rest", "jerk_ratio"] and not notes
    assert records["a_s0"][2] == {"success": 0.0, "time_to_rest": 4.0, "jerk_ratio": 3.0}  # a failure: the time limit
    assert records["a_s0"][1] == {"success": 1.0, "time_to_rest": 1.5, "jerk_ratio": None}
    matrix, tasks = S.score_matrix(records, S.Config("a", ("a_s0", "a_s1")), S.METRICS[2], [1, 2])
    assert tasks == [2] and matrix.tolist() == [[3.0], [1.0]]  # episode 1 undefined for a_s0: dropped


def test_success_without_time_uses_steps_dt(tmp_path):
    row = episode("p", 1, True, None)
    row["steps"] = 40
    records, _, _ = S.read_episodes([write_csv(tmp_path / "e.csv", [row])], time_limit=5.0, dt=0.02)
    assert records["p"][1]["time_to_rest"] == pytest.approx(0.8)


def test_jerk_ratio_absent_is_skipped_with_a_note(tmp_path):
    fields = [f for f in FIELDS if f != "jerk_ratio"]
    path = write_csv(tmp_path / "e.csv", [episode("p", 1, True, 1.0)], fields)
    _, metrics, notes = S.read_episodes([path])
    assert [m.name for m in metrics] == ["success", "time_to_rest"]
    assert "jerk_ratio" in notes[0] and "e.csv" in notes[0]


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def test_cli_writes_tables_csvs_and_plot(tmp_path, capsys):
    rng = np.random.default_rng(8)
    scripted = [episode("joint", s, True, 1.5 + 0.1 * i) for i, s in enumerate(SEEDS)]
    a = write_csv(tmp_path / "a.csv", config_rows("res_50k", 5, 0.9, 1.0, rng) + scripted)
    b = write_csv(tmp_path / "b.csv", config_rows("base", 5, 0.5, 2.0, rng))
    out = tmp_path / "out"
    assert S.cli([str(a), str(b), "--out", str(out), "--reps", "200", "--seed", "3"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["improvement.csv", "seeds.csv", "seeds.md", "seeds.png"]
    assert (out / "seeds.png").read_bytes().startswith(PNG_MAGIC)
    md = (out / "seeds.md").read_text()
    table = md_rows(md)
    assert set(table) == {"res_50k", "base", "joint"}
    assert table["res_50k"][1] == "5" and table["joint"][1] == "1 †"
    assert len(table["base"][-1].split(", ")) == 5  # the per-run success rates
    assert "Probability of improvement" in md and "| res_50k | base |" in md
    rows = read_rows(out / "seeds.csv")
    assert {(r["config"], r["metric"]) for r in rows} == {(c, m.name) for c in table for m in S.METRICS}
    for r in rows:
        assert float(r["ci_low"]) <= float(r["iqm"]) <= float(r["ci_high"])
        assert r["ci_over"] == ("episodes" if r["config"] == "joint" else "runs")
    joint_time = next(r for r in rows if (r["config"], r["metric"]) == ("joint", "time_to_rest"))
    assert float(joint_time["ci_low"]) < float(joint_time["ci_high"])  # one run: the CI resamples its episodes
    imps = read_rows(out / "improvement.csv")
    assert len(imps) == 3 * 3  # 3 pairs x 3 metrics
    first = (out / "seeds.csv").read_text()
    assert S.cli([str(a), str(b), "--out", str(out), "--reps", "200", "--seed", "3"]) == 0
    assert (out / "seeds.csv").read_text() == first  # seeded


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[list[str], str]]:
    rng = np.random.default_rng(9)
    good = write_csv(tmp_path / "good.csv", config_rows("c", 2, 0.8, 1.0, rng))
    no_col = write_csv(
        tmp_path / "nocol.csv", [episode("p", 1, True, 1.0)], [f for f in FIELDS if f != "time_to_success"]
    )
    other = config_rows("d", 2, 0.8, 1.0, rng)
    other[-1]["seed"] = 42
    mismatched = write_csv(tmp_path / "mismatch.csv", other)
    bad_bool = write_csv(tmp_path / "badbool.csv", [dict(episode("p", 1, True, 1.0), success="yes")])
    slow = write_csv(tmp_path / "slow.csv", [episode("p", 1, True, 7.5)])
    g = str(good)
    return {
        "missing file": ([str(tmp_path / "nope.csv")], "nope.csv"),
        "missing column": ([str(no_col)], "'time_to_success'"),
        "too few seeds": ([g, "--min-seeds", "5"], "config 'c' has 2 training seed(s)"),
        "mismatched seeds": ([g, str(mismatched)], "run 'd_s1' (config 'd')"),
        "bad value": ([str(bad_bool)], "badbool.csv' line 2, column 'success'"),
        "slow success": ([str(slow)], "exceeds --time-limit 5"),
        "bad group": ([g, "--group", "x=c_s0,zz"], "--group x: policy 'zz'"),
        "bad exclude": ([g, "--exclude", "nobody"], "--exclude 'nobody'"),
        "group syntax": ([g, "--group", "x"], "NAME=POLICY1"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing file",
        "missing column",
        "too few seeds",
        "mismatched seeds",
        "bad value",
        "slow success",
        "bad group",
        "bad exclude",
        "group syntax",
    ],
)
def test_cli_bad_input_exits_1_naming_it(tmp_path, capsys, case):
    args, needle = _bad_inputs(tmp_path)[case]
    out = tmp_path / "out"
    assert S.cli([*args, "--out", str(out), "--reps", "10"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err, err
    assert not (out / "seeds.md").exists()


def test_bad_input_is_invalid_input(tmp_path):
    with pytest.raises(InvalidInput, match="does not exist"):
        S.main([str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")])


def test_out_not_writable_exits_1(tmp_path, capsys):
    rng = np.random.default_rng(10)
    good = write_csv(tmp_path / "good.csv", config_rows("c", 2, 0.8, 1.0, rng))
    (tmp_path / "file").write_text("x")
    assert S.cli([str(good), "--out", str(tmp_path / "file" / "sub")]) == 1
    assert "is a file" in capsys.readouterr().err
