"""Source-term estimation: a particle filter over the source's position and intensity (and background).

The state of one hypothesis is ``(x_m, y_m, log B_cpm)`` with the intensity integrated out on a log grid. Each reading of ``c`` counts over a
dwell of ``t`` s at detector position ``p`` weighs it by the Poisson likelihood of the physics model of
``saccl.sim.radiation``, restricted to what the agent knows::

    lambda(p) = (I * (r0 / max(|p - s|, r_min))**2 * exp(-sum_k mu_k * l_k(s -> p)) + B) * t / 60

with the chords ``l_k`` through the *known* obstacles only (``SiteMap``), computed for all hypotheses at
once by ``slab_chords`` (the 2-D slab method on oriented boxes). Unknown obstacles are the model's
mismatch: readings behind one are lower than predicted, so the filter first explains them by a source
farther away or weaker, and recovers once the robot measures with a clear line of sight (measured in
docs/estimation.md).

Filter: likelihood weighting in log space, systematic resampling when the effective sample size falls
below ``resample_ess`` * N, then a regularisation move (a Gaussian kernel with the weighted covariance
times the optimal bandwidth, plus a small floor so that a collapsed cloud can still move). Priors: the
position uniform over the arena, log-uniform intensity over ``intensity_prior_cpm``, and the background
either given (the site's surveyed value) or log-uniform over ``background_prior_cpm``.

Degenerate inputs: a NaN, negative or non-integer count, a non-finite position or a non-positive dwell
raises ``ValueError``; all-zero readings are valid data (they push the posterior away from the robot and
towards weak intensities); an arena with no known obstacles is free space. The estimate is never NaN.

Units: m, s, CPM (counts per minute), m^-1. This module knows nothing of MuJoCo, gym or RL.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from saccl.config import ConfigError, Finite, Ge, Gt, Le, PositiveFloat, check_fields

__all__ = ["EstimatorConfig", "ParticleFilter", "SiteMap", "SourceEstimate", "slab_chords"]

CHI2_2DOF_95 = 5.991464547107979
"""The 95% quantile of a chi-square with 2 degrees of freedom: the credible ellipse's squared radius."""


