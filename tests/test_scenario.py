"""saccl.task.scenario: validated scenarios, the built-ins, case sampling and exact case replay."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
import typing
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from saccl.config import ConfigError, convert, override, to_dict
from saccl.task.catalog import builtin_scenarios, load_scenario, save_scenario
from saccl.task.family import InteriorWalls, ObstacleGroup, SiteFamily
from saccl.task.scenario import (
    ROBOT_RADIUS_M,
    Case,
    CaseSource,
    Obstacle,
    Range,
    Region,
    SamplingError,
    Scenario,
    SourceSpec,
    UnknownObstacles,
    point_box_distance,
)
from saccl.yamlio import Loader

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def err(fn, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as info:
        fn(*args, **kwargs)
    return str(info.value)


def wall_distance(p, arena) -> float:
    return min(p[0], arena[0] - p[0], p[1], arena[1] - p[1])


def check_case(scenario: Scenario, case: Case, source_region: Region | None = None) -> None:
    """Every constraint ``sample_case`` promises."""
    c = scenario.clearance_m
    for p in (case.source_xy, case.start_xy):
        assert wall_distance(p, case.arena) >= c
        for ob in case.obstacles:
            assert ob.distance_to_point(p) >= c, (p, ob)
    assert (source_region or scenario.source_region).contains(case.source_xy)
    assert scenario.start_region.contains(case.start_xy)
    assert math.dist(case.source_xy, case.start_xy) >= scenario.min_start_source_distance_m
    assert -math.pi <= case.start_yaw < math.pi
    assert scenario.source.intensity_cpm.contains(case.intensity_cpm)
    assert scenario.source.background_cpm.contains(case.background_cpm)
    assert case.obstacles[: len(scenario.obstacles)] == scenario.obstacles
    u = scenario.unknown_obstacles
    unknown = case.obstacles[len(scenario.obstacles) :]
    assert u.count[0] <= len(unknown) <= u.count[1]
    for i, ob in enumerate(unknown):
        assert not ob.known and ob.name == f"unknown_{i}"
        assert all(u.size.contains(s) for s in ob.size) and u.mu_per_m.contains(ob.mu_per_m)
        assert u.yaw.contains(ob.yaw) and u.height.contains(ob.height)
        for corner in ob.corners():
            assert u.region.contains(corner, tol=1e-9)
            assert wall_distance(corner, case.arena) >= u.min_gap_m - 1e-9
        for other in case.obstacles:
            if other is not ob:
                assert ob.distance_to(other) >= u.min_gap_m - 1e-9 and ob.distance_to(other) > 0
        if u.avoid_start_region:
            assert all(not scenario.start_region.contains(corner) for corner in ob.corners())


# ---------------------------------------------------------------------------------------------- built-ins
def test_builtin_names_and_unknown_name_error():
    assert builtin_scenarios() == ("fixed", "free", "several", "sites", "sites_mix", "unknown", "world")
    msg = err(load_scenario, "fixd")
    assert "unknown scenario 'fixd'" in msg and "fixed, free, several, sites, sites_mix, unknown" in msg


def test_the_several_scenario_is_the_multi_unknown_family():
    from saccl.task.testset import GroupSpec

    overrides = {
        "source.count": [0, 3],
        "source.intensity_cpm": [2000.0, 20000.0],
        "max_steps": 300,
        "min_start_source_distance_m": 1.0,
    }
    family = GroupSpec("all", 1, "unknown", overrides).resolved().to_dict()
    several = load_scenario("several").to_dict()
    for d in (family, several):
        d.pop("name"), d.pop("description", None)
    assert several == family


def test_builtins_match_the_documented_choices():
    free, fixed, unknown = (load_scenario(n) for n in ("free", "fixed", "unknown"))
    for s in (free, fixed, unknown):
        assert s.arena == (20.0, 20.0)
        assert s.source == SourceSpec(Range(5520.0, 5520.0), Range(20.0, 20.0))
        assert s.start_region == Region((0.0, 20.0), (0.0, 5.0))
        assert s.source_region == Region((0.0, 20.0), (0.0, 20.0))
        assert (s.success_radius_m, s.max_steps, s.dwell_s, s.clearance_m) == (0.5, 150, 1.0, 0.35)
    assert free.obstacles == () and free.max_obstacles == 0
    assert [(o.center, o.size, o.mu_per_m, o.known) for o in fixed.obstacles] == [
        ((6.0, 10.0), (2.0, 2.0), 10.0, True),
        ((14.0, 12.0), (2.0, 2.0), 10.0, True),
    ]
    assert unknown.obstacles == fixed.obstacles and unknown.max_obstacles == 3
    u = unknown.unknown_obstacles
    assert u.count == (1, 1) and u.size == Range(1.0, 3.0) and u.mu_per_m == Range(10.0, 20.0)
    assert u.region == Region((0.0, 20.0), (6.0, 20.0)) and u.yaw == Range(0.0, math.pi / 2)


def test_load_scenario_from_file_and_save_round_trip(tmp_path):
    for name in builtin_scenarios():
        s = load_scenario(name)
        assert type(s).from_dict(s.to_dict()) == s
        for suffix in (".yaml", ".json"):
            path = save_scenario(s, tmp_path / f"{name}{suffix}")
            assert load_scenario(path) == s and load_scenario(str(path)) == s


def test_missing_scenario_file_is_named(tmp_path):
    path = tmp_path / "site.yaml"
    assert err(load_scenario, path) == f"{path}: no such file"


def test_malformed_yaml_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\nobstacles:\n  - center: [1, 2\n    size: [1, 1]\n")
    msg = err(load_scenario, path)
    assert msg.startswith(str(path)) and "line" in msg and "invalid YAML" in msg


def test_invalid_field_in_file_names_file_and_path(tmp_path):
    path = tmp_path / "site.yaml"
    path.write_text(
        "name: s\nobstacles:\n  - {center: [5, 5], size: [1, 1]}\n  - {center: [9, 9], sise: [1, 1]}\n"
    )
    msg = err(load_scenario, path)
    assert msg.startswith(f"{path}: obstacles[1].sise: unknown key (did you mean 'size'?)")
    assert "center, size, yaw, mu_per_m, height, known, name" in msg


# ---------------------------------------------------------------------------------------------- validation
def base(**changes) -> dict:
    d = {"name": "t", "obstacles": [{"center": [5.0, 10.0], "size": [2.0, 1.0]}]}
    d.update(changes)
    return d


@pytest.mark.parametrize(
    "data, path, problem",
    [
        (
            base(obstacles=[{"center": [5, 10], "size": [2, 1]}, {"center": [9, 9], "size": [-1, 1]}]),
            "obstacles[1].size",
            "> 0",
        ),
        (
            base(obstacles=[{"center": [5, 10], "size": "big"}]),
            "obstacles[0].size",
            "expected tuple[float, float]",
        ),
        (
            base(obstacles=[{"center": [5, 10], "size": [1, 1], "mu_per_m": 10, "mu_per_cm": 0.1}]),
            "obstacles[0].mu_per_cm",
            "exactly one of mu_per_m",
        ),
        (
            base(obstacles=[{"center": [5, 10], "size": [1, 1], "mu_per_m": -1}]),
            "obstacles[0].mu_per_m",
            ">= 0",
        ),
        (base(obstacles=[{"center": [19.5, 10], "size": [2, 2]}]), "obstacles[0]", "outside the arena"),
        (
            base(obstacles=[{"center": [1.2, 10], "size": [2, 2], "yaw": 0.7}]),
            "obstacles[0]",
            "outside the arena",
        ),
        (
            base(obstacles=[{"center": [5, 10], "size": [1, 1], "known": "yes"}]),
            "obstacles[0].known",
            "expected bool",
        ),
        (
            base(
                obstacles=[
                    {"center": [5, 10], "size": [1, 1], "name": "a"},
                    {"center": [9, 9], "size": [1, 1], "name": "a"},
                ]
            ),
            "obstacles[1].name",
            "duplicate",
        ),
        (base(start_region={"x": [0, 21], "y": [0, 5]}), "start_region", "inside the arena"),
        (base(start_region={"x": [5, 1], "y": [0, 5]}), "start_region.x", "min <= max"),
        (base(start_region={"x": [0, 0.2], "y": [0, 5]}), "start_region", "clearance_m"),
        (base(source_region=[[0, 20], [-1, 20]]), "source_region", "inside the arena"),
        (base(source={"intensity_cpm": [6000, 5000]}), "source.intensity_cpm", "lo <= hi"),
        (base(source={"intensity_cpm": 0}), "source.intensity_cpm", "> 0"),
        (base(source={"background_cpm": -1}), "source.background_cpm", ">= 0"),
        (base(source={"intensity_cpm": "a lot"}), "source.intensity_cpm.lo", "expected float"),
        (base(arena=[20, 0]), "arena", "> 0"),
        (base(max_steps=0), "max_steps", ">= 1"),
        (base(max_steps=1.5), "max_steps", "expected int"),
        (base(success_radius_m=0), "success_radius_m", "> 0"),
        (base(dwell_s="inf"), "dwell_s", "finite"),
        (base(clearance_m=-0.1), "clearance_m", ">= 0"),
        (base(min_start_source_distance_m=30), "min_start_source_distance_m", "diagonal"),
        (base(name=""), "name", "empty"),
        (base(colour="red"), "colour", "unknown key"),
        (base(unknown_obstacles={"count": [2, 1]}), "unknown_obstacles.count", "min <= max"),
        (base(unknown_obstacles={"count": 1.5}), "unknown_obstacles.count", "expected tuple[int, int]"),
        (base(unknown_obstacles={"size": [0, 1]}), "unknown_obstacles.size", "> 0"),
        (
            base(unknown_obstacles={"mu_per_m": [10, 20], "mu_per_cm": [0.1, 0.2]}),
            "unknown_obstacles.mu_per_cm",
            "exactly one",
        ),
        (base(unknown_obstacles={"mu_per_cm": [0.2, 0.1]}), "unknown_obstacles.mu_per_cm", "lo <= hi"),
        (
            base(unknown_obstacles={"region": {"x": [0, 30], "y": [0, 20]}}),
            "unknown_obstacles.region",
            "inside",
        ),
        (
            base(unknown_obstacles={"count": 1, "size": 5, "region": {"x": [0, 4], "y": [10, 20]}}),
            "unknown_obstacles.region",
            "cannot hold",
        ),
        (base(unknown_obstacles={"count": 1, "colour": 1}), "unknown_obstacles.colour", "unknown key"),
    ],
)
def test_bad_input_names_the_field(data, path, problem):
    msg = err(Scenario.from_dict, data)
    assert msg.startswith(f"{path}: "), msg
    assert problem in msg, msg


def test_missing_name_is_reported():
    assert "missing required field(s) of Scenario: name" in err(Scenario.from_dict, {})
    assert "missing required field(s) of Obstacle: size" in err(
        Scenario.from_dict, base(obstacles=[{"center": [1, 1]}])
    )


def test_python_construction_validates_and_normalises():
    ob = Obstacle(center=[1, 2], size=np.array([1.0, 2.0]))
    assert ob.center == (1.0, 2.0) and ob.size == (1.0, 2.0) and type(ob.size[0]) is float
    with pytest.raises(ConfigError, match="^size: must be > 0"):
        Obstacle(center=(1, 1), size=(0, 1))
    s = Scenario(name="p", source=SourceSpec(intensity_cpm=(1000, 2000), background_cpm=5))
    assert s.source.intensity_cpm == Range(1000.0, 2000.0) and s.source.background_cpm == Range(5.0, 5.0)
    assert UnknownObstacles(count=2).count == (2, 2)
    with pytest.raises(ConfigError, match=r"^obstacles\[0\]: extends outside the arena"):
        Scenario(name="p", obstacles=[Obstacle(center=(0.1, 5), size=(1, 1))])


# ---------------------------------------------------------------------------------------------- units and shorthands
def test_mu_per_cm_converts_exactly_and_inf_blocks():
    s = Scenario.from_dict(
        base(
            obstacles=[
                {"center": [5, 10], "size": [1, 1], "mu_per_cm": 0.1},
                {"center": [9, 10], "size": [1, 1], "mu_per_cm": 0.2},
                {"center": [13, 10], "size": [1, 1], "mu_per_cm": ".inf"},
                {"center": [17, 10], "size": [1, 1], "mu_per_m": "inf"},
                {"center": [17, 15], "size": [1, 1]},
            ],
            unknown_obstacles={"mu_per_cm": [0.1, 0.2]},
        )
    )
    assert [o.mu_per_m for o in s.obstacles] == [10.0, 20.0, math.inf, math.inf, 10.0]
    assert s.unknown_obstacles.mu_per_m == Range(10.0, 20.0)
    d = s.to_dict()
    assert d["obstacles"][2]["mu_per_m"] == "inf" and "mu_per_cm" not in d["obstacles"][0]
    assert Scenario.from_dict(json.loads(json.dumps(d, allow_nan=False))) == s


def test_range_and_region_shorthands():
    assert Range.of(3) == Range(3.0, 3.0) and Range.of([1, 2]) == Range(1.0, 2.0)
    assert Range.of({"lo": 1, "hi": 2}) == Range(1.0, 2.0)
    assert Range.of("inf") == Range(math.inf, math.inf)
    with pytest.raises(ConfigError, match="finite"):
        Range(1.0, math.inf)
    with pytest.raises(ConfigError, match=r"\[lo, hi\]"):
        Range.of([1, 2, 3])
    r = Region.of(((1, 2), (3, 5)))
    assert r == Region((1.0, 2.0), (3.0, 5.0)) == Region.of({"x": [1, 2], "y": [3, 5]})
    assert r.area == 2.0 and r.contains((1.0, 5.0)) and not r.contains((0.99, 4.0))
    assert r.intersect(Region((1.5, 9), (0, 4))) == Region((1.5, 2.0), (3.0, 4.0))
    assert r.intersect(Region((3, 4), (3, 4))) is None and r.shrink(0.6) is None


def test_range_and_region_sample_inside():
    rng = np.random.default_rng(1)
    r, g = Range(2.0, 3.0), Region((1.0, 2.0), (5.0, 9.0))
    assert all(r.contains(r.sample(rng)) for _ in range(1000))
    assert all(g.contains(g.sample(rng)) for _ in range(1000))
    assert Range(4.0, 4.0).sample(rng) == 4.0 and Region((1, 1), (2, 2)).sample(rng) == (1.0, 2.0)


# ---------------------------------------------------------------------------------------------- geometry
def test_point_box_distance_known_values():
    assert point_box_distance((3, 0), (0, 0), (2, 2)) == pytest.approx(2.0)
    assert point_box_distance((2, 2), (0, 0), (2, 2)) == pytest.approx(math.sqrt(2))
    assert point_box_distance((0.5, 0), (0, 0), (2, 2)) == 0.0
    assert point_box_distance((0.5, 0), (0, 0), (2, 2), signed=True) == pytest.approx(-0.5)
    # a 2 x 2 square rotated 45 degrees reaches sqrt(2) along x
    assert point_box_distance((3, 0), (0, 0), (2, 2), math.pi / 4) == pytest.approx(3 - math.sqrt(2))
    # a long thin box along y after a 90 degree turn
    assert point_box_distance((0, 4), (0, 0), (6, 1), math.pi / 2) == pytest.approx(1.0)


def _dense_boundary_distance(p, center, size, yaw, n=2000):
    t = np.linspace(-0.5, 0.5, n)
    hx, hy = size[0], size[1]
    local = np.concatenate(
        [
            np.stack([t * hx, np.full(n, hy / 2)], 1),
            np.stack([t * hx, np.full(n, -hy / 2)], 1),
            np.stack([np.full(n, hx / 2), t * hy], 1),
            np.stack([np.full(n, -hx / 2), t * hy], 1),
        ]
    )
    c, s = math.cos(yaw), math.sin(yaw)
    world = local @ np.array([[c, s], [-s, c]]) + np.asarray(center)
    return float(np.min(np.hypot(*(world - np.asarray(p)).T)))


coord = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    px=coord, py=coord, cx=coord, cy=coord, sx=st.floats(0.1, 5), sy=st.floats(0.1, 5), yaw=st.floats(-4, 4)
)
def test_point_box_distance_matches_brute_force(px, py, cx, cy, sx, sy, yaw):
    d = point_box_distance((px, py), (cx, cy), (sx, sy), yaw)
    signed = point_box_distance((px, py), (cx, cy), (sx, sy), yaw, signed=True)
    boundary = _dense_boundary_distance((px, py), (cx, cy), (sx, sy), yaw)
    if signed < 0:
        assert d == 0.0 and abs(signed) == pytest.approx(boundary, abs=5e-3)
    else:
        assert d == signed and d == pytest.approx(boundary, abs=5e-3)


@settings(max_examples=200, deadline=None)
@given(
    cx=coord,
    cy=coord,
    sx=st.floats(0.1, 4),
    sy=st.floats(0.1, 4),
    yaw=st.floats(-4, 4),
    sx2=st.floats(0.1, 4),
    sy2=st.floats(0.1, 4),
    yaw2=st.floats(-4, 4),
)
def test_box_distance_matches_brute_force(cx, cy, sx, sy, yaw, sx2, sy2, yaw2):
    a = Obstacle(center=(0.0, 0.0), size=(sx, sy), yaw=yaw)
    b = Obstacle(center=(cx, cy), size=(sx2, sy2), yaw=yaw2)
    d = a.distance_to(b)
    assert d == pytest.approx(b.distance_to(a), abs=1e-9)
    # brute force: sample b's boundary densely and measure to a (0 if any b boundary point is inside a,
    # or a's centre is inside b)
    t = np.linspace(0, 1, 400)
    corners = np.array(b.corners() + b.corners()[:1])
    pts = np.concatenate(
        [p0 + t[:, None] * (p1 - p0) for p0, p1 in zip(corners[:-1], corners[1:], strict=True)]
    )
    brute = min(a.distance_to_point(p) for p in pts)
    if b.distance_to_point(a.center) == 0.0:
        brute = 0.0
    assert d == pytest.approx(brute, abs=2e-2)


# ---------------------------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("name", ["free", "fixed", "unknown"])
def test_same_seed_same_case_different_seed_different_case(name):
    s = load_scenario(name)
    a = s.sample_case(np.random.default_rng(123))
    b = s.sample_case(np.random.default_rng(123))
    c = s.sample_case(np.random.default_rng(124))
    assert a == b and a.to_dict() == b.to_dict()
    assert a != c
    assert a.scenario == name


@pytest.mark.parametrize("name", ["free", "fixed", "unknown"])
def test_many_samples_honour_clearance_regions_and_ranges(name):
    s = load_scenario(name)
    rng = np.random.default_rng(7)
    for _ in range(1500):
        check_case(s, s.sample_case(rng))


def test_sources_cover_the_arena_and_avoid_the_fixed_obstacles():
    s = load_scenario("fixed")
    rng = np.random.default_rng(3)
    pts = np.array([s.sample_case(rng).source_xy for _ in range(3000)])
    assert pts[:, 0].min() < 1 and pts[:, 0].max() > 19 and pts[:, 1].min() < 1 and pts[:, 1].max() > 19
    inside_west = (np.abs(pts[:, 0] - 6) < 1.35) & (np.abs(pts[:, 1] - 10) < 1.35)
    assert not inside_west.any()


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(0, 3),
    gap=st.floats(0.0, 1.0),
    dmin=st.floats(0.0, 12.0),
    clearance=st.floats(0.0, 0.8),
)
def test_sampling_property_over_random_scenarios(seed, count, gap, dmin, clearance):
    s = Scenario.from_dict(
        {
            "name": "prop",
            "obstacles": load_scenario("fixed").to_dict()["obstacles"],
            "unknown_obstacles": {
                "count": [0, count],
                "size": [0.5, 2.5],
                "min_gap_m": gap,
                "region": [[0, 20], [5.5, 20]],
            },
            "min_start_source_distance_m": dmin,
            "clearance_m": clearance,
        }
    )
    rng = np.random.default_rng(seed)
    for _ in range(5):
        check_case(s, s.sample_case(rng))


def test_min_start_source_distance_is_honoured():
    s = override(load_scenario("unknown"), {"min_start_source_distance_m": 15.0})
    rng = np.random.default_rng(0)
    cases = [s.sample_case(rng) for _ in range(300)]
    assert min(math.dist(c.source_xy, c.start_xy) for c in cases) >= 15.0


def test_explicit_source_region_is_respected():
    s = load_scenario("unknown")
    zone = Region((10.0, 15.0), (15.0, 20.0))
    rng = np.random.default_rng(5)
    for _ in range(500):
        case = s.sample_case(rng, source_region=zone)
        assert zone.contains(case.source_xy)
        check_case(s, case, source_region=zone)
    # the tuple form the env's reset options use, and clipping to the arena
    case = s.sample_case(rng, source_region=((18.0, 25.0), (-3.0, 2.0)))
    assert 18.0 <= case.source_xy[0] <= 20.0 - s.clearance_m and s.clearance_m <= case.source_xy[1] <= 2.0
    with pytest.raises(SamplingError, match="does not overlap the arena"):
        s.sample_case(rng, source_region=((21.0, 25.0), (0.0, 5.0)))
    with pytest.raises(SamplingError, match="clearance_m"):
        s.sample_case(rng, source_region=((0.0, 0.2), (0.0, 20.0)))
    assert s.source_region == Region((0.0, 20.0), (0.0, 20.0))  # not sticky


def test_blocked_source_region_fails_clearly():
    s = load_scenario("fixed")
    inside_obstacle = Region((5.5, 6.5), (9.5, 10.5))
    with pytest.raises(SamplingError, match=r"source within clearance_m=0.35 m of an obstacle 200 times"):
        s.sample_case(np.random.default_rng(0), source_region=inside_obstacle, max_tries=200)


def test_blocked_start_region_and_unattainable_distance_fail_clearly():
    s = Scenario(
        name="b",
        start_region=Region((0.0, 20.0), (0.0, 3.0)),
        source_region=Region((0, 20), (5, 20)),
        obstacles=(Obstacle(center=(10.0, 1.5), size=(20.0, 3.0)),),
    )
    with pytest.raises(SamplingError, match=r"start within clearance 100 times"):
        s.sample_case(np.random.default_rng(0), max_tries=100)
    far = Scenario(name="f", min_start_source_distance_m=20.0, source_region=Region((0, 20), (0, 5)))
    with pytest.raises(SamplingError, match=r"distance < 20 m 50 times"):
        far.sample_case(np.random.default_rng(0), max_tries=50)


def test_unknown_obstacle_that_cannot_fit_fails_clearly():
    # region only just holds a 3 m box; with a large gap to the fixed boxes nothing can be placed
    s = Scenario.from_dict(
        {
            "name": "tight",
            "obstacles": [{"center": [10, 10], "size": [2, 2]}],
            "unknown_obstacles": {"count": 1, "size": 3, "region": [[7, 13], [7, 13]], "min_gap_m": 1.0},
        }
    )
    with pytest.raises(SamplingError, match="could not place unknown obstacle 0"):
        s.sample_case(np.random.default_rng(0), max_tries=50)


def test_variable_unknown_count_and_ranges():
    s = Scenario.from_dict(
        {
            "name": "v",
            "unknown_obstacles": {"count": [0, 3], "region": [[0, 20], [6, 20]]},
            "source": {"intensity_cpm": [1000, 9000], "background_cpm": [10, 30]},
        }
    )
    rng = np.random.default_rng(2)
    cases = [s.sample_case(rng) for _ in range(400)]
    assert {len(c.obstacles) for c in cases} == {0, 1, 2, 3}
    intensities = [c.intensity_cpm for c in cases]
    assert min(intensities) < 2000 and max(intensities) > 8000
    for c in cases:
        check_case(s, c)


def test_sampling_is_fast():
    s = load_scenario("unknown")
    rng = np.random.default_rng(0)
    s.sample_case(rng)
    n = 300
    t0 = time.perf_counter()
    for _ in range(n):
        s.sample_case(rng)
    per_case = (time.perf_counter() - t0) / n
    assert per_case < 2e-3, f"{per_case * 1e3:.2f} ms per case"  # ~0.2 ms typical; slack for slow CI


# ---------------------------------------------------------------------------------------------- Case
def test_case_round_trip_exact_through_dict_json_and_yaml():
    s = load_scenario("unknown")
    rng = np.random.default_rng(11)
    for _ in range(50):
        case = s.sample_case(rng)
        d = case.to_dict()
        assert Case.from_dict(d) == case
        assert Case.from_dict(json.loads(json.dumps(d, allow_nan=False))) == case
        assert Case.from_dict(yaml.safe_load(yaml.safe_dump(d))) == case
        assert Case.from_dict(d).to_dict() == d
        assert case.known_obstacles == s.obstacles and len(case.unknown_obstacles) == 1


def test_case_with_infinite_mu_round_trips():
    case = Case(
        arena=(6.0, 6.0),
        sources=(CaseSource((1.5, 5.0), 8000.0),),
        background_cpm=20.0,
        start_xy=(3.0, 0.5),
        start_yaw=math.pi / 2,
        success_radius_m=0.5,
        max_steps=60,
        dwell_s=1.0,
        obstacles=(Obstacle(center=(2.0, 3.0), size=(1.0, 0.05), mu_per_m=math.inf, name="iron"),),
    )
    d = case.to_dict()
    assert d["obstacles"][0]["mu_per_m"] == "inf"
    assert Case.from_dict(json.loads(json.dumps(d, allow_nan=False))) == case


@pytest.mark.parametrize(
    "change, path, problem",
    [
        ({"source_xy": [21.0, 3.0]}, "source_xy", "must lie in the arena"),
        ({"start_xy": [6.0, 10.0]}, "start_xy", "inside obstacles[0]"),
        ({"intensity_cpm": -5}, "intensity_cpm", "> 0"),
        ({"max_steps": 0}, "max_steps", ">= 1"),
        ({"start_yaw": "north"}, "start_yaw", "expected float"),
        (
            {"obstacles": [{"center": [6.0, 10.0], "size": [2.0, 2.0], "colour": 1}]},
            "obstacles[0].colour",
            "unknown key",
        ),
        ({"obstacles": [{"center": [19.5, 10.0], "size": [2.0, 2.0]}]}, "obstacles[0]", "outside the arena"),
        ({"seed": 3}, "seed", "unknown key"),
    ],
)
def test_case_from_dict_validates(change, path, problem):
    d = load_scenario("fixed").sample_case(np.random.default_rng(0)).to_dict()
    d.update(change)
    msg = err(Case.from_dict, d)
    assert msg.startswith(f"{path}: ") and problem in msg, msg


def test_case_missing_fields_are_named():
    d = load_scenario("free").sample_case(np.random.default_rng(0)).to_dict()
    del d["source_xy"], d["dwell_s"]
    assert "missing required field(s) of Case: source_xy, dwell_s" in err(Case.from_dict, d)


# ---------------------------------------------------------------------------------------------- docs
def _doc_rows() -> dict[str, dict[str, str]]:
    """``{class: {field: default cell}}`` from the ``### `Class` `` field tables of docs/scenarios.md."""
    tables: dict[str, dict[str, str]] = {}
    section = None
    for line in DOCS.read_text().splitlines():
        m = re.match(r"^###\s+`(\w+)`", line)
        if m:
            section = m.group(1)
            tables[section] = {}
        elif section is not None and (m := re.match(r"^\|\s*`(\w+)`\s*\|[^|]*\|([^|]*)\|", line)):
            tables[section][m.group(1)] = m.group(2).strip()
    return tables


