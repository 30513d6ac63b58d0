"""The MuJoCo model: naming, physical sanity, obstacle slots edited in place."""

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from saccl.sim.drive import DiffDriveController, DriveConfig
from saccl.sim.world import GROUP_OBSTACLES, World


def box(cx, cy, sx=2.0, sy=2.0, yaw=0.0, mu=10.0, known=True):
    return SimpleNamespace(center=(cx, cy), size=(sx, sy), yaw=yaw, mu_per_m=mu, height=1.0, known=known)


@pytest.fixture(scope="module")
def world():
    return World(obstacle_slots=3)


def test_every_element_is_named(world):
    m = world.model
    kinds = {
        "body": (m.nbody, mujoco.mjtObj.mjOBJ_BODY),
        "joint": (m.njnt, mujoco.mjtObj.mjOBJ_JOINT),
        "geom": (m.ngeom, mujoco.mjtObj.mjOBJ_GEOM),
        "site": (m.nsite, mujoco.mjtObj.mjOBJ_SITE),
        "actuator": (m.nu, mujoco.mjtObj.mjOBJ_ACTUATOR),
        "camera": (m.ncam, mujoco.mjtObj.mjOBJ_CAMERA),
    }
    for kind, (n, obj) in kinds.items():
        start = 1 if kind == "body" else 0  # the world body is unnamed by definition
        for i in range(start, n):
            assert mujoco.mj_id2name(m, obj, i), f"unnamed {kind} {i}"
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert np.all(m.actuator_forcelimited == 1), "wheel torque must be bounded"


def test_noisy_driving_stays_upright_and_warning_free(world):
    """Menagerie-style: step under noisy commands; no MuJoCo warning, no flip, no wheelie."""
    rng = np.random.default_rng(0)
    world.clear_obstacles()
    world.set_robot_pose(10.0, 10.0, 0.3)
    max_tilt = 0.0
    for _ in range(600):  # 6 s of bang-bang-ish wheel commands
        world.set_wheel_speeds(*rng.uniform(-20, 20, size=2))
        world.step(1)
        max_tilt = max(max_tilt, world.robot_tilt_rad())
    assert np.all(world.data.warning.number == 0), world.data.warning.number
    assert max_tilt < math.radians(10), f"robot tilted {math.degrees(max_tilt):.1f} deg"


def test_commanded_wheel_speeds_are_tracked(world):
    world.clear_obstacles()
    world.set_robot_pose(10.0, 10.0, 0.0)
    world.set_wheel_speeds(10.0, 10.0)
    world.step(100)
    vx, vy = world.robot_velocity()
    # 10 rad/s * 0.08 m = 0.8 m/s; sphere wheels slip about 1%.
    assert vx == pytest.approx(10.0 * world.wheel_radius_m, rel=0.03)
    assert abs(vy) < 0.01


def test_obstacle_slots_move_in_place_for_rays_and_collisions(world):
    model_before = world.model
    for ob in (box(5.0, 5.0, yaw=0.3), box(12.0, 14.0, sx=1.0, sy=3.0, yaw=1.0, mu=20.0, known=False)):
        world.set_obstacles([ob])
        assert world.model is model_before  # no recompile
        gid = world.obstacle_geom_ids[0]
        assert world.geom_mu_per_m[gid] == ob.mu_per_m
        assert world.model.geom_group[gid] == GROUP_OBSTACLES
        # Drive straight at the box from 2 m away: it must stop at the surface, not pass through.
        cx, cy = ob.center
        world.set_robot_pose(cx - 3.0, cy, 0.0)
        world.set_wheel_speeds(12.0, 12.0)
        touched = False
        for _ in range(400):
            world.step(1)
            touched |= world.robot_touches_barrier()
        world.sync()
        x, _, _ = world.robot_pose()
        assert touched
        assert x < cx - 0.3, f"robot passed into the box: x={x:.2f}, box centre {cx}"
    world.clear_obstacles()
    assert world.geom_mu_per_m.sum() == 0
    assert np.all(world.model.geom_rgba[world.obstacle_geom_ids, 3] == 0)  # invisible to mj_ray


