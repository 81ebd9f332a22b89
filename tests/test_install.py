"""The package works outside the repository after a regular (non-editable) install.

Builds a wheel of this checkout, installs it into a fresh virtual environment (its dependencies
come from the running interpreter's site-packages, a venv's or the machine's, through a ``.pth``
file, so nothing is downloaded), and from a temporary folder outside the repository runs what a new user would: an
env preset by name, the benchmark with a shipped policy by name, a short training run with a
shipped config by name, and every console script's ``--help``.
"""

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = (
    "dualarm-train",
    "dualarm-benchmark",
    "dualarm-paper",
    "dualarm-speed",
    "dualarm-constraint",
    "dualarm-workspace",
    "dualarm-video",
    "dualarm-demos",
)


def _run(cmd, cwd, env, timeout=600):
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def _see_the_running_site_packages(venv_dir: Path) -> None:
    """Make the running interpreter's site-packages (this venv's, or the machine's) importable
    in the new venv, after its own. ``system_site_packages=True`` would give the *base*
    interpreter's instead, which lacks everything when the suite runs inside a venv. The folders
    are plain path entries: their ``.pth`` files (this checkout's editable install) are not run,
    so ``dualarm_env`` comes from the wheel."""
    running = [*site.getsitepackages(), sysconfig.get_paths()["purelib"]]
    if site.ENABLE_USER_SITE:
        running.append(site.getusersitepackages())
    (target,) = (venv_dir / "lib").glob("python*/site-packages")
    folders = [p for p in dict.fromkeys(running) if Path(p).is_dir()]
    (target / "_running_site_packages.pth").write_text("".join(f"{p}\n" for p in folders))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin folder, a working folder outside the repo, the environment to run in)."""
    base = tmp_path_factory.mktemp("install")
    wheels = base / "wheels"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(ROOT)],
        cwd=base,
        env=os.environ.copy(),
    )
    (wheel,) = wheels.glob("dualarm_env-*.whl")
    venv.create(base / "venv", with_pip=True)
    _see_the_running_site_packages(base / "venv")
    bin_dir = base / "venv" / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PATH=f"{bin_dir}{os.pathsep}{env['PATH']}")
    _run([str(bin_dir / "python"), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], cwd=base, env=env)
    work = base / "work"
    work.mkdir()
    return bin_dir, work, env


def test_the_wheel_is_what_gets_imported(installed):
    bin_dir, work, env = installed
    out = _run([str(bin_dir / "python"), "-c", "import dualarm_env; print(dualarm_env.__file__)"], work, env)
    assert out.strip().startswith(str(bin_dir.parent)), out  # the venv's copy, not this checkout


def test_env_preset_by_name_outside_the_repo(installed):
    bin_dir, work, env = installed
    code = (
        "import gymnasium as gym, dualarm_env\n"
        "e = gym.make('DualArmCarry-v0', config='hard')\n"
        "e.reset(seed=0); e.step(e.action_space.sample())\n"
        "print(e.unwrapped.params.task, e.unwrapped.params.object_mass_range)\n"
    )
    assert _run([str(bin_dir / "python"), "-c", code], work, env).split() == ["hard", "(0.2,", "0.8)"]


def test_every_console_script_has_help(installed):
    bin_dir, work, env = installed
    for script in SCRIPTS:
        assert "usage:" in _run([str(bin_dir / script), "--help"], work, env)


def test_benchmark_with_a_shipped_policy_by_name(installed):
    bin_dir, work, env = installed
    _run(
        [
            str(bin_dir / "dualarm-benchmark"),
            "--policies",
            "joint,sac_master_lowpass",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--no-plots",
            "--out",
            "bench",
        ],
        work,
        env,
    )
    summary = (work / "bench" / "summary.csv").read_text()
    assert "sac_master_lowpass" in summary and "joint" in summary
    assert len((work / "bench" / "episodes.csv").read_text().strip().splitlines()) == 1 + 2 * 2


def test_short_training_with_a_shipped_config_by_name(installed):
    bin_dir, work, env = installed
    _run(
        [
            str(bin_dir / "dualarm-train"),
            "--algo",
            "sac",
            "--config",
            "sac_lowpass",
            "--env-config",
            "hard",
            "--total-timesteps",
            "300",
            "--hyperparams",
            "learning_starts=100",
            "--eval-freq",
            "0",
            "--checkpoint-freq",
            "0",
            "--no-progress",
            "--run-dir",
            "runs",
            "--run-name",
            "smoke",
        ],
        work,
        env,
    )
    run = work / "runs" / "smoke"
    assert (run / "model.zip").is_file() and (run / "config.yaml").is_file()
    text = (run / "config.yaml").read_text()
    assert str(work) not in text and str(bin_dir.parent) not in text  # no absolute path of this machine
