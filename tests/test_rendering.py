"""Offscreen rendering really renders: frame size, content, the robot and source where the state says,
frames that follow the robot, and a clear error when no GL context can be made."""

import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from saccl.sim.rendering import TRAIL_RGBA, make_renderer
from saccl.sim.world import World
from saccl.task.env import RadSearchEnv
from saccl.task.scenario import Case, Obstacle

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[1]
GEOM, SITE = int(mujoco.mjtObj.mjOBJ_GEOM), int(mujoco.mjtObj.mjOBJ_SITE)
CHASSIS_TOP_Z_M = 0.16  # base origin on the axle (0.08 m) + chassis centre 0.03 + half height 0.05


def make_case(**kw) -> Case:
    d = dict(
        arena=(20.0, 20.0),
        source_xy=(15.0, 14.0),
        intensity_cpm=5520.0,
        background_cpm=20.0,
        start_xy=(4.0, 5.0),
        start_yaw=0.3,
        success_radius_m=0.5,
        max_steps=20,
        dwell_s=1.0,
        obstacles=(Obstacle(center=(10.0, 10.0), size=(2.0, 3.0), yaw=0.4, mu_per_m=10.0),),
    )
    d.update(kw)
    return Case.from_dict(d)


@pytest.fixture(scope="module")
def env():
    e = RadSearchEnv("fixed", render_mode="rgb_array", config={"render_size": (240, 240)})
    e.reset(seed=0, options={"case": make_case()})
    yield e
    e.close()


@pytest.fixture(scope="module")
def renderer(env):
    r = make_renderer(env.world.model, height=240, width=320)  # not square: the projection must handle it
    yield r
    r.close()


def robot_xy(env):
    x, y, _ = env.world.robot_pose()
    return x, y


