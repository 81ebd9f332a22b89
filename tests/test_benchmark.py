"""dualarm_env.benchmark (dualarm-benchmark): a tiny run, its outputs' consistency, errors, ablation, payload sweep.

CI-sized: 2 policies x 3 episodes for the main run (subprocess, 2 workers), 1 episode for the
other modes (in-process, 1 worker); learned policies are untrained 16x16 SAC models, besides one
episode of a shipped one. Subprocesses run in a temporary folder outside the clone.
"""

import csv
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("matplotlib")
pytest.importorskip("stable_baselines3")

from dualarm_env.layout import OBS  # noqa: E402

from dualarm_env import benchmark as B  # noqa: E402
from dualarm_env import benchmark_episodes, learned  # noqa: E402
from dualarm_env.evaluation import bench_output as BO  # noqa: E402
from dualarm_env.exceptions import OutputError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FLOAT = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def md_table(text: str) -> tuple[list[str], list[list[str]]]:
    """(header cells, row cells) of the Markdown table in text."""
    lines = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in text.splitlines() if ln.startswith("|")]
    return lines[0], lines[2:]


def md_rows(text: str) -> dict[str, list[dict]]:
    """Table rows as {header: cell} dicts, grouped by their first cell."""
    heads, rows = md_table(text)
    out = {}
    for cells in rows:
        out.setdefault(cells[0], []).append(dict(zip(heads, cells)))
    return out


def assert_close(text: str, value: str):
    """A Markdown number (4 significant digits) against the CSV's full-precision one."""
    assert float(text) == pytest.approx(float(value), rel=1e-3, abs=1e-12), (text, value)