def _close(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=1e-4, abs=1e-9)
    return a == b


@pytest.mark.parametrize(
    "cls",
    [
        Scenario,
        SourceSpec,
        Obstacle,
        UnknownObstacles,
        Region,
        Range,
        Case,
        CaseSource,
        SiteFamily,
        InteriorWalls,
        ObstacleGroup,
    ],
)
def test_docs_table_lists_every_field_with_its_default(cls):
    """The docs' default column is a YAML value in backticks (or "required"); it must match the code."""
    rows = _doc_rows()[cls.__name__]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    assert list(rows) == list(fields), f"{cls.__name__}: docs {list(rows)} vs fields {list(fields)}"
    hints = typing.get_type_hints(cls)
    for name, f in fields.items():
        cell = rows[name]
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            assert cell == "required", (cls.__name__, name, cell)
            continue
        m = re.match(r"^`([^`]*)`", cell)
        assert m, (cls.__name__, name, cell)
        documented = convert(hints[name], yaml.load(m.group(1), Loader=Loader), name)
        actual = f.default
        if documented is None or actual is None:
            assert documented is actual, (cls.__name__, name, cell)
        else:
            plain = lambda v: to_dict(v) if dataclasses.is_dataclass(v) else v  # noqa: E731
            assert _close(plain(documented), plain(actual)), (cls.__name__, name, documented, actual)


