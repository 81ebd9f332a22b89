"""Camera images in the observation, for learning from pixels.

``CameraObservation(gym.make("DualArmCarry-v0"), cameras=("front", "overview"), width=84,
height=84)`` turns the flat state observation into a ``Dict``::

    {"state": the env's observation (float32, its Box),
     "front": (height, width, 3) uint8 RGB image, "overview": ...}

Each image is rendered offscreen with MuJoCo's ``Renderer`` from the simulator's current state,
after ``reset`` and after every ``step`` (headless with ``MUJOCO_GL=egl``). With one camera,
Gymnasium's own ``AddRenderObservation(gym.make("DualArmCarry-v0", render_mode="rgb_array",
width=84, height=84, camera_name="front"), render_only=False)`` gives the same images (a test
holds the two equal) under the keys ``state`` and ``pixels``. Frame rates are in
``dualarm-speed``'s table (``results/speed.md``).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import mujoco
import numpy as np

from dualarm_env.exceptions import InvalidInput

__all__ = ["CameraObservation", "CameraRenderer"]


class CameraRenderer:
    """RGB images of named cameras of ``model`` at ``data``'s current state, offscreen.

    ``CameraRenderer(model, ("front",), 84, 84).render(data)`` -> ``{"front": (84, 84, 3) uint8}``.
    Bad names or sizes raise :class:`~dualarm_env.exceptions.InvalidInput`.
    """

    def __init__(self, model, cameras: Sequence[str], width: int, height: int):
        names = [model.camera(i).name for i in range(model.ncam)]
        cameras = tuple(cameras)
        if not cameras or len(set(cameras)) != len(cameras) or any(c not in names for c in cameras):
            raise InvalidInput(f"cameras={cameras!r}: expected one or more distinct names of {names}")
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not 16 <= value <= 1024:
                raise InvalidInput(f"{name}={value!r}: expected an integer from 16 to 1024 [pixels]")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise InvalidInput(
                f"{width}x{height} is larger than the scene's offscreen buffer "
                f"({model.vis.global_.offwidth}x{model.vis.global_.offheight})"
            )
        self.cameras = cameras
        self.shape = (int(height), int(width), 3)
        self._model = model
        # Our own GL context, current only while rendering: a context left current would receive
        # the deletes of another renderer's MjrContext when the garbage collector frees it (e.g.
        # Gymnasium's viewer after env.close()), and then render black.
        self._gl = mujoco.GLContext(int(width), int(height))
        with self._gl.as_current():
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, int(width), int(height))
        self._ids = {name: model.camera(name).id for name in cameras}

    def render(self, data) -> dict[str, np.ndarray]:
        out = {}
        with self._gl.as_current():
            for name in self.cameras:
                self._camera.fixedcamid = self._ids[name]
                mujoco.mjv_updateScene(
                    self._model,
                    data,
                    self._option,
                    self._perturb,
                    self._camera,
                    mujoco.mjtCatBit.mjCAT_ALL.value,
                    self._scene,
                )
                mujoco.mjr_render(self._rect, self._scene, self._con)
                image = np.empty(self.shape, np.uint8)
                mujoco.mjr_readPixels(image, None, self._rect, self._con)
                out[name] = np.flipud(image).copy()  # OpenGL's rows run bottom-up
        return out

    def close(self) -> None:
        if self._gl is not None:
            with self._gl.as_current():
                self._con.free()
            self._gl.free()
            self._gl = None


class CameraObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The state observation plus one RGB image per camera (see the module docstring).

    Args:
        env: a ``DualArmCarry-v0`` env (any wrapper of it).
        cameras: camera names of the scene (``front``, ``overview``), at least one, no repeats.
        width, height: image size [pixels], 16 to 1024 each.
    """

    def __init__(self, env: gym.Env, cameras: Sequence[str] = ("front",), width: int = 84, height: int = 84):
        gym.utils.RecordConstructorArgs.__init__(self, cameras=tuple(cameras), width=width, height=height)
        gym.ObservationWrapper.__init__(self, env)
        self._cameras = CameraRenderer(env.unwrapped.model, cameras, width, height)  # type: ignore[attr-defined]
        self.cameras = self._cameras.cameras
        image = gym.spaces.Box(0, 255, self._cameras.shape, np.uint8)
        self.observation_space = gym.spaces.Dict({"state": env.observation_space, **dict.fromkeys(self.cameras, image)})

    def observation(self, observation):
        return {"state": observation, **self._cameras.render(self.env.unwrapped.data)}  # type: ignore[attr-defined]

    def close(self):
        self._cameras.close()
        super().close()
