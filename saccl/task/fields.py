"""Building the detector's field model for one case from the scenario's ``field:`` section.

``FieldBuilder(spec).build(case, source_z_m, tracer, data, mu_per_m_by_geom, r_min_m)`` returns an
``AnalyticField``, a ``FittedField`` or a ``MeasuredField`` (``saccl.sim``); the env calls it on every
reset. The survey is read and fitted once per builder (per env), not per episode.
"""

from __future__ import annotations

import math

import numpy as np

from saccl.config import ConfigError
from saccl.estimation.fieldfit import FieldFit
from saccl.sim.fields import FittedField, InverseSquare, MeasuredField
from saccl.sim.radiation import AnalyticField, PointSource
from saccl.task.fieldspec import FieldSpec
from saccl.task.scenario import Case
from saccl.task.survey import Survey, load_survey

_SOURCE_TOL_M = 1e-6


def measured_field(survey: Survey, fit: FieldFit | None, r_min_m: float = 0.1) -> MeasuredField:
    """The measured map of a survey: its (x, y) readings if it has any (all profiles), else its free radial
    profile about ``source_xy``; the reference shape is ``fit``'s free-space Eq. 18 (when given and the
    source position is known)."""
    src = survey.source_xy
    ref = InverseSquare(src, fit.k_cpm_m2, fit.background_cpm, r_min_m) if (fit and src is not None) else None
    has_xy = survey.has_xy
    if np.any(has_xy):
        return MeasuredField.from_points(
            survey.xy_m[has_xy], survey.cpm[has_xy], ref, dwell_s=survey.dwell_s[has_xy]
        )
    if src is None:
        raise ConfigError("a radial-profile survey needs '# source_xy: [x, y]' to be placed", "", survey.path)
    free = survey.free & np.isfinite(survey.r_m)
    if not np.any(free):
        raise ConfigError("the survey has no (x_m, y_m) readings and no free profile to map", "", survey.path)
    return MeasuredField.from_profile(
        src, survey.r_m[free], survey.cpm[free], ref, dwell_s=survey.dwell_s[free]
    )


class FieldBuilder:
    """Builds the field of each case for one ``FieldSpec`` (None or ``analytic``: today's physics)."""

    def __init__(self, spec: FieldSpec | None) -> None:
        self.spec = spec or FieldSpec()
        self.survey: Survey | None = None
        self.fit: FieldFit | None = None
        self._measured: MeasuredField | None = None
        if self.spec.model == "analytic":
            return
        path = self.spec.survey_path()
        self.survey = load_survey(path)
        try:
            self.fit = self.survey.fit(exclude_within_m=self.spec.exclude_within_m)
        except ValueError as err:
            if self.spec.model == "fitted":
                raise ConfigError(f"cannot fit Eq. 18: {err}", "", str(path)) from None
            self.fit = None  # the measured map then interpolates log(rate) itself
        if self.spec.model == "measured":
            self._measured = measured_field(self.survey, self.fit)

    def build(
        self, case: Case, source_z_m: float, tracer, data, mu_per_m_by_geom: np.ndarray, r_min_m: float
    ):
        """The case's field, its sources at height ``source_z_m`` (m); a fitted or measured field holds the
        one source where it was surveyed, so it refuses a case with another number of sources."""
        model = self.spec.model
        if model == "analytic":
            sources = [
                PointSource(position_m=(s.xy[0], s.xy[1], source_z_m), intensity_cpm=s.intensity_cpm)
                for s in case.sources
            ]
            return AnalyticField(
                sources, case.background_cpm, tracer, data, mu_per_m_by_geom, r_min_m=r_min_m
            )
        if len(case.sources) != 1:
            raise ValueError(
                f"a {model} field is of the one source that was surveyed; the case holds {len(case.sources)}"
            )
        self._check_case(case)
        if model == "fitted":
            return FittedField(
                (case.source_xy[0], case.source_xy[1], source_z_m),
                self.fit.k_cpm_m2,
                self.fit.background_cpm,
                tracer,
                data,
                mu_per_m_by_geom,
                r_min_m=r_min_m,
            )
        return self._measured

    def _check_case(self, case: Case) -> None:
        s = self.survey
        if s.arena is not None and tuple(s.arena) != tuple(case.arena):
            raise ValueError(f"the survey {s.path} is of a {s.arena} m arena, the case's is {case.arena} m")
        if self.spec.model == "measured":
            if s.source_xy is not None and math.dist(s.source_xy, case.source_xy) > _SOURCE_TOL_M:
                raise ValueError(
                    f"the measured field of {s.path} is of a source at {s.source_xy} m; the case's source is at "
                    f"{case.source_xy} m (a measured map holds one source where it was surveyed)"
                )
            w, h = case.arena
            has = s.has_xy
            if np.any(has) and not (
                np.all(s.xy_m[has] >= 0) and np.all(s.xy_m[has, 0] <= w) and np.all(s.xy_m[has, 1] <= h)
            ):
                raise ValueError(f"survey {s.path} has points outside the case's arena {case.arena} m")
