"""Source-term estimation: vectorised chords, the particle filter, its degenerate inputs, the env's belief
block, the estimator baselines and the evaluation's estimate columns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap, slab_chords
from saccl.sim.radiation import ChordTracer, box_chord_analytic
from saccl.sim.world import World
from saccl.task.scenario import Obstacle

SOURCE = (12.0, 14.0)
I_CPM, B_CPM = 5520.0, 20.0


# ---------------------------------------------------------------------------------------------- chords
@pytest.fixture(scope="module")
def world_two_boxes():
    obstacles = [
        Obstacle(center=(6.0, 10.0), size=(2.0, 2.0)),
        Obstacle(center=(14.0, 12.0), size=(2.0, 3.0), yaw=0.3),
    ]
    w = World(arena_size_m=(20.0, 20.0), obstacle_slots=2)
    w.set_obstacles(obstacles)
    boxes = np.array([[*o.center, o.size[0] / 2, o.size[1] / 2, o.yaw] for o in obstacles])
    return w, boxes, obstacles


def test_slab_chords_match_the_3d_oracle_on_random_segments(world_two_boxes):
    w, boxes, _ = world_two_boxes
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 20, (500, 2)), rng.uniform(0, 20, (500, 2))
    b[:100, 1] = a[:100, 1]  # axis-parallel segments, horizontal and vertical
    b[100:200, 0] = a[100:200, 0]
    ours = slab_chords(boxes, a, b)
    z = 0.2
    for k, (cx, cy, hx, hy, yaw) in enumerate(boxes):
        rot = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        ref = [
            box_chord_analytic((cx, cy, 0.5), (hx, hy, 0.5), rot, (*p, z), (*q, z))
            for p, q in zip(a, b, strict=True)
        ]
        np.testing.assert_allclose(ours[:, k], ref, atol=1e-12)
    assert (ours > 0).any(), "no segment crossed a box: the test would prove nothing"


def test_mj_ray_tracer_and_slab_agree_through_corners(world_two_boxes):
    """Segments through a box corner exactly: the tracer once gave the whole source-to-corner distance."""
    w, boxes, obstacles = world_two_boxes
    tracer = ChordTracer(w.model, 3)
    z = float(w.detector_position()[2])
    gids = [int(g) for g in w.obstacle_geom_ids[:2]]
    rng = np.random.default_rng(1)
    worst, crossed = 0.0, 0
    for ob in obstacles:
        for corner in ob.corners():
            for _ in range(60):
                ang = rng.uniform(0, 2 * math.pi)
                u = np.array([math.cos(ang), math.sin(ang)])
                a, b = np.array(corner) + rng.uniform(0.5, 8) * u, np.array(corner) - rng.uniform(0.5, 8) * u
                chords = tracer.chords(w.data, [*a, z], [*b, z])
                mj = np.array([chords.get(g, 0.0) for g in gids])
                sl = slab_chords(boxes, a, b)[0]
                worst = max(worst, float(np.max(np.abs(mj - sl))))
                crossed += int((sl > 0).any())
    assert worst < 1e-9
    assert crossed > 50  # both kinds: lines through the interior and lines that only touch a corner


# ---------------------------------------------------------------------------------------------- filter
def _site(boxes=(), mu=(), background=B_CPM) -> SiteMap:
    return SiteMap(
        (20.0, 20.0), np.asarray(boxes, float).reshape(-1, 5), np.asarray(mu, float), 1.0, background
    )


def _expected_counts(site: SiteMap, det, source=SOURCE, intensity=I_CPM, background=B_CPM) -> float:
    r2 = max((det[0] - source[0]) ** 2 + (det[1] - source[1]) ** 2, 0.01)
    depth = float((slab_chords(site.boxes, source, det)[0] * site.mu_per_m).sum()) if len(site.boxes) else 0.0
    return (intensity / r2 * math.exp(-depth) + background) * site.dwell_s / 60.0


def _path() -> np.ndarray:
    """A fixed survey: up the middle from the entrance, then a loop around the source at 1-3 m."""
    up = np.column_stack([np.full(12, 10.0), np.linspace(1.0, 12.0, 12)])
    t = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    loop = np.column_stack([SOURCE[0] + 2.0 * np.cos(t), SOURCE[1] + 2.0 * np.sin(t)])
    near = np.column_stack([SOURCE[0] + 0.8 * np.cos(t[::2]), SOURCE[1] + 0.8 * np.sin(t[::2])])
    return np.vstack([up, loop, near])


def _run(site: SiteMap, seed: int, path: np.ndarray | None = None) -> ParticleFilter:
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(site, EstimatorConfig(), np.random.default_rng(seed + 1000))
    for det in _path() if path is None else path:
        pf.update(det, int(rng.poisson(_expected_counts(site, det))))
    return pf


def test_converges_on_a_synthetic_survey_in_free_space():
    est = _run(_site(), seed=0).estimate()
    assert est.error_m(SOURCE) < 0.2
    assert abs(math.log(est.intensity_cpm / I_CPM)) < 0.25
    assert est.region_contains(SOURCE)
    assert est.mass_within_1m > 0.9


def test_converges_with_a_known_obstacle_between_path_and_source():
    box = (10.5, 11.0, 1.0, 0.6, 0.0)  # across the line of sight of the approach
    site = _site([box], [20.0])
    path = _path()
    assert (slab_chords(site.boxes, np.asarray(SOURCE)[None], path)[:, 0] > 0).sum() >= 3
    est = _run(site, seed=3, path=path).estimate()
    assert est.error_m(SOURCE) < 0.25
    # A filter without the box absorbs the same readings too (the near loop dominates its estimate), but
    # only the aware one predicts the attenuated rate behind the box for a hypothesis at the source.
    unaware = ParticleFilter(_site(), EstimatorConfig(), np.random.default_rng(1003))
    rng = np.random.default_rng(3)
    for det in path:
        unaware.update(det, int(rng.poisson(_expected_counts(site, det))))
    assert unaware.n_updates == len(path)
    chords = slab_chords(site.boxes, np.asarray(SOURCE)[None], path)[:, 0]
    shadowed = path[int(np.argmax(chords))]
    chord = float(chords.max())
    assert chord > 0
    at_source = np.asarray([SOURCE])
    aware_rate = float(ParticleFilter(site).geometry(shadowed, at_source)[0])
    free_rate = float(unaware.geometry(shadowed, at_source)[0])
    assert aware_rate == pytest.approx(free_rate * math.exp(-20.0 * chord), rel=1e-9)
    assert aware_rate < 0.1 * free_rate


def test_credible_region_coverage_lies_in_its_band():
    """Over 30 seeded surveys the 95% region covers the source in 80-100% of them (the shipped test sets
    measure 86-99%, docs/estimation.md); a covariance 10x too small covers far fewer."""
    covered, covered_shrunk = 0, 0
    for seed in range(30):
        pf = _run(_site(), seed=100 + seed, path=_path()[:30])  # stop before the close loop: wider posteriors
        est = pf.estimate()
        covered += est.region_contains(SOURCE)
        covered_shrunk += est.region_contains(SOURCE, level=5.991 / 10.0)
    assert 24 <= covered <= 30
    assert covered_shrunk < covered


def test_same_seed_same_estimate_and_background_can_be_estimated():
    a, b = _run(_site(), seed=5).estimate(), _run(_site(), seed=5).estimate()
    assert a == b
    est = _run(_site(background=None), seed=6).estimate()
    assert est.error_m(SOURCE) < 0.4
    assert 5.0 < est.background_cpm < 80.0


@pytest.mark.parametrize("counts", [math.nan, -1, 2.5, math.inf])
def test_bad_counts_raise(counts):
    pf = ParticleFilter(_site())
    with pytest.raises(ValueError, match="counts"):
        pf.update((1.0, 1.0), counts)


def test_bad_position_dwell_and_arena_raise():
    pf = ParticleFilter(_site())
    with pytest.raises(ValueError, match="detector_xy"):
        pf.update((math.nan, 1.0), 3)
    with pytest.raises(ValueError, match="dwell_s"):
        pf.update((1.0, 1.0), 3, dwell_s=0.0)
    with pytest.raises(ValueError, match="arena_m"):
        SiteMap((0.0, 20.0), np.zeros((0, 5)), np.zeros(0))


def test_all_zero_readings_give_a_finite_estimate_away_from_the_robot():
    pf = ParticleFilter(_site())
    for k in range(40):
        pf.update((2.0 + 0.1 * k, 2.0), 0)
    est = pf.estimate()
    assert all(math.isfinite(v) for v in (*est.mean_xy, est.intensity_cpm, est.ess, *np.ravel(est.cov_xy)))
    assert est.error_m((2.0, 2.0)) > 3.0  # zeros say "not here"
    assert est.intensity_cpm < math.sqrt(1e3 * 1e5)  # and "rather weak"


def test_update_cost_is_small():
    """The issue's budget is 2 ms per update with 2000 particles; this guards a 10x regression only."""
    import time

    site = _site([(6.0, 10.0, 1.0, 1.0, 0.0), (14.0, 12.0, 1.0, 1.0, 0.0)], [10.0, 10.0])
    pf = ParticleFilter(site)
    t0 = time.perf_counter()
    for k in range(50):
        pf.update((10.0, 1.0 + 0.2 * k), 1)
    assert (time.perf_counter() - t0) / 50 < 0.02


