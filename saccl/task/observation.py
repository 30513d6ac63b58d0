"""What the agent sees: ``ObservationConfig`` and ``Observer``, which builds the vector from measurements.

The env (``saccl.task.env``) feeds an ``Observer`` with MuJoCo's pose, ranges and readings; the deployed
searcher (``saccl.deploy``) feeds one with a robot's. Both therefore give the policy the same numbers for
the same measurements. The layout is the table in ``RadSearchEnv``'s docstring. This module imports numpy,
the config helpers and the estimation package only: no MuJoCo, gym or torch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np

from saccl.config import ConfigError, Finite, Ge, Gt, check_fields
from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap, SourceEstimate
from saccl.estimation.planning import PATH_CLEARANCE_M, first_leg
from saccl.estimation.sequential import NextSource
from saccl.task.scenario import MAX_SOURCES

__all__ = [
    "BELIEF_SIZE",
    "METRIC_SCALE_M",
    "SECTOR_RADIUS_M",
    "ObservationConfig",
    "Observer",
    "metric_distance",
]

BELIEF_SIZE = 10  # entries of the belief block (ObservationConfig.belief)
SECTOR_RADIUS_M = 6.0
"""How far around the robot the sectors of ``ObservationConfig.sectors`` reach, m: about twice the distance
within which one 1 s reading of a 6,000 CPM source stands out of a bright background."""
_SECTOR_RADII, _SECTOR_ANGLES = 12, 6  # the polar grid that measures each sector's area inside the arena
_NEAR_FIELD_M = 3.0  # scale of the belief block's near-field distance, m
METRIC_SCALE_M = 100.0
"""The metric frame's distance scale: a distance d enters as log(1 + d / 1 m) / log(1 + 100), so 1 m reads
0.15, 10 m 0.52, 50 m 0.85 and 100 m 1.0 in every site (``ObservationConfig.frame``)."""


@dataclass(frozen=True)
class ObservationConfig:
    """What the agent sees. See the table in ``RadSearchEnv``'s docstring."""

    history_steps: Annotated[int, Ge(0)] = 3
    """Past readings and actions to include: 3 is the paper's selective history, 0 switches it off, and
    up to ``max_steps`` exposes the full history (zero-padded)."""
    n_ranges: Annotated[int, Ge(0)] = 8
    """Range rays, evenly spaced around the robot starting straight ahead, counter-clockwise."""
    range_max_m: Annotated[float, Ge(1.2), Finite] = 3.0
    """Range cap, m (at least R_o's 1.2 m)."""
    reading_scale_cpm: Annotated[float, Gt(1), Finite] = 1.0e6
    """Readings enter as log10(1 + cpm) / log10(1 + reading_scale_cpm)."""
    belief: bool = False
    """Append the source estimate of a particle filter over all readings so far (``saccl.estimation.filter``,
    not in the paper): 10 values, see the table in ``RadSearchEnv``. The filter knows the arena, the dwell,
    the background and the *known* obstacles, never the source or the unknown obstacles."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """The filter behind ``belief`` (unused when it is off)."""
    frame: Literal["arena", "metric"] = "arena"
    """How geometry is scaled. ``arena`` (the paper's, and every policy trained before 2026-12-20): the
    position as fractions of the arena, the belief's distances over max(W, H). ``metric``: no absolute
    position, every distance in metres on one fixed log scale (``METRIC_SCALE_M``), so that the same
    situation around the robot reads the same in a 6 m and a 40 m site (docs/env.md, "Frames")."""

    sectors: Annotated[int, Ge(0)] = 0
    """With ``belief``: where the posterior's mass lies around the robot, in this many equal sectors of the
    arena frame (the first centred on +x, then counter-clockwise) out to ``SECTOR_RADIUS_M``. Each reads
    p / (p + q), p the posterior mass in the sector and q the mass a uniform posterior would put there
    (its area inside the arena over the arena's): 0 where the readings have ruled the area out, 0.5 where
    nothing is known yet, towards 1 where the source is likely, 0 for a sector wholly outside the arena.
    So the policy sees which directions are still unexplored. 0: off, as in every earlier policy."""
    leg: Literal["bare", "distance"] = "bare"
    """With ``belief``: how the first leg treats a known box the robot is already within ``PATH_CLEARANCE_M``
    of (``saccl.estimation.planning.first_leg``'s ``near``). ``bare`` (every policy trained before
    2026-12-25): the box without clearance, so the leg may graze a corner the robot's body cannot pass;
    ``distance``: the box grown by the distance the robot has."""
    found: bool = False
    """Several sources (docs/multisource.md): append the number found so far, n / ``MAX_SOURCES``; with
    ``belief`` also P(another source | readings), and the belief is then of the next source, the found ones
    taken out (``saccl.estimation.sequential.NextSource``). Off in every earlier policy."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.sectors and not self.belief:
            raise ConfigError(f"needs belief: true, got {self.sectors} with the belief off", "sectors")
        if self.leg != "bare" and not self.belief:
            raise ConfigError(f"needs belief: true, got {self.leg!r} with the belief off", "leg")

    def size(self) -> int:
        """Length of the observation vector: 5 + n_ranges + 3 * history_steps + 10 * belief + sectors +
        the found block (1, 2 with the belief), less the 2 position entries in the ``metric`` frame."""
        position = 2 if self.frame == "arena" else 0
        belief = BELIEF_SIZE * int(self.belief) + self.sectors
        return 3 + position + self.n_ranges + 3 * self.history_steps + belief + self.found_size()

    def found_size(self) -> int:
        """Entries of the found block: the count, and with the belief P(another source)."""
        return (1 + int(self.belief)) if self.found else 0

    def layout(self) -> dict[str, slice]:
        """Where the parts of the observation vector lie: ``reading``, ``heading`` (cos, sin), ``position``
        (x, y; ``arena`` frame only), ``ranges``, ``history_readings``, ``history_actions`` (newest first,
        (x, y) each) from the front, then ``belief``, ``sectors`` and ``found`` at the end (empty slices for
        parts that are off)."""
        lengths = {
            "reading": 1,
            "heading": 2,
            "position": 2 if self.frame == "arena" else 0,
            "ranges": self.n_ranges,
            "history_readings": self.history_steps,
            "history_actions": 2 * self.history_steps,
        }
        out, start = {}, 0
        for name, n in lengths.items():
            out[name] = slice(start, start + n)
            start += n
        end = self.size() - self.found_size()
        out["found"] = slice(end, self.size())
        out["sectors"] = slice(end - self.sectors, end)
        out["belief"] = slice(end - self.sectors - BELIEF_SIZE * int(self.belief), end - self.sectors)
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of every entry (float64), the env's ``observation_space``."""
        k, r = self.history_steps, self.n_ranges
        spread_hi = 1.0 if self.frame == "arena" else 1.5
        b_low, b_high = (
            ([-1.0] * 4 + [0.0] * 6, [1.0] * 4 + [1.5, 1, spread_hi, spread_hi, 1, 1])
            if self.belief
            else ([], [])
        )
        pose = 4 if self.frame == "arena" else 2  # heading (cos, sin), then x, y in the arena frame
        n = self.sectors + self.found_size()
        low = np.concatenate(
            [[0.0], -np.ones(pose), np.zeros(r), np.zeros(k), -np.ones(2 * k), b_low, np.zeros(n)]
        )
        high = np.concatenate(
            [[1.5], np.ones(pose), np.ones(r), np.full(k, 1.5), np.ones(2 * k), b_high, np.ones(n)]
        )
        return low, high

    def range_angles_rad(self) -> np.ndarray:
        """The range rays' angles from the heading, rad: 2 pi k / n_ranges, counter-clockwise."""
        return 2.0 * np.pi * np.arange(self.n_ranges) / max(self.n_ranges, 1)


def metric_distance(d_m: float) -> float:
    """A distance (m) on the metric frame's log scale: log(1 + d / 1 m) / log(1 + ``METRIC_SCALE_M``)."""
    return math.log1p(max(d_m, 0.0)) / math.log1p(METRIC_SCALE_M)


class Observer:
    """The observation vector of one episode, from what the robot measures.

    Per control period: ``absorb`` the new reading's counts (the belief's filter), ``observe`` to get the
    vector the policy acts on, then ``advance`` with the reading acted on and the direction taken (the
    history). ``reset`` starts an episode in a site.
    """

    def __init__(self, config: ObservationConfig) -> None:
        self.config = config
        self.low, self.high = config.bounds()
        self.range_angles_rad = config.range_angles_rad()
        self._log_scale = 1.0 / math.log10(1.0 + config.reading_scale_cpm)
        self._log_intensity_prior = tuple(math.log(v) for v in config.estimator.intensity_prior_cpm)
        k = config.history_steps
        self._history_readings = np.zeros(k)
        self._history_actions = np.zeros((k, 2))
        self.estimator: ParticleFilter | None = None
        """The belief's particle filter in this episode (``belief`` only; with ``found``, over the next source)."""
        self.search: NextSource | None = None
        """With ``belief`` and ``found``: the found sources and the filter over the next one."""
        self.estimate: SourceEstimate | None = None
        """Its estimate after the last ``absorb``."""
        self._sector_grid = _sector_grid(config.sectors)

    def reset(self, site: SiteMap | None = None, rng: np.random.Generator | None = None) -> None:
        """A new episode: empty history, and with ``belief`` a fresh filter over ``site`` drawing from ``rng``."""
        self._history_readings.fill(0.0)
        self._history_actions.fill(0.0)
        self.estimate = None
        self.estimator = None
        self.search = None
        if self.config.belief:
            if site is None:
                raise ValueError("an observation with the belief needs the site map")
            if self.config.found:
                self.search = NextSource(site, self.config.estimator, rng)
                self.estimator = self.search.filter
            else:
                self.estimator = ParticleFilter(site, self.config.estimator, rng)

    def absorb(self, detector_xy: Sequence[float], counts: int, dwell_s: float, found: int = 0) -> None:
        """One reading of ``counts`` over ``dwell_s`` at ``detector_xy`` (m) into the belief (a no-op without),
        with ``found`` sources found so far (read with ``found`` only)."""
        if self.search is not None:
            self.search.absorb(detector_xy, counts * 60.0 / dwell_s, found)
            self.estimator = self.search.filter
            self.estimate = self.estimator.estimate()
        elif self.estimator is not None:
            self.estimator.update(detector_xy, counts, dwell_s)
            self.estimate = self.estimator.estimate()

    def scaled_reading(self, cpm: float) -> float:
        return min(1.5, math.log10(1.0 + cpm) * self._log_scale)

    def observe(
        self,
        reading_cpm: float,
        pose: tuple[float, float, float],
        ranges_m: np.ndarray | None,
        arena_m: tuple[float, float],
        found: int = 0,
    ) -> np.ndarray:
        """The vector (float32): the reading (CPM), the pose (x m, y m, yaw rad) in the arena frame, the
        ``n_ranges`` range readings (m, capped at ``range_max_m``, ahead first, counter-clockwise), the
        arena's (W, H) in m and the number of sources found so far (the ``found`` entry)."""
        x, y, yaw = pose
        cfg = self.config
        width, height = arena_m
        head = [self.scaled_reading(reading_cpm), math.cos(yaw), math.sin(yaw)]
        if cfg.frame == "arena":
            head += [2 * x / width - 1, 2 * y / height - 1]
        parts = [head]
        if cfg.n_ranges:
            parts.append(np.asarray(ranges_m, dtype=np.float64) / cfg.range_max_m)
        if cfg.history_steps:
            parts.append(self._history_readings)
            parts.append(self._history_actions.reshape(-1))
        if cfg.belief:
            parts.append(self._belief(x, y, max(width, height) if cfg.frame == "arena" else None))
        if cfg.sectors:
            parts.append(self._sectors(x, y))
        if cfg.found:
            parts.append([found / MAX_SOURCES])
            if self.search is not None:
                p = self.search.p_source()
                parts.append([0.5 if p is None else p])
        obs = np.concatenate(parts)
        # Clip only guards the declared bounds (e.g. a robot pushed onto a wall edge); values are already scaled.
        return np.clip(obs, self.low, self.high).astype(np.float32)

    def advance(self, reading_cpm: float, direction: np.ndarray) -> None:
        """Shift the history: the reading the last action was chosen on (CPM) and its unit direction."""
        if self._history_readings.size:
            self._history_readings[1:] = self._history_readings[:-1]
            self._history_readings[0] = self.scaled_reading(reading_cpm)
            self._history_actions[1:] = self._history_actions[:-1]
            self._history_actions[0] = direction

    def _belief(self, x: float, y: float, side_m: float | None) -> list[float]:
        """The belief block; distances over ``side_m`` (the arena frame) or on the metric log scale (None)."""
        est = self.estimate
        dx, dy = est.mean_xy[0] - x, est.mean_xy[1] - y
        d = math.hypot(dx, dy)
        ux, uy = (dx / d, dy / d) if d > 1e-6 else (0.0, 0.0)
        site = self.estimator.site
        leg, _ = first_leg(
            (x, y), est.mean_xy, site.boxes, PATH_CLEARANCE_M, site.arena_m, near=self.config.leg
        )
        lo, hi = self._log_intensity_prior
        log_i = (math.log(est.intensity_cpm) - lo) / (hi - lo) if hi > lo else 0.5
        sx, sy = (math.sqrt(max(float(v), 0.0)) for v in np.diag(est.cov_xy))
        scale = (lambda m: m / side_m) if side_m is not None else metric_distance
        return [
            ux,
            uy,
            float(leg[0]),
            float(leg[1]),
            scale(d),
            min(d, _NEAR_FIELD_M) / _NEAR_FIELD_M,
            scale(sx),
            scale(sy),
            log_i,
            est.mass_within_1m,
        ]

    def _sectors(self, x: float, y: float) -> np.ndarray:
        """The sector block (``ObservationConfig.sectors``) around the robot at (x, y), m."""
        n = self.config.sectors
        est = self.estimator
        w, h = est.site.arena_m
        # q: each sector's share of the arena, from a polar grid of area elements around the robot.
        offsets, areas, grid_sector = self._sector_grid
        gx, gy = x + offsets[:, 0], y + offsets[:, 1]
        inside = (gx > 0.0) & (gx < w) & (gy > 0.0) & (gy < h)
        q = np.bincount(grid_sector[inside], areas[inside], n) / (w * h)
        # p: the posterior's mass there.
        dx, dy = est.particles[:, 0] - x, est.particles[:, 1] - y
        near = np.hypot(dx, dy) < SECTOR_RADIUS_M
        angle = np.arctan2(dy[near], dx[near])
        sector = np.floor((angle + np.pi / n) * (n / (2.0 * np.pi))).astype(np.int64) % n
        p = np.bincount(sector, est.weights()[near], n)
        total = p + q
        return np.divide(p, total, out=np.zeros(n), where=total > 0.0)


def _sector_grid(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets (m), areas (m^2) and sectors of a polar grid of area elements covering the sectors' disc."""
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64)
    dr = SECTOR_RADIUS_M / _SECTOR_RADII
    r = (np.arange(_SECTOR_RADII) + 0.5) * dr
    da = 2.0 * np.pi / (n * _SECTOR_ANGLES)
    a = -np.pi / n + (np.arange(n * _SECTOR_ANGLES) + 0.5) * da
    rr, aa = np.meshgrid(r, a, indexing="ij")
    offsets = np.stack([rr * np.cos(aa), rr * np.sin(aa)], axis=-1).reshape(-1, 2)
    sector = np.broadcast_to(np.arange(n * _SECTOR_ANGLES) // _SECTOR_ANGLES, rr.shape).reshape(-1)
    return offsets, (rr * dr * da).reshape(-1), sector.astype(np.int64)
