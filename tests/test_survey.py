"""Surveys, the Eq. 18 fit, the fitted and measured field models, and the paper's real scene."""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from saccl.config import ConfigError
from saccl.estimation.fieldfit import fit_survey_model
from saccl.experiments import real_scene as rs
from saccl.sim.fields import FittedField, InverseSquare, MeasuredField
from saccl.sim.radiation import AnalyticField, PointSource
from saccl.task.catalog import load_scenario
from saccl.task.env import RadSearchEnv
from saccl.task.fieldspec import FieldSpec
from saccl.task.scenario import Scenario
from saccl.task.survey import load_survey, save_survey
from saccl.task.testset import load_testset

ROOT = Path(__file__).resolve().parents[1]
K_TRUE = 4 * math.pi * 5520.0
H_TRUE = 20.0


def poisson_profile(rng, r, dwell=60.0, k=K_TRUE, h=H_TRUE, tau=0.0):
    lam = k / (4 * math.pi * np.maximum(r, 0.1) ** 2) * np.exp(-tau) + h
    return rng.poisson(lam * dwell / 60.0) * 60.0 / dwell


# ---------------------------------------------------------------------------------------------- the fit
def test_fit_recovers_k_and_background_inside_the_reported_95pc_interval():
    """200 seeded surveys (a profile every 0.2 m to 6 m, 60 s each, the paper's 1 m cut): the true K and H_b
    each lie inside the fit's 95% interval in >= 90% of them (95% expected), and the intervals are not
    vacuous (K's relative half-width under 3%)."""
    r = np.arange(0.2, 6.01, 0.2)
    inside_k = inside_h = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        fit = fit_survey_model(r, poisson_profile(rng, r), 60.0, exclude_within_m=1.0)
        assert fit.converged
        lo, hi = fit.ci95("K")
        inside_k += lo <= K_TRUE <= hi
        lo, hi = fit.ci95("H_b")
        inside_h += lo <= H_TRUE <= hi
        assert fit.se("K") / fit.k_cpm_m2 < 0.03
    assert inside_k >= 180 and inside_h >= 180, (inside_k, inside_h)


def test_fit_recovers_an_obstacle_attenuation_from_a_profile_behind_it():
    r = np.arange(0.6, 4.01, 0.2)
    inside = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        cpm = np.concatenate([poisson_profile(rng, r), poisson_profile(rng, r, tau=0.44)])
        prof = ["free"] * r.size + ["iron"] * r.size
        fit = fit_survey_model(np.r_[r, r], cpm, 60.0, profile=prof)
        lo, hi = fit.ci95("tau:iron")
        inside += lo <= 0.44 <= hi
    assert inside >= 90


def test_excluding_the_near_field_removes_a_casing_bias():
    """The paper's cased source reads low within 1 m; fitting those readings biases K, the 1 m cut does not."""
    rng = np.random.default_rng(3)
    r = np.arange(0.2, 6.01, 0.2)
    cpm = poisson_profile(rng, r)
    cased = np.where(r < 1.0, cpm * 0.6, cpm)
    biased = fit_survey_model(r, cased, 60.0, exclude_within_m=0.0)
    lo, hi = biased.ci95("K")
    assert not lo <= K_TRUE <= hi
    cut = fit_survey_model(r, cased, 60.0, exclude_within_m=1.0)
    lo, hi = cut.ci95("K")
    assert lo <= K_TRUE <= hi
    assert not cut.used[r < 1.0].any() and cut.used[r >= 1.0].all()


def test_fit_needs_two_free_readings():
    with pytest.raises(ValueError, match="at least 2 unobstructed"):
        fit_survey_model([0.5, 2.0], [100.0, 30.0], 60.0, exclude_within_m=1.0)


# ---------------------------------------------------------------------------------------------- fields
def test_measured_field_reproduces_the_points_exactly_and_is_positive_everywhere():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 6.0, (120, 2))
    ref = InverseSquare((1.5, 5.0), K_TRUE, H_TRUE)
    cpm = ref(pts) * rng.uniform(0.3, 2.0, 120)
    cpm[:5] = 0.0  # zero counts: mapped to the floor, still > 0
    for reference in (ref, None):
        field = MeasuredField.from_points(pts, cpm, reference)
        got = field.expected_cpm_xy(pts)
        np.testing.assert_array_equal(got[5:], cpm[5:])
        assert all(field.expected_cpm((x, y, 0.3)) == c for (x, y), c in zip(pts[5:], cpm[5:], strict=True))
        q = np.vstack([rng.uniform(-2.0, 8.0, (20000, 2)), pts + 1e-6, [[1.5, 5.0]]])
        vals = field.expected_cpm_xy(q)
        assert np.all(np.isfinite(vals)) and np.all(vals > 0)


