"""The Gymnasium task: API conformance, determinism, physics-driven motion, rewards and info."""

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import saccl  # noqa: F401  (registers the envs)
from saccl.config import ConfigError
from saccl.task.catalog import load_scenario
from saccl.task.env import EnvConfig, ObservationConfig, RadSearchEnv, SpeedConfig
from saccl.task.scenario import Case, SamplingError


def free_case(source=(10.0, 18.0), start=(10.0, 2.0), yaw=math.pi / 2, **kw):
    d = dict(
        arena=(20.0, 20.0),
        source_xy=source,
        intensity_cpm=5520.0,
        background_cpm=20.0,
        start_xy=start,
        start_yaw=yaw,
        obstacles=(),
        success_radius_m=0.5,
        max_steps=150,
        dwell_s=1.0,
    )
    d.update(kw)
    return Case.from_dict(d)


@pytest.mark.parametrize("name", ["free", "fixed", "unknown", "world"])
def test_check_env_passes(name):
    env = gym.make(f"saccl/RadSearch-{name}-v0")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize(
    "history,ranges,belief",
    [(3, 8, False), (0, 8, False), (0, 0, False), (10, 4, False), (3, 8, True), (0, 0, True)],
)
def test_observation_layout_matches_the_documented_table(history, ranges, belief):
    obs_cfg = ObservationConfig(history_steps=history, n_ranges=ranges, belief=belief)
    env = RadSearchEnv("free", config=EnvConfig(observation=obs_cfg))
    # The docstring states n = 5 + n_ranges + 3 * history_steps (+ 10); keep the spec and the space in step.
    assert re.search(r"n = 5 \+ n_ranges \+ 3 \* history_steps", RadSearchEnv.__doc__)
    expected = 5 + ranges + 3 * history + 10 * int(belief)
    assert env.observation_space.shape == (expected,) and obs_cfg.size() == expected
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)


def test_same_seed_same_trajectory_and_different_seed_differs():
    def rollout(seed):
        env = gym.make("saccl/RadSearch-unknown-v0")
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        traj = [obs]
        for _ in range(20):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            traj.append(np.append(obs, r))
            if term or trunc:
                break
        return np.concatenate(traj), info["pose"]

    a, pa = rollout(3)
    b, pb = rollout(3)
    c, _ = rollout(4)
    np.testing.assert_array_equal(a, b)
    assert pa == pb
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_replayed_case_is_exact_and_accepts_dicts():
    env = RadSearchEnv("unknown")
    env.reset(seed=11)
    case = env.case
    outs = []
    for c in (case, case.to_dict()):
        obs, info = env.reset(seed=5, options={"case": c})
        steps = [env.step(np.array([0.3, 1.0]))[0] for _ in range(5)]
        outs.append(np.concatenate([obs, *steps]))
        assert env.case == case
    np.testing.assert_array_equal(outs[0], outs[1])


def test_held_direction_moves_along_it_with_the_adaptive_speed():
    env = RadSearchEnv("free")
    env.reset(seed=0, options={"case": free_case(source=(19.0, 19.0), start=(5.0, 5.0), yaw=0.0)})
    target = math.radians(60.0)
    action = np.array([math.cos(target), math.sin(target)])
    env.step(action)  # first period: turn and accelerate
    poses = []
    for _ in range(3):
        _, _, _, _, info = env.step(action)
        poses.append(info["pose"])
        assert info["speed_m_s"] == 1.0  # far from the source: low tier
    (x0, y0, _yaw0), (x1, y1, yaw1) = poses[0], poses[-1]
    assert abs(math.degrees(math.atan2(y1 - y0, x1 - x0) - target)) < 3.0
    assert abs(math.degrees(yaw1 - target)) < 3.0
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(2.0, rel=0.03)


def test_speed_tiers_follow_the_paper():
    rule = SpeedConfig()
    assert [rule.speed(c) for c in (0, 999.9, 1000, 5000, 5000.1, 1e6)] == [1.0, 1.0, 0.8, 0.8, 0.6, 0.6]
    assert SpeedConfig(adaptive=False, constant_speed_m_s=0.7).speed(1e6) == 0.7
    # In the env: next to the source the reading is far above 5000 CPM and the robot slows to 0.6 m/s.
    env = RadSearchEnv("free")
    env.reset(seed=0, options={"case": free_case(source=(10.0, 10.0), start=(10.0, 10.8), yaw=0.0)})
    _, _, _, _, info = env.step(np.array([1.0, 0.0]))
    assert info["speed_m_s"] == 0.6 and info["speed_tier"] == 2