# ---------------------------------------------------------------------------------------------- env
def test_belief_block_follows_the_env_filter_and_leaves_readings_unchanged():
    from saccl.task.env import BELIEF_SIZE, RadSearchEnv

    plain = RadSearchEnv("fixed")
    belief = RadSearchEnv("fixed", config={"observation": {"belief": True}})
    assert belief.observation_space.shape[0] == plain.observation_space.shape[0] + BELIEF_SIZE
    o1, i1 = plain.reset(seed=4)
    o2, i2 = belief.reset(seed=4)
    np.testing.assert_array_equal(o1, o2[: o1.shape[0]])
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        o1, *_, i1 = plain.step(a)
        o2, *_, i2 = belief.step(a)
        assert i1["counts"] == i2["counts"]
    est = i2["estimate"]
    x, y, _ = i2["pose"]
    block = o2[-BELIEF_SIZE:]
    d = math.hypot(est.mean_xy[0] - x, est.mean_xy[1] - y)
    np.testing.assert_allclose(block[:2], [(est.mean_xy[0] - x) / d, (est.mean_xy[1] - y) / d], atol=1e-5)
    np.testing.assert_allclose(block[4], d / 20.0, atol=1e-5)
    assert np.hypot(*block[2:4]) == pytest.approx(1.0, abs=1e-5)
    assert belief.observation_space.contains(o2)
    assert belief.estimator.n_updates == 16  # the reset reading and one per step
    assert "estimate" not in i1


