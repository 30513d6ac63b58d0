"""The estimator of several sources: the number and the positions from readings, and its evidence."""

import dataclasses
import math

import numpy as np
import pytest

from saccl.estimation.filter import SiteMap
from saccl.estimation.multisource import MultiSourceConfig, _Likelihood, estimate_sources

FREE = SiteMap((20.0, 20.0), np.zeros((0, 5)), np.zeros(0), 1.0, 20.0)
CFG = MultiSourceConfig(n_particles=1000, max_sources=2)


def survey(sources, background=20.0, seed=0, rows=(2, 6, 10, 14, 18)):
    """A lawnmower survey of the 20 m arena, a reading every metre (free space)."""
    rng = np.random.default_rng(seed)
    pts = np.array(
        [(x, y) for i, y in enumerate(rows) for x in np.arange(1.0, 20.0)[:: 1 if i % 2 == 0 else -1]]
    )
    rate = np.full(len(pts), background)
    for (sx, sy), intensity in sources:
        rate += intensity / np.maximum((pts[:, 0] - sx) ** 2 + (pts[:, 1] - sy) ** 2, 0.01)
    return pts, rng.poisson(rate / 60.0)


def nearest(est, xy):
    return min(math.dist(xy, s.mean_xy) for s in est.sources)


@pytest.mark.parametrize(
    "sources",
    [[], [((7.0, 12.0), 5520.0)], [((5.0, 4.0), 5520.0), ((15.0, 15.0), 8000.0)]],
    ids=["none", "one", "two"],
)
def test_the_count_and_the_positions_come_back(sources):
    pts, counts = survey(sources)
    est = estimate_sources(FREE, pts, counts, CFG, np.random.default_rng(0))
    assert est.count == len(sources) and est.p_count[len(sources)] > 0.9, est.p_count
    assert len(est.sources) == len(sources)
    for xy, _ in sources:
        assert nearest(est, xy) < 0.5
    for s in est.sources:
        assert s.region_axes()[0] < 2.0  # a 95% region of metres, not of the arena


def test_an_unknown_background_is_estimated_with_them():
    sources = [((5.0, 4.0), 5520.0), ((15.0, 15.0), 8000.0)]
    pts, counts = survey(sources, background=200.0, seed=1)
    site = SiteMap((20.0, 20.0), np.zeros((0, 5)), np.zeros(0), 1.0, None)
    est = estimate_sources(site, pts, counts, CFG, np.random.default_rng(1))
    assert est.count == 2 and abs(math.log(est.background_cpm / 200.0)) < 0.25
    assert all(nearest(est, xy) < 0.5 for xy, _ in sources)


def test_no_source_evidence_is_the_closed_form_and_draws_are_seeded():
    pts, counts = survey([])
    lam, r = 20.0 / 60.0, 1.0 / CFG.dispersion  # negative binomial, its terms in the counts alone dropped
    est = estimate_sources(FREE, pts, counts, CFG, np.random.default_rng(3))
    want = float(np.sum(counts * math.log(lam) - (counts + r) * math.log(r + lam)))
    assert est.log_evidence[0] == pytest.approx(want, rel=1e-12)
    poisson = estimate_sources(FREE, pts, counts, dataclasses.replace(CFG, dispersion=0.0, max_sources=0))
    assert poisson.log_evidence == pytest.approx((float(np.sum(counts * math.log(lam) - lam)),), rel=1e-12)
    again = estimate_sources(FREE, pts, counts, CFG, np.random.default_rng(3))
    assert again == est


def test_known_obstacles_attenuate_through_the_cell_table():
    boxes = np.array([[10.0, 10.0, 1.0, 3.0, 0.3]])
    site = SiteMap((20.0, 20.0), boxes, np.array([20.0]), 1.0, 20.0)
    det = np.array([[3.0, 10.0], [17.0, 9.0], [10.0, 2.0]])
    like = _Likelihood(site, det, np.zeros(3), np.ones(3), CFG)
    src = np.array([[14.125, 10.125], [6.125, 12.125]])  # cell centres: the table is exact there
    from saccl.estimation.filter import ParticleFilter

    pf = ParticleFilter(site, rng=np.random.default_rng(0))
    exact = np.stack([pf.geometry(p, src) for p in det], axis=1)
    assert np.allclose(like.geometry(src), exact, rtol=1e-5)
    assert exact[0, 0] < 0.01 * 1.0 / ((14.125 - 3) ** 2 + 0.125**2)  # behind the box: shielded