def test_reward_is_the_sum_of_its_terms_and_success_terminates():
    env = RadSearchEnv("free")
    env.reset(seed=0, options={"case": free_case(source=(10.0, 6.0), start=(10.0, 2.0))})
    total_terms = []
    for _ in range(10):
        _, r, term, trunc, info = env.step(np.array([0.0, 1.0]))
        assert r == pytest.approx(sum(info["reward_terms"].values()))
        total_terms.append(info["reward_terms"])
        if term:
            break
    assert term and info["is_success"] and info["distance_m"] <= 0.5
    assert total_terms[-1]["success"] == env.config.reward.success
    assert all(t["time"] == -env.config.reward.time for t in total_terms)
    assert any(t["rise"] > 0 for t in total_terms) and any(t["new_max"] > 0 for t in total_terms)


def test_truncation_at_max_steps():
    env = RadSearchEnv("free")
    env.reset(seed=0, options={"case": free_case(max_steps=4)})
    flags = [env.step(np.zeros(2))[2:4] for _ in range(4)]  # hold still
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_obstacle_penalty_only_within_range_and_larger_when_closer():
    env = RadSearchEnv("fixed")
    scen = load_scenario("fixed")
    ob = scen.obstacles[0]
    west_face = ob.center[0] - ob.size[0] / 2
    penalties = []
    for gap in (3.0, 1.0, 0.5):
        env.reset(
            seed=0,
            options={
                "case": free_case(start=(west_face - gap, ob.center[1]), yaw=0.0, obstacles=scen.obstacles)
            },
        )
        _, _, _, _, info = env.step(np.array([1.0, 0.0]))
        penalties.append(info["reward_terms"]["obstacle"])
    assert penalties[0] == 0.0
    assert penalties[2] < penalties[1] < 0.0


def test_robot_never_ends_inside_a_box_under_random_driving():
    env = RadSearchEnv("unknown")
    rng = np.random.default_rng(0)
    for ep in range(3):
        env.reset(seed=ep)
        for _ in range(40):
            env.step(rng.uniform(-1, 1, size=2))
            x, y, _ = env.unwrapped.world.robot_pose()
            for ob in env.case.obstacles:
                c, s = math.cos(-ob.yaw), math.sin(-ob.yaw)
                lx = c * (x - ob.center[0]) - s * (y - ob.center[1])
                ly = s * (x - ob.center[0]) + c * (y - ob.center[1])
                inside = abs(lx) < ob.size[0] / 2 and abs(ly) < ob.size[1] / 2
                assert not inside, f"robot at ({x:.2f}, {y:.2f}) inside {ob}"
            assert 0 < x < 20 and 0 < y < 20


def test_unknown_obstacles_change_each_episode_without_recompiling():
    env = RadSearchEnv("unknown")
    env.reset(seed=0)
    model = env.world.model
    unknown = []
    for seed in range(4):
        env.reset(seed=seed)
        assert env.world.model is model
        unknown.append([ob for ob in env.case.obstacles if not ob.known])
    assert all(len(u) == 1 for u in unknown)
    assert len({(u[0].center, u[0].size, u[0].mu_per_m) for u in unknown}) == 4


def test_field_queries_agree_with_the_measurement_model():
    env = RadSearchEnv("fixed")
    _, info = env.reset(seed=2)
    x, y, _ = info["pose"]
    assert env.expected_cpm_at((x, y)) == pytest.approx(info["expected_cpm"], rel=1e-9)
    # Behind an obstacle the rate is attenuated, by exactly exp(-mu * chord).
    ob = load_scenario("fixed").obstacles[0]
    case = free_case(source=(ob.center[0] - 2.0, ob.center[1]), obstacles=load_scenario("fixed").obstacles)
    env.reset(seed=0, options={"case": case})
    behind = (ob.center[0] + 2.0, ob.center[1])
    chords = env.chords_at(behind)
    assert sum(chords.values()) == pytest.approx(ob.size[0], abs=1e-9)
    free_rate = 5520.0 * (1.0 / 4.0) ** 2
    assert env.expected_cpm_at(behind) - 20.0 == pytest.approx(
        free_rate * math.exp(-ob.mu_per_m * ob.size[0])
    )


