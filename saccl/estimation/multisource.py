"""Several sources of unknown number: the posterior over how many there are, and where, from the readings.

The model is ``saccl.estimation.filter``'s, summed over K sources::

    lambda(p) = (B + sum_k I_k * (r0 / max(|p - s_k|, r_min))**2 * exp(-sum_b mu_b * l_b(s_k -> p))) * t / 60

with the chords through the *known* obstacles only. The number K is part of the state: each K in
``0 .. max_sources`` is a model, and ``P(K | readings)`` is proportional to its marginal likelihood (its
evidence) under a uniform prior on K. That is the model selection of Morelande, Ristic and Gunatilaka
(2007, "Detection and parameter estimation of multiple radioactive sources", ICASSP), who estimate each
K's evidence by importance sampling with progressive correction. Here each K > 0 gets a tempered
sequential Monte Carlo sampler (Del Moral, Doucet and Jasra 2006), the same idea made adaptive: particles
from the prior, the likelihood raised to a power phi from 0 to 1 in steps that keep the effective sample
size at ``ess_target`` of the particles, resampling and random-walk Metropolis moves after each step; the
product of the steps' mean incremental weights estimates the evidence. K = 0 has its evidence in closed
form for a known background, and by quadrature over ln B for an unknown one.

Sources are exchangeable (label switching): before summarising, each particle's sources are permuted to
best match the posterior's per-source means (iterated), so that each source gets its own mean, covariance
and 95% region. Attenuation by the known obstacles is looked up on a grid of cells (``attenuation_cell_m``)
per reading; the inverse-square term is exact.

Batch, not sequential: ``estimate_sources`` takes all the readings so far. Units: m, s, CPM, m^-1. No
MuJoCo, gym or RL here.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np

from saccl.config import Finite, Ge, Gt, Le, NonNegativeFloat, PositiveFloat, check_fields
from saccl.estimation.filter import (
    MAX_PARTICLES,
    SiteMap,
    SourceEstimate,
    check_priors,
    slab_chords,
    systematic_indices,
)

__all__ = [
    "FoundFit",
    "FoundSourceFit",
    "MultiSourceConfig",
    "MultiSourceEstimate",
    "estimate_sources",
    "fit_found_source",
    "gain",
]

_MAX_K = 4  # the relabelling tries every permutation of K sources: 4! = 24


@dataclass(frozen=True)
class MultiSourceConfig:
    """Settings of the estimator of several sources (module docstring)."""

    max_sources: Annotated[int, Ge(0), Le(_MAX_K)] = 3
    """The most sources a hypothesis holds; P(K) is over 0 .. max_sources."""
    n_particles: Annotated[int, Ge(50), Le(MAX_PARTICLES)] = 4000
    """Particles of each K's sampler (docs/multisource.md: on 100 lawnmower surveys 4000 counted 98% right,
    2000 93%, at about twice the time)."""
    mcmc_steps: Annotated[int, Ge(1)] = 5
    """Metropolis moves after each tempering step."""
    ess_target: Annotated[float, Gt(0), Le(0.95)] = 0.5
    """Each tempering step keeps the effective sample size at this fraction of the particles."""
    intensity_prior_cpm: Annotated[tuple[float, float], Gt(0), Finite] = (1.0e3, 1.0e5)
    """Log-uniform prior of each source's count rate at 1 m, CPM."""
    background_prior_cpm: Annotated[tuple[float, float], Gt(0), Finite] = (1.0, 5.0e3)
    """Log-uniform prior of the background when the site map does not give it, CPM."""
    attenuation_cell_m: PositiveFloat = 0.25
    """Side of the cells the known obstacles' attenuation is looked up on, m (at least max(W, H) / 120)."""
    dispersion: NonNegativeFloat = 0.01
    """Relative variance alpha of a reading beyond Poisson: counts are negative binomial with variance
    lambda + alpha lambda^2 (0 = Poisson). A near reading of 20,000 counts then weighs as one of 10%
    error rather than 0.7%, so that a model a little off there (position, dead time, an unknown obstacle)
    is not answered by an extra source elsewhere."""
    r_min_m: PositiveFloat = 0.1
    """Distances below this are clamped in the inverse-square law, m."""
    r0_m: PositiveFloat = 1.0
    """Reference distance of the intensity, m."""

    def __post_init__(self) -> None:
        check_fields(self)
        check_priors(self, strict=True)  # the sampler draws inside (lo, hi)


