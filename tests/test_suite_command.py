"""``dualarm-benchmark --task <id>`` on the tasks of the suite, and ``dualarm-suite``'s table, checked
against the per-task files it wrote and the envs themselves."""

from __future__ import annotations

import argparse
import csv

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env.envs.carry.params import EnvParams
from dualarm_env.evaluation import benchmark, suite
from dualarm_env.evaluation import episodes as E
from dualarm_env.evaluation.task_choice import task_kwargs


def _opts(task: str) -> argparse.Namespace:
    return argparse.Namespace(task=task, action_mode=None)


@pytest.mark.parametrize(
    ("task", "env_id", "horizon"),
    [
        ("default", "DualArmCarry-v0", 250),
        ("hard", "DualArmCarry-v0", 250),
        ("DualArmCarryHeavy-v0", "DualArmCarryHeavy-v0", 250),
        ("DualArmCarryWaypoints-v0", "DualArmCarryWaypoints-v0", 500),
    ],
)
def test_a_task_of_the_suite_runs_its_own_env_preset_and_horizon(task, env_id, horizon):
    opts = _opts(task)
    kw = task_kwargs(opts)
    (spec,) = E.resolve_policies(["via"], opts, kw)
    assert spec["env_id"] == env_id and spec["time_limit"] == horizon
    env, _ = E.build_policy({**spec, "key": "x"})
    try:
        u = env.unwrapped
        assert env.spec.id == env_id and u.max_episode_steps == horizon
        expected = EnvParams.build(gym.spec(env_id).kwargs.get("config"), task=kw["task"], action_mode="object")
        if task == "hard":
            expected = EnvParams.build(task="hard", action_mode="object")
        assert u.params == expected  # the preset's grip limits and speeds, not only its payloads
    finally:
        env.close()


def test_benchmark_on_a_suite_task_names_it_in_the_header(tmp_path):
    # first the default task with the same policy names in this process: its envs must not be reused
    benchmark.main(
        ["--policies", "cartesian,via", "--episodes", "1", "--workers", "1", "--no-plots", "--out", str(tmp_path / "d")]
    )
    r = benchmark.main(
        ["--task", "DualArmCarryMovingGoal-v0", "--policies", "cartesian,via", "--episodes", "2"]
        + ["--workers", "1", "--no-plots", "--out", str(tmp_path)]
    )
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("DualArmCarryMovingGoal-v0 benchmark,")
    by = {s["policy"]: s for s in r["summary"]}
    assert by["cartesian"]["successes"] == 0 and by["via"]["successes"] == 2  # a plan for the first goal fails
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    assert {row["policy"] for row in rows} == {"cartesian", "via"} and all(
        float(x["peak_grasp_force"]) > 0 for x in rows
    )


def test_suite_table_agrees_with_the_files_of_each_task(tmp_path):
    tasks = ["DualArmCarry-v0", "DualArmCarryHeavy-v0"]
    r = suite.main(
        ["--tasks", ",".join(tasks), "--policies", "cartesian,joint", "--episodes", "2", "--workers", "1"]
        + ["--out", str(tmp_path)]
    )
    rows = list(csv.DictReader(open(tmp_path / "suite.csv")))
    assert [(x["task"], x["policy"]) for x in rows] == [(t, p) for t in tasks for p in ("cartesian", "joint")]
    for row in rows:
        per_task = {s["policy"]: s for s in csv.DictReader(open(tmp_path / row["task"] / "summary.csv"))}[row["policy"]]
        for k in ("successes", "episodes", "grasp_breaks", "collisions", "time_to_rest_median", "jerk_ratio_median"):
            assert row[k] == per_task[k], k
        eps = [e for e in csv.DictReader(open(tmp_path / row["task"] / "episodes.csv")) if e["policy"] == row["policy"]]
        peak = max(float(e["peak_grasp_force"]) for e in eps)
        limit = 7.2 if row["task"] == "DualArmCarryHeavy-v0" else 30.0
        assert float(row["grip_force_limit"]) == limit
        np.testing.assert_allclose(float(row["peak_grasp_force_over_limit"]), peak / limit, rtol=1e-6)
    md = (tmp_path / "suite.md").read_text()
    assert (
        md.startswith("Task suite,") and "| DualArmCarryHeavy-v0 | joint |" in md and r["rows"][0]["task"] == tasks[0]
    )


def test_suite_refuses_an_unknown_task_before_running_anything(tmp_path):
    with pytest.raises(E.BenchmarkError, match=r"unknown task\(s\) \['DualArmCarryFoo-v0'\].*DualArmCarryHeavy-v0"):
        suite.main(["--tasks", "DualArmCarry-v0,DualArmCarryFoo-v0", "--out", str(tmp_path / "s")])
    assert not (tmp_path / "s" / "DualArmCarry-v0").exists()
    assert suite.cli(["--tasks", "nope", "--out", str(tmp_path / "s")]) == 1


def test_a_learned_policy_that_does_not_fit_a_task_is_left_out_and_said_so(tmp_path):
    r = suite.main(
        ["--tasks", "DualArmCarryHeavy-v0,DualArmCarryObstacle-v0", "--policies", "via,sac_master_lowpass"]
        + ["--episodes", "1", "--workers", "1", "--out", str(tmp_path)]
    )
    ran = [(x["task"], x["policy"]) for x in r["rows"]]
    assert ran == [
        ("DualArmCarryHeavy-v0", "via"),
        ("DualArmCarryHeavy-v0", "sac_master_lowpass"),  # the same observation as the default task
        ("DualArmCarryObstacle-v0", "via"),
    ]
    assert len(r["skipped"]) == 1 and r["skipped"][0].startswith("sac_master_lowpass on DualArmCarryObstacle-v0:")
    assert "the model's observation space has shape (58,)" in r["skipped"][0] and "/" not in r["skipped"][0]
    assert "Not run: sac_master_lowpass on DualArmCarryObstacle-v0" in (tmp_path / "suite.md").read_text()