def test_bad_actions_and_options_are_rejected_clearly():
    env = RadSearchEnv("free")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"sorce_region": None})
    with pytest.raises(RuntimeError, match="reset"):
        RadSearchEnv("free").step(np.zeros(2))


def test_source_region_is_sticky_and_can_be_reset():
    env = RadSearchEnv("free")
    env.unwrapped.set_source_region(((0.0, 20.0), (15.0, 20.0)))
    for seed in range(5):
        env.reset(seed=seed)
        assert env.case.source_xy[1] >= 15.0
    env.set_source_region(None)
    assert env.source_region == env.scenario.source_region


@pytest.mark.render
def test_rendered_frame_changes_when_the_robot_moves():
    env = RadSearchEnv("fixed", render_mode="rgb_array")
    env.reset(seed=0, options={"case": free_case(start=(4.0, 3.0), yaw=0.0)})
    a = env.render()
    assert a.shape == (480, 480, 3) and a.dtype == np.uint8
    assert a.std() > 5  # not blank
    for _ in range(3):
        env.step(np.array([1.0, 0.0]))
    b = env.render()
    assert np.abs(a.astype(int) - b.astype(int)).sum(axis=2).astype(bool).sum() > 50
    env.close()


def test_bad_env_config_names_the_field():

    with pytest.raises(ConfigError, match=r"observation\.history_steps: must be >= 0"):
        RadSearchEnv("free", config={"observation": {"history_steps": -1}})
    with pytest.raises(ConfigError, match=r"reward.*unknown key.*succes"):
        RadSearchEnv("free", config={"reward": {"succes": 1.0}})
    with pytest.raises(ConfigError, match=r"drive\.control_hz: must be > 0"):
        RadSearchEnv("free", config={"drive": {"control_hz": 0}})
    env = RadSearchEnv("free", config={"speed": {"adaptive": False}, "observation": {"history_steps": 0}})
    assert env.observation_space.shape == (13,) and not env.config.speed.adaptive


def test_history_blocks_hold_the_last_three_readings_and_actions_newest_first():
    """The paper's selective history: after each step the blocks hold exactly the previous 3 readings and
    the last 3 unit actions, newest first, zero before the start (a mutation that only fills the newest
    entry, or does not shift, fails here)."""
    import math

    env = RadSearchEnv("fixed")
    k, r = env.config.observation.history_steps, env.config.observation.n_ranges
    assert k == 3
    scale = math.log10(1.0 + env.config.observation.reading_scale_cpm)
    obs, info = env.reset(seed=11)
    readings = [info["reading_cpm"]]
    actions = []
    np.testing.assert_array_equal(obs[5 + r : 5 + r + 3 * k], 0.0)
    rng = np.random.default_rng(3)
    for _ in range(6):
        a = rng.uniform(-1, 1, 2)
        obs, *_, info = env.step(a.astype(np.float32))
        readings.append(info["reading_cpm"])
        actions.append(a / np.hypot(*a))
        hist_r = obs[5 + r : 5 + r + k]
        hist_a = obs[5 + r + k : 5 + r + 3 * k].reshape(k, 2)
        want_r = [min(1.5, math.log10(1.0 + c) / scale) for c in readings[-2::-1][:k]]
        want_a = actions[::-1][:k]
        want_r += [0.0] * (k - len(want_r))
        want_a += [np.zeros(2)] * (k - len(want_a))
        np.testing.assert_allclose(hist_r, want_r, atol=1e-6)
        np.testing.assert_allclose(hist_a, np.asarray(want_a), atol=1e-6)
        assert obs[0] == pytest.approx(min(1.5, math.log10(1.0 + readings[-1]) / scale), abs=1e-6)


def test_observation_layout_names_the_parts_of_the_vector():
    cfg = EnvConfig(observation=ObservationConfig(history_steps=2, n_ranges=4, belief=True))
    at = cfg.observation.layout()
    assert [at[k].stop - at[k].start for k in ("reading", "heading", "position", "ranges")] == [1, 2, 2, 4]
    assert at["history_actions"].stop == 5 + 4 + 3 * 2 and at["belief"].stop == cfg.observation.size()
    env = RadSearchEnv("free", config=cfg)
    before, _ = env.reset(seed=1)
    after, _, _, _, _ = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert after[at["history_readings"]][0] == pytest.approx(before[at["reading"]][0])
    assert after[at["history_actions"]][:2] == pytest.approx([0.0, 1.0], abs=1e-6)
    assert np.all(np.abs(after[at["belief"]]) <= 1.5)