@dataclass(frozen=True)
class MultiSourceEstimate:
    """The posterior after a batch of readings."""

    p_count: tuple[float, ...]
    """P(K = k | readings) for k = 0 .. max_sources."""
    log_evidence: tuple[float, ...]
    """ln p(readings | K = k), up to a constant common to every k."""
    sources: tuple[SourceEstimate, ...]
    """Each source of the most probable K, with its 95% region (``SourceEstimate.region_axes``)."""
    background_cpm: float
    """Posterior geometric mean of the background under the most probable K, CPM."""
    n_readings: int

    @property
    def count(self) -> int:
        """The posterior mode of the number of sources."""
        return int(np.argmax(self.p_count))


class _Likelihood:
    """ln p(readings | hypotheses) for many hypotheses at once."""

    def __init__(self, site: SiteMap, det_xy: np.ndarray, counts: np.ndarray, dwell_s: np.ndarray, cfg):
        self.det, self.counts, self.cfg = det_xy, counts, cfg
        self.tau = dwell_s / 60.0  # min
        w, h = site.arena_m
        self.table = None
        if site.boxes.shape[0] > 0 and len(det_xy):
            cell = max(cfg.attenuation_cell_m, max(w, h) / 120.0)
            self.nx, self.ny = max(1, math.ceil(w / cell)), max(1, math.ceil(h / cell))
            self.cell = (w / self.nx, h / self.ny)
            cx = (np.arange(self.nx) + 0.5) * self.cell[0]
            cy = (np.arange(self.ny) + 0.5) * self.cell[1]
            centres = np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1).reshape(-1, 2)
            table = np.empty((len(centres), len(det_xy)), dtype=np.float32)
            for t, p in enumerate(det_xy):  # (cells, boxes) chords of each cell centre -> reading
                depth = slab_chords(site.boxes, centres, p) * site.mu_per_m
                table[:, t] = np.exp(-np.where(depth > 0.0, depth, 0.0).sum(axis=1))
            self.table = table

    def geometry(self, src: np.ndarray) -> np.ndarray:
        """(M, T) rate per unit intensity at every reading from each of the ``src`` (M, 2) positions."""
        cfg = self.cfg
        d2 = (src[:, None, 0] - self.det[None, :, 0]) ** 2 + (src[:, None, 1] - self.det[None, :, 1]) ** 2
        g = cfg.r0_m**2 / np.maximum(d2, cfg.r_min_m**2)
        if self.table is not None:
            ix = np.clip((src[:, 0] / self.cell[0]).astype(int), 0, self.nx - 1)
            iy = np.clip((src[:, 1] / self.cell[1]).astype(int), 0, self.ny - 1)
            g = g * self.table[ix * self.ny + iy]
        return g

    def __call__(self, k: int, x: np.ndarray, log_b: np.ndarray) -> np.ndarray:
        """(N,) log-likelihoods of N hypotheses of ``k`` sources: ``x`` (N, k, 3) as (x m, y m, ln I)."""
        rate = np.repeat(np.exp(log_b)[:, None], len(self.counts), axis=1)
        for j in range(k):
            rate += np.exp(x[:, j, 2])[:, None] * self.geometry(x[:, j, :2])
        lam = np.maximum(rate * self.tau[None, :], 1e-12)
        c = self.counts[None, :]
        if self.cfg.dispersion == 0.0:
            return (c * np.log(lam) - lam).sum(axis=1)  # lgamma(c + 1): common to every K
        r = 1.0 / self.cfg.dispersion  # negative binomial; the terms in c and r alone are common: dropped
        return (c * np.log(lam) - (c + r) * np.log(r + lam)).sum(axis=1)