def test_parked_slots_are_invisible_to_rays(world):
    world.clear_obstacles()
    world.set_robot_pose(10.0, 10.0, 0.0)
    origin = world.data.site_xpos[world.lidar_site_id].copy()
    # Straight down through where parked slots wait (z = -50): only the floor is there, and it is not ranged.
    assert world.ray_distance(origin, np.array([0.0, 0.0, -1.0]), 100.0) == 100.0


def test_rotated_box_range_is_exact(world):
    world.set_obstacles([box(5.0, 5.0, yaw=0.3)])
    world.set_robot_pose(3.0, 5.0, 0.0)
    origin = world.data.site_xpos[world.lidar_site_id].copy()
    d = world.ray_distance(origin, np.array([1.0, 0.0, 0.0]), 5.0)
    assert d == pytest.approx((5.0 - 1.0 / math.cos(0.3)) - 3.0, abs=1e-9)


@pytest.mark.parametrize("target_deg,start_yaw", [(0, 0.0), (90, 0.0), (180, 0.0), (-135, 0.4), (30, -2.0)])
def test_controller_holds_a_commanded_direction(world, target_deg, start_yaw):
    world.clear_obstacles()
    world.set_robot_pose(10.0, 10.0, start_yaw)
    cfg = DriveConfig()
    ctrl = DiffDriveController(cfg, world.wheel_radius_m, world.track_width_m)
    sub = round(1.0 / (cfg.control_hz * world.model.opt.timestep))
    target = math.radians(target_deg)
    start = None
    for period in range(3):
        if period == 1:
            start = world.robot_pose()  # after one period of turning/accelerating
        for _ in range(int(cfg.control_hz)):
            world.set_wheel_speeds(*ctrl.wheel_speeds(world.robot_pose()[2], target, 1.0))
            world.step(sub)
    end = world.robot_pose()
    dx, dy = end[0] - start[0], end[1] - start[1]
    moved = math.degrees(math.atan2(dy, dx))
    assert abs((moved - target_deg + 180) % 360 - 180) < 3.0, f"moved along {moved:.1f} deg"
    assert math.hypot(dx, dy) == pytest.approx(2.0, rel=0.03)  # 2 periods at 1 m/s


def test_barrier_contact_shortcut_agrees_with_the_explicit_geom_check(world):
    """robot_touches_barrier counts non-floor contacts; check it against robot-vs-barrier geom pairs."""
    world.set_obstacles([box(4.0, 10.0), box(10.0, 1.5, yaw=0.5)])
    rng = np.random.default_rng(1)
    seen = {True: 0, False: 0}
    for start in ((2.5, 10.0), (10.0, 0.4), (19.7, 19.7)):
        world.set_robot_pose(*start, rng.uniform(-math.pi, math.pi))
        for _ in range(300):
            world.set_wheel_speeds(*rng.uniform(-5, 20, size=2))
            world.step(1)
            g = world.data.contact.geom[: world.data.ncon]
            r, b = world.is_robot_geom, world.is_barrier_geom
            explicit = bool(np.any((r[g[:, 0]] & b[g[:, 1]]) | (r[g[:, 1]] & b[g[:, 0]])))
            assert world.robot_touches_barrier() == explicit
            seen[explicit] += 1
    assert seen[True] > 20 and seen[False] > 20  # both cases really exercised


def test_robot_radius_constant_holds_the_whole_footprint(world):
    """``saccl.task.scenario.ROBOT_RADIUS_M`` (what start checks use) covers every robot geom at any yaw."""
    from saccl.task.scenario import ROBOT_RADIUS_M

    m, d = world.model, world.data
    world.set_robot_pose(10.0, 10.0, 0.3)
    mujoco.mj_kinematics(m, d)
    root = d.xpos[world.robot_body_id]
    radius = 0.0
    for g in np.flatnonzero(m.geom_group == 2):
        c, rot, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            corners = [
                c + rot @ (np.array([a, b, e]) * size) for a in (-1, 1) for b in (-1, 1) for e in (-1, 1)
            ]
            r = max(math.hypot(*(p - root)[:2]) for p in corners)
        else:  # spheres and the cylinder: centre distance plus radius
            r = math.hypot(*(c - root)[:2]) + size[0]
        radius = max(radius, r)
    assert 0.25 < radius <= ROBOT_RADIUS_M < radius + 0.02