def test_background_relative_speed_rule_keys_the_tiers_on_the_source_not_the_background():
    rule = SpeedConfig(reference="case")
    assert [rule.speed(c, 1500.0) for c in (2000.0, 2600.0, 7000.0)] == [1.0, 0.8, 0.6]
    assert SpeedConfig().speed(2000.0) == 0.8  # the paper's absolute rule: background alone is "medium"
    # A bright site, source far away: the absolute rule crawls at 0.8 m/s, the relative ones drive at 1.0.
    case = free_case(source=(18.0, 18.0), start=(2.0, 2.0), background_cpm=2000.0, intensity_cpm=6000.0)
    speeds = {}
    for ref in ("absolute", "case", "estimate"):
        env = RadSearchEnv("free", config={"speed": {"reference": ref}})
        env.reset(seed=1, options={"case": case})
        speeds[ref] = [env.step(np.array([0.0, 1.0]))[4]["speed_m_s"] for _ in range(6)]
    assert set(speeds["absolute"]) == {0.8}
    assert set(speeds["case"]) == {1.0} and set(speeds["estimate"]) == {1.0}
    with pytest.raises(ConfigError, match="reference"):
        RadSearchEnv("free", config={"speed": {"reference": "relative"}})


def test_reading_scale_neither_saturates_nor_vanishes_over_the_sites_range():
    """log10(1 + cpm) / log10(1 + 1e6): 20 CPM -> 0.22, 3000 -> 0.58, 60,000 at 0.1 m -> 1.13 (cap 1.5)."""
    env = RadSearchEnv("free")
    scale = env.observer.scaled_reading
    values = [scale(c) for c in (20.0, 600.0, 3000.0, 63000.0, 6.0e6 + 3000.0)]
    assert values == sorted(values) and 0.2 < values[0] and values[-1] < 1.2 < 1.5
    assert scale(3000.0) - scale(600.0) > 0.1  # backgrounds stay apart


def _metric_env(belief: bool) -> RadSearchEnv:
    return RadSearchEnv("free", config={"observation": {"frame": "metric", "belief": belief}})


def test_metric_frame_reads_the_same_situation_the_same_in_a_6_m_and_a_40_m_arena():
    # Robot 1.5 m from two walls, source 2.5 m ahead, nothing else within the 3 m ranges: the same
    # situation. The arena frame tells the two apart (the position is a fraction of the arena); the
    # metric frame must not.
    def run(arena, frame):
        env = RadSearchEnv("free", config={"observation": {"frame": frame}})
        case = free_case(arena=arena, source=(4.0, 1.5), start=(1.5, 1.5), yaw=0.0)
        obs = [env.reset(seed=3, options={"case": case})[0]]
        for a in ([0.0, 1.0], [-1.0, 0.0]):  # the far walls stay beyond the 3 m ranges
            obs.append(env.step(np.array(a, dtype=np.float32))[0])
        return np.array(obs)

    small, large = run((6.0, 6.0), "metric"), run((40.0, 40.0), "metric")
    assert small.shape[1] == ObservationConfig(frame="metric").size() == ObservationConfig().size() - 2
    np.testing.assert_array_equal(small, large)
    assert not np.array_equal(run((6.0, 6.0), "arena"), run((40.0, 40.0), "arena"))


def test_metric_belief_block_depends_on_the_estimate_relative_to_the_robot_not_on_the_arena():
    small, large = _metric_env(True), _metric_env(True)
    small.reset(seed=0, options={"case": free_case(arena=(6.0, 6.0), source=(4.0, 1.5), start=(1.5, 1.5))})
    large.reset(seed=0, options={"case": free_case(arena=(40.0, 40.0), source=(4.0, 1.5), start=(1.5, 1.5))})
    large.observer.estimate = small.observer.estimate  # the same posterior: the block must read the same
    np.testing.assert_array_equal(
        small.observer._belief(1.5, 1.5, None), large.observer._belief(1.5, 1.5, None)
    )
    # Distances are metres on one log scale: 1 m reads 0.15, 100 m reads 1.
    from saccl.task.env import metric_distance

    assert metric_distance(1.0) == pytest.approx(math.log(2) / math.log(101))
    assert metric_distance(100.0) == pytest.approx(1.0)
    obs = small._observation()
    assert small.observation_space.contains(obs)