def test_radial_measured_field_is_exact_on_its_radii_and_symmetric():
    r = np.arange(0.2, 6.01, 0.2)
    cpm = poisson_profile(np.random.default_rng(1), r)
    ref = InverseSquare((1.5, 5.0), K_TRUE, H_TRUE)
    field = MeasuredField.from_profile((1.5, 5.0), r, cpm, ref)
    for ang in (0.0, 1.0, 4.0):
        xy = np.column_stack([1.5 + r * math.cos(ang), 5.0 + r * math.sin(ang)])
        np.testing.assert_array_equal(field.expected_cpm_xy(xy), cpm)
    vals = field.expected_cpm_xy(np.random.default_rng(2).uniform(-5, 10, (5000, 2)))
    assert np.all(vals > 0)


def test_measured_field_refuses_points_on_a_line():
    with pytest.raises(ValueError, match="span an area"):
        MeasuredField.from_points([[0, 0], [1, 1], [2, 2]], [1.0, 2.0, 3.0])


def test_fitted_field_is_the_analytic_field_with_k_over_4pi():
    a = AnalyticField([PointSource((1.0, 2.0, 0.2), intensity_cpm=K_TRUE / (4 * math.pi))], H_TRUE)
    f = FittedField((1.0, 2.0, 0.2), K_TRUE, H_TRUE)
    for p in [(0.0, 0.0, 0.2), (1.0, 2.5, 0.2), (5.0, 5.0, 0.2)]:
        assert f.expected_cpm(p) == pytest.approx(a.expected_cpm(p), rel=1e-12)


# ---------------------------------------------------------------------------------------------- the file format
GOOD_HEAD = "# saccl-survey v1\n# source_xy: [1.5, 5.0]\n# arena: [6, 6]\n"


@pytest.mark.parametrize(
    "text,problem",
    [
        ("x_m,y_m,cpm\n1,1,10\n", "line 1: the first line must be '# saccl-survey v1'"),
        ("# saccl-survey v2\nr_m,cpm\n1,2\n", "line 1: the first line must be"),
        (GOOD_HEAD + "x_m,y_m,cpm\n1,1,10\n2,nan,10\n", "line 6: y_m: is NaN"),
        (GOOD_HEAD + "r_m,cpm\n1,10\n2,-5\n", "line 6: cpm: negative reading"),
        (GOOD_HEAD + "x_m,y_m,cpm\n1,1,10\n7,1,10\n", "line 6: point (7, 1) lies outside the arena"),
        (GOOD_HEAD + "x_m,y_m\n1,1\n", "line 4: missing column 'cpm'"),
        (GOOD_HEAD + "cpm,dwell_s\n1,1\n", "line 4: missing position columns"),
        (GOOD_HEAD + "x_m,cpm\n1,1\n", "line 4: x_m and y_m come together"),
        (GOOD_HEAD + "r_m,cpm\n1,10\n2\n", "line 6: 1 cells, the header has 2"),
        (GOOD_HEAD + "r_m,cpm\n1,ten\n", "line 5: cpm: not a number: 'ten'"),
        (GOOD_HEAD + "r_m,cpm\n1,10\n2,\n", "line 6: cpm: missing value"),
        (GOOD_HEAD + "r_m,cpm,dwell_s\n1,10,0\n", "line 5: dwell_s: must be > 0 s"),
        (GOOD_HEAD + "r_m,cpm,count\n1,10,3\n", "line 4: unknown column(s) ['count']"),
        (GOOD_HEAD + "x_m,y_m,r_m,cpm\n,,,10\n", "line 5: no position"),
        (GOOD_HEAD + "r_m,cpm\n", "line 4: no data rows"),
        ("# saccl-survey v1\n# sorce_xy: [1, 2]\nr_m,cpm\n1,2\n", "line 2: unknown metadata key 'sorce_xy'"),
        ("# saccl-survey v1\n# arena: [6, 0]\nr_m,cpm\n1,2\n", "line 2: arena: must be 2 finite numbers > 0"),
        (
            '# saccl-survey v1\n# obstacles: [{"centre": [1, 1]}]\nr_m,cpm\n1,2\n',
            "line 2: obstacles[0].centre",
        ),
        (GOOD_HEAD + "x_m,y_m,r_m,cpm\n1.5,4.0,3.0,10\n", "line 5: r_m = 3 m disagrees"),
    ],
)
def test_malformed_survey_files_name_the_file_and_line(tmp_path, text, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_survey(path)
    assert str(err.value).startswith(str(path)), str(err.value)
    assert problem in str(err.value), str(err.value)


def test_missing_survey_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="nope.csv: survey file not found"):
        load_survey(tmp_path / "nope.csv")


def test_survey_round_trips_through_the_file(tmp_path):
    survey = load_survey(rs.scene_path(rs.SURVEY_FILE))
    again = load_survey(save_survey(survey, tmp_path / "s.csv"))
    np.testing.assert_array_equal(again.cpm, survey.cpm)
    np.testing.assert_array_equal(again.r_m, survey.r_m)
    np.testing.assert_array_equal(again.xy_m, survey.xy_m)
    assert again.profile == survey.profile and again.obstacles == survey.obstacles


