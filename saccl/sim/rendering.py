"""Offscreen frames of a world through ``mujoco.Renderer`` (EGL on servers, Mesa llvmpipe on CPUs).

The top-down and chase cameras are defined in the MJCF (``arena.xml``, ``robot.xml``). Obstacles live
in geom group 3, which MuJoCo hides by default, so the scene options switch it on.

Frames are RGB ``uint8`` arrays of shape (height, width, 3). A path (the robot's trail) can be drawn into
any frame as thin capsules added to the scene, so it shows in every camera and needs no 2D drawing code.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import mujoco
import numpy as np

from saccl.config import UserError
from saccl.sim.world import GROUP_OBSTACLES, ROBOT_PREFIX

EGL_HELP = (
    "offscreen rendering needs an OpenGL context. On Debian/Ubuntu install the Mesa EGL packages "
    "('apt-get install libegl1 libopengl0 libgl1-mesa-dri', as scripts/setup.sh does) and set MUJOCO_GL=egl "
    "before importing mujoco"
)

TRAIL_RGBA = (0.1, 0.35, 1.0, 1.0)  # the robot's blue, fully saturated so it reads against the grey floor
TRAIL_RADIUS_M = 0.05  # about 2 px wide in a 480 px top-down frame of a 20 m arena
_TRAIL_Z_M = 0.02  # just above the floor, below the robot


class RenderError(RuntimeError, UserError):
    """No OpenGL context could be made (EGL/OSMesa missing or misconfigured); the message names the fix."""


class WorldRenderer:
    """Renders the named cameras of a world model to RGB arrays (uint8, H x W x 3).

    Raises ``RenderError`` when no GL context can be created, and ``ValueError`` when the frame is larger
    than the model's offscreen buffer (``<visual><global offwidth/offheight>``, 640 x 640 in ``arena.xml``).
    """

    def __init__(self, model: mujoco.MjModel, height: int = 480, width: int = 480) -> None:
        buf_w, buf_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if not (0 < width <= buf_w and 0 < height <= buf_h):
            # Checked here so that a size mistake is not reported as a missing GL library below.
            raise ValueError(
                f"frame size {height}x{width} (height x width) px must be positive and fit the model's offscreen "
                f"buffer {buf_h}x{buf_w}; raise <visual><global offwidth/offheight> in the MJCF for larger frames"
            )
        from saccl.safeio import pop_invalid_gl_backend

        problem = pop_invalid_gl_backend()  # a bad MUJOCO_GL removed at import: say so, not "no GL library"
        if problem:
            raise RenderError(f"cannot create a MuJoCo renderer: {problem}")
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except (
            Exception
        ) as exc:  # mujoco raises plain Exceptions (ImportError, RuntimeError) from the GL layer
            backend = os.environ.get("MUJOCO_GL", "<unset>")
            reason = str(exc).strip().rstrip(".") or type(exc).__name__
            msg = f"cannot create a MuJoCo renderer (MUJOCO_GL={backend}): {reason}. {EGL_HELP}"
            raise RenderError(msg) from exc
        self.model = model
        self.height, self.width = int(height), int(width)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[GROUP_OBSTACLES] = 1
        self.topdown_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "topdown")
        self.chase_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, ROBOT_PREFIX + "chase")
        self._closed = False

    def render(
        self, data: mujoco.MjData, camera: int | str, *, trail_m: Sequence | np.ndarray | None = None
    ) -> np.ndarray:
        """One RGB frame from ``camera``; ``trail_m`` is an optional (n, 2|3) path in m drawn as a line."""
        self._check_open()
        self._renderer.update_scene(data, camera=camera, scene_option=self.option)
        if trail_m is not None:
            self._add_trail(np.asarray(trail_m, dtype=float))
        return self._renderer.render()

    def render_topdown(self, data: mujoco.MjData, *, trail_m=None) -> np.ndarray:
        return self.render(data, self.topdown_id, trail_m=trail_m)

    def render_chase(self, data: mujoco.MjData, *, trail_m=None) -> np.ndarray:
        return self.render(data, self.chase_id, trail_m=trail_m)

    def render_segmentation(self, data: mujoco.MjData, camera: int | str | None = None) -> np.ndarray:
        """Per pixel (object id, ``mjtObj`` type) as int32 (H, W, 2); background is (-1, -1).

        Geoms come out as ``mjOBJ_GEOM`` with their geom id, sites as ``mjOBJ_SITE``.
        """
        self._check_open()
        cam = self.topdown_id if camera is None else camera
        self._renderer.update_scene(data, camera=cam, scene_option=self.option)
        self._renderer.enable_segmentation_rendering()
        try:
            return self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()

    def project(self, data: mujoco.MjData, point_m, camera: int | None = None) -> tuple[int, int]:
        """Pixel (row, col) of a world point in a fixed camera's frame (for tests and overlays)."""
        cam = self.topdown_id if camera is None else camera
        h, w = self.height, self.width
        pos = data.cam_xpos[cam]
        rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
        p = rot.T @ (np.asarray(point_m, dtype=float) - pos)
        fovy = np.deg2rad(self.model.cam_fovy[cam])
        f = (h / 2) / np.tan(fovy / 2)
        col = w / 2 + f * p[0] / -p[2]
        row = h / 2 - f * p[1] / -p[2]
        return int(round(row)), int(round(col))

    def close(self) -> None:
        if not self._closed:
            self._renderer.close()
            self._closed = True

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this WorldRenderer was closed; make a new one with make_renderer()")

    def _add_trail(self, points: np.ndarray) -> None:
        if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] not in (2, 3):
            return
        scene = self._renderer.scene
        room = scene.maxgeom - scene.ngeom
        if points.shape[0] - 1 > room:
            # Keep the newest part of a very long path rather than fail.
            points = points[-(room + 1) :]
        pts = np.zeros((len(points), 3))
        pts[:, : points.shape[1]] = points
        if points.shape[1] == 2:
            pts[:, 2] = _TRAIL_Z_M
        rgba = np.array(TRAIL_RGBA, dtype=np.float32)
        eye = np.eye(3).reshape(-1)
        zero = np.zeros(3)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if np.allclose(a, b):
                continue  # a zero-length connector has no direction
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, zero, zero, eye, rgba)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, TRAIL_RADIUS_M, a, b)
            scene.ngeom += 1


def make_renderer(model: mujoco.MjModel, height: int = 480, width: int = 480) -> WorldRenderer:
    return WorldRenderer(model, height=height, width=width)


def check_rendering() -> None:
    """Make and close one small renderer: ``RenderError`` now, before a run or an evaluation writes anything,
    rather than when the first frame is due."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='1' type='sphere'/></worldbody></mujoco>"
    )
    make_renderer(model, 8, 8).close()
