"""dualarm_env.sweep (dualarm-sweep): the sweep's spec, trial names and statistics; real sweeps on Ray.

Two real sweeps, through the public command, in subprocesses:

* local (no ``--address``): the command starts Ray itself; an Optuna search of 2 points, each final
  model benchmarked; Ray's sockets must all be on the loopback interface;
* on a cluster: the test starts a one-machine cluster (``ray start --head --block`` on free ports,
  2 CPUs, node address 127.0.0.1, its own temp folder) and stops it afterwards, pass or fail, by
  signalling that one process (``ray stop`` would stop every Ray of this user on the machine).
  2 configs x 2 seeds of a few hundred steps; it SIGKILLs the Ray worker of a trial mid-run,
  interrupts the sweep (SIGINT, as Ctrl-C) once two trials finished, continues it with
  ``--resume`` and checks every run folder, the resumed trial, the untouched finished ones, the
  tables against the run folders' own eval logs and the best config against the trainer's loader.

Skipped without Ray Tune (the ``sweep`` extra). About 3 minutes on 2 busy cores.
"""

import csv
import importlib.util
import ipaddress
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from dualarm_env.benchmark_report import wilson_interval
from dualarm_env.config import load_yaml, parse_yaml

from dualarm_env.exceptions import ConfigError
from dualarm_env.sweep import command as S


