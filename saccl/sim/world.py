"""The physical world: robot + walled arena + box obstacles, as one MuJoCo model.

The scene is composed once with ``mujoco.MjSpec`` from the robot and arena assets, with a fixed number of
obstacle *slots*: one mocap body holding one box geom each. Changing obstacles between episodes (the
"unknown" scenario) edits those slots in place: no file is re-read and nothing is recompiled. Unused
slots are made invisible to rays (rgba alpha 0, which ``mj_ray`` skips) and to collisions (contype 0).

Why mocap bodies and not plain world geoms: the world body's collision BVH is built at compile time, so
moving a static world geom later leaves collisions testing its old place. A mocap body carries its own
(one-node) BVH in its local frame, which stays right when the body moves.

This module knows physics and geometry only: nothing of rewards, observations or RL.
Units: m, s, rad; attenuation coefficients in m^-1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np

from saccl import paths

# Geom groups (see docs/architecture.md). Rays for radiation chords test only GROUP_OBSTACLES;
# range sensing tests walls and obstacles.
GROUP_FLOOR = 0
GROUP_WALLS = 1
GROUP_ROBOT = 2
GROUP_OBSTACLES = 3

ROBOT_PREFIX = "robot/"
_PARKED_Z_M = -50.0  # where unused obstacle slots wait, far below the floor


class ObstacleLike(Protocol):
    """What the world needs of an obstacle (``saccl.task.scenario.Obstacle`` satisfies it)."""

    center: tuple[float, float]  # m
    size: tuple[float, float]  # full extents along the box's own x and y, m
    yaw: float  # rad
    mu_per_m: float  # linear attenuation coefficient, m^-1
    height: float  # m
    known: bool


def _group_mask(*groups: int) -> np.ndarray:
    mask = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    for g in groups:
        mask[g] = 1
    return mask


def obstacle_rgba(mu_per_m: float, known: bool) -> tuple[float, float, float, float]:
    """Colour by attenuation: light at 10 m^-1, dark at 20 m^-1 and above; unknown ones are reddish."""
    t = 1.0 if not math.isfinite(mu_per_m) else float(np.clip((mu_per_m - 5.0) / 20.0, 0.0, 1.0))
    shade = 0.75 - 0.55 * t
    if known:
        return (shade, shade * 0.8, shade * 0.55, 0.95)
    return (min(1.0, shade + 0.2), shade * 0.45, shade * 0.45, 0.95)


class World:
    """A compiled scene with named accessors for the robot, the source marker and the obstacle slots.

    Args:
        arena_size_m: (W, H) of the walkable floor, m. The walls stand just outside it.
        obstacle_slots: how many box obstacles the model can hold at once.
        source_slots: how many source markers it can show at once (>= 1).
        wall_height_m, wall_thickness_m: wall geometry, m.
        timestep_s: physics step, s (the arena asset's default is 0.01 s).
    """

    def __init__(
        self,
        arena_size_m: tuple[float, float] = (20.0, 20.0),
        obstacle_slots: int = 4,
        source_slots: int = 1,
        wall_height_m: float = 0.5,
        wall_thickness_m: float = 0.2,
        timestep_s: float | None = None,
    ) -> None:
        width, height = (float(v) for v in arena_size_m)
        if not (width > 0 and height > 0):
            raise ValueError(f"arena_size_m must be positive, got {arena_size_m}")
        if obstacle_slots < 0:
            raise ValueError(f"obstacle_slots must be >= 0, got {obstacle_slots}")
        if source_slots < 1:
            raise ValueError(f"source_slots must be >= 1, got {source_slots}")
        self.arena_size_m = (width, height)
        self.obstacle_slots = int(obstacle_slots)
        self.source_slots = int(source_slots)
        spec = self._compose(width, height, self.obstacle_slots, wall_height_m, wall_thickness_m)
        marker = spec.find_default("marker")
        for i in range(1, self.source_slots):  # "source" itself is in the arena asset
            spec.worldbody.add_site(name=f"source_{i}", default=marker, pos=[0.0, 0.0, _PARKED_Z_M])
        if timestep_s is not None:
            spec.option.timestep = float(timestep_s)
        self.model: mujoco.MjModel = spec.compile()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self._index()
        self.clear_obstacles()
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ building
    @staticmethod
    def _compose(width, height, slots, wall_h, wall_t) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_file(str(paths.arena_xml()))
        floor = spec.geom("floor")
        # A plane's size is half-extent (visual only); it collides everywhere anyway.
        floor.size = [width / 2 + wall_t, height / 2 + wall_t, 0.05]
        floor.pos = [width / 2, height / 2, 0.0]
        floor.material = "floor"
        wb = spec.worldbody
        arena_cls = spec.find_default("wall")
        half_t, half_h = wall_t / 2, wall_h / 2
        walls = {
            "wall_entrance": ([width / 2, -half_t, half_h], [width / 2 + wall_t, half_t, half_h]),
            "wall_back": ([width / 2, height + half_t, half_h], [width / 2 + wall_t, half_t, half_h]),
            "wall_left": ([-half_t, height / 2, half_h], [half_t, height / 2, half_h]),
            "wall_right": ([width + half_t, height / 2, half_h], [half_t, height / 2, half_h]),
        }
        for name, (pos, size) in walls.items():
            wb.add_geom(name=name, default=arena_cls, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, size=size)
        obstacle_cls = spec.find_default("obstacle")
        for i in range(slots):
            body = wb.add_body(name=f"obstacle_{i}", mocap=True, pos=[0.0, 0.0, _PARKED_Z_M])
            body.add_geom(
                name=f"obstacle_{i}",
                default=obstacle_cls,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.5, 0.5, 0.5],
            )
        # Top-down camera: high enough that the whole arena fits the vertical field of view.
        cam = spec.camera("topdown")
        fovy = math.radians(cam.fovy)
        half_extent = max(width, height) / 2 + wall_t + 0.3
        cam.pos = [width / 2, height / 2, half_extent / math.tan(fovy / 2)]
        robot = mujoco.MjSpec.from_file(str(paths.robot_xml()))
        spec.attach(robot, frame=wb.add_frame(name="robot_mount"), prefix=ROBOT_PREFIX)
        return spec

    def _index(self) -> None:
        m = self.model
        name = mujoco.mj_name2id
        self.robot_body_id = name(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + "base")
        root = name(m, mujoco.mjtObj.mjOBJ_JOINT, ROBOT_PREFIX + "robot_root")
        self._qpos_adr = int(m.jnt_qposadr[root])
        self._qvel_adr = int(m.jnt_dofadr[root])
        self.detector_site_id = name(m, mujoco.mjtObj.mjOBJ_SITE, ROBOT_PREFIX + "detector")
        self.lidar_site_id = name(m, mujoco.mjtObj.mjOBJ_SITE, ROBOT_PREFIX + "lidar")
        self.source_site_id = name(m, mujoco.mjtObj.mjOBJ_SITE, "source")
        self._marker_z_m = float(m.site_pos[self.source_site_id][2])
        self.source_site_ids = [self.source_site_id] + [
            name(m, mujoco.mjtObj.mjOBJ_SITE, f"source_{i}") for i in range(1, self.source_slots)
        ]
        self.left_actuator_id = name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, ROBOT_PREFIX + "left_wheel")
        self.right_actuator_id = name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, ROBOT_PREFIX + "right_wheel")
        self.obstacle_geom_ids = np.array(
            [name(m, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}") for i in range(self.obstacle_slots)],
            dtype=np.int64,
        )
        left = name(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + "left_wheel")
        right = name(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + "right_wheel")
        left_geom = name(m, mujoco.mjtObj.mjOBJ_GEOM, ROBOT_PREFIX + "left_wheel")
        self.wheel_radius_m = float(m.geom_size[left_geom][0])
        self.track_width_m = float(abs(m.body_pos[left][1] - m.body_pos[right][1]))
        self.spawn_height_m = float(self.wheel_radius_m)  # the root body sits on the axle
        self.is_robot_geom = m.geom_group == GROUP_ROBOT
        self.is_barrier_geom = (m.geom_group == GROUP_WALLS) | (m.geom_group == GROUP_OBSTACLES)
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") != 0:
            raise RuntimeError("the arena's floor must be geom 0 (robot_touches_barrier relies on it)")
        self.obstacle_body_ids = m.geom_bodyid[self.obstacle_geom_ids].copy()
        self._obstacle_mocap_ids = m.body_mocapid[self.obstacle_body_ids].copy()
        self._obstacle_bvh_ids = m.body_bvhadr[self.obstacle_body_ids].copy()
        self.geom_mu_per_m = np.zeros(m.ngeom)  # attenuation per geom id, m^-1; 0 = transparent
        self.active_obstacles: tuple[ObstacleLike, ...] = ()
        self._range_groups = _group_mask(GROUP_WALLS, GROUP_OBSTACLES)
        self._ray_geomid = np.zeros(1, dtype=np.int32)

    # ------------------------------------------------------------------ obstacles and source
    def clear_obstacles(self) -> None:
        self.set_obstacles(())

    def set_obstacles(self, obstacles: Sequence[ObstacleLike]) -> None:
        """Place ``obstacles`` in the slots (in place, no recompile) and park the rest."""
        if len(obstacles) > self.obstacle_slots:
            raise ValueError(
                f"{len(obstacles)} obstacles given but the world has {self.obstacle_slots} slots; "
                "build the World with more obstacle_slots"
            )
        m = self.model
        self.geom_mu_per_m[:] = 0.0
        for slot, gid in enumerate(self.obstacle_geom_ids):
            if slot < len(obstacles):
                ob = obstacles[slot]
                hx, hy, hz = ob.size[0] / 2, ob.size[1] / 2, ob.height / 2
                pos = (ob.center[0], ob.center[1], hz)
                quat = (math.cos(ob.yaw / 2), 0.0, 0.0, math.sin(ob.yaw / 2))
                m.geom_size[gid] = (hx, hy, hz)
                m.geom_rgba[gid] = obstacle_rgba(ob.mu_per_m, ob.known)
                m.geom_contype[gid] = 1
                m.geom_conaffinity[gid] = 1
                self.geom_mu_per_m[gid] = ob.mu_per_m
            else:
                hx = hy = hz = 0.5
                pos, quat = (0.0, 0.0, _PARKED_Z_M), (1.0, 0.0, 0.0, 0.0)
                m.geom_size[gid] = (hx, hy, hz)
                m.geom_rgba[gid] = (0.0, 0.0, 0.0, 0.0)  # alpha 0: skipped by mj_ray and invisible
                m.geom_contype[gid] = 0
                m.geom_conaffinity[gid] = 0
            # The body defaults (used by mj_resetData) and the live mocap pose both move.
            body, mocap = self.obstacle_body_ids[slot], self._obstacle_mocap_ids[slot]
            m.body_pos[body], m.body_quat[body] = pos, quat
            self.data.mocap_pos[mocap], self.data.mocap_quat[mocap] = pos, quat
            # Derived bounds used by collision broad/mid-phase and ray culling must follow the new size.
            m.geom_rbound[gid] = math.sqrt(hx * hx + hy * hy + hz * hz)
            m.geom_aabb[gid] = (0.0, 0.0, 0.0, hx, hy, hz)
            m.bvh_aabb[self._obstacle_bvh_ids[slot]] = (0.0, 0.0, 0.0, hx, hy, hz)
        self.active_obstacles = tuple(obstacles)
        mujoco.mj_kinematics(m, self.data)

    def set_source_markers(self, xys_m: Sequence[Sequence[float]]) -> None:
        """Put a visual source marker (a site: invisible to rays and collisions) at each (x, y), m; the
        unused ones wait below the floor."""
        if len(xys_m) > self.source_slots:
            raise ValueError(f"{len(xys_m)} sources, but the world has {self.source_slots} marker slots")
        for i, site in enumerate(self.source_site_ids):
            if i < len(xys_m):
                self.model.site_pos[site] = (xys_m[i][0], xys_m[i][1], self._marker_z_m)
            else:
                self.model.site_pos[site] = (0.0, 0.0, _PARKED_Z_M)
        mujoco.mj_kinematics(self.model, self.data)

    # ------------------------------------------------------------------ robot state
    def set_robot_pose(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Put the robot at rest at (x, y) with heading yaw, on the floor."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        q = self._qpos_adr
        d.qpos[q : q + 3] = (x_m, y_m, self.spawn_height_m)
        d.qpos[q + 3 : q + 7] = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
        mujoco.mj_forward(self.model, d)

    def robot_pose(self) -> tuple[float, float, float]:
        """(x m, y m, yaw rad) of the robot base, read from the free joint (always current)."""
        q = self._qpos_adr
        qp = self.data.qpos
        w, x, y, z = qp[q + 3], qp[q + 4], qp[q + 5], qp[q + 6]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return float(qp[q]), float(qp[q + 1]), yaw

    def robot_velocity(self) -> tuple[float, float]:
        """Planar linear velocity (vx, vy) of the base in the world frame, m/s."""
        v = self.data.qvel
        return float(v[self._qvel_adr]), float(v[self._qvel_adr + 1])

    def robot_tilt_rad(self) -> float:
        """Angle between the base's z axis and the world's z axis, rad (0 = upright)."""
        q = self._qpos_adr
        _, x, y, _ = self.data.qpos[q + 3 : q + 7]
        return math.acos(float(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))

    def detector_position(self) -> np.ndarray:
        """Detector site position in the world, m. Call after ``sync()`` if physics stepped."""
        return self.data.site_xpos[self.detector_site_id].copy()

    def sync(self) -> None:
        """Recompute poses after ``mj_step`` (whose site/geom poses are one step stale)."""
        mujoco.mj_kinematics(self.model, self.data)

    def set_wheel_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        ctrl = self.data.ctrl
        ctrl[self.left_actuator_id] = left_rad_s
        ctrl[self.right_actuator_id] = right_rad_s

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep)

    def robot_touches_barrier(self) -> bool:
        """Whether any robot geom is in contact with a wall or obstacle right now.

        Static geoms (floor, walls, mocap obstacles) never collide with each other and the robot's own
        parts are parent/child-filtered, so every contact is robot-floor or robot-barrier: a contact
        touches a barrier exactly when neither side is the floor (geom 0). Counting is ~5x cheaper than
        a per-contact check, which matters at 20 checks per step.
        """
        n = self.data.ncon
        if n == 0:
            return False
        c = self.data.contact
        return int(np.count_nonzero(c.geom1[:n])) + int(np.count_nonzero(c.geom2[:n])) > n

    # ------------------------------------------------------------------ sensing geometry
    def ray_distance(self, origin_m: np.ndarray, direction: np.ndarray, max_range_m: float) -> float:
        """Distance (m) along a unit ``direction`` to the first wall/obstacle, capped at ``max_range_m``."""
        dist = mujoco.mj_ray(
            self.model, self.data, origin_m, direction, self._range_groups, 1, -1, self._ray_geomid
        )
        return max_range_m if dist < 0 or dist > max_range_m else float(dist)

    def ranges(self, directions_world: np.ndarray, max_range_m: float) -> np.ndarray:
        """Range readings (m) from the lidar site along each unit direction (n, 3), capped at max range."""
        origin = self.data.site_xpos[self.lidar_site_id]
        n = len(directions_world)
        dist = np.empty(n)
        geomid = np.empty(n, dtype=np.int32)
        mujoco.mj_multiRay(
            self.model,
            self.data,
            origin,
            directions_world.reshape(-1),
            self._range_groups,
            1,
            -1,
            geomid,
            dist,
            None,
            n,
            max_range_m,
        )
        dist[(dist < 0) | (dist > max_range_m)] = max_range_m
        return dist
