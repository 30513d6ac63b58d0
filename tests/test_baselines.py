"""Baselines: the Policy interface, seeding, observation decoding, source seeking and obstacle avoidance."""

import math

import numpy as np
import pytest

from saccl.config import ConfigError
from saccl.evaluation.baselines import (
    BASELINES,
    Decoded,
    GradientConfig,
    GradientPolicy,
    ObservationDecoder,
    RandomPolicy,
    make_baseline,
)
from saccl.evaluation.protocol import Policy
from saccl.task.env import EnvConfig, ObservationConfig, RadSearchEnv
from saccl.task.scenario import Case, CaseSource, Obstacle


def case(source=(10.0, 9.0), start=(10.0, 2.0), yaw=math.pi / 2, obstacles=(), max_steps=60):
    return Case(
        arena=(20.0, 20.0),
        sources=(CaseSource(source, 5520.0),),
        background_cpm=20.0,
        start_xy=start,
        start_yaw=yaw,
        success_radius_m=0.5,
        max_steps=max_steps,
        dwell_s=1.0,
        obstacles=obstacles,
    )


def run(policy, c, seed=0, env=None):
    env = env or RadSearchEnv("free")
    if hasattr(policy, "set_site"):  # as the evaluation does: the site map (its background, for gradient)
        from saccl.estimation.filter import SiteMap

        policy.set_site(SiteMap.from_case(c))
    policy.reset(seed)
    obs, info = env.reset(seed=seed, options={"case": c})
    actions = []
    while True:
        a = policy.act(obs)
        actions.append(np.asarray(a, dtype=float))
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            return info, term, np.array(actions)


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_are_policies_with_unit_actions(name):
    pol = make_baseline(name, seed=1)
    assert isinstance(pol, Policy)
    env = RadSearchEnv("fixed")
    obs, _ = env.reset(seed=3)
    if hasattr(pol, "set_site"):  # the estimator baselines get the map, as the evaluation gives it
        from saccl.estimation.filter import SiteMap

        pol.set_site(SiteMap.from_case(env.case))
    pol.reset(3)
    for _ in range(15):
        a = np.asarray(pol.act(obs))
        assert a.shape == (2,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        assert np.hypot(*a) == pytest.approx(1.0)
        obs, *_ = env.step(a)


def test_unknown_baseline_lists_the_valid_names():
    with pytest.raises(ConfigError, match="random, gradient"):
        make_baseline("nope")


def test_random_policy_is_seeded():
    obs = np.zeros(5 + 8 + 9, dtype=np.float32)

    def actions(seed):
        p = RandomPolicy()
        p.reset(seed)
        return np.array([p.act(obs) for _ in range(10)])

    np.testing.assert_array_equal(actions(4), actions(4))
    assert not np.allclose(actions(4), actions(5))
    angles = np.arctan2(*actions(7).T[::-1])
    assert np.ptp(angles) > 2.0  # directions spread over the circle


@pytest.mark.parametrize(
    "history,ranges,extras",
    [(3, 8, {}), (0, 8, {}), (2, 16, {}), (3, 8, {"belief": True})],
)
def test_decoder_recovers_pose_reading_and_ranges(history, ranges, extras):
    cfg = EnvConfig(observation=ObservationConfig(history_steps=history, n_ranges=ranges, **extras))
    env = RadSearchEnv("fixed", config=cfg)
    dec = ObservationDecoder(cfg.observation, (20.0, 20.0))
    obs, info = env.reset(seed=2, options={"case": case(source=(10.0, 5.0), start=(4.5, 9.7), yaw=0.3)})
    for _ in range(4):
        d = dec(obs)
        x, y, yaw = info["pose"]
        assert (d.x_m, d.y_m) == pytest.approx((x, y), abs=1e-5)
        assert d.yaw_rad == pytest.approx(yaw, abs=1e-5)
        assert d.reading_cpm == pytest.approx(info["reading_cpm"], rel=1e-4, abs=1e-3)
        assert d.ranges_m.shape == (ranges,) and np.all(d.ranges_m <= cfg.observation.range_max_m + 1e-6)
        obs, _, _, _, info = env.step(np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="expects"):
        ObservationDecoder(ObservationConfig(history_steps=history + 1, n_ranges=ranges), (20.0, 20.0))(obs)


def test_gradient_policy_climbs_to_a_nearby_source():
    info, success, actions = run(GradientPolicy(), case(source=(12.0, 4.5), start=(10.0, 2.0)))
    assert success and info["distance_m"] <= 0.5
    assert info["steps"] < 25


def test_gradient_policy_sweeps_to_a_far_source_without_crashing():
    info, success, _ = run(GradientPolicy(), case(source=(4.0, 16.0), start=(17.0, 1.5), max_steps=150))
    assert success
    assert info["collisions"] <= 2


def test_gradient_policy_is_deterministic_and_ignores_the_seed():
    c = case(source=(15.0, 12.0), start=(3.0, 2.0), max_steps=40)
    _, _, a = run(GradientPolicy(), c, seed=5)
    pol = GradientPolicy()
    _, _, b = run(pol, c, seed=5)
    np.testing.assert_array_equal(a, b)
    _, _, again = run(pol, c, seed=5)  # reset clears the memory
    np.testing.assert_array_equal(a, again)


def test_avoidance_turns_away_from_a_hit_ahead_and_keeps_its_side():
    pol = GradientPolicy()
    ranges = np.full(8, 3.0)
    ranges[0] = 0.45  # something 0.45 m straight ahead (yaw 0 = +x)
    ranges[1] = ranges[7] = 0.7
    d = Decoded(reading_cpm=20.0, x_m=10.0, y_m=10.0, yaw_rad=0.0, ranges_m=ranges)
    heading = pol._avoid(0.0, d)
    assert abs(math.degrees(heading)) >= 60  # not into the obstacle
    side = pol.state.side
    assert side in (1, -1)
    assert np.sign(pol._avoid(0.0, d)) == side  # sticks to the chosen side
    free = Decoded(reading_cpm=20.0, x_m=10.0, y_m=10.0, yaw_rad=0.0, ranges_m=np.full(8, 3.0))
    assert pol._avoid(0.4, free) == pytest.approx(0.4)


def test_gradient_policy_goes_around_an_obstacle_in_the_way():
    wall = Obstacle(center=(10.0, 6.0), size=(5.0, 1.0), mu_per_m=10.0, known=False)
    info, success, _ = run(
        GradientPolicy(), case(source=(10.0, 9.5), start=(10.0, 2.0), obstacles=(wall,), max_steps=150)
    )
    assert success
    assert info["collisions"] <= 5


def _sweep_readings(policy, background_cpm, n=40, seed=0):
    rng = np.random.default_rng(seed)
    obs_cfg = ObservationConfig()
    scale = math.log10(1.0 + obs_cfg.reading_scale_cpm)
    policy.reset(0)
    for counts in rng.poisson(background_cpm / 60.0, size=n):
        obs = np.zeros(obs_cfg.size(), dtype=np.float32)
        obs[0] = math.log10(1.0 + counts * 60.0) / scale
        obs[1], obs[3], obs[4] = 1.0, -0.8, -0.8  # heading +x, at (2, 2) m: far from any source
        obs[5 : 5 + obs_cfg.n_ranges] = 1.0
        policy.act(obs)


@pytest.mark.parametrize("background", [600.0, 1500.0, 3000.0])
def test_gradient_estimates_the_background_and_does_not_climb_on_it(background):
    pol = GradientPolicy(GradientConfig(background="estimate"))
    _sweep_readings(pol, background)
    assert pol.background_cpm() == pytest.approx(background, rel=0.15)
    detect, lose = pol.thresholds_cpm()
    assert background < lose < detect < 1.6 * background
    assert not pol.state.climbing  # background alone never looks like a source
    # The fixed thresholds of the paper's sites would climb on background noise at once.
    fixed = GradientPolicy(GradientConfig(adapt_to_background=False))
    _sweep_readings(fixed, background)
    assert fixed.state.climbing


def test_gradient_keeps_the_papers_thresholds_at_20_cpm():
    pol = GradientPolicy(GradientConfig(background="estimate"))
    _sweep_readings(pol, 20.0)
    assert pol.thresholds_cpm() == (180.0, 60.0)


def test_gradient_finds_a_strong_source_over_a_bright_background():
    c = Case(
        arena=(20.0, 20.0),
        sources=(CaseSource((12.0, 9.0), 30000.0),),
        background_cpm=1500.0,
        start_xy=(10.0, 2.0),
        start_yaw=math.pi / 2,
        success_radius_m=0.5,
        max_steps=120,
        dwell_s=1.0,
    )
    for background in ("site", "estimate"):
        info, term, _ = run(GradientPolicy(GradientConfig(background=background)), c)
        assert term, (background, info["distance_m"])


def test_gradient_takes_the_site_maps_background_when_given():
    from saccl.estimation.filter import SiteMap

    pol = GradientPolicy()
    pol.set_site(
        SiteMap(arena_m=(20.0, 20.0), boxes=np.zeros((0, 5)), mu_per_m=np.zeros(0), background_cpm=900.0)
    )
    pol.reset(0)
    assert pol.background_cpm() == 900.0