def test_frame_has_the_expected_size_and_is_not_blank(env, renderer):
    frame = renderer.render_topdown(env.world.data)
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 10
    colours = np.unique(frame.reshape(-1, 3) // 32, axis=0)
    assert len(colours) >= 5  # floor checker, walls, obstacle, robot, source
    assert env.render().shape == (240, 240, 3)  # the env's render() goes through the same renderer


def test_robot_source_and_obstacle_are_where_the_state_says(env, renderer):
    data = env.world.data
    seg = renderer.render_segmentation(data)
    frame = renderer.render_topdown(data)
    w = env.world

    x, y = robot_xy(env)
    r, c = renderer.project(data, (x, y, CHASSIS_TOP_Z_M))
    objid, objtype = seg[r, c]
    assert objtype == GEOM and w.is_robot_geom[objid], "the robot's pixel shows no robot geom"
    patch = frame[r - 3 : r + 4, c - 3 : c + 4].reshape(-1, 3).astype(int)
    assert np.any((patch[:, 2] > patch[:, 0] + 60) & (patch[:, 2] > 120)), (
        "no blue chassis near the robot's pixel"
    )

    sx, sy = env.case.source_xy
    r, c = renderer.project(data, (sx, sy, 0.15))
    assert tuple(seg[r, c]) == (w.source_site_id, SITE)
    red = frame[r, c].astype(int)
    assert red[0] > 180 and red[1] < 80 and red[2] < 80, f"source pixel is not red: {red}"

    ob = env.case.obstacles[0]
    r, c = renderer.project(data, (*ob.center, ob.height))
    objid, objtype = seg[r, c]
    assert objtype == GEOM and objid in w.obstacle_geom_ids

    # Pixels that are robot geoms cluster around the projection, not elsewhere.
    rows, cols = np.nonzero((seg[..., 1] == GEOM) & w.is_robot_geom[np.clip(seg[..., 0], 0, None)])
    pr, pc = renderer.project(data, (x, y, CHASSIS_TOP_Z_M))
    assert np.max(np.hypot(rows - pr, cols - pc)) < 12


def test_frame_follows_the_robot_when_it_moves(env, renderer):
    data = env.world.data
    env.reset(options={"case": make_case()})
    before = renderer.render_topdown(data)
    old = renderer.project(data, (*robot_xy(env), CHASSIS_TOP_Z_M))
    for _ in range(2):
        env.step(np.array([1.0, 0.0]))
    after = renderer.render_topdown(data)
    new = renderer.project(data, (*robot_xy(env), CHASSIS_TOP_Z_M))
    assert math.dist(old, new) > 10  # about 2 m at 12 px/m
    changed = np.any(before != after, axis=2)
    rows, cols = np.nonzero(changed)
    assert len(rows) > 20
    # Only the robot moved: every changed pixel lies near its old or its new place.
    d = np.minimum(np.hypot(rows - old[0], cols - old[1]), np.hypot(rows - new[0], cols - new[1]))
    assert d.max() < 15


def test_chase_camera_looks_at_the_robot(env, renderer):
    data = env.world.data
    frame = renderer.render_chase(data)
    assert frame.shape == (240, 320, 3) and frame.std() > 10
    seg = renderer.render_segmentation(data, camera=renderer.chase_id)
    robot = (seg[..., 1] == GEOM) & env.world.is_robot_geom[np.clip(seg[..., 0], 0, None)]
    rows, cols = np.nonzero(robot)
    assert robot.sum() > 100  # the robot fills a good part of the view
    assert abs(cols.mean() - 160) < 40 and abs(rows.mean() - 120) < 60  # near the centre


def test_trail_is_drawn_along_the_path(env, renderer):
    data = env.world.data
    path = np.array([[2.0, 2.0], [2.0, 17.0], [17.0, 17.0]])
    plain = renderer.render_topdown(data)
    trail = renderer.render_topdown(data, trail_m=path)
    ngeom_scene = renderer._renderer.scene.ngeom
    assert ngeom_scene >= 2
    r, c = renderer.project(data, (2.0, 10.0, 0.02))  # the middle of the first segment
    want = np.array(TRAIL_RGBA[:3]) * 255
    assert np.abs(trail[r, c].astype(float) - want).max() < 90 and np.any(plain[r, c] != trail[r, c])
    # The next frame without a trail has none: the extra geoms live only in that one scene update.
    assert np.array_equal(renderer.render_topdown(data), plain)


def test_frame_larger_than_the_offscreen_buffer_is_a_value_error():
    model = World(obstacle_slots=0).model
    with pytest.raises(ValueError, match="offwidth"):
        make_renderer(model, height=480, width=model.vis.global_.offwidth + 1)


def test_closed_renderer_refuses_to_render():
    w = World(obstacle_slots=0)
    r = make_renderer(w.model, 32, 32)
    r.close()
    r.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        r.render_topdown(w.data)


def test_missing_gl_driver_raises_render_error_naming_the_packages():
    # LIBGL_DRIVERS_PATH pointing nowhere is what a machine without libgl1-mesa-dri (swrast) looks like.
    code = (
        "from saccl.task.env import RadSearchEnv\n"
        "from saccl.sim.rendering import RenderError\n"
        "env = RadSearchEnv('free', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "try:\n"
        "    env.render()\n"
        "except RenderError as e:\n"
        "    print('RENDER_ERROR', e)\n"
    )
    env = dict(os.environ, MUJOCO_GL="egl", LIBGL_DRIVERS_PATH="/nonexistent", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert "RENDER_ERROR" in out.stdout, out.stdout + out.stderr
    for pkg in ("libegl1", "libopengl0", "libgl1-mesa-dri", "MUJOCO_GL=egl"):
        assert pkg in out.stdout


VIDEO = [str(ROOT / "eval/evaluate.py"), "gradient", "free", "--limit", "1", "--out", "out", "--video", "v"]
VIDEO += ["--video-cases", "0"]


def _script(args: list[str], gl: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=gl, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=300
    )


def test_a_bad_mujoco_gl_stops_only_what_renders(tmp_path):
    scripts = ["eval/evaluate.py", "eval/make_testset.py", "train/sac.py"]
    scripts += ["bench/bench_train.py", "bench/bench_update.py", "bench/bench_validation.py"]  # torchrl first
    for script in scripts:
        done = _script([str(ROOT / script), "--help"], "bogus", tmp_path)
        assert done.returncode == 0 and "Traceback" not in done.stderr, (script, done.stderr[-500:])
    done = _script(
        [str(ROOT / "eval/make_testset.py"), "--scenario", "free", "--n", "2", "--out", "x.json"],
        "bogus",
        tmp_path,
    )
    assert done.returncode == 0 and (tmp_path / "x.json").is_file(), done.stderr[-500:]
    done = _script(VIDEO, "bogus", tmp_path)
    assert done.returncode == 2 and done.stderr.strip().splitlines()[-1].startswith(
        "error: --video: MUJOCO_GL=bogus"
    )


def test_no_gl_context_is_one_line_before_any_folder_exists(tmp_path):
    # osmesa is a valid value; without libOSMesa no context can be made (this machine has EGL only).
    import ctypes.util

    if ctypes.util.find_library("OSMesa"):
        pytest.skip("OSMesa is installed here")
    done = _script(VIDEO, "osmesa", tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-1000:]
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .startswith("error: cannot create a MuJoCo renderer (MUJOCO_GL=osmesa)")
    )
    train = [str(ROOT / "train/sac.py"), "--scenario", "free", "--episodes", "1", "--out", "runs"]
    done = _script(
        [*train, "--set", "log.record_every=1", "--set", "log.record_frames_every=1"], "osmesa", tmp_path
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-1000:]
    assert not any(tmp_path.iterdir())  # no output, video or run folder
