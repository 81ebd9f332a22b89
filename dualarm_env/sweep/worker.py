"""One trial on a Ray worker: the trainer in a child process under a supervisor, watched, reported, resumable.

:func:`run_trial` is Ray Tune's trial function; the folder layout of a trial is :class:`TrialPaths`,
its record (``trials/<trial>.json``) :func:`read_record`. See "Fault tolerance" in
:mod:`dualarm_env.sweep.command`'s docstring for why the trainer is the worker's grandchild.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import io
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dualarm_env.common.io import atomic_write_text
from dualarm_env.sweep.spec import PROG, is_num
from dualarm_env.sweep.trials import TrialPoint, TrialSettings

__all__ = [
    "POLL_S",
    "WATCH_S",
    "TrialPaths",
    "benchmark_row",
    "child_main",
    "eval_metrics",
    "eval_rows",
    "read_record",
    "run_trial",
    "timestamp",
    "wait_for_trainers",
]

POLL_S = 0.5  # how often a trial reads its eval log
WATCH_S = 0.2  # how often a trial's supervisor and trainer check that their parent is alive
_CHILD = "from dualarm_env.sweep.worker import child_main; raise SystemExit(child_main())"
# The process between a trial's Ray worker and its trainer. When Ray stops a worker it SIGKILLs the
# worker's children and its process group, so the trainer is a grandchild, in a session of its own.
# Standard library only (it starts in milliseconds): it ignores Ctrl-C, hands the trial's lock on,
# asks the trainer to stop (SIGINT: it saves, as on Ctrl-C) when the worker dies, and exits with the
# trainer's code (128 + signal if the trainer was killed).
_SUPERVISOR = """
import os, signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])  # Ray's thread blocked it; the trainer inherits the mask
worker = int(sys.argv[1])
os.environ["DUALARM_SWEEP_SUPERVISOR"] = str(os.getpid())
child = subprocess.Popen(sys.argv[2:], close_fds=False)
while child.poll() is None:
    if worker and os.getppid() != worker:
        child.send_signal(signal.SIGINT)
        worker = 0
    time.sleep(0.2)  # WATCH_S
sys.exit(child.returncode if child.returncode >= 0 else 128 - child.returncode)
"""


# ---------------------------------------------------------------------------------------------
# Worker side: one trial = the trainer in a child process, watched, reported, resumable
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialPaths:
    out: Path
    key: str

    @property
    def run(self) -> Path:
        return self.out / "runs" / self.key

    @property
    def record(self) -> Path:
        return self.out / "trials" / f"{self.key}.json"

    @property
    def log(self) -> Path:
        return self.out / "trials" / f"{self.key}.log"

    @property
    def lock(self) -> Path:
        return self.out / "trials" / f"{self.key}.lock"

    @property
    def benchmark(self) -> Path:
        return self.out / "benchmark" / self.key


def read_record(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_record(path: Path, record: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(record, indent=1, sort_keys=True) + "\n")


def timestamp() -> str:
    return _dt.datetime.now().isoformat(timespec="seconds")


def run_trial(config: dict, settings: TrialSettings) -> None:
    """Ray Tune's trial function: train (or resume, or skip if finished), benchmark, report."""
    from ray import tune

    point = TrialPoint.from_tune(config)
    paths = TrialPaths(Path(settings.out), point.key)
    paths.record.parent.mkdir(parents=True, exist_ok=True)
    with _trial_lock(paths.lock) as lock_fd:  # a previous attempt's trainer may still be saving
        record = dict(read_record(paths.record), **point.record())
        report = _Reporter(paths, point, tune.report)
        if not (record.get("trained") and (paths.run / "model.zip").is_file()):
            record["attempts"] = record.get("attempts", 0) + 1
            argv = _resume_or_fresh(settings, point, paths)
            _run_child(record, paths, "train", argv, lock_fd, report)
            record.update(trained=True, benchmarked=False)
        report.rows()
        if settings.benchmark_episodes and not record.get("benchmarked"):
            argv = ["--policies", str(paths.run), "--episodes", str(settings.benchmark_episodes)]
            argv += ["--workers", str(max(1, int(settings.cpus_per_trial))), "--out", str(paths.benchmark)]
            _run_child(record, paths, "benchmark", [*argv, "--no-plots"], lock_fd, report)
            record["benchmarked"] = True
        if record.get("state") != "done":
            record.update(state="done", finished=timestamp())
            _write_record(paths.record, record)
        report.final()


def wait_for_trainers(out: Path, timeout: float = 300.0) -> None:
    """After Ctrl-C: wait until the trainers of stopped trials have saved and exited (their locks free)."""
    import fcntl

    busy = [
        p for p in sorted((out / "trials").glob("*.lock")) if read_record(p.with_suffix(".json")).get("state") != "done"
    ]
    deadline, said = time.time() + timeout, False
    for path in busy:
        with open(path, "a+") as f:
            while True:
                try:
                    fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    fcntl.flock(f.fileno(), fcntl.LOCK_UN)
                    break
                except BlockingIOError:
                    if time.time() > deadline:
                        print(f"warning: {path.stem}'s trainer is still running after {timeout:.0f} s", file=sys.stderr)
                        break
                    if not said:
                        print("Waiting for the stopped trials' trainers to save ...", flush=True)
                        said = True
                    time.sleep(0.5)