def _sector_observer(arena, particles_xy, n_particles=20000):
    """An observer whose filter holds the given particles (equal weights) in a free arena."""
    from saccl.estimation.filter import EstimatorConfig, SiteMap
    from saccl.task.observation import Observer

    estimator = EstimatorConfig(n_particles=n_particles)
    observer = Observer(ObservationConfig(frame="metric", belief=True, sectors=8, estimator=estimator))
    observer.reset(SiteMap.of_obstacles(arena, [], 1.0, 20.0), np.random.default_rng(0))
    if particles_xy is not None:
        observer.estimator.particles[:, :2] = particles_xy
    return observer


def test_sectors_read_one_half_where_nothing_is_known_and_zero_where_it_is_ruled_out():
    # The filter's prior is uniform over the arena: p = q in every sector, away from the walls.
    observer = _sector_observer((40.0, 40.0), None)
    np.testing.assert_allclose(observer._sectors(20.0, 20.0), 0.5, atol=0.06)
    # Every particle 2 m east of the robot: the east sector holds it all, the others nothing.
    observer = _sector_observer((40.0, 40.0), np.array([22.0, 20.0]))
    np.testing.assert_allclose(observer._sectors(20.0, 20.0), [1.0] + [0.0] * 7, atol=0.01)
    # ... and beyond the sectors' 6 m it is no sector's: all read 0.
    np.testing.assert_array_equal(observer._sectors(10.0, 20.0), np.zeros(8))


def test_sectors_read_a_ruled_out_neighbourhood_alike_in_a_6_m_and_a_40_m_arena():
    # Uniform over the arena except a disc of 2 m round the robot that the readings have ruled out, 1.5 m
    # from two walls: "nothing here, nothing known beyond" in both sites. The unexplored sectors read a
    # little more in the small one, whose remaining area is a smaller share of the prior (p / q grows).
    def sectors(side):
        rng = np.random.default_rng(1)
        xy = rng.uniform(0.0, side, (400000, 2))
        xy = xy[np.hypot(*(xy - 1.5).T) > 2.0][:20000]
        return _sector_observer((side, side), xy, len(xy))._sectors(1.5, 1.5)

    small, large = sectors(6.0), sectors(40.0)
    assert small[4] == large[4] == small[6] == large[6] == 0.0  # west, south: the wall within the disc
    assert np.all((small[:3] > 0.45) & (small[:3] < 0.6)) and np.all((large[:3] > 0.4) & (large[:3] < 0.55))
    np.testing.assert_allclose(small, large, atol=0.12)


def test_sectors_need_the_belief_and_leave_every_earlier_observation_unchanged():
    with pytest.raises(ConfigError, match="sectors"):
        ObservationConfig(sectors=8)
    plain = ObservationConfig(frame="metric", belief=True)
    with_sectors = ObservationConfig(frame="metric", belief=True, sectors=8)
    assert with_sectors.size() == plain.size() + 8
    assert with_sectors.layout()["belief"] == plain.layout()["belief"]
    assert plain.layout()["sectors"] == slice(plain.size(), plain.size())
    env = RadSearchEnv("world", config={"observation": {"frame": "metric", "belief": True, "sectors": 8}})
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        assert env.observation_space.contains(obs)
        obs = env.step(env.action_space.sample())[0]


def test_the_first_leg_rule_reaches_the_planner(monkeypatch):
    """``ObservationConfig.leg`` is what the belief's first leg is planned with (the planner's own behaviour:
    tests/test_estimation.py)."""
    from saccl.task import observation

    rules = []

    def spy(*args, near="bare"):
        rules.append(near)
        return first_leg(*args, near=near)

    first_leg = observation.first_leg
    monkeypatch.setattr(observation, "first_leg", spy)
    for leg in ("bare", "distance"):
        env = RadSearchEnv("fixed", config={"observation": {"belief": True, "leg": leg}})
        env.reset(seed=0)
        env.step(env.action_space.sample())
        assert rules and set(rules) == {leg}
        rules.clear()