def test_unknown_obstacles_keep_off_the_start_region_unless_allowed():
    def hits(avoid: bool) -> int:
        s = Scenario.from_dict({"name": "a", "unknown_obstacles": {"count": 2, "avoid_start_region": avoid}})
        rng = np.random.default_rng(4)
        n = 0
        for _ in range(300):
            case = s.sample_case(rng)
            check_case(s, case)
            n += sum(ob._box().overlaps(s.start_region._box()) for ob in case.unknown_obstacles)
        return n

    assert hits(True) == 0
    assert hits(False) > 0


def test_declared_bounds_hold_for_python_construction_too():
    with pytest.raises(ConfigError, match=r"^max_steps: must be >= 1 and <= 100000, got 0"):
        Scenario(name="p", max_steps=0)
    with pytest.raises(ConfigError, match=r"^mu_per_m: must be >= 0, got -1.0"):
        Obstacle(center=(1, 1), size=(1, 1), mu_per_m=-1)
    with pytest.raises(ConfigError, match=r"^size: must be > 0"):
        UnknownObstacles(size=(0.0, 1.0))
    with pytest.raises(ConfigError, match=r"^intensity_cpm: must be > 0 and <= 1e\+09"):
        SourceSpec(intensity_cpm=0)


# ---------------------------------------------------------------------------------------------- robot footprint
@pytest.mark.parametrize(
    "start, problem",
    [
        ((0.05, 3.0), "overlaps the wall x = 0"),
        ((10.0, 19.9), "overlaps the wall y = 20"),
        ((6.0, 8.8), "overlaps obstacles[0] (fixed_west)"),  # 0.2 m below the 2 m square at (6, 10)
    ],
)
def test_a_start_whose_footprint_overlaps_a_wall_or_an_obstacle_is_refused(start, problem):
    d = load_scenario("fixed").sample_case(np.random.default_rng(0)).to_dict()
    d["start_xy"] = list(start)
    msg = err(Case.from_dict, d)
    assert msg.startswith("start_xy: ") and problem in msg and "radius 0.28 m" in msg, msg
    assert "scenario 'fixed'" in msg  # names the case it came from