def test_bad_readings_are_refused():
    with pytest.raises(ValueError, match="2 detector positions but 1 counts"):
        estimate_sources(FREE, [[1.0, 1.0], [2.0, 2.0]], [3], CFG)
    with pytest.raises(ValueError, match="counts finite integers >= 0"):
        estimate_sources(FREE, [[1.0, 1.0]], [-1], CFG)


# ---------------------------------------------------------------------------------------------- evaluation
def test_ospa_counts_misses_and_false_sources_at_the_cutoff():
    from saccl.evaluation.multisource import ospa

    assert ospa([], []) == 0.0 and ospa([], [(1.0, 1.0)]) == 2.0 and ospa([(1.0, 1.0)], []) == 2.0
    assert ospa([(0.0, 0.0), (5.0, 5.0)], [(0.3, 0.4), (5.0, 5.0)]) == pytest.approx(0.25)
    assert ospa([(0.0, 0.0)], [(0.0, 0.5), (9.0, 9.0)]) == pytest.approx((0.5 + 2.0) / 2)
    assert ospa([(0.0, 0.0)], [(0.0, 7.0)]) == pytest.approx(2.0)  # farther than the cutoff: the cutoff


def test_the_evaluation_scores_finds_counts_and_false_alarms(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from saccl.evaluation.baselines import make_baseline
    from saccl.evaluation.multisource import evaluate_multi
    from saccl.task.testset import load_testset

    ts = load_testset("multi_free").subset([0, 50])  # no source; two sources
    assert [len(e.case.sources) for e in ts] == [0, 2]
    episodes, rows, _ = evaluate_multi(make_baseline("gradient"), ts, estimator=CFG)
    none, two = episodes
    assert none.n_sources == 0 and none.found == 0 and not none.all_found and none.steps == 300
    assert two.n_sources == 2 and two.found >= 1 and len(two.source_errors_m) == min(2, two.count_estimate)
    assert [r["group"] for r in rows] == ["all", "0 sources", "2 sources"]
    assert rows[1]["false_alarm_rate"] == float(none.count_estimate > 0)
    assert rows[2]["fraction_found"] == two.found / 2
    script = Path(__file__).resolve().parents[1] / "eval" / "evaluate.py"
    cli = subprocess.run(
        [
            sys.executable,
            str(script),
            "gradient",
            "multi_free",
            "--cases",
            "50",
            "--out",
            str(tmp_path / "e"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert cli.returncode == 0, cli.stderr
    assert "| 2 sources | 1 |" in cli.stdout and (tmp_path / "e" / "summary.json").is_file()
    bad = subprocess.run(
        [sys.executable, str(script), "gradient", "multi_free", "--ray", "--cases", "0"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert (
        bad.returncode == 2 and bad.stderr.strip() == "error: --ray: not yet for test sets of several sources"
    )


def test_a_declaring_policy_is_scored_and_right_only_without_a_source():
    from saccl.evaluation.multisource import evaluate_multi
    from saccl.task.env import EnvConfig
    from saccl.task.testset import load_testset

    class DeclareAtOnce:
        def reset(self, seed):
            pass

        def act(self, obs):
            return np.array([0.0, 1.0, 1.0])

    ts = load_testset("multi_free").subset([0, 30])  # no source; one source
    episodes, _, _ = evaluate_multi(DeclareAtOnce(), ts, env_config=EnvConfig(declare=True), estimator=CFG)
    assert [(e.n_sources, e.steps, e.all_found) for e in episodes] == [(0, 1, True), (1, 1, False)]


def test_a_found_source_is_fitted_from_the_readings_near_it():
    from saccl.estimation.multisource import fit_found_source, gain

    rng = np.random.default_rng(3)
    source, intensity = np.array([10.3, 9.8]), 8000.0
    t = np.linspace(0.0, 1.0, 25)
    path = np.stack([4.0 + 6.0 * t, 4.0 + 5.5 * t], axis=1)  # ends 0.42 m from the source
    counts = rng.poisson((20.0 + intensity * gain(FREE, [source], path)[0]) / 60.0)
    xy, fitted, region = fit_found_source(FREE, path, counts, path[-1], background_cpm=20.0)
    assert math.dist(xy, source) < 0.15 and abs(math.log(fitted / intensity)) < 0.25
    assert math.dist(xy, source) <= region < 0.6  # the 95% region holds the source
    # Readings all round it pin it far better than readings from one side.
    a = np.linspace(0.0, 2.0 * math.pi, 40)
    ring = source + 0.4 * np.stack([np.cos(a), np.sin(a)], axis=1)
    around = rng.poisson((20.0 + intensity * gain(FREE, [source], ring)[0]) / 60.0)
    xy_r, _, region_r = fit_found_source(FREE, ring, around, ring[-1], background_cpm=20.0)
    assert math.dist(xy_r, source) <= region_r < region / 4
    # A second source, known, is taken out of the rate: the fit of the first stays where it was.
    other = ((11.5, 11.0), 40000.0)
    counts2 = counts + rng.poisson(other[1] * gain(FREE, [other[0]], path)[0] / 60.0)
    xy2, fitted2, _ = fit_found_source(FREE, path, counts2, path[-1], background_cpm=20.0, known=[other])
    assert math.dist(xy2, source) < 0.15 and abs(math.log(fitted2 / intensity)) < 0.3
    _, biased, _ = fit_found_source(FREE, path, counts2, path[-1], background_cpm=20.0)
    assert biased > 1.3 * fitted2  # without it the fit takes the other's counts for its own


def test_a_fit_kept_up_to_date_equals_a_fit_from_scratch():
    from saccl.estimation.multisource import FoundSourceFit, fit_found_source, gain

    rng = np.random.default_rng(4)
    source = np.array([10.3, 9.8])
    path = np.stack([np.linspace(4.0, 10.0, 30), np.linspace(4.0, 9.5, 30)], axis=1)
    path = np.vstack([path, source + rng.normal(0.0, 0.5, (15, 2))])  # lingering near the find
    counts = rng.poisson((20.0 + 8000.0 * gain(FREE, [source], path)[0]) / 60.0)
    other = ((12.0, 12.0), 5000.0)
    kept = FoundSourceFit(FREE, path[29])
    for n in range(30, len(path) + 1):
        known = [other] if n % 7 == 0 else []  # a change of the others' fits starts the sum again
        fresh = fit_found_source(FREE, path[:n], counts[:n], path[29], background_cpm=20.0, known=known)
        assert kept.fit(path[:n], counts[:n], background_cpm=20.0, known=known) == fresh
    # Readings that do not extend the last call's (as many, the last ones elsewhere) start it again.
    moved = path.copy()
    moved[-5:] += 0.4
    fresh = fit_found_source(FREE, moved, counts, path[29], background_cpm=20.0)
    assert kept.fit(moved, counts, background_cpm=20.0) == fresh


def test_the_filter_weighs_another_source_against_none():
    from saccl.estimation.filter import ParticleFilter

    pts, flat = survey([], seed=1)
    f = ParticleFilter(FREE, rng=np.random.default_rng(0))
    for p, c in zip(pts, flat, strict=True):
        f.update(p, c)
    assert f.log_evidence_none > f.log_evidence + 3.0  # a swept site with background only: no source
    pts, hot = survey([((7.0, 12.0), 5520.0)], seed=1)
    g = ParticleFilter(FREE, rng=np.random.default_rng(0))
    for p, c in zip(pts, hot, strict=True):
        g.update(p, c)
    assert g.log_evidence > g.log_evidence_none + 50.0
    assert f.p_source() < 0.05 and g.p_source() > 0.999
    assert ParticleFilter(dataclasses.replace(FREE, background_cpm=None)).p_source() is None
    # A known rate on top of the background is the background raised, and an excluded disc holds nothing.
    raised = ParticleFilter(dataclasses.replace(FREE, background_cpm=520.0), rng=np.random.default_rng(5))
    offset = ParticleFilter(FREE, rng=np.random.default_rng(5))
    offset.exclude((7.0, 12.0), 2.0)
    for p, c in zip(pts[:40], hot[:40], strict=True):
        raised.update(p, c)
        offset.update(p, c, offset_cpm=500.0)
    near = np.hypot(offset.particles[:, 0] - 7.0, offset.particles[:, 1] - 12.0) <= 2.0
    assert offset.weights()[near].sum() == 0.0
    assert offset.log_evidence_none == pytest.approx(raised.log_evidence_none)


@pytest.mark.parametrize("name", ["gradient", "pf_infotaxis"])
def test_the_baselines_search_on_after_a_find_and_declare_when_done(name):
    from saccl.evaluation.baselines import SEVERAL_SOURCES_ENV, make_baseline
    from saccl.evaluation.multisource import evaluate_multi
    from saccl.task.testset import load_testset

    ts = load_testset("multi_free").subset([0, 50])  # no source; two sources
    policy = make_baseline(name, env_config=SEVERAL_SOURCES_ENV)
    policy.set_site(SiteMap.from_case(ts[0].case))
    policy.reset(0)
    assert policy.act(np.zeros(SEVERAL_SOURCES_ENV.observation.size(), np.float32)).shape == (3,)
    episodes, _, _ = evaluate_multi(policy, ts, env_config=SEVERAL_SOURCES_ENV, estimator=CFG)
    none, two = episodes
    assert none.all_found and none.steps < 150  # declared, long before the 300-step limit
    assert two.found == 2 and two.all_found and two.steps < 300
    # The same policy in the one-source env has neither: it stays at its first find.
    plain, _, _ = evaluate_multi(make_baseline(name), ts.subset([1]), estimator=CFG)
    assert plain[0].found == 1 and plain[0].steps == 300


def test_the_next_source_is_sought_on_the_rest_of_the_readings():
    from saccl.estimation.sequential import NextSource

    sources = [((6.0, 6.0), 8000.0), ((14.0, 14.0), 6000.0)]
    pts, counts = survey(sources, seed=2, rows=(6, 10, 14))  # the first row passes over the first source
    search = NextSource(FREE, rng=np.random.default_rng(0))
    found = 0
    for p, c in zip(pts, counts, strict=True):
        found = max(found, sum(math.dist(p, s) <= 0.5 for s, _ in sources[:1]))  # only the first is found
        search.absorb(p, c * 60.0, found)
    ((fit_xy, fit_i),) = search.found.sources
    assert math.dist(fit_xy, sources[0][0]) < 0.3 and abs(math.log(fit_i / 8000.0)) < 0.3
    assert 0.05 <= search.found.regions95_m[0] <= 0.6
    # K = 0, 1 or 2: the found one is certain, the other all but.
    assert search.count_posterior() == pytest.approx([0.0, 1.0 - search.p_source(), search.p_source()])
    est = search.filter.estimate()
    assert math.dist(est.mean_xy, sources[1][0]) < 1.0  # the filter is on the other one, not the found one
    assert search.p_source() > 0.999 and search.n_restarts >= 1
    # With only the found one there, nothing is left to explain: another source becomes unlikely.
    pts, counts = survey(sources[:1], seed=2)
    alone = NextSource(FREE, rng=np.random.default_rng(0))
    found = 0
    for p, c in zip(pts, counts, strict=True):
        found = max(found, int(math.dist(p, sources[0][0]) <= 0.5))
        alone.absorb(p, c * 60.0, found)
    assert found == 1 and alone.p_source() < 0.05


def test_finds_bound_the_count_and_pin_their_sources():
    sources = [((5.0, 4.0), 5520.0), ((15.0, 15.0), 8000.0)]
    pts, counts = survey(sources, seed=4)
    finds = [(5.3, 4.2), (14.8, 15.3)]  # within 0.5 m of each
    est = estimate_sources(FREE, pts, counts, CFG, np.random.default_rng(0), found_at_xy=finds)
    assert est.p_count[0] == 0.0 and est.p_count[1] == 0.0 and est.count == 2
    for (fx, fy), s in zip(finds, est.sources, strict=True):  # in find order, inside each disc
        assert math.hypot(s.mean_xy[0] - fx, s.mean_xy[1] - fy) <= 0.5
    assert nearest(est, sources[0][0]) < 0.3 and nearest(est, sources[1][0]) < 0.3
    with pytest.raises(ValueError, match="3 finds, but the estimator counts at most 2"):
        estimate_sources(FREE, pts, counts, CFG, found_at_xy=[*finds, (1.0, 1.0)])


def test_the_training_validation_takes_cases_of_several_sources():
    from saccl.config import ConfigError
    from saccl.evaluation.baselines import SEVERAL_SOURCES_ENV, make_baseline
    from saccl.evaluation.protocol import EvalConfig, evaluate
    from saccl.task.testset import load_testset

    ts = load_testset("multi_free").subset([0, 50])  # no source; two sources
    policy = make_baseline("gradient", env_config=SEVERAL_SOURCES_ENV)
    quiet = EvalConfig(observer=False, progress=False, keep_paths=False)
    result = evaluate(policy, ts, quiet, env_config=SEVERAL_SOURCES_ENV)  # as saccl.training.validation does
    assert [(e.success, e.final_error_m) for e in result.episodes][0] == (True, 0.0)
    assert result.episodes[1].success and math.isnan(result.episodes[1].source_xy[0])
    with pytest.raises(ConfigError, match="hold other than one source"):  # the estimate metrics: one source
        evaluate(policy, ts, EvalConfig(progress=False), env_config=SEVERAL_SOURCES_ENV)