def _along_the_wall(clearance_m: float) -> tuple[float, int, float]:
    """Eight steps of a direction mostly into the west wall (x = 0): the gain in y (m), the contact steps,
    and the last step's R_o."""
    env = RadSearchEnv("free", config={"slide": {"clearance_m": clearance_m}})
    env.reset(seed=0, options={"case": free_case(start=(1.5, 10.0), yaw=math.pi)})
    for _ in range(8):
        _, _, _, _, info = env.step(np.array([-1.0, 0.25]))
    return info["pose"][1] - 10.0, info["collisions"], info["reward_terms"]["obstacle"]


def test_the_slide_turns_a_push_into_a_wall_into_motion_along_it():
    pinned, slid = _along_the_wall(0.0), _along_the_wall(0.4)
    assert pinned[0] < 0.5 and pinned[1] >= 6  # off: the robot stands against the wall
    assert slid[0] > 2 * pinned[0] + 0.5 and slid[1] <= pinned[1] // 2
    assert slid[2] < 0.0  # R_o still reads the policy's direction, into the wall


def test_the_slide_bends_only_what_points_into_a_close_ray():
    from saccl.task.motion import SlideConfig, slide

    cfg, rays = SlideConfig(clearance_m=0.4), np.arange(8) * math.pi / 4
    ranges = np.full(8, 3.0)
    ranges[0] = 0.2  # a wall straight ahead, along +x
    north = np.array([0.0, 1.0])
    assert np.array_equal(slide(north, ranges, rays, 0.0, cfg), north)  # along the wall: unchanged
    assert np.array_equal(slide(np.array([-1.0, 0.0]), ranges, rays, 0.0, cfg), [-1.0, 0.0])  # away from it
    bent = slide(np.array([0.6, 0.8]), ranges, rays, 0.0, cfg)
    assert bent[0] < 0.0 < bent[1] and math.hypot(*bent) == pytest.approx(1.0)
    head_on = slide(np.array([1.0, 0.0]), ranges, rays, -0.5, cfg)  # facing south of east: slides south
    assert head_on[1] < 0.0 and head_on[0] < 0.0
    assert np.array_equal(slide(np.zeros(2), ranges, rays, 0.0, cfg), np.zeros(2))  # a hold stays a hold
    assert np.array_equal(slide(np.array([1.0, 0.0]), ranges, rays, 0.0, SlideConfig()), [1.0, 0.0])  # off
    with pytest.raises(ConfigError, match=r"slide\.clearance_m: needs range rays"):
        RadSearchEnv("free", config={"slide": {"clearance_m": 0.4}, "observation": {"n_ranges": 0}})
    with pytest.raises(ConfigError, match=r"slide\.clearance_m: must be below the rays' cap"):
        RadSearchEnv("free", config={"slide": {"clearance_m": 3.0}})


def test_the_slide_follows_a_flat_wall_that_several_rays_reach():
    """A wall 0.25 m ahead reaches the rays at +-45 degrees too (0.35 m): they must not tilt the wall, so a
    direction north of east slides north and one south of east slides south, each backing off as much
    (``back_off`` 1: 45 degrees off the wall)."""
    from saccl.task.motion import SlideConfig, slide

    rays = np.arange(8) * math.pi / 4
    ranges = np.array([min(0.25 / math.cos(a), 3.0) if math.cos(a) > 1e-9 else 3.0 for a in rays])
    assert (ranges < 0.4).sum() == 3
    for degrees in (10, 30, 60, 80, -10, -30, -60):
        a = math.radians(degrees)
        out = slide(np.array([math.cos(a), math.sin(a)]), ranges, rays, 0.0, SlideConfig(clearance_m=0.4))
        assert out == pytest.approx([-math.sqrt(0.5), math.copysign(math.sqrt(0.5), degrees)])
    between = np.full(8, 3.0)
    between[[2, 6]] = 0.3  # a passage as wide on either side: nothing to slide along
    assert np.array_equal(
        slide(np.array([0.0, 1.0]), between, rays, 0.0, SlideConfig(clearance_m=0.4)), [0, 1]
    )


def test_baselines_refuse_the_metric_frame_they_cannot_decode():
    from saccl.evaluation.baselines import ObservationDecoder

    with pytest.raises(ValueError, match="metric"):
        ObservationDecoder(ObservationConfig(frame="metric"))


