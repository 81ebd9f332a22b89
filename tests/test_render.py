"""Rendering: cameras by name or id, the human viewer (under a virtual display), clear errors."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dualarm_env.env import DualArmCarryEnv

import dualarm_env  # noqa: F401
from dualarm_env.exceptions import InvalidInput

ROOT = Path(__file__).resolve().parents[1]
HUMAN_SCRIPT = """
import numpy as np, gymnasium as gym, mujoco, dualarm_env
env = gym.make("DualArmCarry-v0", render_mode="human", width=320, height=240)
env.reset(seed=0)
for _ in range(3):
    env.step(np.zeros(6))
u = env.unwrapped
viewer = u.mujoco_renderer._viewers["human"]
front = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
print(viewer._hide_menu, int(viewer.cam.type) == int(mujoco.mjtCamera.mjCAMERA_FIXED), viewer.cam.fixedcamid == front)
env.close()
"""


def test_the_scene_has_a_front_and_an_overview_camera_that_see_differently():
    frames = {}
    for cam in ("front", "overview"):
        env = DualArmCarryEnv(render_mode="rgb_array", camera_name=cam, width=96, height=72)
        env.reset(seed=3)
        frames[cam] = env.render().astype(int)
        env.close()
    assert frames["front"].shape == (72, 96, 3)
    assert np.abs(frames["front"] - frames["overview"]).mean() > 5
    by_id = DualArmCarryEnv(render_mode="rgb_array", camera_id=1, width=96, height=72)
    by_id.reset(seed=3)
    np.testing.assert_array_equal(by_id.render(), frames["overview"])  # camera 1 is "overview"


def test_human_mode_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InvalidInput, match="needs a display.*xvfb-run"):
        DualArmCarryEnv(render_mode="human")


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run not installed (.ci/run installs xvfb)")
def test_human_viewer_opens_on_the_front_camera_without_the_menu():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-c", HUMAN_SCRIPT],
        capture_output=True, text=True, timeout=180, env=env, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split()[-3:] == ["True", "True", "True"], proc.stdout
