"""The regional curriculum advances by its rules, in the configured order, and round-trips its state."""

import math

import numpy as np
import pytest

from saccl.config import ConfigError, from_dict
from saccl.task.scenario import Region, Scenario
from saccl.training.curriculum import WHOLE_AREA, CurriculumConfig, RegionCurriculum

AREA = Region((0.0, 20.0), (0.0, 20.0))


def test_default_regions_are_four_bands_ordered_from_the_entrance():
    cur = RegionCurriculum(CurriculumConfig(), AREA)
    assert [r.y for r in cur.regions] == [(0.0, 5.0), (5.0, 10.0), (10.0, 15.0), (15.0, 20.0)]
    assert all(r.x == (0.0, 20.0) for r in cur.regions)
    assert cur.stage_name == "U1" and cur.region == cur.regions[0]
    # listed out of order: sorted by the distance of the centre from y = 0
    shuffled = CurriculumConfig(regions=(((0, 1), (0.5, 1)), ((0, 0.5), (0, 0.5)), ((0.5, 1), (0, 0.5))))
    cur = RegionCurriculum(shuffled, AREA)
    assert [(r.x, r.y) for r in cur.regions] == [((0, 10), (0, 10)), ((10, 20), (0, 10)), ((0, 20), (10, 20))]
    # an explicit order wins
    cur = RegionCurriculum(CurriculumConfig(order=(3, 2, 1, 0)), AREA)
    assert cur.regions[0].y == (15.0, 20.0)


def test_regions_are_fractions_of_the_source_area():
    cur = RegionCurriculum(CurriculumConfig(), Region((1.0, 5.0), (2.0, 6.0)))
    assert cur.regions[0] == Region((1.0, 5.0), (2.0, 3.0))
    assert cur.regions[-1] == Region((1.0, 5.0), (5.0, 6.0))


def test_advances_after_n_episodes_then_stays_on_the_whole_area():
    cur = RegionCurriculum(CurriculumConfig(episodes_per_region=3, success_threshold=None), AREA)
    stages = []
    for _ in range(16):
        stages.append(cur.stage_name)
        cur.record(success=False)
    assert stages == ["U1"] * 3 + ["U2"] * 3 + ["U3"] * 3 + ["U4"] * 3 + [WHOLE_AREA] * 4
    assert cur.region is None and cur.finished
    assert [h["episode"] for h in cur.history] == [0, 3, 6, 9, 12]


def test_advances_early_on_the_moving_success_rate_but_not_before_the_window_fills():
    cfg = CurriculumConfig(episodes_per_region=100, success_threshold=0.75, window=4)
    cur = RegionCurriculum(cfg, AREA)
    for _ in range(3):
        assert not cur.record(True)  # 3/3 successes, but the window needs 4
    assert cur.record(True)  # 4/4 >= 0.75
    assert cur.stage_name == "U2" and cur.episodes_in_stage == 0 and math.isnan(cur.success_rate)
    outcomes = [False, True, True, False, True, True]  # windows: ..., [T,T,F,T]=0.75 at the 5th
    advanced = [cur.record(s) for s in outcomes]
    assert advanced == [False, False, False, False, True, False]
    assert "success 0.75" in cur.history[-1]["reason"]


def test_disabled_means_the_whole_area_from_the_start():
    cur = RegionCurriculum(CurriculumConfig(enabled=False), AREA)
    assert cur.region is None and cur.stage_name == WHOLE_AREA
    assert not any(cur.record(True) for _ in range(10))


def test_state_round_trip():
    cfg = CurriculumConfig(episodes_per_region=5, success_threshold=0.5, window=3)
    a = RegionCurriculum(cfg, AREA)
    for s in [True, False, False, False, False, True, True]:
        a.record(s)
    b = RegionCurriculum(cfg, AREA)
    b.load_state_dict(a.state_dict())
    assert b.state_dict() == a.state_dict() and b.region == a.region
    for s in [True, True, False, True]:
        assert a.record(s) == b.record(s)
    with pytest.raises(ValueError, match="stages"):
        RegionCurriculum(CurriculumConfig(regions=(((0, 1), (0, 1)),)), AREA).load_state_dict(a.state_dict())


def test_sources_follow_the_current_region():
    scenario = Scenario(name="t", arena=(20.0, 20.0))
    cur = RegionCurriculum(CurriculumConfig(), scenario.source_region)
    rng = np.random.default_rng(0)
    for region in cur.regions:
        for _ in range(20):
            assert region.contains(scenario.sample_case(rng, source_region=region).source_xy)


@pytest.mark.parametrize(
    "data,field",
    [
        ({"regions": [[[0, 1], [0.5, 0.2]]]}, "regions[0]"),
        ({"regions": []}, "regions"),
        ({"order": [0, 0, 1, 2]}, "order"),
        ({"episodes_per_region": 0}, "episodes_per_region"),
        ({"success_threshold": 1.5}, "success_threshold"),
        ({"windw": 3}, "windw"),
        ({"source_counts": [2, 1]}, "source_counts"),
        ({"source_counts": [-1]}, "source_counts"),
    ],
)
def test_bad_configs_name_the_field(data, field):
    with pytest.raises(ConfigError) as err:
        from_dict(CurriculumConfig, data, "curriculum")
    assert f"curriculum.{field}" in str(err.value)


def test_expanding_mode_keeps_the_earlier_regions_in_the_mix():
    cfg = CurriculumConfig(episodes_per_region=2, success_threshold=None, mode="expanding")
    cur = RegionCurriculum(cfg, AREA)
    seen = []
    for _ in range(10):
        seen.append(None if cur.region is None else cur.region.y)
        cur.record(success=True)
    assert seen == [(0.0, 5.0)] * 2 + [(0.0, 10.0)] * 2 + [(0.0, 15.0)] * 2 + [(0.0, 20.0)] * 2 + [None] * 2
    # the partition mode (the paper's) draws from the current band alone
    part = RegionCurriculum(
        CurriculumConfig(episodes_per_region=2, success_threshold=None, mode="partition"), AREA
    )
    for _ in range(4):
        part.record(success=True)
    assert part.region.y == (10.0, 15.0)
    with pytest.raises(ConfigError, match="mode"):
        from_dict(CurriculumConfig, {"mode": "mixed"})


def test_a_curriculum_over_the_number_of_sources():
    cfg = CurriculumConfig(source_counts=(1, 2), episodes_per_region=3, success_threshold=None)
    cur = RegionCurriculum(cfg, AREA)
    seen = []
    for _ in range(8):
        seen.append((cur.stage_name, cur.max_sources, cur.region))
        cur.record(success=True)
    assert seen == [("K<=1", 1, None)] * 3 + [("K<=2", 2, None)] * 3 + [(WHOLE_AREA, None, None)] * 2
    assert "K<=1: at most 1 source(s)" in cur.describe()
    again = RegionCurriculum(cfg, AREA)
    again.load_state_dict(cur.state_dict())
    assert again.stage_name == WHOLE_AREA
    off = RegionCurriculum(CurriculumConfig(source_counts=(1,), enabled=False), AREA)
    assert off.max_sources is None and off.finished


def test_the_cap_bounds_the_number_of_sources_drawn():
    from saccl.task.catalog import load_scenario

    scenario = load_scenario("several")
    rng = np.random.default_rng(0)
    counts = {len(scenario.sample_case(rng, max_sources=1).sources) for _ in range(40)}
    assert counts == {0, 1}
    assert max(len(scenario.sample_case(rng).sources) for _ in range(40)) == 3