def _have(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # a parent package missing or broken
        return False


HAVE_RAY = _have("ray.tune") and _have("optuna")
needs_ray = pytest.mark.skipif(
    not HAVE_RAY, reason="Ray Tune and Optuna are not installed (the sweep extra: pip install 'dualarm-env[sweep]')"
)
needs_sb3 = pytest.mark.skipif(not _have("stable_baselines3"), reason="needs the train extra (stable-baselines3)")

# A few hundred steps per trial; 50-step episodes so that monitor rows (and the kill below) come early.
TINY = [
    "--total-timesteps",
    "300",
    "--hyperparams",
    "learning_starts=100",
    "--hyperparams",
    "max_episode_steps=50",
    "--eval-freq",
    "150",
    "--eval-episodes",
    "1",
    "--checkpoint-freq",
    "0",
]


# ------------------------------------------------------------------------------ spec, names, statistics
def test_seeds_space_and_defaults_parse():
    spec = S.load_spec(None, {"seeds": "0-2,7", "space": {"gamma": [0.98, 0.99], "policy_kwargs.net_arch": [[64, 64]]}})
    assert spec.seeds == [0, 1, 2, 7]
    assert spec.configs == ["sac"] and spec.env_configs == [] and spec.search == "grid"
    # grid values travel as the YAML text --hyperparams gets
    assert spec.space == {"gamma": {"choice": ["0.98", "0.99"]}, "policy_kwargs.net_arch": {"choice": ["[64, 64]"]}}
    assert S.load_spec(None, {"seeds": [3]}).seeds == [3]
    assert S.SweepSpec().configs == ["sac"] and S.SweepSpec().configs is not S.SweepSpec().configs


@pytest.mark.parametrize(
    "over, pattern",
    [
        ({"seeds": "a"}, "seeds"),
        ({"seeds": "1,1"}, "none twice"),
        ({"space": {"gamma": {"uniform": [0.9, 0.99]}}}, "needs search: optuna"),
        ({"search": "optuna", "space": {"gamma": {"uniform": [0.99, 0.9]}}}, "low < high"),
        ({"search": "optuna", "space": {"learning_rate": {"loguniform": [0, 1]}}}, "low > 0"),
        ({"search": "optuna", "seeds": [0, 1]}, "one seed"),
        ({"search": "bayes"}, "search="),
        ({"metric": "loss"}, "metric="),
        ({"cpus_per_trial": 0}, "cpus_per_trial"),
        ({"hyperparams": ["gamma=0.9"], "space": {"gamma": [0.98]}}, "both fixed"),
        ({"train_args": "--seed 3"}, "set by the sweep"),
        ({"colour": "red"}, "unknown sweep key"),
        ({"num_samples": 4}, "optuna"),
    ],
)
def test_bad_sweeps_name_the_problem(over, pattern):
    with pytest.raises(ConfigError, match=pattern):
        S.load_spec(None, over)


def test_trial_names_are_distinct_and_follow_what_they_train(tmp_path):
    spec = S.load_spec(
        None,
        {"configs": "sac,sac_lowpass", "seeds": "0,1", "env_configs": "default,hard", "space": {"tau": [0.005, 0.01]}},
    )
    points = S.trial_points(spec, S.settings_for(spec, tmp_path))
    assert len(points) == 2 * 2 * 2 * 2 == len({p.key for p in points})
    assert len({p.group for p in points}) == 8  # seeds share a group, nothing else does
    for p in points:
        assert p.key == f"{p.group}__s{p.seed}"
    # Ray Tune hands over numbers for sampled values: the same point is the same trial
    a = S.TrialPoint.from_tune({"config": "sac", "env_config": None, "seed": 0, "hp": {"gamma": 0.98}})
    b = S.TrialPoint.from_tune({"config": "sac", "env_config": None, "seed": 0, "hp": {"gamma": "0.98"}})
    assert a.key == b.key and a.key.startswith("sac__h") and a.key.endswith("__s0")
    assert S.TrialPoint("sac", None, 3).key == "sac__s3"


def test_trainer_arguments_of_a_trial(tmp_path):
    spec = S.load_spec(None, {"configs": ["sac"], "env_configs": ["hard"], "hyperparams": ["tau=0.01"]})
    settings = S.settings_for(spec, tmp_path)
    point = S.TrialPoint("sac", "hard", 4, (("gamma", "0.99"),))
    argv = settings.trainer_argv(point)
    assert argv[argv.index("--seed") + 1] == "4" and argv[argv.index("--env-config") + 1] == "hard"
    assert argv[argv.index("--run-dir") + 1] == str((tmp_path / "runs").resolve())
    assert argv[argv.index("--run-name") + 1] == point.key and "--no-progress" in argv
    hyper = [argv[i + 1] for i, a in enumerate(argv) if a == "--hyperparams"]
    assert hyper == ["tau=0.01", "gamma=0.99"]  # searched values after the fixed ones
    assert argv[argv.index("--algo") + 1] == "sac"  # from the config's name


def test_seed_statistics_per_config_match_numpy():
    def row(group, seed, rate, reward, state="done", episodes=10):
        return dict(
            key=f"{group}__s{seed}",
            group=group,
            config=group,
            env_config=None,
            hyperparameters="{}",
            seed=seed,
            state=state,
            timesteps=300,
            success_rate=rate,
            mean_reward=reward,
            mean_ep_length=100.0,
            eval_episodes=episodes,
        )

    rows = [row("a", 0, 0.3, -10.0), row("a", 1, 0.5, -20.0), row("a", 2, 0.9, -12.0), row("a", 3, 1.0, 0, "failed")]
    rows += [row("b", 0, 0.0, -5.0)]
    summary = S.summarize_configs(rows, "mean_reward")
    assert [s["group"] for s in summary] == ["b", "a"]  # ranked by mean reward
    a = summary[1]
    assert a["seeds"] == 3 and a["trials"] == 4  # the failed seed does not count
    assert a["success_rate_mean"] == pytest.approx(np.mean([0.3, 0.5, 0.9]))
    assert a["success_rate_std"] == pytest.approx(np.std([0.3, 0.5, 0.9], ddof=1))
    assert a["mean_reward_std"] == pytest.approx(np.std([-10.0, -20.0, -12.0], ddof=1))
    assert (a["eval_successes"], a["eval_episodes"]) == (17, 30)
    assert (a["eval_ci_low"], a["eval_ci_high"]) == wilson_interval(17, 30)
    assert summary[0]["mean_reward_std"] is None  # one seed: no spread
    assert S.summarize_configs(rows, "success_rate")[0]["group"] == "a"


def test_progress_line_counts_and_best():
    trials = [
        ("TERMINATED", 0, {"mean_reward": -3.0, "trial_key": "x__s0", "success_rate": 0.5, "timesteps": 300}),
        ("RUNNING", 1, {"mean_reward": -1.0, "trial_key": "x__s1", "success_rate": 0.0, "timesteps": 150}),
        ("ERROR", 3, {}),
        ("PENDING", 0, None),
    ]
    line = S.progress_line(trials, "mean_reward", total=6)
    assert line.startswith("1 done, 1 running, 3 pending, 1 failed (1 retried) of 6")
    assert "best mean_reward -1 (x__s1" in line


def test_eval_rows_skip_a_line_being_written(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("timesteps,mean_reward\n150,-1.5\n300,-1")
    assert [r["timesteps"] for r in S.eval_rows(log)] == ["150"]
    assert S.eval_rows(tmp_path / "missing.csv") == []


@needs_sb3
def test_bad_trial_arguments_fail_before_ray_starts(tmp_path):
    out = tmp_path / "sweep"
    with pytest.raises(ConfigError, match="gamma=2 is invalid"):
        S.main(["--configs", "sac", "--hyperparams", "gamma=2", "--out", str(out)])
    with pytest.raises(ConfigError, match="at least one evaluation"):
        S.main(["--configs", "sac", "--total-timesteps", "100", "--eval-freq", "150", "--out", str(out)])
    assert not out.exists()
    assert S.cli(["--configs", "nope", "--out", str(out)]) == 1


# ------------------------------------------------------------------------------ a real cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _session_pids(sid: int) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rindex(")") + 2 :].split()[3]) == sid:  # field 6: session id
                pids.append(int(d.name))
    return pids


def _listening(pids: list[int]) -> list[tuple[str, int]]:
    """(address, pid) of every listening TCP socket of these processes, from /proc."""
    inodes = {}
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes[link[8:-1]] = pid
    out = []
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # state LISTEN
                raw = bytes.fromhex(f[1].split(":")[0])
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))  # per 32-bit word
                out.append((str(ipaddress.ip_address(words)), inodes[f[9]]))
    return out