@contextlib.contextmanager
def _trial_lock(path: Path) -> Iterator[int]:
    """An exclusive lock on a trial, held by the trial and passed to its trainer, so that a retry
    waits until the trainer of a dead worker has saved and exited (flock: released when both are gone)."""
    import fcntl

    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield f.fileno()
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _resume_or_fresh(settings: TrialSettings, point: TrialPoint, paths: TrialPaths) -> list[str]:
    """``--resume`` if the run folder holds a model or checkpoint, else a fresh run (a model-less folder removed)."""
    run = paths.run
    has_model = (run / "model.zip").is_file() or any((run / "checkpoints").glob("*_steps.zip"))
    if (run / "config.yaml").is_file() and has_model:
        return ["--resume", str(run), "--no-progress"]
    if run.exists():
        shutil.rmtree(run)  # stopped before its first save: nothing to continue
    return settings.trainer_argv(point)


def _run_child(record: dict, paths: TrialPaths, kind: str, argv: list[str], lock_fd: int, report: _Reporter) -> None:
    """Run ``dualarm-train``/``dualarm-benchmark`` in a child process until it exits; raise if it failed."""
    record.update(
        state="running",
        host=socket.gethostname(),
        worker_pid=os.getpid(),
        started=timestamp(),
        step=kind,
        log=str(paths.log),
    )
    with open(paths.log, "ab") as log:
        log.write(
            f"\n=== {timestamp()} {kind}, attempt {record.get('attempts')} on {record['host']}: {argv}\n".encode()
        )
        log.flush()
        proc = subprocess.Popen(
            [sys.executable, "-c", _SUPERVISOR, str(os.getpid()), sys.executable, "-c", _CHILD, kind, *argv],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=paths.out,
            pass_fds=(lock_fd,),
            start_new_session=True,  # raylet kills the worker's process group: not this one
        )
    record["supervisor_pid"] = proc.pid  # the trainer (benchmark) is its child
    _write_record(paths.record, record)
    t0 = time.time()
    try:
        while proc.poll() is None:
            report.rows()
            time.sleep(POLL_S)
    except BaseException:  # the trial is being stopped: let the trainer save, as on Ctrl-C
        record["state"] = "stopped"
        _write_record(paths.record, record)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=300)
        except subprocess.TimeoutExpired:
            proc.kill()
        raise
    record["wall_s"] = round(record.get("wall_s", 0.0) + time.time() - t0, 1)
    record["returncode"] = proc.returncode
    if proc.returncode != 0:
        record["state"] = "failed"
        _write_record(paths.record, record)
        raise RuntimeError(f"{PROG}: {kind} of trial {paths.key} exited with {proc.returncode}; see {paths.log}")
    _write_record(paths.record, record)


def child_main() -> int:
    """A trial's trainer (or benchmark) process: stops as on Ctrl-C if its supervisor is killed."""
    parent = int(os.environ.pop("DUALARM_SWEEP_SUPERVISOR", os.getppid()))
    signal.signal(signal.SIGINT, signal.default_int_handler)  # the supervisor ignores it
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])  # a Ray worker's thread blocks it
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    kind, *argv = sys.argv[1:]
    if kind == "train":
        from dualarm_env.learning.train import cli
    else:
        from dualarm_env.evaluation.benchmark import cli
    return cli(argv)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_S)
    os.kill(os.getpid(), signal.SIGINT)  # the trainer saves model, buffer and statistics, then exits


class _Reporter:
    """Reports each new row of a run's eval/log.csv to Ray Tune (and the benchmark's summary at the end)."""

    def __init__(self, paths: TrialPaths, point: TrialPoint, report: Callable[[dict], None]):
        self.paths, self.point, self.report = paths, point, report
        self.n = 0
        self.last: dict[str, Any] | None = None

    def rows(self) -> None:
        rows = eval_rows(self.paths.run / "eval" / "log.csv")
        for row in rows[self.n :]:
            self.last = dict(eval_metrics(row), trial_key=self.point.key, group=self.point.group)
            self.report(self.last)
        self.n = max(self.n, len(rows))

    def final(self) -> None:
        bench = benchmark_row(self.paths.benchmark)
        if bench is not None or self.last is None:
            extra = {f"benchmark_{k}": v for k, v in (bench or {}).items() if is_num(v)}
            self.report(dict(self.last or {"mean_reward": math.nan, "success_rate": math.nan}, **extra))


def eval_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of an eval/log.csv (a line being written is skipped)."""
    try:
        text = path.read_text()
    except OSError:
        return []
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


def _num(s: Any) -> float:
    try:
        return float(s)
    except (TypeError, ValueError):
        return math.nan


def eval_metrics(row: dict[str, str]) -> dict[str, float]:
    return {
        "timesteps": int(t) if math.isfinite(t := _num(row.get("timesteps"))) else 0,
        "mean_reward": _num(row.get("mean_reward")),
        "std_reward": _num(row.get("std_reward")),
        "success_rate": _num(row.get("success_rate")),
        "mean_ep_length": _num(row.get("mean_ep_length")),
        "train_time_s": _num(row.get("time_s")),
    }


def benchmark_row(folder: Path) -> dict[str, Any] | None:
    path = folder / "summary.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    keys = ("episodes", "successes", "success_rate", "return_mean", "time_to_success_mean", "rms_joint_jerk_mean")
    return {k: _num(rows[0].get(k)) for k in keys}
