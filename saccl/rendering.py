"""Offscreen frames of a world through ``mujoco.Renderer`` (EGL on servers, Mesa llvmpipe on CPUs).

The top-down and chase cameras are defined in the MJCF (``arena.xml``, ``robot.xml``). Obstacles live
in geom group 3, which MuJoCo hides by default, so the scene options switch it on.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from saccl.world import GROUP_OBSTACLES, ROBOT_PREFIX

EGL_HELP = (
    "offscreen rendering needs an OpenGL context. On Debian/Ubuntu install the Mesa EGL packages "
    "('apt-get install libegl1 libopengl0 libgl1-mesa-dri', as scripts/setup.sh does) and set MUJOCO_GL=egl "
    "before importing mujoco"
)


class RenderError(RuntimeError):
    pass


class WorldRenderer:
    """Renders the named cameras of a world model to RGB arrays (uint8, H x W x 3)."""

    def __init__(self, model: mujoco.MjModel, height: int = 480, width: int = 480) -> None:
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # mujoco raises plain Exceptions from the GL layer
            backend = os.environ.get("MUJOCO_GL", "<unset>")
            raise RenderError(f"cannot create a MuJoCo renderer (MUJOCO_GL={backend}): {exc}. {EGL_HELP}") from exc
        self.model = model
        self.option = mujoco.MjvOption()
        self.option.geomgroup[GROUP_OBSTACLES] = 1
        self.topdown_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "topdown")
        self.chase_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, ROBOT_PREFIX + "chase")

    def render(self, data: mujoco.MjData, camera: int | str) -> np.ndarray:
        self._renderer.update_scene(data, camera=camera, scene_option=self.option)
        return self._renderer.render()

    def render_topdown(self, data: mujoco.MjData) -> np.ndarray:
        return self.render(data, self.topdown_id)

    def render_chase(self, data: mujoco.MjData) -> np.ndarray:
        return self.render(data, self.chase_id)

    def project(self, data: mujoco.MjData, point_m, camera: int | None = None) -> tuple[int, int]:
        """Pixel (row, col) of a world point in a fixed camera's frame (for tests and overlays)."""
        cam = self.topdown_id if camera is None else camera
        h, w = self._renderer.height, self._renderer.width
        pos = data.cam_xpos[cam]
        rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
        p = rot.T @ (np.asarray(point_m, dtype=float) - pos)
        fovy = np.deg2rad(self.model.cam_fovy[cam])
        f = (h / 2) / np.tan(fovy / 2)
        col = w / 2 + f * p[0] / -p[2]
        row = h / 2 - f * p[1] / -p[2]
        return int(round(row)), int(round(col))

    def close(self) -> None:
        self._renderer.close()


def make_renderer(model: mujoco.MjModel, height: int = 480, width: int = 480) -> WorldRenderer:
    return WorldRenderer(model, height=height, width=width)
