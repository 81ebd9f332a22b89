"""Tests of the paper reproduction (dualarm_env.paper) in quick mode."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dualarm_env.trajectory import read_trajectory_file

from dualarm_env import paper

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
N_QUICK = paper.SIM_STEPS_QUICK + 1  # samples of step 3 in quick mode (t = 0 .. 1 s)

PNGS = [
    "step1_fk_pose.png",
    "fig5_joint_angles.png",
    "fig6_joint_velocities.png",
    "fig7_joint_accelerations.png",
    "fig9_ee_displacement.png",
    "fig10_ee_velocity.png",
    "fig11_ee_acceleration.png",
    "fig_carry_displacement.png",
    "fig_carry_velocity.png",
    "fig_carry_acceleration.png",
    "fig_carry_grasp.png",
]
XYZ = [f"{c}[m]" for c in "xyz"] + [f"v{c}[m/s]" for c in "xyz"] + [f"a{c}[m/s^2]" for c in "xyz"]
Q = [f"q{j}[rad]" for j in range(1, 7)]
QD = [f"qd{j}[rad/s]" for j in range(1, 7)]
QDD = [f"qdd{j}[rad/s^2]" for j in range(1, 7)]
CSVS = {  # name: (columns, rows)
    "step1_fk.csv": (["row", "col", "computed", "paper", "abs_diff"], 16),
    "step2_trajectory.csv": (["time[s]"] + Q + QD + QDD, 26),
    "step3_prescribed.csv": (["time[s]"] + Q + QD + QDD + XYZ + [f"dh_{c}" for c in XYZ], N_QUICK),
    "step3_servo.csv": (["time[s]"] + Q + [f"e{j}[rad]" for j in range(1, 7)] + XYZ + ["ee_pos_error[m]"], N_QUICK),
}
STEP_NAMES = ["step1_fk", "step2_trajectory", "step3_multibody", "step4_carry"]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return out, paper.run(out, quick=True)


def read_csv(path):
    with open(path, newline="") as f:
        header = next(csv.reader(f))
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_all_checks_passed(result):
    _, s = result
    assert s["passed"] is True
    assert s["quick"] is True
    assert s["steps"][: len(STEP_NAMES)] == STEP_NAMES
    for name in s["steps"]:
        step = s[name]
        assert step["passed"] is True, name
        assert step["checks"], name
        for cname, c in step["checks"].items():
            assert c["passed"] is True, (name, cname, c)
            if c["comparison"] == "==":
                assert c["value"] == c["threshold"], (name, cname, c)
            else:
                assert c["value"] < c["threshold"], (name, cname, c)


def test_numbers_below_thresholds(result):
    _, s = result
    fk = s["step1_fk"]
    assert fk["max_abs_diff"] < 1e-4
    np.testing.assert_allclose(fk["T06_computed"], paper.T06_PAPER, atol=1e-4)
    c = s["step3_multibody"]["checks"]
    assert c["ee_pos_error"]["value"] < 1e-12
    assert c["ee_vel_error"]["value"] < 1e-9
    assert c["ee_acc_error"]["value"] < 1e-9
    assert c["servo_joint_error"]["value"] < 1e-3
    assert c["servo_ee_pos_error"]["value"] < 1e-3
    assert c["mujoco_warnings"]["value"] == 0
    assert s["step3_multibody"]["n_steps"] == paper.SIM_STEPS_QUICK
    assert s["step3_multibody"]["duration_s"] == pytest.approx(1.0)


def test_carry_step_holds_the_grasp_and_reaches_the_goal(result):
    out, s = result
    c = s["step4_carry"]["checks"]
    assert c["carry_grasp_breaks"]["value"] == 0
    # the hands hold the bar rigidly: measured 4.1e-5 m and 0.072 deg here (quick, 2 s), 3.0e-5 m
    # and 0.071 deg in the full 5 s run; the bounds leave a factor of about 2.5, not paper.py's
    # looser TOLERANCES (2e-3 m, 1 deg), which a grasp slipping by a millimetre would still pass
    assert c["carry_grasp_error_pos"]["value"] < 1e-4
    assert c["carry_grasp_error_rot"]["value"] < 0.2
    assert c["carry_final_pos_error"]["value"] < 0.01
    header, data = read_csv(out / "step4_carry.csv")
    assert header[0] == "time[s]" and "twist_residual[m/s]" in header
    assert data.shape == (101, len(header))  # 2 s at 50 Hz in quick mode, plus t = 0
    assert np.all(np.isfinite(data))


def test_summary_files(result):
    out, s = result
    assert json.loads((out / "summary.json").read_text()) == s
    md = (out / "summary.md").read_text()
    assert "PASSED" in md and "fk_max_abs_diff" in md


@pytest.mark.parametrize("name", PNGS)
def test_png(result, name):
    out, _ = result
    data = (out / name).read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_MAGIC)


@pytest.mark.parametrize("name", sorted(CSVS))
def test_csv(result, name):
    out, _ = result
    columns, rows = CSVS[name]
    header, data = read_csv(out / name)
    assert header == columns
    assert data.shape == (rows, len(columns))
    assert np.all(np.isfinite(data))


def test_csv_contents(result):
    out, _ = result
    _, fk = read_csv(out / "step1_fk.csv")
    np.testing.assert_array_equal(fk[:, 3].reshape(4, 4), paper.T06_PAPER)
    _, traj = read_csv(out / "step2_trajectory.csv")
    np.testing.assert_allclose(traj[:, 0], np.arange(26) * 0.2, atol=1e-12)
    np.testing.assert_allclose(traj[-1, 1:7], paper.Q_PAPER, atol=1e-12)
    _, pre = read_csv(out / "step3_prescribed.csv")
    np.testing.assert_allclose(pre[:, 0], np.arange(N_QUICK) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(pre[:, 19:28], pre[:, 28:37], atol=1e-12)  # MuJoCo == D-H


def test_guanjie_files(result):
    out, _ = result
    _, traj = read_csv(out / "step2_trajectory.csv")
    for j in range(6):
        path = out / "trajectory" / f"guanjie{j + 1}.txt"
        assert path.stat().st_size > 0
        t, q = read_trajectory_file(path)
        assert q.shape == (26, 1)
        np.testing.assert_array_equal(t, paper.TRAJ_TIMES)
        np.testing.assert_allclose(q[:, 0], traj[:, 1 + j], rtol=0, atol=1e-15)


def test_jacobian_dot_matches_finite_difference():
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-1, 1, (20, 6)), rng.uniform(-1, 1, (20, 6))
    arm = paper.K.LEFT_ARM
    h = 1e-6
    fd = (paper.K.jacobian_world(arm, q + h * qd) - paper.K.jacobian_world(arm, q - h * qd)) / (2 * h)
    np.testing.assert_allclose(paper.dh_jacobian_dot(arm, q, qd), fd, atol=1e-8)


def test_command_line_quick(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    out = tmp_path / "cli"
    proc = subprocess.run(
        [sys.executable, "-m", "dualarm_env.paper", "--out", str(out), "--quick"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASSED" in proc.stdout
    assert json.loads((out / "summary.json").read_text())["passed"] is True


def test_failed_check_gives_nonzero_exit(tmp_path, monkeypatch):
    monkeypatch.setattr(paper, "STEPS", [paper.step1_fk])
    monkeypatch.setitem(paper.TOLERANCES, "fk_max_abs_diff", 1e-6)  # the paper's 4 decimals cannot meet this
    assert paper.main(["--out", str(tmp_path)]) == 1
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["passed"] is False and s["step1_fk"]["checks"]["fk_max_abs_diff"]["passed"] is False
    assert "FAILED" in (tmp_path / "summary.md").read_text()
