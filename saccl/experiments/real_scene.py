"""The paper's real-scene check (section IV.3): fit the survey, import the field, search in it.

``assets/scenes/real_scene.yaml`` is the scene (6 m x 6 m, source at (1.5, 5.0) m, two wooden boards and
an iron plate, entrance y = 0) and ``assets/scenes/real_scene_survey.csv`` its survey. The survey is
**synthetic**: the paper's raw readings are not public, so :func:`synthesize_survey` makes one from a
ground truth (Eq. 18 with the obstacles' attenuation along straight lines, the values in
``GROUND_TRUTH``) with Poisson noise, laid out like the paper's: a free radial profile every 0.2 m, a
profile behind each obstacle, and a 0.5 m grid of readings in the scene's own layout.

``eval/real_scene.py`` is the command line; docs/survey.md has the numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saccl import paths
from saccl.estimation.fieldfit import FieldFit, pearson_residuals
from saccl.estimation.filter import slab_chords
from saccl.task.catalog import load_scenario
from saccl.task.fieldspec import FieldSpec
from saccl.task.scenario import Case, Scenario
from saccl.task.survey import FREE, SCENE, Survey, load_survey
from saccl.task.testset import GroupSpec, TestCase, TestSet, generate_testset

SCENE_FILE = "real_scene.yaml"
SURVEY_FILE = "real_scene_survey.csv"
TESTSET_SEED = 20261217
SURVEY_SEED = 20261216

#: The paper's outcome: the trained agent ended at (1.4, 4.8) m, 0.22 m from the source (Fig. 12).
PAPER_SOURCE_XY = (1.5, 5.0)
PAPER_FOUND_XY = (1.4, 4.8)
PAPER_ERROR_M = 0.22
#: The paper's single run starts from the entrance side; we start it mid-wall, facing into the room.
CHECK_START_XY = (3.0, 0.5)
CHECK_START_YAW = math.pi / 2
#: Free comments written at the top of the shipped survey.
SURVEY_COMMENTS = (
    "SYNTHETIC: not the paper's data (which is not public). Made by",
    "saccl.experiments.real_scene.synthesize_survey (python eval/real_scene.py --make-survey).",
    "Rows with r_m only: radial profiles (free, or behind the named obstacle); rows with x_m,y_m: the scene grid.",
)


@dataclass(frozen=True)
class GroundTruth:
    """What the synthetic survey is drawn from (a guess: the paper publishes no fitted numbers)."""

    intensity_cpm: float = 5520.0
    """Rate at 1 m, CPM: the paper's simulated source, so the trained agent sees the readings it learnt on."""
    background_cpm: float = 20.0
    """H_b, CPM: the paper's simulated background."""
    r_min_m: float = 0.1
    profile_step_m: float = 0.2
    """The paper's spacing of its radial profile, m."""
    profile_max_m: float = 6.0
    behind_radii_m: tuple[float, float] = (0.6, 3.0)
    """Readings behind each obstacle from ... to ... m (the obstacle set up square on at 0.4 m)."""
    grid_step_m: float = 0.5
    profile_dwell_s: float = 60.0
    grid_dwell_s: float = 30.0

    @property
    def k_cpm_m2(self) -> float:
        return 4.0 * math.pi * self.intensity_cpm


GROUND_TRUTH = GroundTruth()


def scene_path(name: str = SCENE_FILE) -> Path:
    return paths.scenes_dir() / name


def load_scene(field_model: str | None = None) -> Scenario:
    """The shipped scene; ``field_model`` ``analytic`` / ``fitted`` / ``measured`` overrides its field."""
    scenario = load_scenario(scene_path())
    if field_model is None or field_model == scenario.field.model:
        return scenario
    spec = (
        FieldSpec()
        if field_model == "analytic"
        else FieldSpec(field_model, scenario.field.survey, scenario.field.exclude_within_m).with_base_dir(
            paths.scenes_dir()
        )
    )
    out = dataclasses.replace(scenario)
    object.__setattr__(out, "field", spec)
    return out