# ---------------------------------------------------------------------------------------------- baselines
@pytest.mark.parametrize("name", ["pf_greedy", "pf_infotaxis"])
def test_estimator_baselines_find_sources(name):
    from saccl.evaluation.baselines import make_baseline
    from saccl.evaluation.protocol import evaluate
    from saccl.task.testset import load_testset

    ts = load_testset("fixed").subset(range(6))
    result = evaluate(make_baseline(name), ts, config=None)
    assert sum(e.success for e in result.episodes) >= 5
    assert all(math.isfinite(e.estimate_error_m) for e in result.episodes)


def test_estimator_baseline_needs_the_site_map():
    from saccl.evaluation.baselines import make_baseline

    policy = make_baseline("pf_greedy")
    with pytest.raises(RuntimeError, match="set_site"):
        policy.reset(0)


# ---------------------------------------------------------------------------------------------- planning
def test_first_leg_goes_round_a_box_and_straight_when_clear():
    from saccl.estimation.planning import first_leg

    boxes = np.array([[6.0, 10.0, 1.0, 1.0, 0.0], [14.0, 12.0, 1.0, 1.0, 0.0]])
    leg, length = first_leg((10.0, 2.0), (10.0, 18.0), boxes, 0.45, (20.0, 20.0))
    np.testing.assert_allclose(leg, [0.0, 1.0])
    assert length == pytest.approx(16.0)
    leg, length = first_leg((6.0, 7.0), (6.0, 13.0), boxes, 0.45, (20.0, 20.0))  # the west box in the way
    corner = np.array([7.45, 8.55])  # or its mirror: both are shortest; one must be chosen
    mirrored = np.array([4.55, 8.55])
    start = np.array([6.0, 7.0])
    want = [(c - start) / np.hypot(*(c - start)) for c in (corner, mirrored)]
    assert any(np.allclose(leg, w, atol=1e-6) for w in want)
    assert length == pytest.approx(2 * math.hypot(1.45, 1.55) + 2.9, rel=1e-6)
    # The goal inside a box: straight there (the estimate may sit in a shielded spot).
    leg, _ = first_leg((6.0, 7.0), (6.0, 10.0), boxes, 0.45, (20.0, 20.0))
    np.testing.assert_allclose(leg, [0.0, 1.0])