def _is_loopback(addr: str) -> bool:
    ip = ipaddress.ip_address(addr)
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or bool(mapped and mapped.is_loopback)


@pytest.fixture(scope="module")
def cluster():
    """A one-machine Ray cluster of 2 CPUs on 127.0.0.1; stopped afterwards, whatever happened."""
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    port = _free_port()
    cmd = [
        sys.executable,
        "-m",
        "ray.scripts.scripts",
        "start",
        "--head",
        "--block",
        "--port",
        str(port),
        "--num-cpus",
        "2",
    ]
    cmd += ["--node-ip-address", "127.0.0.1", "--include-dashboard=false", "--disable-usage-stats"]
    cmd += ["--ray-client-server-port", str(_free_port()), "--dashboard-agent-listen-port", str(_free_port())]
    cmd += ["--temp-dir", temp]
    env = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")  # Ray keeps 127.0.0.1 as the node address
    log = open(Path(temp) / "ray-start.log", "w+")
    head = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.time() + 90
        while "Ray runtime started" not in (Path(temp) / "ray-start.log").read_text():
            assert head.poll() is None and time.time() < deadline, (Path(temp) / "ray-start.log").read_text()
            time.sleep(0.5)
        yield {"address": f"127.0.0.1:{port}", "sid": head.pid, "env": env}
    finally:
        head.send_signal(signal.SIGTERM)  # ray start --block stops the processes it started
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
        _kill_session(head.pid)  # anything of this cluster left over
        log.close()
        subprocess.run(["rm", "-rf", temp], check=False)


def _records(out: Path) -> dict[str, dict]:
    return {r["key"]: r for r in map(S.read_record, (out / "trials").glob("*.json")) if "key" in r}


def _wait(what, predicate, timeout: float, proc=None):
    deadline = time.time() + timeout
    while True:
        value = predicate()
        if value:
            return value
        assert proc is None or proc.poll() is None, f"the sweep exited ({proc.returncode}) while waiting for {what}"
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def _finished(out: Path) -> list[str]:
    return [k for k, r in _records(out).items() if r.get("state") == "done"]


def _learning(out: Path):
    """A trial whose trainer is inside model.learn (an episode in its monitor file) and not finished."""
    for key, r in _records(out).items():
        run = out / "runs" / key
        monitor = run / "monitor" / "0.monitor.csv"
        if r.get("state") == "running" and monitor.is_file() and len(monitor.read_text().splitlines()) >= 3:
            if not (run / "model.zip").exists():
                return key, r
    return None


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()


def _last_eval(run: Path) -> dict:
    with (run / "eval" / "log.csv").open(newline="") as f:
        return list(csv.DictReader(f))[-1]