# ---------------------------------------------------------------------------------------------- the survey
def truth_rate(truth: GroundTruth, source_xy, points_xy: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The ground-truth rate (CPM) at points (N, 2) in the scene, through its obstacles."""
    p = np.atleast_2d(np.asarray(points_xy, dtype=float))
    r = np.maximum(np.hypot(p[:, 0] - source_xy[0], p[:, 1] - source_xy[1]), truth.r_min_m)
    boxes = np.array([(*ob.center, ob.size[0] / 2, ob.size[1] / 2, ob.yaw) for ob in scenario.obstacles])
    mu = np.array([ob.mu_per_m for ob in scenario.obstacles])
    depth = slab_chords(boxes, np.asarray(source_xy, dtype=float), p) @ mu if len(mu) else 0.0
    return truth.intensity_cpm / (r * r) * np.exp(-depth) + truth.background_cpm


def synthesize_survey(
    scenario: Scenario, truth: GroundTruth = GROUND_TRUTH, seed: int = SURVEY_SEED
) -> Survey:
    """A SYNTHETIC survey of the scene: Poisson readings around ``truth`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    src = scenario.source_region.x[0], scenario.source_region.y[0]
    rows_xy, rows_r, rows_tau, rows_t, rows_p = [], [], [], [], []
    step = truth.profile_step_m
    for r in np.arange(step, truth.profile_max_m + 1e-9, step):
        rows_xy.append((math.nan, math.nan)), rows_r.append(round(r, 6)), rows_tau.append(0.0)
        rows_t.append(truth.profile_dwell_s), rows_p.append(FREE)
    lo, hi = truth.behind_radii_m
    for ob in scenario.obstacles:
        tau = ob.mu_per_m * min(ob.size)  # square on through its thickness
        for r in np.arange(lo, hi + 1e-9, step):
            rows_xy.append((math.nan, math.nan)), rows_r.append(round(r, 6)), rows_tau.append(tau)
            rows_t.append(truth.profile_dwell_s), rows_p.append(ob.name)
    w, h = scenario.arena
    g = truth.grid_step_m
    for y in np.arange(g / 2, h, g):
        for x in np.arange(g / 2, w, g):
            if any(ob.distance_to_point((x, y)) < 0.05 for ob in scenario.obstacles):
                continue
            rows_xy.append((round(x, 6), round(y, 6))), rows_r.append(math.nan), rows_tau.append(math.nan)
            rows_t.append(truth.grid_dwell_s), rows_p.append(SCENE)
    xy = np.array(rows_xy, dtype=float)
    r = np.array(rows_r, dtype=float)
    t = np.array(rows_t, dtype=float)
    rate = np.empty(len(r))
    prof = np.isfinite(r)
    rate[prof] = (
        truth.intensity_cpm / np.maximum(r[prof], truth.r_min_m) ** 2 * np.exp(-np.array(rows_tau)[prof])
        + truth.background_cpm
    )
    rate[~prof] = truth_rate(truth, src, xy[~prof], scenario)
    counts = rng.poisson(rate * t / 60.0)
    cpm = counts * 60.0 / t
    r_all = r.copy()
    r_all[~prof] = np.hypot(xy[~prof, 0] - src[0], xy[~prof, 1] - src[1])
    return Survey(
        xy_m=xy,
        r_m=r_all,
        cpm=cpm,
        dwell_s=t,
        profile=tuple(rows_p),
        lines=tuple(range(len(r))),
        name="real_scene_synthetic",
        description=(
            "SYNTHETIC survey of the paper's real scene (the paper's readings are not public): Poisson "
            f"readings around {truth.intensity_cpm:g} CPM at 1 m and {truth.background_cpm:g} CPM background, "
            f"seed {seed}, made by saccl.experiments.real_scene.synthesize_survey"
        ),
        source_xy=(float(src[0]), float(src[1])),
        arena=tuple(scenario.arena),
        obstacles=scenario.obstacles,
    )


def plot_fit(survey: Survey, fit: FieldFit, path: str | Path, title: str = "") -> Path:
    """Readings with the fitted Eq. 18 (top, log scale) and the Pearson residuals (bottom) against distance;
    left-out readings are hollow, each obstacle profile has its own colour and fitted curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = np.isfinite(survey.r_m) & np.array([p != SCENE for p in survey.profile])
    r, x, t = survey.r_m[rows], survey.cpm[rows], survey.dwell_s[rows]
    prof = [p for p, k in zip(survey.profile, rows, strict=True) if k]
    used = fit.used[rows]
    res = pearson_residuals(fit, r, x, t, prof)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    grid = np.linspace(max(min(r.min(), 0.2), 0.05), r.max(), 300)
    labels = [FREE] + sorted({p for p in prof if p != FREE})
    for k, lab in enumerate(labels):
        sel = np.array([p == lab for p in prof])
        if not sel.any():
            continue
        colour = f"C{k}"
        tau = 0.0 if lab == FREE else fit.attenuation.get(lab, math.nan)
        for mask, fill in ((sel & used, colour), (sel & ~used, "none")):
            ax.scatter(r[mask], x[mask], s=16, facecolors=fill, edgecolors=colour)
            ax2.scatter(r[mask], res[mask], s=16, facecolors=fill, edgecolors=colour)
        name = "free" if lab == FREE else f"behind {lab} (tau {tau:.3f})"
        ax.plot(grid, fit.predict(grid, tau), color=colour, lw=1, label=name)
    ax.set_yscale("log")
    ax.set_ylabel("reading (CPM)")
    ax.legend(fontsize=8)
    ax.set_title(
        title
        or f"Eq. 18 fit: K/4pi = {fit.intensity_cpm:.0f} +- {fit.se('K') / (4 * math.pi):.0f} CPM at 1 m, "
        f"H_b = {fit.background_cpm:.1f} +- {fit.se('H_b'):.1f} CPM (hollow: left out)",
        fontsize=9,
    )
    ax2.axhline(0, color="k", lw=0.5)
    for v in (-2, 2):
        ax2.axhline(v, color="k", lw=0.5, ls=":")
    ax2.set_xlabel("distance to the source R (m)")
    ax2.set_ylabel("(n - mu) / sqrt(mu)")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------------------------- search
def scene_testset(scenario: Scenario | None = None, n_cases: int = 100, seed: int = TESTSET_SEED) -> TestSet:
    """``n_cases`` starts in the scene's entrance zone, each with its own noise seed."""
    scenario = scenario or load_scene()
    return generate_testset(
        "real_scene",
        [GroupSpec("all", n_cases, scenario)],
        seed,
        description=(
            "The paper's real scene (assets/scenes/real_scene.yaml): source at (1.5, 5.0) m, start anywhere "
            "in x [0, 6] m, y [0, 1] m (0.35 m from the walls), each case its own noise seed."
        ),
    )


def check_case(scenario: Scenario | None = None) -> TestCase:
    """The paper's single search: from the entrance side, into the room."""
    scenario = scenario or load_scene()
    sample = scenario.sample_case(np.random.default_rng(0))
    case = dataclasses.replace(sample, start_xy=CHECK_START_XY, start_yaw=CHECK_START_YAW)
    return TestCase("real_scene-check", "check", 0, Case.from_dict(case.to_dict()))


def evaluate_in_scene(
    policy_name: str, testset: TestSet, field_model: str | None = None, noise_seeds: int = 1
):
    """Evaluate a baseline name, shipped policy or run dir on ``testset`` with the scene's field model."""
    from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy
    from saccl.task.env import RadSearchEnv

    scenario = load_scene(field_model)
    loaded = load_policy(policy_name, arena_m=scenario.arena)
    env = RadSearchEnv(scenario, config=loaded.env_config)
    try:
        return evaluate(
            loaded,
            testset,
            EvalConfig(noise_seeds=noise_seeds, progress=False),
            env_for_case=lambda *_: env,
        )
    finally:
        env.close()


LOG_FILE = "real_scene_drive.csv"
LOG_COMMENTS = (
    "SYNTHETIC: not a measurement. The paper's single search (start (3.0, 0.5) m) driven by the gradient",
    "baseline in saccl's real scene, its readings drawn from the SYNTHETIC survey's field with noise seed 0.",
    'Written by: python eval/real_scene.py --make-log. Format: docs/deploy.md, "Logs".',
)


def drive_log(policy_name: str = "gradient") -> tuple[str, dict]:
    """The paper's single search driven by ``policy_name`` in the scene (measured field), as a robot logs
    it: (CSV text with ``LOG_COMMENTS``, the site-file data of what the robot knew). SYNTHETIC."""
    from saccl.deploy.site import site_to_dict
    from saccl.estimation.filter import SiteMap
    from saccl.evaluation.protocol import load_policy
    from saccl.task.env import RadSearchEnv

    scenario = load_scene()
    loaded = load_policy(policy_name, arena_m=scenario.arena)
    env = RadSearchEnv(scenario, config=loaded.env_config)
    entry = check_case(scenario)
    loaded.policy.reset(entry.seed)
    obs, info = env.reset(seed=entry.seed, options={"case": entry.case})
    period = env.config.control_period_s
    n = len(info["ranges_m"])
    lines = [f"# {c}" for c in LOG_COMMENTS]
    lines.append(
        ",".join(["time_s", "x_m", "y_m", "heading_rad", "cpm", *(f"range_{k}_m" for k in range(n))])
    )
    done = False
    while True:
        x, y, yaw = info["pose"]
        lines.append(
            ",".join(
                f"{v:.4f}"
                for v in (info["steps"] * period, x, y, yaw, info["reading_cpm"], *info["ranges_m"])
            )
        )
        if done:
            break
        obs, _, terminated, truncated, info = env.step(np.asarray(loaded.policy.act(obs), dtype=np.float32))
        done = terminated or truncated
    env.close()
    return "\n".join(lines) + "\n", site_to_dict(SiteMap.from_case(entry.case))


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


__all__ = [
    "GROUND_TRUTH",
    "PAPER_ERROR_M",
    "PAPER_FOUND_XY",
    "check_case",
    "evaluate_in_scene",
    "load_scene",
    "load_survey",
    "plot_fit",
    "scene_testset",
    "synthesize_survey",
]