def estimate_sources(
    site: SiteMap,
    detector_xy_m: Sequence[Sequence[float]],
    counts: Sequence[int],
    config: MultiSourceConfig | None = None,
    rng: np.random.Generator | None = None,
    *,
    dwell_s: float | Sequence[float] | None = None,
    found_at_xy: Sequence[Sequence[float]] = (),
    found_radius_m: float = 0.5,
) -> MultiSourceEstimate:
    """The posterior over the number of sources and their parameters from readings of ``counts`` (integers
    >= 0) over ``dwell_s`` (default the site's) at ``detector_xy_m`` (m). ``rng`` seeds every draw.

    ``found_at_xy``: where the searcher found a source (m), each within ``found_radius_m`` of one: there are
    at least that many (P(K) is 0 below), and the first sources of each hypothesis lie in those discs (their
    prior is uniform there), which is what a find tells; the rest are uniform over the arena."""
    cfg = config or MultiSourceConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    det = np.asarray(detector_xy_m, dtype=float).reshape(-1, 2)
    c = np.asarray(counts, dtype=float).reshape(-1)
    if len(c) != len(det):
        raise ValueError(f"{len(det)} detector positions but {len(c)} counts")
    if not (
        np.all(np.isfinite(det)) and np.all(np.isfinite(c)) and np.all(c >= 0) and np.all(c == np.round(c))
    ):
        raise ValueError("detector positions must be finite (m) and counts finite integers >= 0")
    dwell = np.broadcast_to(np.asarray(site.dwell_s if dwell_s is None else dwell_s, dtype=float), c.shape)
    if not np.all(np.isfinite(dwell) & (dwell > 0)):
        raise ValueError("dwell_s must be finite and > 0 s")
    found = np.asarray(found_at_xy, dtype=float).reshape(-1, 2)
    if len(found) > cfg.max_sources:
        raise ValueError(f"{len(found)} finds, but the estimator counts at most {cfg.max_sources} sources")
    like = _Likelihood(site, det, c, dwell.astype(float), cfg)
    no_source_evidence, no_source_log_b = _no_source(site, like, cfg)
    log_evidence, runs = [no_source_evidence if not len(found) else -math.inf], [None]
    for k in range(1, cfg.max_sources + 1):
        if k < len(found):
            log_evidence.append(-math.inf)
            runs.append(None)
            continue
        log_z, x, log_b = _tempered_smc(k, site, like, cfg, rng, found, found_radius_m)
        log_evidence.append(log_z)
        runs.append((x, log_b))
    ev = np.array(log_evidence)
    p = np.exp(ev - ev.max())
    p /= p.sum()
    k = int(np.argmax(p))
    if k == 0:
        background = math.exp(no_source_log_b)
        sources: tuple[SourceEstimate, ...] = ()
    else:
        x, log_b = runs[k]
        x = np.concatenate([x[:, : len(found)], _relabel(x[:, len(found) :])], axis=1)  # the found stay put
        background = float(np.exp(log_b.mean()))
        sources = tuple(_summary(x[:, j], background, len(c)) for j in range(k))
    return MultiSourceEstimate(
        p_count=tuple(float(v) for v in p),
        log_evidence=tuple(float(v) for v in ev),
        sources=sources,
        background_cpm=background,
        n_readings=len(c),
    )


# ---------------------------------------------------------------------------------------------- a found source
def gain(
    site: SiteMap,
    sources_xy: Sequence[Sequence[float]] | np.ndarray,
    detector_xy: Sequence[Sequence[float]] | np.ndarray,
    r_min_m: float = 0.1,
    r0_m: float = 1.0,
) -> np.ndarray:
    """(M, N) rate per unit intensity at each of N detector positions from each of M source positions (m):
    ``(r0 / max(r, r_min))**2 * exp(-sum mu l)`` through the site's known obstacles, exact chords."""
    src = np.asarray(sources_xy, dtype=float).reshape(-1, 2)
    det = np.asarray(detector_xy, dtype=float).reshape(-1, 2)
    d2 = (src[:, None, 0] - det[None, :, 0]) ** 2 + (src[:, None, 1] - det[None, :, 1]) ** 2
    g = r0_m**2 / np.maximum(d2, r_min_m**2)
    if site.boxes.shape[0] > 0:
        for n, p in enumerate(det):
            depth = slab_chords(site.boxes, src, p) * site.mu_per_m
            g[:, n] *= np.exp(-np.where(depth > 0.0, depth, 0.0).sum(axis=1))
    return g


class FoundFit(NamedTuple):
    """A found source's fit (``fit_found_source``)."""

    xy_m: tuple[float, float]
    """Its position, m."""
    intensity_cpm: float
    """Its intensity, CPM at 1 m."""
    region95_m: float
    """The radius of its position's 95% region around ``xy_m``, m: the farthest grid position whose profile
    likelihood (maximised over the intensity) lies within ``chi2_2(0.95) / 2 = ln 20`` of the maximum (Wilks),
    at least the grid step (5 cm) and at most the search radius."""


_FIT_STEP_M = 0.05
_LN_20 = math.log(20.0)  # half the chi-square(2) 95% quantile, which is -2 ln 0.05
_FIT_LEVELS_CPM = np.exp(np.linspace(math.log(1e2), math.log(1e6), 161))


