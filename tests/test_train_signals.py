"""dualarm-train under signals: Ctrl-C (twice), SIGTERM, kill -9 in the middle of a save, Ctrl-C in an evaluation.

Real trainer subprocesses, real signals, real files. What is checked is what a user sees: the exit
code, and that the run folder resumes from its last complete save, whose model zip and replay
buffer are read here directly (zipfile, pickle), independently of the trainer's own checks:
the timestep count and the transitions stored always agree.
"""

import json
import os
import pickle
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from dualarm_env import learned as L  # noqa: E402

SMALL = ["--hyperparams", "max_episode_steps=50", "--hyperparams", "policy_kwargs.net_arch=[64, 64]", "--no-progress"]
# a 50 MB replay buffer: a save takes long enough (~0.3 s) for a second signal to land in it
SAC = ["--algo", "sac", "--hyperparams", "learning_starts=50", "--hyperparams", "buffer_size=100000", *SMALL]


class Trainer:
    """A ``python -m dualarm_env.train`` subprocess; its output goes to a file (a pipe nobody reads can fill up)."""

    def __init__(self, args, cwd: Path, sigint_ignored=False, new_group=False):
        self.log = cwd / f"trainer-{time.time_ns()}.log"
        preexec = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
        with open(self.log, "w") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "dualarm_env.train", *args],
                cwd=cwd,
                stdout=out,
                stderr=subprocess.STDOUT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
                preexec_fn=preexec,
                start_new_session=new_group,
            )

    def output(self) -> str:
        return self.log.read_text()

    def wait_for(self, done, what: str, timeout=240) -> None:
        deadline = time.time() + timeout
        while not done():
            assert self.proc.poll() is None, (
                f"trainer exited ({self.proc.returncode}) before {what}:\n{self.output()[-3000:]}"
            )
            assert time.time() < deadline, f"no {what} after {timeout} s:\n{self.output()[-3000:]}"
            time.sleep(0.02)

    def wait_for_output(self, text: str) -> None:
        self.wait_for(lambda: text in self.output(), repr(text))

    def finish(self, timeout=90) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(
                f"trainer still running {timeout} s after being told to stop:\n{self.output()[-3000:]}"
            ) from None

    def resumed(self) -> tuple[Path, int]:
        """The save this trainer resumed from, and its timesteps ("Resuming RUN from PATH at N timesteps")."""
        m = re.search(r"Resuming \S+ from (\S+) at (\d+) timesteps", self.output())
        assert m, self.output()[-3000:]
        return self.log.parent / m.group(1), int(m.group(2))


@pytest.fixture
def trainers():
    """Starts trainers; kills any still running when the test ends."""
    started: list[Trainer] = []

    def start(*args, **kwargs) -> Trainer:
        started.append(Trainer(*args, **kwargs))
        return started[-1]

    yield start
    for t in started:
        if t.proc.poll() is None:
            t.proc.kill()
            t.proc.wait()


def checkpoints(run: Path) -> set[Path]:
    """Checkpoints whose last file SB3 writes (the statistics) is there: one per save, this version's and older."""
    return set((run / "checkpoints").glob("model_vecnormalize_*_steps.pkl"))


def wait_for_a_new_checkpoint(t: Trainer, run: Path) -> int:
    """Wait until a new checkpoint is complete; its timesteps."""
    before = checkpoints(run)
    t.wait_for(lambda: checkpoints(run) - before, "a new checkpoint")
    new = max(int(re.search(r"_(\d+)_steps", p.name).group(1)) for p in checkpoints(run) - before)
    time.sleep(0.3)  # its manifest, if any, written
    return new


def replay_buffer(model_zip: Path) -> Path | None:
    """The replay buffer a save's manifest lists (the run folder's one buffer, or none), read as JSON here."""
    entry = json.loads(L.manifest_path(model_zip).read_text())["files"].get("replay_buffer")
    return None if entry is None else model_zip.parent / entry["name"]


def counts(model_zip: Path) -> tuple[int, int | None]:
    """(timesteps in the zip, transitions in the replay buffer saved with it), read without the trainer."""
    with zipfile.ZipFile(model_zip) as z:
        steps = json.loads(z.read("data"))["num_timesteps"]
    replay = replay_buffer(model_zip)
    if replay is None:
        return steps, None
    with open(replay, "rb") as f:
        rb = pickle.load(f)
    return steps, (rb.buffer_size if rb.full else rb.pos) * rb.n_envs