# ---------------------------------------------------------------------------------------------- geometry
def slab_chords(boxes: np.ndarray, start_xy: np.ndarray, end_xy: np.ndarray) -> np.ndarray:
    """Chord lengths (m) of 2-D segments through oriented boxes, for many segments at once.

    Args:
        boxes: (K, 5) rows ``(cx, cy, half_x, half_y, yaw)``, m and rad.
        start_xy: (N, 2) or (2,) segment starts, m.
        end_xy: (N, 2) or (2,) segment ends, m (broadcast against ``start_xy``).

    Returns:
        (N, K) chords, m: the length of each segment inside each box (0 when it misses, also for a segment
        that only touches a corner or an edge).

    The segments lie in the plane of the detector, inside every box's height (the env's obstacles are 1 m
    tall and the detector is at 0.2 m), so the 3-D chord equals the 2-D one.
    """
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 5)
    a = np.atleast_2d(np.asarray(start_xy, dtype=float))
    b = np.atleast_2d(np.asarray(end_xy, dtype=float))
    a, b = np.broadcast_arrays(a, b)
    if boxes.shape[0] == 0:
        return np.zeros((a.shape[0], 0))
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])[:, None]
    c, s = np.cos(boxes[:, 4])[None, :], np.sin(boxes[:, 4])[None, :]
    rx, ry = a[:, :1] - boxes[None, :, 0], a[:, 1:] - boxes[None, :, 1]
    # (N, K) segment starts and directions in each box's frame (world = R @ local).
    local = (
        (rx * c + ry * s, d[:, :1] * c + d[:, 1:] * s, boxes[None, :, 2]),
        (-rx * s + ry * c, -d[:, :1] * s + d[:, 1:] * c, boxes[None, :, 3]),
    )
    t_lo = np.zeros((a.shape[0], boxes.shape[0]))
    t_hi = np.ones_like(t_lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        for o, dd, h in local:
            t1 = (-h - o) / dd
            t2 = (h - o) / dd
            parallel = dd == 0.0
            if parallel.any():
                # Parallel to this slab: the whole line inside it, or none of it (an empty interval).
                inside = np.abs(o) < h
                t1 = np.where(parallel, np.where(inside, -np.inf, np.inf), t1)
                t2 = np.where(parallel, np.inf, t2)
            np.maximum(t_lo, np.minimum(t1, t2), out=t_lo)
            np.minimum(t_hi, np.maximum(t1, t2), out=t_hi)
    return np.clip(t_hi - t_lo, 0.0, None) * length


# ---------------------------------------------------------------------------------------------- site
@dataclass(frozen=True)
class SiteMap:
    """What the searcher knows of the site before it starts (never the source, never unknown obstacles)."""

    arena_m: tuple[float, float]
    """(W, H) of the walled area x in [0, W], y in [0, H], m."""
    boxes: np.ndarray
    """(K, 5) known obstacles as ``(cx, cy, half_x, half_y, yaw)``, m and rad."""
    mu_per_m: np.ndarray
    """(K,) their attenuation coefficients, m^-1 (``inf`` = a full block)."""
    dwell_s: float = 1.0
    """Detector dwell per reading, s."""
    background_cpm: float | None = None
    """The site's surveyed background, CPM; None = unknown, estimated with the source."""

    def __post_init__(self) -> None:
        w, h = (float(v) for v in self.arena_m)
        if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
            raise ValueError(f"SiteMap.arena_m must be two finite sides > 0 m, got {self.arena_m!r}")
        object.__setattr__(self, "arena_m", (w, h))
        boxes = np.asarray(self.boxes, dtype=float).reshape(-1, 5)
        mu = np.asarray(self.mu_per_m, dtype=float).reshape(-1)
        if mu.shape[0] != boxes.shape[0]:
            raise ValueError(f"SiteMap: {boxes.shape[0]} boxes but {mu.shape[0]} attenuation coefficients")
        if np.any(np.isnan(mu)) or np.any(mu < 0):
            raise ValueError("SiteMap.mu_per_m must be >= 0 m^-1 (inf allowed), no NaN")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "mu_per_m", mu)
        if not (math.isfinite(self.dwell_s) and self.dwell_s > 0):
            raise ValueError(f"SiteMap.dwell_s must be finite and > 0 s, got {self.dwell_s!r}")
        b = self.background_cpm
        if b is not None and not (math.isfinite(b) and b >= 0):
            raise ValueError(f"SiteMap.background_cpm must be finite and >= 0 CPM or None, got {b!r}")

    @classmethod
    def of_obstacles(cls, arena_m, obstacles, dwell_s: float, background_cpm: float | None) -> SiteMap:
        """The map of known ``obstacles``, each with ``center`` (m), full ``size`` (m), ``yaw`` (rad) and
        ``mu_per_m`` (m^-1): a scenario's ``Obstacle`` or a site file's ``KnownObstacle``."""
        boxes = [(*ob.center, ob.size[0] / 2, ob.size[1] / 2, ob.yaw) for ob in obstacles]
        return cls(
            arena_m=tuple(arena_m),
            boxes=np.asarray(boxes, dtype=float).reshape(-1, 5),
            mu_per_m=np.asarray([ob.mu_per_m for ob in obstacles], dtype=float),
            dwell_s=float(dwell_s),
            background_cpm=None if background_cpm is None else float(background_cpm),
        )

    @classmethod
    def from_case(cls, case) -> SiteMap:
        """The map of a ``saccl.task.scenario.Case``: its arena, dwell, background (the site's survey before the
        search) and *known* obstacles only. For an unknown background build ``SiteMap`` with
        ``background_cpm=None``."""
        return cls.of_obstacles(case.arena, case.known_obstacles, case.dwell_s, case.background_cpm)

    def holds(self, x_m: float, y_m: float, margin_m: float = 0.0) -> bool:
        """Whether (x, y) lies in the walled area, or at most ``margin_m`` outside it."""
        w, h = self.arena_m
        return -margin_m <= x_m <= w + margin_m and -margin_m <= y_m <= h + margin_m


# ---------------------------------------------------------------------------------------------- config
MAX_PARTICLES = 1_000_000
"""The most particles a config may ask for (and ``intensity_bins`` at most 1024): an unbounded count in a
file would allocate whatever it says before any step. The arrays hold particles x bins floats: some
hundred MB at the bound with the default 32 bins, several GB with both at their bounds."""