def test_a_start_just_outside_the_footprint_loads():
    d = load_scenario("fixed").sample_case(np.random.default_rng(0)).to_dict()
    for start in ((ROBOT_RADIUS_M + 0.01, 3.0), (6.0, 9.0 - ROBOT_RADIUS_M - 0.01)):
        d["start_xy"] = list(start)
        assert Case.from_dict(d).start_xy == start


def test_sampled_starts_keep_the_footprint_clear_even_with_a_small_clearance():
    s = Scenario.from_dict({"name": "tight", "clearance_m": 0.0, "unknown_obstacles": {"count": 3}})
    rng = np.random.default_rng(3)
    for _ in range(200):
        case = s.sample_case(rng)  # Case validation would raise on an overlapping start
        x, y = case.start_xy
        assert min(x, y, 20.0 - x, 20.0 - y) >= ROBOT_RADIUS_M


# ---------------------------------------------------------------------------------------------- the sites family
def test_sites_family_draws_within_its_documented_ranges():
    s = load_scenario("sites")
    rng = np.random.default_rng(11)
    cases = [s.sample_case(rng) for _ in range(300)]
    counts = [len(c.obstacles) for c in cases]
    assert min(counts) == 0 and max(counts) == 7
    for c in cases:
        assert 6000.0 <= c.intensity_cpm <= 60000.0 and 600.0 <= c.background_cpm <= 3000.0
        assert c.start_distance_m >= 10.0 and 0.0 <= c.start_xy[1] <= 5.0
        for ob in c.obstacles:
            assert not ob.known and all(1.5 <= v <= 3.5 for v in ob.size)
            assert ob.mu_per_m == math.inf or 10.0 <= ob.mu_per_m <= 50.0
            assert all(5.5 <= y <= 20.0 for _, y in ob.corners())
        for i, a in enumerate(c.obstacles):  # corridors of at least min_gap_m = 1 m
            assert all(a.distance_to(b) >= 1.0 - 1e-9 for b in c.obstacles[i + 1 :])
    mus = [ob.mu_per_m for c in cases for ob in c.obstacles]
    assert 0.4 < np.mean([m == math.inf for m in mus]) < 0.6  # full_block_fraction 0.5
    assert 0.0 < min(c.snr for c in cases) < 0.05 < 0.15 < max(c.snr for c in cases)