def snapshot(run: Path) -> dict[Path, tuple[int, int | None] | None]:
    """counts() of every save in the run folder (None: unreadable), taken while no trainer runs."""
    out: dict[Path, tuple[int, int | None] | None] = {}
    for save in [run / "model.zip", *sorted((run / "checkpoints").glob("*_steps.zip"))]:
        try:
            out[save] = counts(save)
        except Exception:  # noqa: BLE001  (a zip or buffer cut short: what the trainer must skip)
            out[save] = None
    return out


def interrupted_at(t: Trainer) -> int:
    m = re.search(r"Interrupted at (\d+) timesteps", t.output())
    assert m, t.output()[-3000:]
    return int(m.group(1))


def sac_run(run_name: str, *extra: str) -> list[str]:
    return [*SAC, "--total-timesteps", "100000", "--run-dir", "runs", "--run-name", run_name, *extra]


# ------------------------------------------------------------------------------ Ctrl-C
def test_ctrl_c_saves_then_exits_130_even_when_started_with_sigint_ignored(tmp_path, trainers):
    # A trainer started as a background job of a script (or under a test runner started so) inherits
    # SIGINT ignored, and Python then installs no KeyboardInterrupt handler: before the fix this
    # trainer trained on, and the SIGINT test timed out.
    run = tmp_path / "runs" / "r"
    t = trainers(sac_run("r", "--eval-freq", "0", "--checkpoint-freq", "100"), tmp_path, sigint_ignored=True)
    wait_for_a_new_checkpoint(t, run)
    t.proc.send_signal(signal.SIGINT)
    assert t.finish(timeout=60) == 130
    assert f"to {run.relative_to(tmp_path)} (continue with --resume" in t.output()
    steps, transitions = counts(run / "model.zip")
    assert steps == interrupted_at(t) >= 100 and transitions == steps


def test_a_second_ctrl_c_while_saving_leaves_a_run_that_resumes(tmp_path, trainers):
    # SIGINT, then SIGINT again a few ms later while the trainer saves: each time the trainer must
    # finish the save, exit 130, and the next --resume start from exactly that save.
    run = tmp_path / "runs" / "r"
    delays = (0.005, 0.05, 0.15, 0.3, 0.5, 0.8)
    hit, last = 0, None
    for i, delay in enumerate(delays):
        if i >= 3 and hit:
            break
        t = trainers(
            sac_run("r", "--eval-freq", "0", "--checkpoint-freq", "100")
            if i == 0
            else ["--resume", "runs/r", "--no-progress"],
            tmp_path,
        )
        if last is not None:
            t.wait_for_output("Resuming")
            assert t.resumed()[1] == last  # the save just made, not an older one
        wait_for_a_new_checkpoint(t, run)
        t.proc.send_signal(signal.SIGINT)
        time.sleep(delay)
        t.proc.send_signal(signal.SIGINT)
        assert t.finish() == 130, t.output()[-3000:]
        last = interrupted_at(t)
        hit += "again during the save" in t.output()
    assert hit, "no second SIGINT landed during a save: the window was never tested"
    t = trainers(["--resume", "runs/r", "--no-progress", "--total-timesteps", str(last + 16)], tmp_path)
    assert t.finish() == 0, t.output()[-3000:]
    assert t.resumed()[1] == last
    for save, (steps, transitions) in snapshot(run).items():  # every save: the final one, every checkpoint
        assert transitions in (None, steps), save  # None: an older checkpoint, the buffer taken over by a newer save


def test_sigterm_saves_then_exits_143_and_a_late_ctrl_c_changes_nothing(tmp_path, trainers):
    run = tmp_path / "runs" / "r"
    t = trainers(sac_run("r", "--eval-freq", "0", "--checkpoint-freq", "100"), tmp_path)
    wait_for_a_new_checkpoint(t, run)
    t.proc.send_signal(signal.SIGTERM)
    t.wait_for_output("Interrupted at")
    for _ in range(20):  # while the interpreter shuts down (a second or more): the run is saved
        if t.proc.poll() is None:
            t.proc.send_signal(signal.SIGINT)
        time.sleep(0.02)
    assert t.finish() == 143, t.output()[-3000:]
    assert "Traceback" not in t.output()
    steps, transitions = counts(run / "model.zip")
    assert steps == interrupted_at(t) and transitions == steps