@dataclass(frozen=True)
class EstimatorConfig:
    """Particle-filter settings. The defaults are the measured ones (docs/estimation.md)."""

    n_particles: Annotated[int, Ge(10), Le(MAX_PARTICLES)] = 2000
    """Position hypotheses (x, y, and log B when the background is unknown)."""
    intensity_bins: Annotated[int, Ge(1), Le(1024)] = 32
    """Points of the log-intensity grid that every particle integrates over."""
    intensity_prior_cpm: Annotated[tuple[float, float], Gt(0), Finite] = (1.0e3, 1.0e5)
    """Log-uniform prior of the source's count rate at 1 m, CPM (the paper's 5520 and RAD-A2C's
    6,000-60,000 inside)."""
    background_prior_cpm: Annotated[tuple[float, float], Gt(0), Finite] = (1.0, 5.0e3)
    """Log-uniform prior of the background when the site map does not give it, CPM."""
    resample_ess: Annotated[float, Gt(0), Le(1)] = 0.5
    """Resample when the effective sample size falls below this fraction of ``n_particles``."""
    jitter_floor_m: PositiveFloat = 0.02
    """Least standard deviation of the position move after resampling, m."""
    jitter_floor_log: PositiveFloat = 0.02
    """Least standard deviation of the log-background move (natural log)."""
    r_min_m: PositiveFloat = 0.1
    """Distances below this are clamped in the inverse-square law, m (the env's ``r_min_m``)."""
    r0_m: PositiveFloat = 1.0
    """Reference distance of the intensity, m."""

    def __post_init__(self) -> None:
        check_fields(self)
        check_priors(self, strict=False)


def check_priors(config, strict: bool) -> None:
    """``intensity_prior_cpm`` and ``background_prior_cpm`` of ``config`` need lo <= hi (lo < hi if
    ``strict``)."""
    for name in ("intensity_prior_cpm", "background_prior_cpm"):
        lo, hi = getattr(config, name)
        if lo > hi or (strict and lo == hi):
            raise ConfigError(f"needs lo {'<' if strict else '<='} hi, got {getattr(config, name)!r}", name)


# ---------------------------------------------------------------------------------------------- estimate
@dataclass(frozen=True)
class SourceEstimate:
    """The posterior summarised after the last update."""

    mean_xy: tuple[float, float]
    """Posterior mean of the source position, m."""
    cov_xy: tuple[tuple[float, float], tuple[float, float]]
    """Posterior covariance of the position, m^2 (``np.asarray`` it for the matrix)."""
    intensity_cpm: float
    """Posterior geometric mean of the intensity (exp of the mean log), CPM at 1 m."""
    intensity_log_std: float
    """Posterior standard deviation of ln(intensity)."""
    background_cpm: float
    """Posterior geometric mean of the background, CPM (the given value when known)."""
    ess: float
    """Effective sample size of the weights, in [1, N]."""
    mass_within_1m: float
    """Posterior probability that the source lies within 1 m of ``mean_xy``: a concentration in [0, 1]."""
    n_updates: int
    """Readings absorbed so far."""

    def region_contains(self, xy: Sequence[float], level: float = CHI2_2DOF_95) -> bool:
        """Whether ``xy`` (m) lies in the 95% credible ellipse (Gaussian approximation of the posterior)."""
        d = np.asarray(xy, dtype=float) - np.asarray(self.mean_xy)
        cov = np.asarray(self.cov_xy) + np.eye(2) * 1e-12
        return bool(d @ np.linalg.solve(cov, d) <= level)

    def region_axes(self, level: float = CHI2_2DOF_95) -> tuple[float, float, float]:
        """(semi-major m, semi-minor m, angle rad of the major axis) of the 95% credible ellipse."""
        vals, vecs = np.linalg.eigh(np.asarray(self.cov_xy))
        vals = np.clip(vals, 0.0, None)
        return (
            float(math.sqrt(level * vals[1])),
            float(math.sqrt(level * vals[0])),
            float(math.atan2(vecs[1, 1], vecs[0, 1])),
        )

    def error_m(self, source_xy: Sequence[float]) -> float:
        """Distance from the posterior mean to a true source position, m."""
        return float(math.hypot(self.mean_xy[0] - source_xy[0], self.mean_xy[1] - source_xy[1]))


