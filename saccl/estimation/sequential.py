"""Several sources, one at a time: what a searcher knows of the sources it has found and of the next one.

A search for several sources is told of each find (the env's ``found`` count: the robot came within the
success radius of a source). From then on:

* ``FoundSources`` fits each found source's position and intensity to the readings near its find
  (``saccl.estimation.multisource.FoundSourceFit``), refits it while the robot stays within
  ``FIT_RADIUS_M`` of the find (the readings on its way out tell more; once it has left, the fit is kept,
  since readings on the way to a source not yet found would be taken for the found one's), and gives the
  found sources' field at every reading, which a searcher takes for part of the background.
* ``NextSource`` adds a particle filter (``saccl.estimation.filter``) over the next source: the found field
  is a known rate in each reading, the readings that its model error (``FOUND_MODEL_ERROR``) swamps are
  left out, and every visited disc of ``EXCLUSION_M`` is ruled out (no source is left unfound there, or
  the env would have counted it). After a find or a refit the filter starts again on every reading so
  far. Its evidence against no further source gives ``p_source``, P(another source | readings).

Sequential and cheap (one filter update per reading, a restart per find), unlike the batch estimator of
``saccl.estimation.multisource``. Units: m, s, CPM. No MuJoCo, gym or RL here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from saccl.estimation.background import reading_sigma_cpm
from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap
from saccl.estimation.multisource import FoundSourceFit, gain

__all__ = ["EXCLUSION_M", "FIT_RADIUS_M", "FOUND_MODEL_ERROR", "FoundSources", "NextSource"]

FOUND_MODEL_ERROR = 0.25
"""Relative standard deviation of a found source's fitted field: the position is known to a few cm at best,
and 1/r^2 is steep near it (on ``multi_free`` the fitted intensity was within 10% for two thirds of the finds
and within 44% for nine tenths)."""
FIT_RADIUS_M = 3.0
"""The readings this near a find fit it, and it is refitted while the robot stays this near, m."""
EXCLUSION_M = 0.5
"""No source is left unfound this near a visited position: the env's default success radius, m."""


class FoundSources:
    """The readings of an episode, the sources found in it and their fitted field at each reading.

    Per reading: ``add`` it, then ``update`` with the env's count of sources found so far.
    """

    def __init__(self, site: SiteMap) -> None:
        self.site = site
        self.xy: list[tuple[float, float]] = []
        """Where each reading was taken, m."""
        self.cpm: list[float] = []
        """Each reading, CPM."""
        self.fields_cpm: list[float] = []
        """The found sources' fitted field at each reading's position, CPM."""
        self.sources: list[tuple[tuple[float, float], float]] = []
        """Each found source's fitted (position m, intensity CPM at 1 m)."""
        self.regions95_m: list[float] = []
        """The radius of each found source's 95% position region (``FoundFit.region95_m``), m."""
        self._found_at: list[tuple[float, float]] = []
        self._refitting: list[bool] = []
        self._fitters: list[FoundSourceFit] = []
        self._gains: list[tuple[tuple[float, float], np.ndarray]] = []

    def add(self, xy: Sequence[float], cpm: float) -> None:
        """One more reading of ``cpm`` at ``xy`` (m)."""
        p = (float(xy[0]), float(xy[1]))
        self.xy.append(p)
        self.cpm.append(float(cpm))
        self.fields_cpm.append(self.field_cpm(p))

    def field_cpm(self, xy: Sequence[float]) -> float:
        """The found sources' fitted field at ``xy`` (m), CPM."""
        return float(sum(i * gain(self.site, [s], [xy])[0, 0] for s, i in self.sources))

    def update(self, found: int, background_cpm: float) -> bool:
        """Take the env's count of sources found so far, after the last ``add``: fit each new find at the
        last reading's position, refit those the robot has stayed near, and recompute the field at every
        reading. True when a fit changed."""
        new = int(found) - len(self.sources)
        if new <= 0 and not any(self._refitting):
            return False
        here = self.xy[-1]
        self.sources.extend([(here, 0.0)] * max(new, 0))
        self.regions95_m.extend([math.nan] * max(new, 0))  # (a new find is fitted below)
        self._found_at.extend([here] * max(new, 0))
        self._refitting.extend([True] * max(new, 0))
        self._fitters.extend(FoundSourceFit(self.site, here, fit_radius_m=FIT_RADIUS_M) for _ in range(new))
        self._gains.extend([(here, np.zeros(0))] * max(new, 0))  # (no reading's gain yet)
        for k, (x, y) in enumerate(self._found_at):
            self._refitting[k] = self._refitting[k] and math.hypot(x - here[0], y - here[1]) <= FIT_RADIUS_M
        near = [k for k, on in enumerate(self._refitting) if on]
        if not near:
            return False
        xy = np.asarray(self.xy)
        counts = np.round(np.asarray(self.cpm) * self.site.dwell_s / 60.0)
        before = list(self.sources)
        # The newest first (the others' fits do not know it yet); near two finds, twice round.
        order = sorted(near, reverse=True)
        for k in order * (2 if len(order) > 1 else 1):
            others = [f for j, f in enumerate(self.sources) if j != k and f[1] > 0.0]
            fit = self._fitters[k].fit(xy, counts, background_cpm=background_cpm, known=others)
            self.sources[k], self.regions95_m[k] = (fit.xy_m, fit.intensity_cpm), fit.region95_m
        fields = sum(i * self._gain_at_readings(k, s, xy) for k, (s, i) in enumerate(self.sources))
        self.fields_cpm = [float(v) for v in fields]
        return self.sources != before

    def _gain_at_readings(self, k: int, xy_m: tuple[float, float], readings_xy: np.ndarray) -> np.ndarray:
        """``gain`` of found source ``k`` at ``xy_m`` at every reading, extended from the last call while its
        fit stays where it was."""
        kept_xy, g = self._gains[k]
        start = len(g) if kept_xy == xy_m else 0
        g = np.concatenate([g[:start], gain(self.site, [xy_m], readings_xy[start:])[0]])
        self._gains[k] = (xy_m, g)
        return g