class FoundSourceFit:
    """``fit_found_source`` for one find, kept up to date as readings come.

    The likelihood of each (position, intensity) cell is a sum over readings, so while the background and
    the other sources' fits stay as they were, a refit adds the new readings' terms to the sum it kept
    instead of summing all of them again (a searcher refits at every step near a find). Any other change,
    or readings that do not extend the last call's, starts the sum again. Either way the fit is
    ``fit_found_source``'s on the same readings (the sums differ only in the order of their terms).
    """

    def __init__(
        self,
        site: SiteMap,
        found_at_xy: Sequence[float],
        *,
        search_radius_m: float = 0.6,
        fit_radius_m: float = 3.0,
        dwell_s: float | None = None,
    ) -> None:
        self.site = site
        self.at = np.asarray(found_at_xy, dtype=float).reshape(2)
        self.search_radius_m = float(search_radius_m)
        self.fit_radius_m = float(fit_radius_m)
        self.tau = (site.dwell_s if dwell_s is None else float(dwell_s)) / 60.0
        self.cfg = MultiSourceConfig()
        k = int(math.ceil(search_radius_m / _FIT_STEP_M))
        grid = np.arange(-k, k + 1)
        offsets = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)
        offsets = (
            offsets[np.hypot(offsets[:, 0], offsets[:, 1]) * _FIT_STEP_M <= search_radius_m] * _FIT_STEP_M
        )
        self.cand = self.at + offsets
        self._key: tuple | None = None
        self._seen = 0  # readings taken into ``_ll`` (or found too far)
        self._last: tuple | None = None  # the last of them (a later call's readings must extend them)
        self._ll: np.ndarray | None = None  # (M, levels) log-likelihood of the near readings so far

    def fit(
        self,
        detector_xy_m: Sequence[Sequence[float]],
        counts: Sequence[int],
        *,
        background_cpm: float,
        known: Sequence[tuple[Sequence[float], float]] = (),
    ) -> FoundFit:
        """The fit on every reading so far (``fit_found_source``'s arguments; the readings of a later call
        extend those of the earlier one)."""
        det = np.asarray(detector_xy_m, dtype=float).reshape(-1, 2)
        c = np.asarray(counts, dtype=float).reshape(-1)
        key = (float(background_cpm), tuple((tuple(map(float, xy)), float(i)) for xy, i in known))
        seen = self._seen
        last = (det[seen - 1].tolist(), float(c[seen - 1])) if 0 < seen <= len(c) else None
        if key != self._key or last != self._last:  # other rates, or not the readings it summed
            self._key, self._last, self._ll, seen = key, None, None, 0
        new_det, new_c = det[seen:], c[seen:]
        near = np.hypot(new_det[:, 0] - self.at[0], new_det[:, 1] - self.at[1]) <= self.fit_radius_m
        if near.any():
            ll = self._log_likelihood(new_det[near], new_c[near], background_cpm, known)
            self._ll = ll if self._ll is None else self._ll + ll
        self._seen = len(c)
        self._last = (det[-1].tolist(), float(c[-1])) if len(c) else None
        if self._ll is None:  # no reading near the find: the nearest
            d = np.hypot(*(det - self.at).T)
            nearest = d <= d.min()
            return self._best(self._log_likelihood(det[nearest], c[nearest], background_cpm, known))
        return self._best(self._ll)

    def _log_likelihood(
        self,
        det: np.ndarray,
        c: np.ndarray,
        background_cpm: float,
        known: Sequence[tuple[Sequence[float], float]],
    ) -> np.ndarray:
        cfg = self.cfg
        base = np.full(len(c), max(float(background_cpm), 0.0))
        for xy, intensity in known:
            base += float(intensity) * gain(self.site, [xy], det, cfg.r_min_m, cfg.r0_m)[0]
        g = gain(self.site, self.cand, det, cfg.r_min_m, cfg.r0_m)  # (M, N)
        levels = _FIT_LEVELS_CPM
        lam = np.maximum((base[None, None, :] + levels[None, :, None] * g[:, None, :]) * self.tau, 1e-12)
        r = 1.0 / cfg.dispersion
        return (c * np.log(lam) - (c + r) * np.log(r + lam)).sum(axis=2)  # (M, levels)

    def _best(self, ll: np.ndarray) -> FoundFit:
        m, j = np.unravel_index(int(np.argmax(ll)), ll.shape)
        profile = ll.max(axis=1)
        inside = self.cand[profile >= profile[m] - _LN_20]
        region = float(np.hypot(*(inside - self.cand[m]).T).max())
        return FoundFit(
            (float(self.cand[m, 0]), float(self.cand[m, 1])),
            float(_FIT_LEVELS_CPM[j]),
            min(max(region, _FIT_STEP_M), self.search_radius_m),
        )