def test_the_rise_term_is_paid_only_for_a_strictly_higher_reading():
    # No background and a vanishing source: every reading is 0 CPM, so none is higher than the last.
    env = RadSearchEnv("free")
    env.reset(seed=0, options={"case": free_case(intensity_cpm=1e-9, background_cpm=0.0)})
    for _ in range(5):
        _, _, _, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
        assert info["reading_cpm"] == 0.0 and info["reward_terms"]["rise"] == 0.0
    # ...and paid when it does rise: a bright source ahead.
    env.reset(seed=0, options={"case": free_case(intensity_cpm=1e6, background_cpm=0.0, source=(10.0, 8.0))})
    rises = [env.step(np.array([0.0, 1.0], dtype=np.float32))[4]["reward_terms"]["rise"] for _ in range(4)]
    assert max(rises) == pytest.approx(0.1)


def test_complex_actions_are_refused_not_truncated():
    env = RadSearchEnv("free")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        env.step(np.array([1 + 2j, 0.0]))


# ---------------------------------------------------------------------------------------------- several sources
def _two_source_env(sources, count=(0, 3)):
    from saccl.task.scenario import Scenario

    scenario = Scenario.from_dict({"name": "multi", "source": {"count": list(count)}})
    case = free_case(max_steps=30).to_dict()
    del case["source_xy"], case["intensity_cpm"]
    case["sources"] = [{"xy": list(xy), "intensity_cpm": i} for xy, i in sources]
    return RadSearchEnv(scenario), Case.from_dict(case)


def test_the_detector_reads_the_sum_of_every_source():
    a, b = ((10.0, 8.0), 5520.0), ((4.0, 15.0), 20000.0)
    env, both = _two_source_env([a, b])
    env.reset(seed=0, options={"case": both})
    point = (7.0, 11.0)
    total = env.expected_cpm_at(point)
    singles = []
    for src in (a, b):
        one_env, one = _two_source_env([src])
        one_env.reset(seed=0, options={"case": one})
        singles.append(one_env.expected_cpm_at(point) - one.background_cpm)
    assert total == pytest.approx(sum(singles) + both.background_cpm, rel=1e-12)
    assert env.chords_at(point, source=1) == {}
    with pytest.raises(ValueError, match="source 2: the case holds 2 source"):
        env.chords_at(point, source=2)
    assert env.world.model.site_pos[env.world.source_site_ids[1]][:2].tolist() == [4.0, 15.0]


def test_each_find_pays_and_the_episode_ends_when_all_are_found():
    # Straight up x = 10 from y = 2: past the source at y = 6, then the one at y = 12.
    env, case = _two_source_env([((10.0, 12.0), 5520.0), ((10.0, 6.0), 5520.0)])
    _, info = env.reset(seed=0, options={"case": case})
    assert info["n_sources"] == 2 and info["sources_found"] == 0 and not info["is_success"]
    finds, end = [], None
    for t in range(30):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 1.0]))
        if info["reward_terms"]["success"]:
            finds.append((t, info["reward_terms"]["success"], info["sources_found"]))
        if terminated or truncated:
            end = (t, terminated, info["is_success"])
            break
    assert [f[1:] for f in finds] == [(10.0, 1), (10.0, 2)] and finds[0][0] < finds[1][0]
    assert end == (finds[1][0], True, True)


def test_a_case_without_a_source_runs_to_its_step_limit():
    env, case = _two_source_env([])
    _, info = env.reset(seed=0, options={"case": case})
    assert info["n_sources"] == 0 and info["distance_m"] == 0.0 and not info["is_success"]
    for _ in range(case.max_steps):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        assert info["reward_terms"]["success"] == 0.0 and not terminated
    assert truncated and not info["is_success"]


def test_a_case_with_more_sources_than_the_scenario_allows_is_refused():
    env, case = _two_source_env([((10.0, 12.0), 5520.0), ((10.0, 6.0), 5520.0)], count=(1, 1))
    with pytest.raises(ValueError, match="holds 2 sources, but scenario 'multi' allows at most 1"):
        env.reset(seed=0, options={"case": case})