class NextSource:
    """``FoundSources`` and a particle filter over the next source (see the module docstring).

    Per reading: ``absorb`` it with the env's found count. ``filter`` is the current filter, ``p_source()``
    the probability that another source remains and ``count_posterior()`` the posterior over the number of
    sources (None with an unknown background).
    """

    def __init__(
        self, site: SiteMap, config: EstimatorConfig | None = None, rng: np.random.Generator | None = None
    ) -> None:
        self.site = site
        self.config = config or EstimatorConfig()
        self.found = FoundSources(site)
        self.filter = ParticleFilter(site, self.config, rng)
        self.n_restarts = 0

    def absorb(self, xy: Sequence[float], cpm: float, found: int) -> None:
        """One reading of ``cpm`` at ``xy`` (m), with ``found`` sources found so far."""
        f = self.found
        f.add(xy, cpm)
        b = self.site.background_cpm
        b = self.filter.estimate().background_cpm if b is None else b
        if f.update(found, b):
            self._restart(b)  # a find or a refit: a filter for the rest
            return
        if not self._dominated(f.fields_cpm[-1], b):
            self.filter.update(f.xy[-1], self._counts(cpm), offset_cpm=f.fields_cpm[-1])
        # No source is left unfound within the success radius of where the robot is.
        if not self.filter.exclude(f.xy[-1], EXCLUSION_M):
            self._restart(b)  # it held every hypothesis: start again from the prior

    def p_source(self, prior: float = 0.5) -> float | None:
        """P(another source | readings), under ``prior``; None when the background is unknown."""
        return self.filter.p_source(prior)

    def count_posterior(self, prior: float = 0.5) -> np.ndarray | None:
        """P(K = k | readings) for k = 0 .. found + 1: the found sources are certain, and the filter weighs
        one more against none (``p_source``), so the last entry is P(K > found). None when the background
        is unknown."""
        p = self.p_source(prior)
        if p is None:
            return None
        n = len(self.found.sources)
        out = np.zeros(n + 2)
        out[n], out[n + 1] = 1.0 - p, p
        return out

    def _counts(self, cpm: float) -> int:
        return round(cpm * self.site.dwell_s / 60.0)  # a reading is counts * 60 / dwell

    def _dominated(self, field_cpm: float, background_cpm: float) -> bool:
        """Whether the found sources' model error swamps a reading there (twice its Poisson noise): such a
        reading says little of any other source."""
        noise = reading_sigma_cpm(background_cpm + field_cpm, self.site.dwell_s)
        return FOUND_MODEL_ERROR * field_cpm > 2.0 * noise

    def _restart(self, background_cpm: float) -> None:
        f = self.found
        fresh = ParticleFilter(self.site, self.config, self.filter.rng)
        fresh.exclude(np.asarray(f.xy), EXCLUSION_M)  # every find and every visit
        for xy, cpm, field_cpm in zip(f.xy, f.cpm, f.fields_cpm, strict=True):
            if not self._dominated(field_cpm, background_cpm):
                fresh.update(xy, self._counts(cpm), offset_cpm=field_cpm)
        self.filter = fresh
        self.n_restarts += 1