def test_ctrl_c_to_the_process_group_spares_the_subprocess_workers(tmp_path, trainers):
    # A terminal's Ctrl-C (and a supervisor's SIGTERM) reaches every process of the group: the
    # two subprocess env workers of a PPO run must outlive it, or the trainer's next step fails.
    ppo = ["--algo", "ppo", "--hyperparams", "n_steps=64", "--hyperparams", "batch_size=64", *SMALL]
    args = [*ppo, "--total-timesteps", "100000", "--run-dir", "runs", "--run-name", "r", "--eval-freq", "0"]
    run = tmp_path / "runs" / "r"
    t = trainers([*args, "--checkpoint-freq", "128"], tmp_path, new_group=True)
    wait_for_a_new_checkpoint(t, run)
    os.killpg(t.proc.pid, signal.SIGTERM)
    time.sleep(0.05)
    os.killpg(t.proc.pid, signal.SIGINT)
    assert t.finish() == 143, t.output()[-3000:]
    at = interrupted_at(t)
    t = trainers(["--resume", "runs/r", "--no-progress", "--total-timesteps", str(at + 128)], tmp_path)
    assert t.finish() == 0, t.output()[-3000:]
    assert t.resumed()[1] == at


# ------------------------------------------------------------------------------ kill -9
def test_kill_9_during_a_save_leaves_a_run_that_resumes_from_its_last_complete_save(tmp_path, trainers):
    # SIGKILL cannot be caught: at whatever point of a save it lands (the final save after a
    # SIGINT, or a checkpoint), the next --resume must start from a complete save no older than
    # the last checkpoint seen complete, and that save must hold as many transitions as timesteps.
    run = tmp_path / "runs" / "r"
    plan = [("final", 0.0), ("checkpoint", 0.9), ("final", 0.1), ("final", 0.25)]
    known, saves = 0, {}
    for i, (during, delay) in enumerate(plan):
        args = sac_run("r", "--eval-freq", "0", "--checkpoint-freq", "100") if i == 0 else ["--resume", "runs/r"]
        t = trainers([*args, "--no-progress"], tmp_path)
        if i:
            t.wait_for_output("Resuming")
            save, steps = t.resumed()
            assert steps >= known and saves.get(save) == (steps, steps), (saves, t.output()[-3000:])
        known = wait_for_a_new_checkpoint(t, run)
        if during == "final":
            t.proc.send_signal(signal.SIGINT)  # the stop's save starts within a rollout (8 steps)
        time.sleep(delay)
        t.proc.kill()
        t.proc.wait()
        saves = snapshot(run)
    t = trainers(["--resume", "runs/r", "--no-progress", "--total-timesteps", str(known + 200)], tmp_path)
    assert t.finish() == 0, t.output()[-3000:]
    save, steps = t.resumed()
    assert steps >= known and saves.get(save) == (steps, steps)
    assert counts(run / "model.zip")[0] >= known + 200


# ------------------------------------------------------------------------------ Ctrl-C in an evaluation
def test_ctrl_c_during_an_evaluation_keeps_timesteps_and_transitions_equal(tmp_path, trainers):
    # SB3 counts a step and runs the callbacks (the evaluation among them) before it stores the
    # step's transition: an interrupt raised inside the evaluation saved one transition too few.
    # Evaluations (10 episodes of 50 steps every 24 steps) take most of the time, so a SIGINT lands in one.
    abandoned = 0
    for i, delay in enumerate((0.7, 1.3, 0.4, 1.0, 1.6)):
        if i >= 2 and abandoned:
            break
        run = tmp_path / "runs" / f"r{i}"
        args = sac_run(f"r{i}", "--eval-freq", "24", "--eval-episodes", "10", "--checkpoint-freq", "0")
        t = trainers(args, tmp_path)
        t.wait_for_output("Eval num_timesteps")
        time.sleep(delay)
        t.proc.send_signal(signal.SIGINT)
        assert t.finish() == 130, t.output()[-3000:]
        abandoned += "abandoned" in t.output()
        steps, transitions = counts(run / "model.zip")
        assert transitions == steps == interrupted_at(t), (i, steps, transitions)
        log = (run / "eval" / "log.csv").read_text().splitlines()
        with zipfile.ZipFile(run / "eval" / "evaluations.npz") as z:  # an npz is a zip: readable, complete
            assert z.testzip() is None
        assert len(log) - 1 == len(np.load(run / "eval" / "evaluations.npz")["timesteps"])
    assert abandoned, "no SIGINT landed during an evaluation"