def fit_found_source(
    site: SiteMap,
    detector_xy_m: Sequence[Sequence[float]],
    counts: Sequence[int],
    found_at_xy: Sequence[float],
    *,
    background_cpm: float,
    known: Sequence[tuple[Sequence[float], float]] = (),
    search_radius_m: float = 0.6,
    fit_radius_m: float = 3.0,
    dwell_s: float | None = None,
) -> FoundFit:
    """Where a source just found at ``found_at_xy`` (the robot's position then, within the success radius
    of it) lies, how bright it is, and how well its position is known.

    The maximum of the likelihood (negative binomial, ``MultiSourceConfig.dispersion``) of the readings
    within ``fit_radius_m`` of the find, on a grid of positions 5 cm apart within ``search_radius_m`` of it
    and of intensities 6% apart over 1e2-1e6 CPM. The rate is ``background_cpm`` plus the ``known``
    sources' (position m, intensity CPM) plus this one's; a source not yet found adds little near a find.
    A searcher subtracts the result from its readings to look for the next source (``FoundSourceFit``
    keeps the fit up to date as readings come).
    """
    fitter = FoundSourceFit(
        site, found_at_xy, search_radius_m=search_radius_m, fit_radius_m=fit_radius_m, dwell_s=dwell_s
    )
    return fitter.fit(detector_xy_m, counts, background_cpm=background_cpm, known=known)


# ---------------------------------------------------------------------------------------------- K = 0
def _background_grid(site: SiteMap, cfg: MultiSourceConfig) -> np.ndarray:
    if site.background_cpm is not None:
        return np.array([math.log(max(site.background_cpm, 1e-300))])
    return np.linspace(*np.log(cfg.background_prior_cpm), 256)


def _no_source(site: SiteMap, like: _Likelihood, cfg: MultiSourceConfig) -> tuple[float, float]:
    """(ln evidence, posterior mean ln B) of the model without a source, on the background's grid."""
    log_b = _background_grid(site, cfg)
    ll = like(0, np.zeros((len(log_b), 0, 3)), log_b)
    w = np.exp(ll - ll.max())
    evidence = _logsumexp(ll) - math.log(len(ll))  # the log-uniform prior's mean on its grid
    return float(evidence), float(w @ log_b / w.sum())


