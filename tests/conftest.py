"""Test-wide setup: headless rendering unless the caller chose a backend."""

import os

# MuJoCo picks its OpenGL backend when the renderer is first created; without a display, GLFW
# fails, so default to EGL (Mesa) as the README and .ci/run do.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
