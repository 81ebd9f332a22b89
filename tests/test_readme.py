"""README's quickstart is what CI runs, and the pinned stack it installs is the one recorded."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quickstart() -> list[str]:
    block = re.search(r"## Quickstart.*?```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert block, "README has no Quickstart bash block"
    return [ln for ln in block[1].splitlines() if ln.strip() and not ln.startswith("#")]


def test_quickstart_has_two_commands_and_ci_runs_the_second_verbatim():
    commands = quickstart()
    assert len(commands) == 2, commands
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert f"{commands[1]} || exit $?" in ci, f"README's test command is not a line of .ci/run:\n{commands[1]}"
    assert "python -m pytest -q" in commands[1] and "dualarm-benchmark" in commands[0]


def test_ci_runs_inside_a_fresh_venv():
    ci = (ROOT / ".ci" / "run").read_text()
    made, used = ci.find("-m venv"), ci.find('. "$venv_dir/bin/activate"')
    assert 0 <= made < used < ci.find(quickstart()[1]), "a venv is made and activated before the tests"


def test_both_commands_install_the_pinned_stack():
    pins = dict(
        ln.split("==", 1) for ln in (ROOT / "constraints.txt").read_text().splitlines() if "==" in ln and ln[0] != "#"
    )
    for name in ("mujoco", "numba", "numpy", "gymnasium", "stable_baselines3"):
        assert name in pins, f"constraints.txt pins no {name}"
    for command in quickstart():
        assert "-c constraints.txt" in command and "torch==2.13.0" in command, command
    text = (ROOT / "README.md").read_text()
    assert f"MuJoCo {pins['mujoco']}" in text and f"numba {pins['numba']}" in text, "README names the pinned stack"