def test_first_leg_near_a_thin_plate_keeps_the_robots_distance_from_its_corner():
    """Within the clearance of a thin plate, the bare plate's corner is a leg the robot's body cannot pass
    (docs/notes.md, 2026-12-20 (later)); ``near="distance"`` keeps the distance the robot already has."""
    from saccl.estimation.planning import first_leg

    plate = np.array([[5.0, 5.0, 0.43, 0.025, 0.0]])  # 0.86 m x 0.05 m
    start, goal = (5.3, 4.75), (5.0, 6.0)  # 0.225 m under the plate, near its east end; the goal across it
    bare, _ = first_leg(start, goal, plate, 0.45, (10.0, 10.0))
    corner = np.array([5.43, 4.975]) - start
    np.testing.assert_allclose(bare, corner / np.hypot(*corner), atol=1e-6)  # grazes the corner
    leg, length = first_leg(start, goal, plate, 0.45, (10.0, 10.0), near="distance")
    assert leg[0] > 0.999 and abs(leg[1]) < 0.01  # along the plate, 0.225 m from it, to round its end
    assert length > first_leg(start, goal, plate, 0.45, (10.0, 10.0))[1]
    from saccl.config import ConfigError
    from saccl.task.observation import ObservationConfig

    with pytest.raises(ConfigError, match="leg: needs belief"):
        ObservationConfig(leg="distance")
    # Outside the clearance both are the same.
    far = (5.3, 4.0)
    np.testing.assert_allclose(
        first_leg(far, goal, plate, 0.45, (10.0, 10.0), near="distance")[0],
        first_leg(far, goal, plate, 0.45, (10.0, 10.0))[0],
    )


def test_posterior_mean_and_spread_are_weighted_by_the_particle_weights():
    pf = ParticleFilter(_site(), EstimatorConfig(n_particles=10), np.random.default_rng(0))
    pf.particles = np.array([[2.0, 3.0, math.log(20.0)]] * 5 + [[12.0, 15.0, math.log(20.0)]] * 5)
    w = np.array([0.02] * 5 + [0.18] * 5)
    pf.log_w = np.log(w)
    est = pf.estimate()
    assert est.mean_xy == pytest.approx((0.1 * 2 + 0.9 * 12, 0.1 * 3 + 0.9 * 15))  # not the plain mean (7, 9)
    assert est.cov_xy[0][0] == pytest.approx(0.1 * 0.9 * 10.0**2)