# ---------------------------------------------------------------------------------------------- field: section
def test_field_spec_checks():
    with pytest.raises(ConfigError, match="analytic model reads no survey"):
        FieldSpec("analytic", "x.csv")
    with pytest.raises(ConfigError, match="measured model needs a survey"):
        FieldSpec("measured")
    with pytest.raises(ConfigError, match="field.model"):
        Scenario.from_dict({"name": "x", "field": {"model": "guessed", "survey": "a.csv"}})


def test_scenario_without_field_writes_no_field_key_and_with_one_round_trips():
    assert "field" not in load_scenario("fixed").to_dict()
    scene = rs.load_scene()
    d = scene.to_dict()
    assert d["field"] == {"model": "measured", "survey": "real_scene_survey.csv", "exclude_within_m": 1.0}
    assert Scenario.from_dict(d) == scene


def test_scenario_file_finds_its_survey_beside_it(tmp_path):
    text = rs.scene_path().read_text()
    (tmp_path / "site.yaml").write_text(text.replace("real_scene_survey.csv", "my_survey.csv"))
    with pytest.raises(ConfigError, match="my_survey.csv' not found"):
        RadSearchEnv(str(tmp_path / "site.yaml"))
    (tmp_path / "my_survey.csv").write_text(rs.scene_path(rs.SURVEY_FILE).read_text())
    env = RadSearchEnv(str(tmp_path / "site.yaml"))
    env.reset(seed=0)
    assert isinstance(env.field, MeasuredField)


# ---------------------------------------------------------------------------------------------- the scene
@pytest.mark.parametrize("model", ["measured", "fitted", "analytic"])
def test_scene_passes_the_env_checks_with_each_field_model(model):
    env = RadSearchEnv(rs.load_scene(model))
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert type(env.field).__name__ == {"measured": "MeasuredField", "fitted": "FittedField"}.get(
        model, "AnalyticField"
    )
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    env.close()


def test_measured_scene_reads_the_survey_at_its_points():
    env = RadSearchEnv(rs.load_scene())
    env.reset(seed=0)
    survey = load_survey(rs.scene_path(rs.SURVEY_FILE))
    has = survey.has_xy
    for (x, y), c in list(zip(survey.xy_m[has], survey.cpm[has], strict=True))[::10]:
        assert env.expected_cpm_at((x, y)) == c


def test_measured_field_refuses_a_case_with_another_source():
    env = RadSearchEnv(rs.load_scene())
    case = env.scenario.sample_case(np.random.default_rng(0))
    moved = dataclasses.replace(case, sources=(dataclasses.replace(case.sources[0], xy=(4.0, 4.0)),))
    with pytest.raises(ValueError, match="source at"):
        env.reset(options={"case": moved})


def test_shipped_scene_fit_recovers_its_ground_truth():
    fit = load_survey(rs.scene_path(rs.SURVEY_FILE)).fit(exclude_within_m=1.0)
    truth = rs.GROUND_TRUTH
    for name, value in (("K", truth.k_cpm_m2), ("H_b", truth.background_cpm)):
        lo, hi = fit.ci95(name)
        assert lo <= value <= hi, (name, value, lo, hi)
    scene = rs.load_scene()
    for ob in scene.obstacles:
        lo, hi = fit.ci95(f"tau:{ob.name}")
        assert lo <= ob.mu_per_m * min(ob.size) <= hi, ob.name
    # The scenario states the fit's numbers (what the pf_* baselines are told), rounded.
    assert scene.source.intensity_cpm.lo == pytest.approx(fit.intensity_cpm, rel=1e-3)
    assert scene.source.background_cpm.lo == pytest.approx(fit.background_cpm, abs=0.05)


def test_shipped_survey_is_the_seeded_synthesis():
    """The shipped CSV is what ``eval/real_scene.py --make-survey`` writes (so it can be regenerated)."""
    from saccl.task.survey import survey_to_text

    made = survey_to_text(rs.synthesize_survey(rs.load_scene()), rs.SURVEY_COMMENTS)
    assert made == rs.scene_path(rs.SURVEY_FILE).read_text()


def test_shipped_scene_testset_is_the_generated_one():
    ts = load_testset(ROOT / "eval" / "testsets" / "real_scene.json")
    assert len(ts) == 100
    assert all(e.case.source_xy == (1.5, 5.0) and e.case.arena == (6.0, 6.0) for e in ts)
    assert all(e.case.start_xy[1] <= 1.0 and len(e.case.obstacles) == 3 for e in ts)
    assert ts == rs.scene_testset()


def test_real_scene_script_smoke(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "eval" / "real_scene.py"),
            "--n",
            "0",
            "--policy",
            "gradient",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "K = " in out.stdout and "paper: (1.4, 4.8) m, 0.22 m" in out.stdout
    assert (tmp_path / "fit_residuals.png").stat().st_size > 10_000
    assert (tmp_path / "real_scene.json").is_file()