def test_full_block_fraction_zero_leaves_other_draws_unchanged():
    base = {"name": "a", "unknown_obstacles": {"count": 2}}
    s0 = Scenario.from_dict(base)
    s1 = Scenario.from_dict({**base, "unknown_obstacles": {"count": 2, "full_block_fraction": 0.0}})
    assert s0.sample_case(np.random.default_rng(4)) == s1.sample_case(np.random.default_rng(4))
    s2 = Scenario.from_dict({**base, "unknown_obstacles": {"count": 2, "full_block_fraction": 1.0}})
    assert all(ob.mu_per_m == math.inf for ob in s2.sample_case(np.random.default_rng(4)).obstacles)
    msg = err(Scenario.from_dict, {**base, "unknown_obstacles": {"full_block_fraction": 1.5}})
    assert "unknown_obstacles.full_block_fraction" in msg and "<= 1" in msg


def test_source_mix_picks_components_by_weight_and_refuses_both_forms():
    s = load_scenario("sites_mix")
    rng = np.random.default_rng(2)
    cases = [s.sample_case(rng) for _ in range(400)]
    paper = [c for c in cases if c.background_cpm == 20.0]
    assert all(c.intensity_cpm == 5520.0 for c in paper)
    assert 0.17 < len(paper) / len(cases) < 0.33  # weight 1 of 4
    assert all(600.0 <= c.background_cpm <= 3000.0 for c in cases if c.background_cpm != 20.0)
    mix = [{"weight": 1.0, "intensity_cpm": 5520.0, "background_cpm": 20.0}]
    msg = err(Scenario.from_dict, {"name": "a", "source": {"mix": mix, "background_cpm": 50.0}})
    assert "source.mix" in msg and "not both" in msg
    msg = err(Scenario.from_dict, {"name": "a", "source": {"mix": [{**mix[0], "weight": 0.0}]}})
    assert "source.mix[0].weight" in msg