def test_a_declaration_ends_the_search_and_is_right_only_with_nothing_left():
    none_env, none = _two_source_env([])
    none_env = RadSearchEnv(none_env.scenario, config={"declare": True})
    assert none_env.action_space.shape == (3,)
    _, info = none_env.reset(seed=0, options={"case": none})
    assert info["reward_terms"]["declare"] == 0.0
    _, _, terminated, _, info = none_env.step(np.array([1.0, 0.0, -1.0]))  # not declared: goes on
    assert not terminated and info["reward_terms"]["declare"] == 0.0
    _, _, terminated, _, info = none_env.step(np.array([1.0, 0.0, 0.98]))  # not above DECLARE_ABOVE
    assert not terminated
    _, _, terminated, truncated, info = none_env.step(np.array([1.0, 0.0, 0.995]))
    assert terminated and not truncated and info["is_success"] and info["reward_terms"]["declare"] == 10.0
    env, two = _two_source_env([((10.0, 12.0), 5520.0), ((10.0, 6.0), 5520.0)])
    env = RadSearchEnv(env.scenario, config={"declare": True})
    env.reset(seed=0, options={"case": two})
    _, _, terminated, _, info = env.step(np.array([0.0, 1.0, 1.0]))
    assert terminated and not info["is_success"] and info["reward_terms"]["declare"] == -20.0
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(np.array([0.0, 1.0]))


def test_the_found_block_counts_finds_and_the_belief_turns_to_the_next_source():
    env, two = _two_source_env([((10.0, 12.0), 5520.0), ((10.0, 6.0), 5520.0)])
    cfg = {"observation": {"belief": True, "found": True}, "declare": True}
    env = RadSearchEnv(env.scenario, config=cfg)
    at = env.config.observation.layout()["found"]
    assert at.stop == env.observation_space.shape[0] and at.stop - at.start == 2
    obs, _ = env.reset(seed=0, options={"case": two})
    assert obs[at][0] == 0.0 and 0.0 < obs[at][1] <= 1.0
    for _ in range(150):  # drive north over (10, 6), then towards (10, 12)
        x, y, _ = env.unwrapped.world.robot_pose()
        goal = (10.0, 6.0) if not env.unwrapped._found[1] else (10.0, 12.0)
        obs, _, terminated, _, info = env.step(np.array([goal[0] - x, goal[1] - y, -1.0]))
        if info["sources_found"] == 1:
            break
    assert info["sources_found"] == 1 and obs[at][0] == pytest.approx(1 / 8)
    assert 0.0 <= obs[at][1] <= 1.0
    assert env.unwrapped.observer.search.found.sources  # fitted, and the belief restarted without it
    assert math.dist(env.unwrapped.observer.search.found.sources[0][0], (10.0, 6.0)) < 0.6


def test_a_declaration_the_belief_does_not_confirm_is_refused():
    """With the belief of the next source the search goes on while the observed P(another source) is not
    below DECLARE_BELOW_P; without it every declaration counts."""
    from saccl.task.env import DECLARE_BELOW_P

    env, none = _two_source_env([])
    for observation, ends in (({"found": True}, True), ({"belief": True, "found": True}, False)):
        declaring = RadSearchEnv(env.scenario, config={"observation": observation, "declare": True})
        obs, _ = declaring.reset(seed=0, options={"case": none})
        if ends is False:
            assert DECLARE_BELOW_P < obs[-1] < 1.0  # nothing measured yet: P(another) is far from 0
        _, _, terminated, _, info = declaring.step(np.array([1.0, 0.0, 1.0]))
        assert terminated is ends and info["reward_terms"]["declare"] == (10.0 if ends else 0.0), observation
        if ends is False:  # once the belief holds another source unlikely, the declaration counts
            declaring.observer.search.p_source = lambda: DECLARE_BELOW_P / 2
            assert declaring.step(np.array([1.0, 0.0, 1.0]))[2] is True
        declaring.close()


def test_a_cap_on_the_number_of_sources_holds_for_every_following_reset():
    env = RadSearchEnv("several", config=EnvConfig(declare=True, observation=ObservationConfig(found=True)))

    def counts(seeds, **options):
        out = []
        for s in seeds:
            env.reset(seed=s, **options)
            out.append(len(env.case.sources))
        return out

    env.set_max_sources(0)
    assert counts(range(5)) == [0] * 5
    env.set_max_sources(None)
    assert max(counts(range(30))) == 3
    assert max(counts(range(30), options={"max_sources": 1})) == 1
    with pytest.raises(ValueError, match="max_sources"):
        env.set_max_sources(True)
    with pytest.raises(ValueError, match="max_sources"):
        env.reset(seed=0, options={"max_sources": -1})
    env.close()
    world = RadSearchEnv("world")
    world.reset(seed=0, options={"max_sources": 1})  # a family's one source is within any cap >= 1
    with pytest.raises(SamplingError, match="one source per case"):
        world.reset(seed=0, options={"max_sources": 0})
    world.close()