# ---------------------------------------------------------------------------------------------- K > 0
def _tempered_smc(
    k: int,
    site: SiteMap,
    like: _Likelihood,
    cfg: MultiSourceConfig,
    rng: np.random.Generator,
    found: np.ndarray | None = None,
    found_radius_m: float = 0.5,
):
    """(ln evidence, final particles (N, k, 3), their ln B (N,)) of the k-source model; its first
    ``len(found)`` sources uniform in the discs of ``found_radius_m`` around ``found`` (m)."""
    found = np.zeros((0, 2)) if found is None else found
    n = cfg.n_particles
    w, h = site.arena_m
    lo_i, hi_i = np.log(cfg.intensity_prior_cpm)
    lo = np.tile([0.0, 0.0, lo_i], k)
    hi = np.tile([w, h, hi_i], k)
    known_b = site.background_cpm is not None
    if known_b:
        b_fixed = math.log(max(site.background_cpm, 1e-300))
    else:
        lo = np.append(lo, math.log(cfg.background_prior_cpm[0]))
        hi = np.append(hi, math.log(cfg.background_prior_cpm[1]))
    dim = len(lo)

    def split(theta):
        x = theta[:, : 3 * k].reshape(-1, k, 3)
        log_b = np.full(len(theta), b_fixed) if known_b else theta[:, -1]
        return x, log_b

    theta = lo + (hi - lo) * rng.random((n, dim))
    for j, (fx, fy) in enumerate(found):  # a found source: uniform in its disc (and the arena)
        xy = theta[:, 3 * j : 3 * j + 2]
        todo = np.ones(n, dtype=bool)
        while todo.any():
            r = found_radius_m * np.sqrt(rng.random(todo.sum()))
            a = rng.uniform(0.0, 2.0 * math.pi, todo.sum())
            xy[todo] = np.stack([fx + r * np.cos(a), fy + r * np.sin(a)], axis=1)
            todo = ~np.all((xy >= 0.0) & (xy <= (w, h)), axis=1)

    def in_discs(t: np.ndarray) -> np.ndarray:
        ok = np.ones(len(t), dtype=bool)
        for j, (fx, fy) in enumerate(found):
            ok &= np.hypot(t[:, 3 * j] - fx, t[:, 3 * j + 1] - fy) <= found_radius_m
        return ok

    ll = like(k, *split(theta))
    phi, log_z = 0.0, 0.0
    scale = 2.38 / math.sqrt(dim)
    while phi < 1.0:
        delta = _next_step(ll, 1.0 - phi, cfg.ess_target * n)
        inc = delta * ll
        log_z += _logsumexp(inc) - math.log(n)
        wts = np.exp(inc - inc.max())
        wts /= wts.sum()
        phi = 1.0 if delta >= 1.0 - phi else phi + delta
        idx = systematic_indices(wts, n, rng)
        theta, ll = theta[idx], ll[idx]
        cov = np.cov(theta, rowvar=False).reshape(dim, dim) + np.eye(dim) * 1e-6
        chol = np.linalg.cholesky(cov)
        for _ in range(cfg.mcmc_steps * (4 if phi >= 1.0 else 1)):  # the last stage: the summary's sample
            prop = theta + scale * rng.standard_normal((n, dim)) @ chol.T
            inside = np.all((prop >= lo) & (prop <= hi), axis=1) & in_discs(prop)
            ll_prop = np.full(n, -np.inf)
            if inside.any():
                ll_prop[inside] = like(k, *split(prop[inside]))
            accept = np.log(rng.random(n)) < phi * (ll_prop - ll)
            theta[accept], ll[accept] = prop[accept], ll_prop[accept]
            rate = accept.mean()
            scale *= math.exp(rate - 0.25)  # towards a quarter accepted
    x, log_b = split(theta)
    return float(log_z), x, log_b


def _next_step(ll: np.ndarray, room: float, ess_goal: float) -> float:
    """The largest power increment (<= ``room``) whose weights keep the ESS at or above ``ess_goal``."""

    def ess(d: float) -> float:
        v = d * ll
        wts = np.exp(v - v.max())
        return float(wts.sum() ** 2 / (wts * wts).sum())

    if ess(room) >= ess_goal:
        return room
    a, b = 0.0, room
    for _ in range(50):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if ess(mid) >= ess_goal else (a, mid)
    return max(a, 1e-12)


# ---------------------------------------------------------------------------------------------- summary
def _relabel(x: np.ndarray, rounds: int = 5) -> np.ndarray:
    """Permute each particle's sources to best match the per-source means (label switching)."""
    k = x.shape[1]
    if k <= 1:
        return x
    x = np.take_along_axis(x, np.argsort(x[:, :, 0], axis=1)[:, :, None], axis=1)
    perms = np.array(list(itertools.permutations(range(k))))
    for _ in range(rounds):
        ref = x[:, :, :2].mean(axis=0)  # (k, 2)
        cost = ((x[:, perms, :2] - ref[None, None]) ** 2).sum(axis=(2, 3))  # (N, perms)
        best = perms[np.argmin(cost, axis=1)]
        x = np.take_along_axis(x, best[:, :, None], axis=1)
    return x


def _summary(x: np.ndarray, background_cpm: float, n_readings: int) -> SourceEstimate:
    """One source's summary from its (N, 3) equally weighted samples (x m, y m, ln I)."""
    mean = x.mean(axis=0)
    d = x[:, :2] - mean[:2]
    cov = d.T @ d / len(x)
    return SourceEstimate(
        mean_xy=(float(mean[0]), float(mean[1])),
        cov_xy=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        intensity_cpm=float(math.exp(mean[2])),
        intensity_log_std=float(x[:, 2].std()),
        background_cpm=background_cpm,
        ess=float(len(x)),
        mass_within_1m=float(((d**2).sum(axis=1) <= 1.0).mean()),
        n_updates=n_readings,
    )


def _logsumexp(v: np.ndarray) -> float:
    m = float(np.max(v))
    return m + math.log(float(np.sum(np.exp(v - m)))) if math.isfinite(m) else m