def test_snr_is_the_free_space_rate_at_the_start_over_the_background():
    d = load_scenario("fixed").sample_case(np.random.default_rng(0)).to_dict()
    d.update(source_xy=[10.0, 15.0], start_xy=[10.0, 5.0], intensity_cpm=20000.0, background_cpm=1000.0)
    assert Case.from_dict(d).snr == pytest.approx(20000.0 / 100.0 / 1000.0)
    d.update(background_cpm=0.0)
    assert Case.from_dict(d).snr == math.inf


# ---------------------------------------------------------------------------------------------- several sources
def _multi(count, **source) -> Scenario:
    return Scenario.from_dict({"name": "multi", "source": {"count": count, **source}, "clearance_m": 0.35})


def test_several_sources_are_drawn_apart_and_clear_of_obstacles():
    s = Scenario.from_dict(
        {
            "name": "multi",
            "source": {"count": [0, 3], "intensity_cpm": [2000, 8000], "min_separation_m": 3.0},
            "unknown_obstacles": {"count": 2},
        }
    )
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(200):
        case = s.sample_case(rng)
        counts.append(len(case.sources))
        for i, a in enumerate(case.sources):
            assert 2000 <= a.intensity_cpm <= 8000
            assert wall_distance(a.xy, case.arena) >= s.clearance_m
            assert all(ob.distance_to_point(a.xy) >= s.clearance_m for ob in case.obstacles)
            assert all(math.dist(a.xy, b.xy) >= 3.0 for b in case.sources[:i])
        assert Case.from_dict(json.loads(json.dumps(case.to_dict()))) == case
    assert set(counts) == {0, 1, 2, 3}
    again = s.sample_case(np.random.default_rng(5))
    assert again == s.sample_case(np.random.default_rng(5))


