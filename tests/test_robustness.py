"""dualarm_env.robustness (dualarm-robustness): conditions from the preset, a tiny run's files and table, errors.

CI-sized: the scripted ``joint`` (and ``cartesian``) with 2 episodes per condition, in-process
(one worker); one episode of the shipped learned policy.
"""

import csv
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("stable_baselines3")

from dualarm_env.config import load_env_config  # noqa: E402
from dualarm_env.params import PARAM_NAMES  # noqa: E402

from dualarm_env import benchmark_episodes, learned  # noqa: E402
from dualarm_env import robustness as R  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def md_rows(text: str) -> list[list[str]]:
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]


def test_conditions_come_from_the_preset_one_knob_each():
    preset, _ = load_env_config("realistic", allowed=set(PARAM_NAMES))
    conds = R.conditions()
    knobs = [k for k in R.KNOBS if k in preset]
    assert knobs, "the realistic preset turns on no knob"
    assert list(conds) == ["nominal", *knobs, "realistic"]
    assert conds["nominal"] == {}
    plain = lambda v: tuple(v) if isinstance(v, list) else v
    for k in knobs:
        assert conds[k] == {k: plain(preset[k])}
    assert conds["realistic"] == {k: plain(v) for k, v in preset.items()}

    specs = benchmark_episodes.resolve_policies(
        ["joint", "cartesian"], R.parse_args(["--out", "x"]), {"task": "default"}
    )
    jobs = R.condition_specs(specs, conds)
    assert len(jobs) == len(specs) * len(conds)
    assert len({j["key"] for j in jobs}) == len(jobs)
    for j in jobs:
        spec = next(s for s in specs if s["name"] == j["name"])
        cond = j["labels"]["condition"]
        assert j["labels"] == {"condition": cond}
        extra = {k: v for k, v in j["env_kwargs"].items() if k not in spec["env_kwargs"]}
        assert extra == conds[cond]  # exactly the condition's knob(s) besides the spec's own
        assert j["env_kwargs"] == {**spec["env_kwargs"], **conds[cond]}
        assert {k: j["env_kwargs"][k] for k in spec["env_kwargs"] if k not in conds[cond]} == {
            k: v for k, v in spec["env_kwargs"].items() if k not in conds[cond]
        }
    assert all("env_kwargs" in s and not set(s["env_kwargs"]) & set(R.KNOBS) for s in specs)  # specs not mutated


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    result = R.main(["--policies", "joint,cartesian", "--episodes", "2", "--workers", "1", "--out", str(out)])
    return out, result


def test_run_writes_every_file(small_run):
    out, result = small_run
    names = {"robustness_episodes.csv", "robustness.csv", "robustness.md", "robustness.png"}
    assert {p.name for p in result["files"]} == names
    assert names <= {p.name for p in out.iterdir()}
    assert not (out / "robustness_episodes.partial.csv").exists()
    assert (out / "robustness.png").read_bytes()[:8] == PNG_MAGIC
    eps = read_csv(out / "robustness_episodes.csv")
    assert len(eps) == 2 * len(R.conditions()) * 2
    assert {"policy", "condition", "seed", "success", "time_to_success", "rms_joint_jerk"} <= set(eps[0])
    header = (out / "robustness.md").read_text().splitlines()[0]
    assert "commit" in header and "machine" in header and "wall time" in header and "worker(s)" in header
    assert "2 episodes per policy and condition" in header


def test_table_has_a_row_per_policy_and_condition(small_run):
    out, result = small_run
    conds = list(R.conditions())
    want = [(p, c) for p in ("joint", "cartesian") for c in conds]
    rows = read_csv(out / "robustness.csv")
    assert [(r["policy"], r["condition"]) for r in rows] == want
    md = md_rows((out / "robustness.md").read_text())
    assert [(r[0], r[1]) for r in md] == want
    eps = read_csv(out / "robustness_episodes.csv")
    for r, m in zip(rows, md):
        recs = [e for e in eps if e["policy"] == r["policy"] and e["condition"] == r["condition"]]
        k = sum(e["success"] == "True" for e in recs)
        assert int(r["episodes"]) == len(recs) == 2 and int(r["successes"]) == k
        assert m[2] == f"{k}/2"
        assert int(r["grasp_breaks"]) == sum(e["grasp_broken"] == "True" for e in recs)
        assert 0 <= float(r["ci_low"]) <= float(r["success_rate"]) <= float(r["ci_high"]) <= 1


def test_unknown_condition_errors_naming_the_valid_ones(tmp_path, capsys):
    rc = R.cli(
        ["--policies", "joint", "--episodes", "1", "--conditions", "nominal,gravity", "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert rc == 1
    assert "gravity" in err and all(c in err for c in R.conditions())
    assert not (tmp_path / "o").exists()  # nothing ran, nothing written
    assert R.cli(["--policies", "joint,nope", "--out", str(tmp_path / "o")]) == 1
    assert "unknown policy 'nope'" in capsys.readouterr().err
    assert R.cli(["--episodes", "0", "--out", str(tmp_path / "o")]) == 1
    assert "--episodes=0" in capsys.readouterr().err


def test_learned_policy_keeps_its_training_env_kwargs(tmp_path, monkeypatch):
    shipped = learned.shipped_policies()
    if not shipped:
        pytest.skip("no shipped learned policy")
    configs = {n: learned.load_policy(f / "model.zip").config or {} for n, f in shipped.items()}
    name = next(n for n, c in configs.items() if c.get("env_id") != "DualArmCarryPrimitive-v0")  # a per-step one
    cfg = configs[name]
    own = {k: v for k, v in (cfg.get("env_kwargs") or {}).items() if k not in R.KNOBS and k != "config"}
    assert own, f"{name} has no env_kwargs of its own to check"
    built: list[dict] = []
    make_env = benchmark_episodes.make_env
    monkeypatch.setattr(
        benchmark_episodes, "make_env", lambda kw, limit, *task: built.append(dict(kw)) or make_env(kw, limit, *task)
    )
    result = R.main(
        ["--policies", name, "--episodes", "1", "--workers", "1", "--conditions", "nominal,action_latency"]
        + ["--out", str(tmp_path)]
    )
    latency = R.conditions()["action_latency"]["action_latency"]
    ran = [kw for kw in built if kw.get("action_latency") == latency]  # the episode's env, built in run_jobs
    assert ran, "no env was built with the action_latency condition"
    for kw in ran + [j["env_kwargs"] for j in result["jobs"]]:
        assert {k: kw.get(k) for k in own} == own
    assert [(r["policy"], r["condition"]) for r in result["rows"]] == [(name, "nominal"), (name, "action_latency")]