def _kill_session(sid: int) -> None:
    for pid in _session_pids(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@needs_ray
@needs_sb3
def test_local_optuna_search_with_benchmark(tmp_path):
    """No --address: Ray starts on this machine (127.0.0.1 only); an Optuna search; each model benchmarked."""
    out = tmp_path / "search"
    cmd = [sys.executable, "-m", "dualarm_env.sweep", "--configs", "sac", "--search", "optuna", "--num-samples", "2"]
    cmd += ["--space", "gamma=[0.95, 0.98]", "--space", "tau={uniform: [0.002, 0.02]}"]
    cmd += ["--total-timesteps", "200", "--hyperparams", "learning_starts=100", "--hyperparams", "max_episode_steps=50"]
    cmd += ["--eval-freq", "100", "--eval-episodes", "1", "--checkpoint-freq", "0", "--benchmark-episodes", "2"]
    cmd += ["--num-cpus", "2", "--out", str(out)]
    log = open(tmp_path / "search.log", "w+")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    driver = subprocess.Popen(cmd, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        _wait("a running trial", lambda: _learning(out), 240, driver)
        sockets = _listening(_session_pids(driver.pid))  # the driver's Ray runs in its session
        assert len(sockets) >= 3 and all(_is_loopback(a) for a, _ in sockets), sockets
        assert driver.wait(timeout=400) == 0, (tmp_path / "search.log").read_text()[-3000:]
    finally:
        if driver.poll() is None:
            driver.kill()
        _kill_session(driver.pid)
        log.close()
    records = _records(out)
    assert len(records) == 2 and all(r["state"] == "done" for r in records.values())
    with (out / "summary.csv").open(newline="") as f:
        summary = list(csv.DictReader(f))
    assert len(summary) == 2 and [r["rank"] for r in summary] == ["1", "2"]
    for row in summary:
        hp = {k: parse_yaml(v, k) for k, v in json.loads(row["hyperparameters"]).items()}
        assert hp["gamma"] in (0.95, 0.98) and 0.002 <= hp["tau"] <= 0.02
        key = row["group"] + "__s0"
        run_cfg = load_yaml(out / "runs" / key / "config.yaml")
        assert run_cfg["hyperparams"]["gamma"] == hp["gamma"] and run_cfg["hyperparams"]["tau"] == hp["tau"]
        bench = list(csv.DictReader((out / "benchmark" / key / "summary.csv").open()))[0]
        assert row["benchmark_episodes"] == bench["episodes"] == "2"
        assert float(row["benchmark_success_rate_mean"]) == float(bench["success_rate"])
    # the best config carries its searched values, and the trainer reads it
    from dualarm_env.train_schema import load_config

    best = load_config(out / "sac_best.yaml", "sac")
    hp = {k: parse_yaml(v, k) for k, v in json.loads(summary[0]["hyperparameters"]).items()}
    assert best["hyperparams"]["gamma"] == hp["gamma"] and best["hyperparams"]["tau"] == hp["tau"]
    assert "benchmark success" in (out / "results.md").read_text()


@needs_ray
@needs_sb3
def test_sweep_on_a_cluster_survives_a_dead_worker_and_ctrl_c(cluster, tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "dualarm_env.sweep", "--configs", "sac,sac_lowpass", "--seeds", "0,1", *TINY]
    cmd += ["--address", cluster["address"], "--out", str(out)]
    first_log = open(tmp_path / "first.log", "w+")
    driver = subprocess.Popen(cmd, cwd=tmp_path, stdout=first_log, stderr=subprocess.STDOUT, env=cluster["env"])
    try:
        # 1. a trial's Ray worker dies mid-training
        victim, rec = _wait("a trial in model.learn", lambda: _learning(out), 180, driver)
        sockets = _listening(_session_pids(cluster["sid"]))
        assert len(sockets) >= 3 and all(_is_loopback(a) for a, _ in sockets), sockets  # Ray: localhost only
        supervisor = rec["supervisor_pid"]
        trainer = _wait("the victim's trainer", lambda: _children(supervisor), 10)[0]
        os.kill(rec["worker_pid"], signal.SIGKILL)
        # 2. Ctrl-C once two trials finished
        done = _wait("two finished trials", lambda: _finished(out) if len(_finished(out)) >= 2 else None, 300, driver)
        driver.send_signal(signal.SIGINT)
        assert driver.wait(timeout=120) == 130, (tmp_path / "first.log").read_text()[-3000:]
    finally:
        if driver.poll() is None:
            driver.kill()
        first_log.close()
    assert len(done) < 4, "every trial finished before Ctrl-C: nothing left to continue"
    before = {k: (_records(out)[k]["attempts"], (out / "runs" / k / "model.zip").stat().st_mtime_ns) for k in done}
    first = (tmp_path / "first.log").read_text()
    assert "Interrupted; continue with" in first and "trials: " in first
    assert not _alive(trainer), "the dead worker's trainer is still running"

    # 3. continue the sweep
    res = subprocess.run(
        [sys.executable, "-m", "dualarm_env.sweep", "--resume", str(out), "--address", cluster["address"]],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=400,
        env=cluster["env"],
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "trials: 4 done, 0 running, 0 pending, 0 failed" in res.stdout

    records = _records(out)
    keys = sorted(f"{c}__s{s}" for c in ("sac", "sac_lowpass") for s in (0, 1))
    assert sorted(records) == keys
    from dualarm_env.learned import zip_timesteps

    for key in keys:
        run = out / "runs" / key
        assert records[key]["state"] == "done"
        for name in ("model.zip", "config.yaml", "vecnormalize.pkl", "replay_buffer.pkl", "eval/log.csv"):
            assert (run / name).is_file(), (key, name)
        assert zip_timesteps(run / "model.zip") >= 300
        steps = [int(r["timesteps"]) for r in csv.DictReader((run / "eval" / "log.csv").open())]
        assert steps and steps == sorted(set(steps)), (key, steps)
    # the killed trial: its trainer saved on the way out, and the retry continued that run
    victim_log = (out / "trials" / f"{victim}.log").read_text()
    assert "Interrupted at" in victim_log and "Resuming" in victim_log
    assert records[victim]["attempts"] >= 2
    resumes = load_yaml(out / "runs" / victim / "config.yaml")["resumes"]
    assert resumes and resumes[0]["timesteps"] > 0
    # the trials finished before Ctrl-C were not trained again
    for k, (attempts, mtime) in before.items():
        assert records[k]["attempts"] == attempts and (out / "runs" / k / "model.zip").stat().st_mtime_ns == mtime

    # 4. the tables, against the run folders' own eval logs
    with (out / "summary.csv").open(newline="") as f:
        summary = {r["group"]: r for r in csv.DictReader(f)}
    assert sorted(summary) == ["sac", "sac_lowpass"]
    for group, row in summary.items():
        last = [_last_eval(out / "runs" / f"{group}__s{s}") for s in (0, 1)]
        rewards = [float(r["mean_reward"]) for r in last]
        rates = [float(r["success_rate"]) for r in last]
        assert row["seeds"] == "2"
        assert float(row["mean_reward_mean"]) == pytest.approx(np.mean(rewards))
        assert float(row["mean_reward_std"]) == pytest.approx(np.std(rewards, ddof=1))
        assert float(row["success_rate_mean"]) == pytest.approx(np.mean(rates))
        assert row["eval_episodes"] == "2"
    with (out / "trials.csv").open(newline="") as f:
        assert sorted(r["key"] for r in csv.DictReader(f)) == keys
    text = (out / "results.md").read_text()
    assert "| 1 | " in text and "| 2 | " in text and all(f"| {k} | done |" in text for k in keys)

    # 5. the best config is a training config the trainer reads back as the best run's
    from dualarm_env.train_schema import RESERVED_KEYS, load_config

    best = min(summary.values(), key=lambda r: int(r["rank"]))
    cfg = load_config(out / "sac_best.yaml", "sac")
    run_cfg = load_yaml(out / "runs" / f"{best['group']}__s0" / "config.yaml")
    assert cfg["hyperparams"] == run_cfg["hyperparams"]
    assert {k: cfg[k] for k in RESERVED_KEYS} == {k: run_cfg[k] for k in RESERVED_KEYS}
    assert math.isfinite(float(best["mean_reward_mean"]))
    assert json.loads(best["hyperparameters"]) == {}


def test_sweep_knows_every_trainer_algorithm():
    """sweep.py lists the algorithms without importing SB3; the list must match the trainer's."""
    from dualarm_env.train_schema import ALGOS

    from dualarm_env import learned
    from dualarm_env.sweep import command as sweep

    assert set(sweep.ALGO_NAMES) == set(ALGOS) == set(learned.ALGO_NAMES)
    assert sweep.SweepSpec().algo_of("caps_residual") == "caps"