def test_one_source_cases_keep_the_file_format_and_several_use_a_list():
    one = load_scenario("free").sample_case(np.random.default_rng(0))
    d = one.to_dict()
    assert list(d)[:3] == ["arena", "source_xy", "intensity_cpm"] and "sources" not in d
    two = _multi(2).sample_case(np.random.default_rng(0))
    d2 = two.to_dict()
    assert "source_xy" not in d2 and len(d2["sources"]) == 2
    assert Case.from_dict(d2) == two
    with pytest.raises(ValueError, match="holds 2 sources, not one"):
        _ = two.source_xy
    none = _multi(0).sample_case(np.random.default_rng(0))
    assert none.sources == () and none.snr == 0.0 and none.start_distance_m == math.inf
    assert Case.from_dict(none.to_dict()) == none


def test_a_single_source_scenario_saves_as_before_several_existed():
    d = load_scenario("fixed").to_dict()
    assert "count" not in d["source"] and "min_separation_m" not in d["source"]
    assert "count" in _multi([1, 2]).to_dict()["source"]


def test_bad_sources_get_one_line_each():
    two = _multi(2).sample_case(np.random.default_rng(1)).to_dict()
    a = two["sources"][0]
    both = {**two, "source_xy": a["xy"], "intensity_cpm": 100.0}
    assert "either source_xy / intensity_cpm (one source) or sources" in err(Case.from_dict, both)
    near = {**two, "sources": [a, {"xy": [a["xy"][0] + 0.6, a["xy"][1]], "intensity_cpm": 10.0}]}
    if near["sources"][1]["xy"][0] > two["arena"][0]:
        near["sources"][1]["xy"][0] = a["xy"][0] - 0.6
    assert re.search(r"sources\[1\]\.xy: overlaps sources\[0\]: 0\.600 m apart", err(Case.from_dict, near))
    box = {"center": a["xy"], "size": [1.0, 1.0], "mu_per_m": 10.0, "known": True, "name": "crate"}
    inside = {**two, "obstacles": [box]}
    assert "sources[0].xy: lies inside obstacles[0] (crate)" in err(Case.from_dict, inside)
    many = {**two, "sources": [{"xy": [1.0 + 2 * i, 10.0], "intensity_cpm": 10.0} for i in range(9)]}
    assert "sources: at most 8 sources, got 9" in err(Case.from_dict, many)
    assert "source.count: must be >= 0 and <= 8, got (1, 9)" in err(_multi, [1, 9])
    assert "source.count: needs 0 <= min <= max" in err(_multi, [3, 1])
    assert "source.min_separation_m: must exceed twice success_radius_m (1 m)" in err(
        _multi, 2, min_separation_m=0.8
    )
    assert "source.count: a site family draws one source" in err(
        SiteFamily.from_dict, {"name": "f", "source": {"count": 2}}
    )
    single = load_scenario("free").sample_case(np.random.default_rng(0)).to_dict()
    del single["intensity_cpm"]
    assert "missing required field(s) of Case: intensity_cpm" in err(Case.from_dict, single)


def test_an_unattainable_separation_fails_fast_and_says_so():
    s = _multi(8, min_separation_m=9.0)
    t0 = time.perf_counter()
    with pytest.raises(SamplingError, match="a further source not placed 9 m from the others"):
        s.sample_case(np.random.default_rng(0))
    assert time.perf_counter() - t0 < 5.0


def test_a_misspelt_key_beside_the_single_source_keys_is_named():
    d = load_scenario("free").sample_case(np.random.default_rng(0)).to_dict()
    d["source_xyz"] = d.pop("source_xy")
    assert "source_xyz: unknown key (did you mean 'source_xy'?)" in err(Case.from_dict, d)


def test_a_surveyed_field_refuses_several_sources():
    from saccl.experiments.real_scene import load_scene

    with pytest.raises(
        ConfigError, match="source.count: a measured field is of the one source that was surveyed"
    ):
        override(load_scene(), {"source.count": [1, 2]})