# ---------------------------------------------------------------------------------------------- filter
class ParticleFilter:
    """Sequential Bayesian estimate of one point source from Poisson readings (see the module docstring).

    Particles carry the position (and the log-background when it is unknown); the intensity is integrated
    out on a log grid per particle (Rao-Blackwellised): each particle keeps its own posterior over
    ``intensity_bins`` intensities, and its weight is the marginal likelihood. Without that, the
    distance-intensity ridge (a far strong source reads like a near weak one) left 2000 particles too few
    to cover the posterior: 20 of 30 seeded surveys had a 95% region that missed the source, against 29-30
    with the grid (docs/estimation.md).

    Args:
        site: the known map.
        config: filter settings.
        rng: the generator of the prior draws and of the resampling (seed it for reproducible estimates).
    """

    def __init__(
        self, site: SiteMap, config: EstimatorConfig | None = None, rng: np.random.Generator | None = None
    ):
        self.site = site
        self.config = config or EstimatorConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        cfg, n = self.config, self.config.n_particles
        w, h = site.arena_m
        lo_i, hi_i = np.log(cfg.intensity_prior_cpm)
        self.log_intensity_grid = (
            np.linspace(lo_i, hi_i, cfg.intensity_bins) if hi_i > lo_i else np.array([lo_i])
        )
        self._intensity_grid = np.exp(self.log_intensity_grid)
        self._intensity_grid_f32 = self._intensity_grid.astype(np.float32)
        self._bounds = np.array([[0.0, w], [0.0, h], list(np.log(cfg.background_prior_cpm))])
        self.particles = np.empty((n, 3))
        """(N, 3): x m, y m, ln(background CPM)."""
        self.particles[:, 0] = self.rng.uniform(0.0, w, n)
        self.particles[:, 1] = self.rng.uniform(0.0, h, n)
        if site.background_cpm is None:
            self.particles[:, 2] = self.rng.uniform(*self._bounds[2], n)
            self._free = np.array([0, 1, 2])
        else:
            self.particles[:, 2] = math.log(max(site.background_cpm, 1e-300))
            self._free = np.array([0, 1])
        k = len(self.log_intensity_grid)
        self.log_p_intensity = np.full((n, k), -math.log(k), dtype=np.float32)
        """(N, K): each particle's log posterior over the intensity grid (a log-uniform prior)."""
        self.log_w = np.full(n, -math.log(n))
        self.n_updates = 0
        self.n_resamples = 0
        self.log_evidence = 0.0
        """ln p(readings so far | one source), less each reading's ln(counts!): the running sum of the
        log mean predicted likelihood (against ``log_evidence_none``, the evidence for another source)."""
        self.log_evidence_none = 0.0
        """The same under no source (known background only; 0 when the background is unknown)."""
        self._attenuating = site.boxes.shape[0] > 0
        self._excluded = np.zeros((0, 2))
        self._exclusion_m = 0.0

    def exclude(self, xy: Sequence[float] | np.ndarray, radius_m: float) -> bool:
        """Rule out a source within ``radius_m`` of each of the points ``xy`` ((2,) or (M, 2), m): where a
        source was found, or where the robot went and found none. Later moves keep out of these discs (one
        radius for all of them, the latest). False, with nothing changed, when no hypothesis would be left."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        inside = self._inside(pts, float(radius_m))
        if np.all(inside | ~np.isfinite(self.log_w)):
            return False
        self.log_w = np.where(inside, -np.inf, self.log_w)
        kept = _logsumexp(
            self.log_w
        )  # ln P(no source in the discs | one source), the evidence of "none there"
        self.log_evidence += kept
        self.log_w -= kept
        self._excluded = np.concatenate([self._excluded, pts])
        self._exclusion_m = float(radius_m)
        return True

    def p_source(self, prior: float = 0.5) -> float | None:
        """P(a source, beyond the known rates | the readings and exclusions so far), from the evidence of one
        source against none under a prior ``prior``; None when the background is unknown."""
        if self.site.background_cpm is None:
            return None
        log_odds = self.log_evidence - self.log_evidence_none + math.log(prior / (1.0 - prior))
        return 1.0 / (1.0 + math.exp(min(-log_odds, 700.0)))

    def _inside(self, pts: np.ndarray, radius_m: float, xy: np.ndarray | None = None) -> np.ndarray:
        """(N,) whether each particle (or each row of ``xy``) lies within ``radius_m`` of one of ``pts``."""
        xy = self.particles[:, :2] if xy is None else xy
        inside = np.zeros(len(xy), dtype=bool)
        for start in range(0, len(pts), 256):  # (N, 256) blocks
            p = pts[start : start + 256]
            d2 = (xy[:, None, 0] - p[None, :, 0]) ** 2 + (xy[:, None, 1] - p[None, :, 1]) ** 2
            inside |= (d2 <= radius_m**2).any(axis=1)
        return inside

    # -- model ---------------------------------------------------------------------------------------
    def geometry(self, detector_xy: Sequence[float], source_xy: np.ndarray | None = None) -> np.ndarray:
        """(N,) rate per unit intensity at ``detector_xy`` (m) from each hypothesis' position (of
        ``source_xy``, (M, 2), when given): ``(r0 / max(r, r_min))**2 * exp(-sum mu l)``."""
        cfg = self.config
        src = (
            self.particles[:, :2] if source_xy is None else np.asarray(source_xy, dtype=float).reshape(-1, 2)
        )
        det = np.asarray(detector_xy, dtype=float).reshape(2)
        r2 = np.maximum((src[:, 0] - det[0]) ** 2 + (src[:, 1] - det[1]) ** 2, cfg.r_min_m**2)
        g = cfg.r0_m**2 / r2
        if self._attenuating:
            chords = slab_chords(self.site.boxes, src, det)
            depth = np.where(chords > 0.0, chords * self.site.mu_per_m, 0.0).sum(axis=1)
            g = g * np.exp(-depth)
        return g

    def sample(self, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``m`` hypotheses drawn from the posterior: positions (m, 2) m, intensities (m,) CPM and
        backgrounds (m,) CPM (systematic draw of particles, then one intensity bin each)."""
        idx = systematic_indices(self.weights(), m, rng)
        p_i = np.exp(self.log_p_intensity[idx])
        cum = np.cumsum(p_i, axis=1)
        bins = np.minimum((cum < rng.uniform(size=(m, 1)) * cum[:, -1:]).sum(axis=1), p_i.shape[1] - 1)
        return self.particles[idx, :2], self._intensity_grid[bins], np.exp(self.particles[idx, 2])

    # -- update --------------------------------------------------------------------------------------
    def update(
        self, detector_xy: Sequence[float], counts: int, dwell_s: float | None = None, offset_cpm: float = 0.0
    ) -> None:
        """Absorb one reading: ``counts`` (an integer >= 0) over ``dwell_s`` (default the site's) at
        ``detector_xy`` (m). ``offset_cpm`` is a known rate there on top of the background (sources already
        found, CPM)."""
        det = np.asarray(detector_xy, dtype=float).reshape(-1)
        if det.shape != (2,) or not np.all(np.isfinite(det)):
            raise ValueError(f"detector_xy must be 2 finite numbers (m), got {detector_xy!r}")
        c = float(counts)
        if not (math.isfinite(c) and c >= 0 and c == int(c)):
            raise ValueError(f"counts must be a finite integer >= 0, got {counts!r}")
        if dwell_s is not None and not (math.isfinite(float(dwell_s)) and float(dwell_s) > 0):
            raise ValueError(f"dwell_s must be finite and > 0 s, got {dwell_s!r}")
        dwell = self.site.dwell_s if dwell_s is None else float(dwell_s)
        # The (N, K) block in float32: twice as fast, and each row is renormalised every step.
        g = self.geometry(det).astype(np.float32)
        background = (np.exp(self.particles[:, 2:3]) + offset_cpm).astype(np.float32)
        lam = (self._intensity_grid_f32[None, :] * g[:, None] + background) * np.float32(dwell / 60.0)
        lam = np.maximum(lam, np.float32(1e-12))
        joint = self.log_p_intensity + (np.float32(c) * np.log(lam) - lam)  # lgamma(c + 1) is common: dropped
        top = joint.max(axis=1, keepdims=True)
        marginal = top[:, 0] + np.log(np.exp(joint - top).sum(axis=1))
        self.log_p_intensity = joint - marginal[:, None]
        self.log_w = self.log_w + marginal.astype(np.float64)
        step_evidence = _logsumexp(self.log_w)  # log_w summed to 1 before: the predicted likelihood
        self.log_evidence += step_evidence
        self.log_w -= step_evidence
        if self.site.background_cpm is not None:
            lam0 = max((self.site.background_cpm + offset_cpm) * dwell / 60.0, 1e-12)
            self.log_evidence_none += c * math.log(lam0) - lam0
        self.n_updates += 1
        if self.ess() < self.config.resample_ess * self.config.n_particles:
            self._resample()

    def ess(self) -> float:
        """Effective sample size 1 / sum(w^2)."""
        w = np.exp(self.log_w)
        return float(1.0 / np.sum(w * w))

    def _resample(self) -> None:
        cfg, n = self.config, self.config.n_particles
        w = self.weights()
        free = self._free
        x = self.particles[:, free]
        mean = w @ x
        cov = ((x - mean) * w[:, None]).T @ (x - mean)
        idx = systematic_indices(w, n, self.rng)
        self.particles = self.particles[idx]
        self.log_p_intensity = self.log_p_intensity[idx]
        # Regularisation (Musso et al. 2001): Gaussian kernel, optimal bandwidth for dimension d.
        d = len(free)
        bandwidth = (4.0 / (n * (d + 2))) ** (1.0 / (d + 4))
        floor = np.array([cfg.jitter_floor_m, cfg.jitter_floor_m, cfg.jitter_floor_log])[free]
        kernel = bandwidth**2 * cov + np.diag(floor**2)
        chol = np.linalg.cholesky(kernel + np.eye(d) * 1e-12)
        moved = self.particles[:, free] + self.rng.standard_normal((n, d)) @ chol.T
        moved = np.clip(moved, self._bounds[free, 0], self._bounds[free, 1])
        if len(self._excluded):  # a move into an excluded disc is not made
            inside = self._inside(self._excluded, self._exclusion_m, moved[:, :2])
            moved[inside] = self.particles[inside][:, free]
        self.particles[:, free] = moved
        self.log_w = np.full(n, -math.log(n))
        self.n_resamples += 1

    # -- summary -------------------------------------------------------------------------------------
    def weights(self) -> np.ndarray:
        """(N,) normalised weights."""
        w = np.exp(self.log_w)
        return w / w.sum()

    def estimate(self) -> SourceEstimate:
        """The posterior summary (see ``SourceEstimate``)."""
        w = self.weights()
        p = self.particles
        mean = w @ p
        dxy = p[:, :2] - mean[:2]
        cov = (dxy * w[:, None]).T @ dxy
        p_bins = w @ np.exp(self.log_p_intensity.astype(np.float64))  # the intensity marginal: a mixture
        p_bins /= p_bins.sum()
        mean_log_i = float(p_bins @ self.log_intensity_grid)
        var_i = float(p_bins @ (self.log_intensity_grid - mean_log_i) ** 2)
        within = float(w[(dxy[:, 0] ** 2 + dxy[:, 1] ** 2) <= 1.0].sum())
        return SourceEstimate(
            mean_xy=(float(mean[0]), float(mean[1])),
            cov_xy=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
            intensity_cpm=float(math.exp(mean_log_i)),
            intensity_log_std=float(math.sqrt(max(var_i, 0.0))),
            background_cpm=float(math.exp(mean[2])),
            ess=float(1.0 / np.sum(w * w)),
            mass_within_1m=within,
            n_updates=self.n_updates,
        )


def systematic_indices(w: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """``m`` indices drawn by systematic resampling: one uniform offset, m evenly spaced pointers."""
    return np.minimum(np.searchsorted(np.cumsum(w), (rng.uniform() + np.arange(m)) / m), len(w) - 1)


def _logsumexp(v: np.ndarray) -> float:
    m = float(np.max(v))
    if not math.isfinite(m):
        raise FloatingPointError("every hypothesis has zero likelihood (weights are all -inf)")
    return m + math.log(float(np.sum(np.exp(v - m))))
