"""Site families (saccl.task.family): sites drawn per case, reachable by construction, loadable like scenarios."""

import math

import numpy as np
import pytest
from scipy import ndimage

from saccl.config import ConfigError, override
from saccl.task.catalog import load_scenario, save_scenario
from saccl.task.env import RadSearchEnv
from saccl.task.family import DIFFICULTY, SiteFamily
from saccl.task.scenario import ROBOT_RADIUS_M, Case

CELL_M = 0.1


def free_cells(case: Case) -> np.ndarray:
    """Cells whose centre the robot's root can occupy: ROBOT_RADIUS_M from every wall and obstacle."""
    w, h = case.arena
    xs = np.arange(CELL_M / 2, w, CELL_M)
    ys = np.arange(CELL_M / 2, h, CELL_M)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    ok = (
        (gx >= ROBOT_RADIUS_M)
        & (gx <= w - ROBOT_RADIUS_M)
        & (gy >= ROBOT_RADIUS_M)
        & (gy <= h - ROBOT_RADIUS_M)
    )
    for ob in case.obstacles:
        c, s = math.cos(ob.yaw), math.sin(ob.yaw)
        dx, dy = gx - ob.center[0], gy - ob.center[1]
        qx = np.abs(c * dx + s * dy) - ob.size[0] / 2
        qy = np.abs(-s * dx + c * dy) - ob.size[1] / 2
        dist = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
        ok &= dist >= ROBOT_RADIUS_M
    return ok


def cell_of(case: Case, xy) -> tuple[int, int]:
    return int(xy[0] // CELL_M), int(xy[1] // CELL_M)


def test_world_family_draws_every_kind_of_site_within_its_ranges():
    family = load_scenario("world")
    assert isinstance(family, SiteFamily) and family.source_region == DIFFICULTY
    rng = np.random.default_rng(0)
    cases = [family.sample_case(rng) for _ in range(300)]
    sides = np.array([sorted(c.arena) for c in cases])
    assert sides.min() >= 5.0 - 1e-9 and sides.max() <= 50.0 + 1e-9
    assert (sides[:, 1] / sides[:, 0]).max() > 3.0  # corridors occur
    assert sides[:, 1].min() < 8 and sides[:, 1].max() > 35  # small and large sites both occur
    names = {ob.name.rsplit("_", 1)[0] for c in cases for ob in c.obstacles}
    assert names == {"wall", "box", "known_box", "plate", "unknown_plate"}
    for c in cases:
        assert c.max_steps == family.steps_for(c.arena) >= 150
        assert all(ob.known for ob in c.obstacles if ob.name.startswith(("wall", "known_box", "plate")))
        assert not any(ob.known for ob in c.obstacles if ob.name.startswith(("box", "unknown_plate")))
    assert family.steps_for((20.0, 20.0)) == 150 and family.steps_for((50.0, 50.0)) == 625


def test_every_source_is_reachable_from_its_start():
    family = load_scenario("world")
    rng = np.random.default_rng(1)
    for _ in range(60):
        case = family.sample_case(rng, DIFFICULTY)
        labels, _ = ndimage.label(free_cells(case))
        start = labels[cell_of(case, case.start_xy)]
        assert start > 0
        # Some free cell within the success radius of the source lies in the start's component.
        w, h = case.arena
        gx, gy = np.meshgrid(
            np.arange(CELL_M / 2, w, CELL_M), np.arange(CELL_M / 2, h, CELL_M), indexing="ij"
        )
        near = np.hypot(gx - case.source_xy[0], gy - case.source_xy[1]) <= case.success_radius_m
        assert np.any(labels[near] == start), case


def test_difficulty_region_sets_size_and_clutter():
    family = load_scenario("world")
    rng = np.random.default_rng(2)
    easy = [family.sample_case(rng, ((0.0, 0.25), (0.0, 0.1))) for _ in range(40)]
    hard = [family.sample_case(rng, ((0.9, 1.0), (0.9, 1.0))) for _ in range(40)]
    assert max(max(c.arena) for c in easy) <= 5.0 * 10**0.25 + 1e-9
    assert min(max(c.arena) for c in hard) >= 5.0 * 10**0.9 - 1e-9
    assert np.mean([len(c.obstacles) for c in easy]) < 1.0 < 10 < np.mean([len(c.obstacles) for c in hard])


def test_same_seed_same_cases_and_files_round_trip(tmp_path):
    family = load_scenario("world")
    a = [family.sample_case(np.random.default_rng(5)) for _ in range(2)]
    b = [family.sample_case(np.random.default_rng(5)) for _ in range(2)]
    assert a == b
    path = save_scenario(family, tmp_path / "mine.yaml")
    assert load_scenario(path) == family
    assert Case.from_dict(a[0].to_dict()) == a[0]


def test_bad_families_name_the_field():
    family = load_scenario("world")
    with pytest.raises(ConfigError, match="side_m"):
        override(family, {"side_m": [2.0, 10.0]})
    with pytest.raises(ConfigError, match="doorway_m"):
        override(family, {"walls.doorway_m": 0.5})
    with pytest.raises(ConfigError, match="count"):
        override(family, {"obstacles.0.count": [3, 1]})
    with pytest.raises(ConfigError, match="min_gap_m"):
        override(family, {"min_gap_m": 0.3})


def test_env_runs_a_family_and_rebuilds_the_world_per_site():
    env = RadSearchEnv("world", config={"observation": {"frame": "metric", "belief": True}})
    arenas = set()
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        arenas.add(env.case.arena)
        assert env.world.arena_size_m == env.case.arena
        for _ in range(3):
            obs, *_ = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
    assert len(arenas) == 3