def run_cli(args, cwd, timeout=120, head=("-m", "dualarm_env.benchmark")):
    return subprocess.run([sys.executable, *head, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


# ------------------------------------------------------------------------------ statistics
def test_wilson_interval_known_values():
    # exact Wilson score bounds, z = 1.959964 (the 97.5% normal quantile)
    assert B.wilson_interval(95, 100) == pytest.approx((0.888250, 0.978456), abs=1e-5)
    assert B.wilson_interval(50, 100) == pytest.approx((0.403832, 0.596168), abs=1e-5)
    assert B.wilson_interval(1, 2) == pytest.approx((0.094531, 0.905469), abs=1e-5)
    assert B.wilson_interval(3, 3) == pytest.approx((0.438503, 1.0), abs=1e-5)
    assert B.wilson_interval(0, 3) == (0.0, pytest.approx(0.561497, abs=1e-5))
    assert B.wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        B.wilson_interval(4, 3)


# ------------------------------------------------------------------------------ the main run
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    r = run_cli(
        ["--policies", "joint,random", "--episodes", "3", "--workers", "2", "--out", str(out)],
        cwd=tmp_path_factory.mktemp("cwd"),
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def test_outputs_exist_and_pngs_are_pngs(small_run):
    out, stdout = small_run
    for name in ("summary.md", "summary.csv", "episodes.csv", "metrics.png", "curves_joint.png", "curves_random.png"):
        assert (out / name).is_file(), name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == PNG_MAGIC, png
    assert not (out / "episodes.partial.csv").exists()  # a complete run removes its progress file
    assert (out / "summary.md").read_text().strip() in stdout  # the table is printed too


def test_episode_records_share_seeds_and_have_no_nan(small_run):
    out, _ = small_run
    rows = read_csv(out / "episodes.csv")
    assert list(rows[0]) == list(B.EPISODE_FIELDS)
    assert len(rows) == 6
    seeds = {p: [int(r["seed"]) for r in rows if r["policy"] == p] for p in ("joint", "random")}
    assert seeds["joint"] == seeds["random"] == [B.SEED_BASE + i for i in range(3)]
    for r in rows:
        assert all(v.lower() not in ("nan", "inf", "-inf", "none") for v in r.values()), r
        assert r["success"] in ("True", "False") and r["grasp_broken"] in ("True", "False")
        if r["success"] == "True":
            assert float(r["time_to_success"]) == pytest.approx(int(r["steps"]) * 0.02)
        else:
            assert r["time_to_success"] == ""
        assert float(r["peak_internal_force"]) >= float(r["mean_internal_force"]) >= 0
        assert float(r["path_length"]) > 0 and float(r["joint_energy"]) >= 0
    # the scripted carry succeeds on the default task; random actions do not
    assert all(r["success"] == "True" for r in rows if r["policy"] == "joint")
    assert all(r["success"] == "False" and r["steps"] == "250" for r in rows if r["policy"] == "random")


def test_summary_matches_episodes_and_markdown(small_run):
    out, _ = small_run
    episodes = read_csv(out / "episodes.csv")
    summary = {r["policy"]: r for r in read_csv(out / "summary.csv")}
    table = md_rows((out / "summary.md").read_text())
    assert set(summary) == set(table) == {"joint", "random"}
    for policy, s in summary.items():
        eps = [r for r in episodes if r["policy"] == policy]
        succ = sum(r["success"] == "True" for r in eps)
        assert int(s["episodes"]) == len(eps) == 3
        assert int(s["successes"]) == succ
        assert int(s["grasp_breaks"]) == sum(r["grasp_broken"] == "True" for r in eps)
        rate, lo, hi = float(s["success_rate"]), float(s["ci_low"]), float(s["ci_high"])
        assert rate == succ / 3 and lo <= rate <= hi
        assert (lo, hi) == pytest.approx(B.wilson_interval(succ, 3))
        vals = [float(r["final_pos_error"]) for r in eps]
        assert float(s["final_pos_error_mean"]) == pytest.approx(np.mean(vals))
        assert float(s["final_pos_error_std"]) == pytest.approx(np.std(vals, ddof=1))
        # the Markdown row shows the same numbers
        (cell,) = table[policy]
        assert cell["success"] == f"{succ}/3"
        shown = FLOAT.findall(cell["success rate [95% CI]"])
        for text, key in zip(shown, ("success_rate", "ci_low", "ci_high")):
            assert_close(text, s[key])
        assert int(cell["grasp breaks"]) == int(s["grasp_breaks"])
        assert int(cell["collisions"]) == int(s["collisions"]) == sum(r["collided"] == "True" for r in eps)
        times = [float(r["time_to_success"]) for r in eps if r["success"] == "True"]
        assert int(s["time_to_rest_n"]) == len(times) == succ
        if times:
            assert float(s["time_to_rest_median"]) == pytest.approx(np.median(times))
            assert float(s["time_to_rest_p90"]) == pytest.approx(np.percentile(times, 90))
            med, p90 = FLOAT.findall(cell["time to rest [s] median [p90]"])
            assert_close(med, s["time_to_rest_median"])
            assert_close(p90, s["time_to_rest_p90"])
        else:
            assert s["time_to_rest_median"] == "" and cell["time to rest [s] median [p90]"] == "-"
        ratios = [float(r["jerk_ratio"]) for r in eps if r["jerk_ratio"] != ""]
        assert int(s["jerk_ratio_n"]) == len(ratios) == 3
        assert float(s["jerk_ratio_median"]) == pytest.approx(np.median(ratios))
        assert float(s["jerk_ratio_p90"]) == pytest.approx(np.percentile(ratios, 90))
        med, p90 = FLOAT.findall(cell["jerk ratio median [p90]"])
        assert_close(med, s["jerk_ratio_median"])
        assert_close(p90, s["jerk_ratio_p90"])
        for key, head in B.METRICS:
            text = cell[head]
            if s[f"{key}_mean"] == "":
                assert text == "-"
                continue
            n = re.search(r"\(n=(\d+)\)", text)
            assert (int(n.group(1)) if n else 3) == int(s[f"{key}_n"])
            nums = FLOAT.findall(re.sub(r"\(n=\d+\)", "", text))
            assert_close(nums[0], s[f"{key}_mean"])
            if s[f"{key}_std"] != "":
                assert_close(nums[1], s[f"{key}_std"])


def test_header(small_run):
    out, _ = small_run
    head = (out / "summary.md").read_text().splitlines()[0]
    for part in (
        "commit",
        "cores",
        "3 episodes",
        "task 'default'",
        f"seeds {B.SEED_BASE}..{B.SEED_BASE + 2}",
        "wall time",
    ):
        assert part in head, (part, head)


def test_one_wall_time_and_the_plots_announced(small_run):
    # the header and the last line give the same duration; the plots are announced, then timed
    out, stdout = small_run
    head = (out / "summary.md").read_text().splitlines()[0]
    (header_time,) = re.findall(
        r"wall time (\d+\.\d) s with 2 worker\(s\), from reading the options to the last file", head
    )
    lines = stdout.splitlines()
    assert re.fullmatch(
        rf"wrote 6 files to {re.escape(str(out))}: .*; wall time {header_time} s, from reading the options "
        "to the last file",
        lines[-1],
    ), lines[-1]
    assert "wall time" not in "\n".join(lines[:-1]).replace(head, "")  # no other duration of the run
    announce = lines.index("drawing 3 plots (metrics.png, curves_joint.png, curves_random.png) ...")
    drew = [i for i, ln in enumerate(lines) if re.fullmatch(r"drew 3 plots in \d+\.\d s", ln)]
    assert drew and announce < drew[0] < lines.index(head)  # the tables (and their time) after the plots


def test_the_progress_bar_writes_its_last_line_once(monkeypatch, capsys):
    # 2 chunks of 3 episodes (one worker): the bar is drawn at 0 and 3 episodes, and once at 6
    # (100%), though the update to 6 came later than tqdm's minimum interval (0.1 s) after the
    # one before, which made tqdm draw it, then draw it again when closed
    pytest.importorskip("tqdm")

    def chunk(spec, seeds, trace_seed):
        time.sleep(0.15)  # at least this long
        return [{"policy": spec["name"], "seed": s} for s in seeds], None

    monkeypatch.setattr(benchmark_episodes, "_run_chunk", chunk)
    records, _ = benchmark_episodes.run_jobs([{"key": "p", "name": "p"}], list(range(6)), workers=1)
    assert [r["seed"] for r in records] == list(range(6))
    lines = [ln for ln in re.split(r"[\r\n]", capsys.readouterr().err) if ln.strip()]
    shown = [re.search(r"\| (\d)/6 \[", ln).group(1) for ln in lines]
    assert shown == ["0", "3", "6"], lines
    assert "100%" in lines[-1]


def test_in_process_single_worker_gives_the_same_episodes(small_run, tmp_path):
    out, _ = small_run
    res = B.main(
        ["--policies", "joint,random", "--episodes", "3", "--workers", "1", "--out", str(tmp_path), "--no-plots"]
    )
    assert not list(tmp_path.glob("*.png"))
    assert (tmp_path / "episodes.csv").read_text() == (out / "episodes.csv").read_text()
    assert [r["policy"] for r in res["summary"]] == ["joint", "random"]


# ------------------------------------------------------------------------------ errors before running
def test_unknown_policy_errors_before_running_and_lists_the_valid_names(tmp_path, monkeypatch):
    monkeypatch.setattr(BO, "run_jobs", lambda *a, **k: pytest.fail("episodes ran"))
    with pytest.raises(
        B.BenchmarkError,
        match=r"unknown policy 'nope'.*joint, cartesian, via, random, ruckig, toppra, ppo_primitive, sac_master",
    ):
        B.main(["--policies", "joint,nope", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


@pytest.fixture
def read_only_dir(tmp_path):
    """An existing folder in which no file can be created, also for root (the tests run as root,
    for whom chmod does not stop writes): made immutable with ``chattr +i`` as root, ``chmod 555``
    otherwise. Skips where neither works (e.g. root on a file system without the attribute)."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    if os.geteuid() == 0:
        if shutil.which("chattr") is None:
            pytest.skip("root without chattr: no way to make a folder read-only")
        made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True, text=True)
        undo = lambda: subprocess.run(["chattr", "-i", str(folder)], check=True)
        if made.returncode != 0:
            pytest.skip(f"chattr +i failed here: {made.stderr.strip()}")
    else:
        folder.chmod(0o555)
        undo = lambda: folder.chmod(0o755)
    try:
        try:
            (folder / "probe").write_text("")
        except OSError:
            pass
        else:
            undo()
            pytest.skip(f"{folder} stayed writable")
        yield folder
    finally:
        undo()


def _no_episodes(monkeypatch):
    monkeypatch.setattr(BO, "run_jobs", lambda *a, **k: pytest.fail("episodes ran"))


def test_out_under_a_regular_file_fails_before_running(tmp_path, monkeypatch):
    _no_episodes(monkeypatch)
    (tmp_path / "taken").write_text("a file, not a folder")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        B.main(["--policies", "joint", "--episodes", "1", "--out", str(tmp_path / "taken" / "out")])
    assert (tmp_path / "taken").read_text() == "a file, not a folder"


def test_an_existing_read_only_out_fails_before_running(read_only_dir, monkeypatch, capsys):
    _no_episodes(monkeypatch)
    with pytest.raises(OutputError, match=re.escape(repr(str(read_only_dir))) + " is not writable"):
        B.main(["--policies", "joint", "--episodes", "1", "--out", str(read_only_dir)])
    assert B.cli(["--policies", "joint", "--episodes", "1", "--out", str(read_only_dir / "sub")]) == 1
    assert "error: --out" in capsys.readouterr().err
    assert list(read_only_dir.iterdir()) == []


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_an_out_where_the_kernel_refuses_files_fails_before_running(monkeypatch):
    # /proc exists and is a folder, but no file can be created in it, not even by root
    _no_episodes(monkeypatch)
    with pytest.raises(OutputError, match="'/proc' is not writable"):
        B.main(["--policies", "joint", "--episodes", "1", "--out", "/proc"])


def test_a_folder_where_a_result_file_goes_fails_before_running(tmp_path, monkeypatch):
    # the atomic writes replace files, never folders: this would fail after every episode had run
    _no_episodes(monkeypatch)
    (tmp_path / "out" / "episodes.csv").mkdir(parents=True)
    with pytest.raises(OutputError, match=r"episodes\.csv' is a folder"):
        B.main(["--policies", "joint", "--episodes", "1", "--out", str(tmp_path / "out"), "--no-plots"])
    (tmp_path / "abl" / "ablation.md").mkdir(parents=True)
    with pytest.raises(OutputError, match=r"ablation\.md' is a folder"):
        B.main(["--ablation", "--policies", "joint", "--episodes", "1", "--out", str(tmp_path / "abl")])
    (tmp_path / "plots" / "curves_joint.png").mkdir(parents=True)
    with pytest.raises(OutputError, match=r"curves_joint\.png' is a folder"):
        B.main(["--policies", "joint", "--episodes", "1", "--out", str(tmp_path / "plots")])


def test_a_run_replaces_what_an_earlier_run_of_its_kind_left(tmp_path, capsys):
    # an earlier main run's plots and frontier (a run without --no-plots and with --frontier, of
    # another policy) go; an ablation's, a payload sweep's and the user's files stay
    out = tmp_path / "out"
    out.mkdir()
    stale = ["curves_gone.png", "frontier.csv", "frontier_episodes.partial.csv", "metrics.png", "time_jerk.md"]
    foreign = ["ablation.md", "payload_episodes.csv", "notes.txt", "curves.png", "my_curves_x.png", "summary.md.bak"]
    for name in stale + foreign:
        (out / name).write_text("earlier")
    (out / "curves_folder.png").mkdir()  # a folder is never the benchmark's
    (out / "summary.md").symlink_to(out / "notes.txt")  # replaced by the new file, its target kept
    res = B.main(["--policies", "joint", "--episodes", "1", "--workers", "1", "--no-plots", "--out", str(out)])
    written = ["episodes.csv", "summary.md", "summary.csv"]
    assert [p.name for p in res["files"]] == written
    assert sorted(p.name for p in res["removed"]) == stale
    assert sorted(p.name for p in out.iterdir()) == sorted([*written, *foreign, "curves_folder.png"])
    assert all((out / name).read_text() == "earlier" for name in foreign)
    assert not (out / "summary.md").is_symlink()
    printed = capsys.readouterr().out.splitlines()
    assert not [ln for ln in printed if ln.startswith("warning")]  # nothing it tried to remove and could not
    assert f"removed 5 file(s) an earlier run had left in {out}: {', '.join(stale)}" in printed
    assert printed[-1].startswith(f"wrote 3 files to {out}: {', '.join(written)}; wall time ")
    # an ablation replaces its own files only: the main run's stay
    res = B.main(["--ablation", "--policies", "joint", "--episodes", "1", "--workers", "1", "--out", str(out)])
    assert res["removed"] == [] and (out / "ablation.md").read_text() != "earlier"
    assert all((out / name).is_file() for name in [*written, "payload_episodes.csv", "notes.txt"])
    assert capsys.readouterr().out.splitlines()[-1].startswith(f"wrote 3 files to {out}: ")


@pytest.mark.parametrize(
    "options",
    [[], ["--no-plots"], ["--frontier"], ["--ablation"], ["--payload-sweep"], ["--ablation", "--payload-sweep"]],
)
def test_every_file_a_run_writes_is_owned_by_its_kind(options):
    # else a later run of that kind would leave it beside files it does not belong to
    from fnmatch import fnmatch

    opts = B.parse_args(options)
    owned = [pat for kind in BO.run_kinds(opts) for pat in BO.OWNED_FILES[kind]]
    names = BO.output_names(opts, [{"name": "sac x"}, {"name": "joint"}])
    assert names and all(any(fnmatch(n, pat) for pat in owned) for n in names), (names, owned)
    others = [pat for kind, pats in BO.OWNED_FILES.items() if kind not in BO.run_kinds(opts) for pat in pats]
    assert not any(fnmatch(n, pat) for n in names for pat in others)


def test_cli_names_an_out_under_a_file_without_a_traceback(tmp_path):
    (tmp_path / "taken").write_text("")
    r = run_cli(["--policies", "joint", "--episodes", "1", "--out", str(tmp_path / "taken" / "out")], cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "error: --out" in r.stderr and "is a file, not a folder" in r.stderr
    assert "Traceback" not in r.stderr and "episodes" not in r.stderr.split("error:")[0]


# ------------------------------------------------------------------------------ nothing lost
def _stop_on_episode(monkeypatch, n: int, exc: BaseException):
    """Make the n-th episode (1-based) of this process raise ``exc``."""
    real, calls = benchmark_episodes.run_episode, [0]

    def run_episode(*a, **k):
        calls[0] += 1
        if calls[0] == n:
            raise exc
        return real(*a, **k)

    monkeypatch.setattr(benchmark_episodes, "run_episode", run_episode)


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), RuntimeError("a bug in episode 3")], ids=["ctrl-c", "error"])
def test_finished_episodes_are_on_disk_when_a_run_stops(exc, tmp_path, monkeypatch, capsys):
    # 4 episodes in chunks of 2 (one worker): the third episode stops the run, the first chunk is kept
    out = tmp_path / "out"
    _stop_on_episode(monkeypatch, 3, exc)
    args = ["--policies", "joint", "--episodes", "4", "--workers", "1", "--no-plots", "--out", str(out)]
    if isinstance(exc, KeyboardInterrupt):
        assert B.cli(args) == 130
    else:
        with pytest.raises(RuntimeError, match="a bug in episode 3"):
            B.main(args)
    rows = read_csv(out / "episodes.partial.csv")
    assert list(rows[0]) == list(B.EPISODE_FIELDS)
    assert [(r["policy"], int(r["seed"])) for r in rows] == [("joint", B.SEED_BASE), ("joint", B.SEED_BASE + 1)]
    assert all(r["success"] == "True" for r in rows)
    assert not (out / "episodes.csv").exists() and not (out / "summary.csv").exists()
    err = capsys.readouterr().err
    assert f"2 of 4 episodes had finished; they are in {out / 'episodes.partial.csv'}" in err


#: Loaded at start-up (``sitecustomize`` on PYTHONPATH) by the command of the Ctrl-C test and by
#: each of its worker processes: the episodes of seed ``HOLD`` and later never end, so the chunk
#: that holds them stays unfinished, whatever the machine's load, until the run is stopped.
HOLD_HOOK = """
import time

import dualarm_env.benchmark_episodes as episodes

HOLD, real = {hold}, episodes.run_episode


def run_episode(env, policy, seed, *args, **kwargs):
    if seed >= HOLD:
        deadline = time.monotonic() + 300  # a guard against a test that never stops the run
        while time.monotonic() < deadline:
            time.sleep(0.01)
        raise RuntimeError("the held episode was never stopped")
    return real(env, policy, seed, *args, **kwargs)


episodes.run_episode = run_episode
"""


def test_ctrl_c_keeps_the_finished_chunks_of_worker_processes(tmp_path):
    # Ctrl-C as a terminal sends it (SIGINT to the command and its two worker processes) while
    # the last of 4 chunks of 5 episodes cannot finish: it waits for a state, not for a clock
    out, hook = tmp_path / "out", tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(HOLD_HOOK.format(hold=B.SEED_BASE + 15))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(hook), *filter(None, [os.environ.get("PYTHONPATH")])]))
    args = ["--policies", "random", "--episodes", "20", "--workers", "2", "--no-plots", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualarm_env.benchmark", *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a command
    )
    partial = out / "episodes.partial.csv"
    deadline = time.monotonic() + 300  # a guard against a hang, not a timing
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            if partial.exists() and len(read_csv(partial)) == 15:  # the 3 chunks that can finish
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it was interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    rows = read_csv(partial)
    assert sorted(int(r["seed"]) for r in rows) == [B.SEED_BASE + i for i in range(15)]
    assert "15 of 20 episodes had finished" in stderr
    assert all(r["success"] == "False" and r["steps"] == "250" for r in rows)
    assert not (out / "episodes.csv").exists()


def test_a_worker_takes_ctrl_c_only_while_it_runs_a_chunk():
    # a worker waiting for a chunk ignores SIGINT (else it dies with a traceback at Ctrl-C); one
    # running a chunk raises KeyboardInterrupt, which stops the chunk (in a subprocess: it sets
    # the process's handlers)
    code = """if True:
        import signal
        from dualarm_env import benchmark_episodes as E

        seen = []
        E._run_chunk = lambda *args: seen.append(signal.getsignal(signal.SIGINT)) or ([], None)
        E._worker_init()
        before = signal.getsignal(signal.SIGINT)
        E._worker_chunk({}, [], None)
        assert (before, seen, signal.getsignal(signal.SIGINT)) == (
            signal.SIG_IGN, [signal.default_int_handler], signal.SIG_IGN
        ), (before, seen, signal.getsignal(signal.SIGINT))
    """
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_cli_reports_errors_without_a_traceback(tmp_path, capsys):
    r = run_cli(["--policies", "nope", "--episodes", "1"], cwd=tmp_path)
    assert r.returncode == 1
    assert "error: unknown policy 'nope'" in r.stderr and "Traceback" not in r.stderr
    assert B.cli(["--policies", "nope"]) == 1 and "error: unknown policy" in capsys.readouterr().err
    assert B.cli(["--help"]) == 0 and "--out results/benchmark" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []


def test_shipped_policy_by_name_from_anywhere_without_the_trainer(tmp_path):
    # a regular install's view: a shipped policy by name, the default --out under the working
    # directory, and the trainer never imported (the learned policy loads through dualarm_env.learned)
    code = (
        "import sys; from dualarm_env.benchmark import cli; "
        "rc = cli(['--policies', 'sac_master_lowpass,joint', '--episodes', '1', '--seed-base', '1000001', "
        "'--workers', '1', '--no-plots']); "
        "assert 'dualarm_env.learning.train' not in sys.modules; raise SystemExit(rc)"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = read_csv(tmp_path / "out" / "benchmark" / "summary.csv")
    assert [row["policy"] for row in rows] == ["sac_master_lowpass", "joint"]
    assert rows[0]["successes"] == "1" and rows[0]["grasp_breaks"] == "0"


def test_help_is_plain_text_for_users(capsys):
    assert B.cli(["--help"]) == 0
    text = capsys.readouterr().out
    # no reStructuredText (``literal``, :func:`x`, a literal block's "::") and no developer notes
    for markup in (r"``", r":[a-z]+:`", r"::\s*$", r"(?i)for now", r"\b_[a-z]"):
        assert not re.search(markup, text, re.MULTILINE), (markup, text)
    assert text.count("dualarm-benchmark --") >= 5  # usage examples
    for part in ("summary.md", "episodes.partial.csv", "leaves every other file alone", "median"):
        assert part in text, part


def test_launcher_is_thin_and_runs_from_anywhere(tmp_path):
    text = (ROOT / "train" / "benchmark.py").read_text()
    assert "sys.path" not in text and len([ln for ln in text.splitlines() if ln.strip()]) <= 4
    r = run_cli(["--help"], cwd=tmp_path, head=(str(ROOT / "train" / "benchmark.py"),))
    assert r.returncode == 0 and "usage: dualarm-benchmark" in r.stdout, r.stderr


def test_missing_model_zip_is_named(tmp_path):
    missing = tmp_path / "nothing" / "model.zip"
    with pytest.raises(B.BenchmarkError, match=re.escape(str(missing)) + ".*does not exist"):
        B.main(["--policies", str(missing), "--out", str(tmp_path / "out")])


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--episodes", "0"], r"--episodes=0"),
        (["--episodes", "-3"], r"--episodes=-3"),
        (["--seed-base", "-1"], r"--seed-base=-1"),
        (["--mass", "-0.2"], r"--mass=-0.2"),
        (["--mass", "nan"], r"--mass=nan"),
        (["--com-offset", "0", "inf", "0"], r"--com-offset"),
        (["--workers", "0"], r"--workers=0"),
        (["--payload-sweep", "--mass", "0.4"], r"cannot be combined with --payload-sweep"),
        (["--ablation", "--action-mode", "free"], r"cannot be combined with --ablation"),
        (
            ["--policies", "joint", "--action-mode", "object"],
            r"'joint'.*does not support --action-mode 'object'.*master, projected",
        ),
        (["--policies", "cartesian", "--action-mode", "projected"], r"'cartesian'.*object, master"),
        (["--policies", "joint,joint"], r"listed twice"),
        (["--policies", "joint,,random"], r"empty name"),
        (["--ablation", "--policies", "cartesian"], r"12-D"),
        (["--frontier-durations", "1,0"], r"--frontier-durations='1,0' is invalid"),
        (["--frontier-durations", "1,x"], r"--frontier-durations='1,x' is invalid"),
        (["--frontier-durations", "1,1"], r"distinct"),
        (["--frontier", "--ablation"], r"--frontier goes with the main run"),
        (["--policies", "joint", "--frontier", "--action-mode", "projected"], r"'cartesian@0.6s'.*does not support"),
        (["--policies", "cartesian@0s"], r"'cartesian@0s': the plan duration must be .* > 0"),
        (["--policies", "random@1s"], r"unknown policy 'random@1s'.*cartesian@1.5s"),
    ],
)
def test_malformed_options_error_before_running(args, pattern, tmp_path):
    with pytest.raises(B.BenchmarkError, match=pattern):
        B.main(args + ["--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ learned policies
def _save_tiny_sac(
    run_dir: Path, env_kwargs: dict, env=None, normalize=True, config=True, max_episode_steps=None
) -> Path:
    """An untrained 16x16 SAC in a dualarm-train-style run folder (model.zip, vecnormalize.pkl, config.yaml).

    ``env_kwargs`` may hold ``max_episode_steps``, as the trainer before the packaging refactor wrote it.
    """
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    run_dir.mkdir(parents=True)
    env = env or B.make_env({k: v for k, v in env_kwargs.items() if k != "max_episode_steps"}, 250)
    venv = DummyVecEnv([lambda: env])
    if normalize:
        venv = VecNormalize(venv, norm_reward=False)
        venv.save(str(run_dir / "vecnormalize.pkl"))
    SAC("MlpPolicy", venv, policy_kwargs={"net_arch": [16, 16]}, buffer_size=10, seed=0).save(run_dir / "model.zip")
    if config:
        cfg = {
            "algo": "sac",
            "env_id": "DualArmCarry-v0",
            "env_kwargs": env_kwargs,
            "normalize": {"norm_obs": True} if normalize else False,
            "max_episode_steps": max_episode_steps or env_kwargs.get("max_episode_steps"),
        }
        (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert isinstance(env, gym.Env)
    return run_dir


def test_model_with_the_wrong_observation_space_names_both_shapes(tmp_path):
    import gymnasium as gym

    run = _save_tiny_sac(tmp_path / "pendulum", {}, env=gym.make("Pendulum-v1"), normalize=False, config=False)
    with (
        pytest.raises(B.BenchmarkError, match=r"observation space has shape \(3,\).*observation shape \(58,\)"),
        pytest.warns(UserWarning, match="RAW observations"),
    ):  # no config, no statistics: said so
        B.main(["--policies", str(run / "model.zip"), "--out", str(tmp_path / "out")])
    # a 6-D master policy where the ablation needs 12-D actions, given explicitly
    master = _save_tiny_sac(tmp_path / "master_run", {"action_mode": "master"}, normalize=False)
    with pytest.raises(B.BenchmarkError, match="12-D"):
        B.main(["--ablation", "--policies", str(master), "--out", str(tmp_path / "out")])


def test_learned_policies_shipped_and_from_a_path(tmp_path, monkeypatch):
    shipped = tmp_path / "policies"
    # an old-style record (the horizon among the env arguments) and a new one (the horizon alone)
    _save_tiny_sac(shipped / "sac_tiny", {"action_mode": "master", "max_episode_steps": 20})
    monkeypatch.setattr(learned, "POLICY_DIR", shipped)
    user = _save_tiny_sac(
        tmp_path / "runs" / "my_run", {"action_mode": "object", "task": "hard"}, normalize=False, max_episode_steps=20
    )
    res = B.main(
        [
            "--policies",
            f"joint,sac_tiny,{user / 'model.zip'}",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "out"),
            "--no-plots",
        ]
    )
    rows = {r["policy"]: r for r in res["summary"]}
    assert set(rows) == {"joint", "sac_tiny", "my_run"}
    assert rows["sac_tiny"]["action_mode"] == "master" and rows["my_run"]["action_mode"] == "object"
    eps = {r["policy"]: r for r in res["episodes"]}
    assert eps["sac_tiny"]["steps"] <= 20 and eps["my_run"]["steps"] <= 20  # their training time limit
    assert {r["seed"] for r in res["episodes"]} == {B.SEED_BASE}
    # the default policy list picks the shipped folder up (between the scripted ones and random)
    out = B.main(
        ["--episodes", "1", "--workers", "1", "--out", str(tmp_path / "out2"), "--no-plots", "--seed-base", "5"]
    )
    assert [r["policy"] for r in out["summary"]] == ["joint", "cartesian", "sac_tiny", "random"]


def test_counts_tell_successes_from_grasp_breaks_and_time_limits(tmp_path):
    # Three policies built to end their episodes three ways, 2 episodes each: ``joint`` reaches
    # the goal (terminated by success); ``breaker``, a model trained with grip_force_limit 1 mN
    # (its config's env_kwargs, which the benchmark keeps), breaks both grasps on its first step
    # (terminated, no success); ``random`` never arrives (truncated at 250 steps). A benchmark
    # that took every terminated episode for a success would count 2 for ``breaker``.
    breaker = _save_tiny_sac(tmp_path / "breaker", {"action_mode": "master", "grip_force_limit": 1e-3})
    out = tmp_path / "out"
    B.main(
        ["--policies", f"joint,{breaker},random", "--episodes", "2", "--workers", "1", "--no-plots", "--out", str(out)]
    )
    expected = {  # policy: (successes, grasp breaks, steps of each episode or None)
        "joint": (2, 0, None),
        "breaker": (0, 2, "1"),
        "random": (0, 0, "250"),
    }
    episodes = read_csv(out / "episodes.csv")
    summary = {r["policy"]: r for r in read_csv(out / "summary.csv")}
    table = md_rows((out / "summary.md").read_text())
    for policy, (succ, breaks, steps) in expected.items():
        eps = [r for r in episodes if r["policy"] == policy]
        assert [r["success"] for r in eps] == ["True"] * succ + ["False"] * (2 - succ), policy
        assert [r["grasp_broken"] for r in eps] == ["True"] * breaks + ["False"] * (2 - breaks), policy
        if steps is not None:
            assert [r["steps"] for r in eps] == [steps, steps]
        row = summary[policy]
        assert (row["episodes"], row["successes"], row["grasp_breaks"]) == ("2", str(succ), str(breaks))
        assert float(row["success_rate"]) == succ / 2
        (cell,) = table[policy]
        assert (cell["success"], cell["grasp breaks"]) == (f"{succ}/2", str(breaks))
    # Wilson 95% intervals of 2/2 and 0/2 (z = 1.959964): (0.342380, 1) and (0, 0.657620)
    assert (float(summary["joint"]["ci_low"]), float(summary["joint"]["ci_high"])) == pytest.approx((0.342380, 1.0))
    for policy in ("breaker", "random"):
        assert (float(summary[policy]["ci_low"]), float(summary[policy]["ci_high"])) == pytest.approx((0.0, 0.657620))
    # time to success is averaged over the successes only: undefined for breaker and random
    assert summary["joint"]["time_to_success_n"] == "2"
    assert summary["breaker"]["time_to_success_mean"] == summary["random"]["time_to_success_mean"] == ""
    assert [r["time_to_success"] for r in episodes if r["policy"] == "breaker"] == ["", ""]


def test_a_normalised_policy_without_its_statistics_is_refused(tmp_path):
    run = _save_tiny_sac(tmp_path / "run", {"action_mode": "master"})
    (run / "vecnormalize.pkl").unlink()
    with pytest.raises(B.BenchmarkError, match=r"policy 'run': .*no VecNormalize statistics were found"):
        B.main(["--policies", str(run), "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_no_shipped_policies_is_a_note(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(learned, "POLICY_DIR", tmp_path / "empty")
    res = B.main(["--episodes", "1", "--workers", "1", "--out", str(tmp_path / "out"), "--no-plots"])
    assert [r["policy"] for r in res["summary"]] == ["joint", "cartesian", "random"]
    assert "no shipped learned policies" in capsys.readouterr().out


# ------------------------------------------------------------------------------ ablation and payload sweep
def test_ablation_run(tmp_path):
    out = tmp_path / "abl"
    res = B.main(["--ablation", "--policies", "joint", "--episodes", "1", "--workers", "1", "--out", str(out)])
    for name in ("ablation.md", "ablation.csv", "ablation_episodes.csv"):
        assert (out / name).is_file()
    rows = read_csv(out / "ablation.csv")
    assert [(r["policy"], r["mode"], r["projection"]) for r in rows] == [
        ("joint", "projected", "on"),
        ("joint", "free", "off"),
    ]
    eps = read_csv(out / "ablation_episodes.csv")
    assert [(r["mode"], int(r["seed"])) for r in eps] == [("projected", B.SEED_BASE), ("free", B.SEED_BASE)]
    for r in rows:
        e = [x for x in eps if x["mode"] == r["mode"]]
        assert int(r["successes"]) == sum(x["success"] == "True" for x in e)
        assert int(r["grasp_breaks"]) == sum(x["grasp_broken"] == "True" for x in e)
        assert float(r["peak_internal_force_mean"]) == pytest.approx(float(e[0]["peak_internal_force"]))
    assert rows[0]["successes"] == "1" and rows[0]["grasp_breaks"] == "0"  # the projection keeps the grasp
    table = md_rows((out / "ablation.md").read_text())
    assert len(table["joint"]) == 2
    assert res["ablation"] is not None and res["summary"] is None
    assert not (out / "summary.csv").exists()


def test_payload_sweep_run(tmp_path):
    out = tmp_path / "pay"
    res = B.main(["--payload-sweep", "--policies", "joint", "--episodes", "1", "--workers", "1", "--out", str(out)])
    for name in ("payload.md", "payload.csv", "payload_episodes.csv"):
        assert (out / name).is_file()
    rows = read_csv(out / "payload.csv")
    masses = [float(r["mass"]) for r in rows]
    lo, hi = B.env_defaults()["object_mass_range"]
    assert masses == pytest.approx([0.5 * (lo + hi), 0.2, 0.6, 0.8, 0.5 * (lo + hi), 0.5 * (lo + hi)])
    assert [r["com_offset"] for r in rows][-2:] == ["0.04 0.0 0.0", "0.0 0.04 0.0"]
    assert [r["in_training_range"] for r in rows] == ["True"] + ["False"] * 5
    eps = read_csv(out / "payload_episodes.csv")
    assert len(eps) == 6 and {int(r["seed"]) for r in eps} == {B.SEED_BASE}
    for r in rows:
        (e,) = [x for x in eps if x["payload"] == r["payload"]]
        assert r["successes"] == ("1" if e["success"] == "True" else "0")
        assert float(r["final_pos_error_mean"]) == pytest.approx(float(e["final_pos_error"]))
    assert len(md_rows((out / "payload.md").read_text())["joint"]) == 6
    assert len(res["payload"]) == 6
    # a heavier payload pulls harder on the hands: same task, more internal force
    force = {r["payload"]: float(r["peak_internal_force_mean"]) for r in rows}
    assert force["mass 0.8 kg"] > force["reference"] > force["mass 0.2 kg"]


def test_same_task_for_every_fixed_payload():
    env = B.make_env({}, 250)
    obs = []
    for mass in (0.2, 0.8):
        options = B.payload_options(
            {"mass": mass, "com_offset": None}, B.SEED_BASE, {"object_mass_range": (0.3, 0.5), "com_offset_range": 0.02}
        )
        o, _ = env.reset(seed=B.SEED_BASE, options=options)
        obs.append(o)
    for key in ("goal_pos", "goal_quat"):  # the same goal
        np.testing.assert_array_equal(obs[0][OBS[key]], obs[1][OBS[key]])
    # the same start pose from the table; the arms settle under the payload at reset (a sag of < 1 cm)
    assert np.linalg.norm(obs[0][OBS["object_pos"]] - obs[1][OBS["object_pos"]]) < 0.01
    assert np.all(np.isfinite(obs[0][OBS["object_pos"]]))


# ------------------------------------------------------------------------------ jerk, accelerations, collisions
class _Recorded(gym.Wrapper):
    """Keeps every observation; step k's info reports the collision_counts[k] and depths[k] given."""

    def __init__(self, env, counts, depths):
        super().__init__(env)
        self.counts, self.depths, self.obs, self.states = counts, depths, [], []

    def _state(self):
        d = self.env.unwrapped.data
        return np.concatenate([d.qpos[:12], d.qvel[:12]])

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.obs, self.states = [obs], [self._state()]
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        k = len(self.obs) - 1
        info = dict(info, collision_count=self.counts[k], collision_depth=self.depths[k])
        self.obs.append(obs)
        self.states.append(self._state())
        return obs, r, term, trunc, info


def test_episode_record_has_the_jerk_ratio_accelerations_and_collisions():
    from dualarm_env.policies import QuinticJointPolicy

    from dualarm_env import metrics

    counts = [0] * 300
    depths = [0.0] * 300
    counts[5:8], depths[5:8] = [1, 2, 1], [0.001, 0.004, 0.002]  # 3 steps in contact, deepest 4 mm
    counts[20], depths[20] = 1, 0.003
    env = _Recorded(B.make_env({}, 250), counts, depths)
    rec, _ = B.run_episode(env, QuinticJointPolicy(env), B.SEED_BASE)
    states = np.asarray(env.states)  # the simulated joints, not the float32 observation
    q, qd, dt = states[:, :12], states[:, 12:], 0.02
    assert len(states) == rec["steps"] + 1 > 21 and rec["success"]
    assert rec["rms_joint_jerk"] == pytest.approx(metrics.rms_joint_jerk(q, dt), rel=1e-12)
    assert rec["jerk_ratio"] == pytest.approx(metrics.jerk_ratio(q, dt), rel=1e-12)
    assert rec["jerk_ratio"] == pytest.approx(
        rec["rms_joint_jerk"] / metrics.rms_joint_jerk(metrics.sampled_quintic(q[0], q[-1], len(q)), dt)
    )
    assert rec["peak_joint_acceleration"] == pytest.approx(np.max(np.abs(np.diff(qd, axis=0))) / dt)
    assert rec["first_step_acceleration"] == pytest.approx(np.max(np.abs(qd[1] - qd[0])) / dt)
    assert rec["peak_joint_acceleration"] > rec["first_step_acceleration"] > 0
    assert (rec["collided"], rec["collision_steps"], rec["max_collision_depth"]) == (True, 4, 0.004)
    clean = _Recorded(B.make_env({}, 250), [0] * 300, [0.0] * 300)
    rec, _ = B.run_episode(clean, QuinticJointPolicy(clean), B.SEED_BASE)
    assert (rec["collided"], rec["collision_steps"], rec["max_collision_depth"]) == (False, 0, 0.0)


def test_a_one_step_episode_has_accelerations_but_no_jerk_ratio():
    env = B.make_env({"grip_force_limit": 1e-3}, 250)  # both grasps break on the first step
    rec, _ = B.run_episode(env, None, B.SEED_BASE)
    assert rec["steps"] == 1 and rec["jerk_ratio"] is None  # 2 samples: no jerk
    assert rec["peak_joint_acceleration"] == rec["first_step_acceleration"] >= 0


def test_summary_counts_collisions_and_takes_the_jerk_ratio_median_and_p90():
    from dualarm_env.benchmark_report import markdown_table, summarize

    base = {k: 1.0 for k in B.EPISODE_FIELDS[2:]} | {"success": True, "grasp_broken": False}
    ratios = [1.2, None, 3.0, 1.0, 2.0, math.nan]  # 4 defined: median 1.6, p90 = 2 + 0.7 (3 - 2) = 2.7
    records = [dict(base, jerk_ratio=x, collided=i in (1, 4)) for i, x in enumerate(ratios)]
    row = summarize(records, policy="p")
    assert row["collisions"] == 2 and row["grasp_breaks"] == 0
    assert (row["jerk_ratio_median"], row["jerk_ratio_n"]) == (pytest.approx(1.6), 4)
    assert row["jerk_ratio_p90"] == pytest.approx(2.7)
    heads, rows = md_table(markdown_table([row], [("policy", "policy")]))
    cell = dict(zip(heads, rows[0]))
    assert cell["collisions"] == "2" and cell["jerk ratio median [p90]"] == "1.6 [2.7] (n=4)"
    assert heads.index("collisions") == heads.index("grasp breaks") + 1


# ------------------------------------------------------------------------------ time-jerk frontier
def test_frontier_run(tmp_path):
    out = tmp_path / "fr"
    args = ["--policies", "cartesian", "--episodes", "2", "--workers", "1", "--out", str(out)]
    res = B.main(args + ["--frontier", "--frontier-durations", "0.8,2.0"])
    for name in ("frontier.csv", "frontier_episodes.csv", "time_jerk.md", "time_jerk.png", "summary.csv"):
        assert (out / name).is_file(), name
    assert (out / "time_jerk.png").read_bytes()[:8] == PNG_MAGIC
    assert not (out / "frontier_episodes.partial.csv").exists()
    rows = read_csv(out / "frontier.csv")
    assert [(r["planner"], float(r["duration"])) for r in rows] == [
        ("cartesian", 0.8),
        ("cartesian", 2.0),
        ("joint", 0.8),
        ("joint", 2.0),
    ]
    eps = read_csv(out / "frontier_episodes.csv")
    assert list(eps[0])[:3] == ["policy", "planner", "duration"]
    main_seeds = [int(r["seed"]) for r in read_csv(out / "episodes.csv")]
    for r in rows:
        mine = [e for e in eps if e["planner"] == r["planner"] and float(e["duration"]) == float(r["duration"])]
        assert [int(e["seed"]) for e in mine] == main_seeds == [B.SEED_BASE, B.SEED_BASE + 1]
        assert int(r["episodes"]) == 2 and int(r["successes"]) == sum(e["success"] == "True" for e in mine)
        ok = [e for e in mine if e["success"] == "True"]
        assert float(r["rms_jerk_median"]) == pytest.approx(np.median([float(e["rms_joint_jerk"]) for e in ok]))
        assert float(r["time_median"]) == pytest.approx(np.median([float(e["time_to_success"]) for e in ok]))
    fast, slow = rows[0], rows[1]  # cartesian at 0.8 s and 2.0 s: slower is smoother
    assert float(slow["rms_jerk_median"]) < float(fast["rms_jerk_median"])
    assert float(slow["time_median"]) > float(fast["time_median"])
    table = md_rows((out / "time_jerk.md").read_text())
    assert len(table["cartesian"]) == 3 and len(table["joint"]) == 2  # + the main run's cartesian
    assert [c["duration [s]"] for c in table["cartesian"]] == ["0.8", "2", "-"]
    assert len(res["frontier"]) == 4 and len(res["frontier_episodes"]) == 8


def test_time_jerk_row_takes_medians_over_the_successful_episodes():
    from dualarm_env.benchmark_report import time_jerk_row, time_jerk_table

    def rec(success, t, jerk, ratio):
        return {"success": success, "time_to_success": t, "rms_joint_jerk": jerk, "jerk_ratio": ratio}

    records = [
        rec(True, 1.0, 2.0, 1.1),
        rec(False, None, 900.0, 50.0),
        rec(True, 2.0, 4.0, None),
        rec(True, 4.0, 3.0, 1.3),
    ]
    row = time_jerk_row(records, planner="cartesian", duration=1.5)
    assert (row["planner"], row["duration"], row["episodes"], row["successes"]) == ("cartesian", 1.5, 4, 3)
    assert (row["time_median"], row["rms_jerk_median"], row["jerk_ratio_median"]) == pytest.approx((2.0, 3.0, 1.2))
    none = time_jerk_row(records[1:2], planner="random")
    assert (none["successes"], none["time_median"], none["jerk_ratio_median"]) == (0, None, None)
    heads, rows = md_table(time_jerk_table([row, none]))
    assert rows == [["cartesian", "1.5", "4", "3", "2", "3", "1.2"], ["random", "-", "1", "0", "-", "-", "-"]]


def test_jerk_is_measured_on_the_motion_not_the_noisy_observation():
    from dualarm_env.policies import QuinticJointPolicy

    from dualarm_env import metrics

    env = _Recorded(B.make_env({"joint_noise_std": 0.0005}, 250), [0] * 300, [0.0] * 300)
    rec, _ = B.run_episode(env, QuinticJointPolicy(env), B.SEED_BASE + 1)
    observed = metrics.rms_joint_jerk(np.asarray(env.obs, dtype=float)[:, OBS["q"]], 0.02)
    simulated = metrics.rms_joint_jerk(np.asarray(env.states)[:, :12], 0.02)
    # 0.5 mrad of encoder noise read as jerk is ~280 rad/s^3; the arms' own jerk (the feedback
    # reacting to the noise) is a fraction of it
    assert rec["rms_joint_jerk"] == pytest.approx(simulated, rel=1e-12)
    assert observed > 150 and simulated < observed / 3


def test_a_scaled_planner_is_the_residual_policies_base():
    import argparse

    opts = argparse.Namespace(action_mode=None)
    (spec,) = benchmark_episodes.resolve_policies(["cartesian@x0.8"], opts, {})
    assert (spec["duration_scale"], spec["duration"], spec["env_kwargs"]["action_mode"]) == (0.8, None, "object")
    env, policy = benchmark_episodes.build_policy(spec)
    assert policy.duration_scale == 0.8
    rec, _ = B.run_episode(env, policy, B.SEED_BASE)
    # the residual env's zero action is this planner: the same episode
    res = B.make_env({"action_mode": "object", "residual_base": "cartesian", "residual_duration_scale": 0.8}, 250)
    zero = type("Zero", (), {"predict": lambda self, o, **kw: (np.zeros(6, np.float32), None)})()
    rec_res, _ = B.run_episode(res, zero, B.SEED_BASE)
    assert rec["success"] and rec_res["steps"] == rec["steps"]
    assert rec_res["rms_joint_jerk"] == pytest.approx(rec["rms_joint_jerk"], rel=0.02)
    with pytest.raises(B.BenchmarkError, match="duration scale"):
        benchmark_episodes.resolve_policies(["cartesian@x5"], opts, {})


def test_interrupt_note_counts_what_the_partial_file_holds(tmp_path, monkeypatch, capsys):
    # Ctrl-C right after a chunk's rows reached the partial file: the note must say what the file
    # holds (10), not the count before that write (5)
    real_write = BO.write_csv
    writes = []

    def write_then_interrupt(path, rows, fields):
        res = real_write(path, rows, fields)
        writes.append(len(rows))
        if len(writes) == 2:
            raise KeyboardInterrupt
        return res

    def fake_run_jobs(specs, seeds, workers, on_progress, **kw):
        on_progress([{"policy": "p", "seed": s} for s in seeds[:5]])
        on_progress([{"policy": "p", "seed": s} for s in seeds[:10]])
        raise AssertionError("not reached")

    monkeypatch.setattr(BO, "write_csv", write_then_interrupt)
    monkeypatch.setattr(BO, "run_jobs", fake_run_jobs)
    with pytest.raises(KeyboardInterrupt):
        B.run_kept([{}], list(range(20)), 1, tmp_path, "episodes", ["policy", "seed"])
    assert len(read_csv(tmp_path / "episodes.partial.csv")) == 10
    assert "10 of 20 episodes had finished" in capsys.readouterr().err
