"""Baselines without learning, behind the same ``Policy`` interface as a trained agent.

Both read only the env's observation (``RadSearchEnv``'s table: the current reading, heading, position,
range readings; history entries are ignored) and keep their own memory of it. No probe measurements,
no access to the case, the source or the obstacle list.

* ``random``: a uniformly random unit direction every step (seeded by ``reset(seed)``).
* ``pf_greedy`` and ``pf_infotaxis``: a particle filter over the source (``saccl.estimation.filter``) absorbs
  every reading; ``pf_greedy`` drives toward the posterior mean (along the shortest path around the known
  obstacles), ``pf_infotaxis`` to the neighbouring
  position (one control period away along a free range ray) with the most expected information, plus the
  chance of finding the source there (Vergassola et al. 2007), and toward the mean once the posterior is
  concentrated. Both avoid obstacles like ``gradient``. They also need the site map (arena, dwell,
  background, *known* obstacles), which ``saccl.evaluation.protocol`` passes through ``set_site`` before each
  episode: the map a responder has, never the source or the unknown obstacles.
* ``gradient``: a sweep-and-climb heuristic. It drives a lawn-mower sweep of the arena (lanes along x,
  ``lane_spacing_m`` apart, from the start side) until the recent readings rise clearly above background,
  then climbs the gradient of log(rate), estimated by least squares from the last few (position, reading)
  pairs, with a small alternating zig-zag so that the pairs span both axes. It falls back to the sweep when
  the signal is lost. Obstacles are avoided with the range readings: when the wanted direction is blocked
  it takes the nearest free ray direction, keeping to one side (a simple wall follower).

  **Several sources** (an observation with ``found``, docs/multisource.md): at each find it fits the found
  source's position and intensity to the readings around it (``fit_found_source``), takes that source's
  field for part of the background from then on (its readings minus the field, the field's 25% model
  error in the noise of the thresholds), and resumes the sweep. With a declaration (``EnvConfig.declare``)
  it declares the search complete when the sweep has covered the arena once.

Units: metres, radians, CPM.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Annotated, Literal

import numpy as np

from saccl.config import ConfigError, Ge, Gt, Le, check_fields
from saccl.estimation.background import background_cpm, reading_sigma_cpm
from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap
from saccl.estimation.planning import PATH_CLEARANCE_M, first_leg
from saccl.estimation.sequential import FOUND_MODEL_ERROR, FoundSources, NextSource
from saccl.sim.drive import wrap_angle
from saccl.task.env import EnvConfig, ObservationConfig, SpeedConfig
from saccl.task.scenario import MAX_SOURCES

__all__ = [
    "BASELINES",
    "SEVERAL_SOURCES_ENV",
    "GradientConfig",
    "GradientPolicy",
    "PFGreedyPolicy",
    "PFInfotaxisPolicy",
    "ObservationDecoder",
    "RandomPolicy",
    "make_baseline",
]

# The gradient baseline's background estimate: this quantile of the sweep's readings, corrected for Poisson
# noise (saccl.estimation.background), readings taken while climbing left out (they hold the source).
_BACKGROUND_QUANTILE = 0.25
# Climb when the mean of the last detect_window readings reaches B + this many standard deviations of that
# mean at the background rate B; back to the sweep below B + _LOSE_SIGMA of the lose_window's.
_DETECT_SIGMA = 3.0
_LOSE_SIGMA = 1.0
_COMPLETE_P = 0.01  # the pf_* declare the search complete when another source is this unlikely


# ---------------------------------------------------------------------------------------------- observation
@dataclass(frozen=True)
class Decoded:
    """One observation in physical units."""

    reading_cpm: float
    x_m: float
    y_m: float
    yaw_rad: float
    ranges_m: np.ndarray
    """Range readings, m, ray k at world angle ``yaw + 2 pi k / n``."""
    found: int = 0
    """Sources found so far (the ``found`` entry; 0 without it)."""


class ObservationDecoder:
    """Undo the env's observation scaling (see the table in ``RadSearchEnv``)."""

    def __init__(self, obs_config: ObservationConfig | None = None, arena_m: Sequence[float] = (20.0, 20.0)):
        self.cfg = obs_config or ObservationConfig()
        if self.cfg.frame != "arena":
            raise ValueError(
                f"the baselines read the robot's position, which the {self.cfg.frame!r} frame leaves out; "
                "run them with observation.frame='arena'"
            )
        self.arena_m = (float(arena_m[0]), float(arena_m[1]))
        self._log_scale = math.log10(1.0 + self.cfg.reading_scale_cpm)
        n = self.cfg.n_ranges
        self.ray_offsets_rad = 2.0 * np.pi * np.arange(n) / max(n, 1)
        self.obs_dim = self.cfg.size()
        self._layout = self.cfg.layout()

    def __call__(self, obs: np.ndarray) -> Decoded:
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.shape[0] != self.obs_dim:
            raise ValueError(
                f"observation has {o.shape[0]} entries, the decoder expects {self.obs_dim} "
                f"(n_ranges={self.cfg.n_ranges}, history_steps={self.cfg.history_steps}); pass the env config"
            )
        w, h = self.arena_m
        at = self._layout
        cos_yaw, sin_yaw = o[at["heading"]]
        x, y = o[at["position"]]
        return Decoded(
            reading_cpm=max(0.0, 10.0 ** (o[at["reading"]][0] * self._log_scale) - 1.0),
            x_m=(x + 1.0) * w / 2.0,
            y_m=(y + 1.0) * h / 2.0,
            yaw_rad=math.atan2(sin_yaw, cos_yaw),
            ranges_m=o[at["ranges"]] * self.cfg.range_max_m,
            found=int(round(float(o[at["found"]][0]) * MAX_SOURCES)) if self.cfg.found else 0,
        )


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


# ---------------------------------------------------------------------------------------------- random
class RandomPolicy:
    """A uniformly random direction each step; ``reset(seed)`` seeds it (None: seed 0)."""

    name = "random"

    def __init__(self, seed: int = 0, declare: bool = False) -> None:
        self._base_seed = int(seed)
        self._rng = np.random.default_rng(self._base_seed)
        self.declare = bool(declare)
        """Act with the third component of ``EnvConfig.declare`` (never declaring)."""

    def reset(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(self._base_seed if seed is None else [int(seed), 0x5A])

    def act(self, obs: np.ndarray) -> np.ndarray:
        direction = _unit(float(self._rng.uniform(-math.pi, math.pi)))
        return np.append(direction, -1.0) if self.declare else direction


# ---------------------------------------------------------------------------------------------- gradient
@dataclass(frozen=True)
class GradientConfig:
    """Tunables of ``GradientPolicy``."""

    detect_cpm: float = 180.0
    """Start climbing when the mean of the last ``detect_window`` readings reaches this, CPM
    (the paper's source at about 5.6 m; a 20 CPM background almost never does)."""
    detect_window: int = 4
    """Readings averaged for detection, steps."""
    lose_cpm: float = 60.0
    """Return to the sweep when the mean of the last ``lose_window`` readings falls below this, CPM."""
    lose_window: int = 6
    """Readings averaged for losing the signal, steps."""
    fit_window: int = 8
    """(position, reading) pairs in the gradient fit, steps."""
    fit_radius_m: float | None = 2.5
    """Only pairs within this distance of the current position enter the fit, m (None: all)."""
    smoothing_cpm: float = 60.0
    """Added to readings before the log (one count per 1 s dwell), CPM; tames Poisson zeros."""
    ridge: float = 0.05
    """Ridge weight of the least-squares gradient fit (per m^2 of position spread)."""
    zigzag_rad: float = 0.5
    """Alternating offset of the climbing direction, rad (keeps the fit two-dimensional)."""
    lane_spacing_m: float = 4.5
    """Distance between sweep lanes, m."""
    wall_margin_m: float = 1.5
    """Sweep lanes and turns keep this far from the walls, m."""
    waypoint_tolerance_m: float = 0.8
    """A sweep waypoint counts as reached within this distance, m."""
    waypoint_patience: int = 40
    """Steps allowed per waypoint before it is skipped (blocked), steps."""
    half_width_m: float = 0.4
    """Half width of the corridor that must be free of range hits, m (the robot is about 0.5 m wide)."""
    lookahead_m: float = 0.9
    """Length of that corridor, m (about one step)."""
    repulse_m: float = 0.8
    """Rays closer than this push the direction away, m."""
    repulse_gain: float = 0.6
    """Strength of that push (1 = as strong as the goal at contact)."""
    stuck_window: int = 8
    """Steps over which less than ``stuck_distance_m`` of progress counts as stuck."""
    stuck_distance_m: float = 1.0
    """See ``stuck_window``, m; when stuck the wall-following side flips and a sweep waypoint is skipped."""
    adapt_to_background: bool = True
    """Set the thresholds from the background (below); False = ``detect_cpm`` and ``lose_cpm`` alone (the
    paper's 20 CPM sites)."""
    background: Literal["site", "estimate"] = "site"
    """Where the background comes from: ``site`` = the site map's surveyed value when the evaluation gives
    one (``set_site``, as for the ``pf_*`` baselines), else the estimate; ``estimate`` = always the on-line
    estimate from the policy's own readings (the ``gradient_online`` baseline)."""
    dispersion_window: Annotated[int, Ge(0)] = 6
    """Also climb when the last this many readings vary far more than Poisson noise at their mean allows
    (a chi-square test at ``dispersion_p``): a field with a gradient, e.g. a start near a source, where
    the readings themselves lift the background estimate. 0 = off (and off with ``adapt_to_background``
    False)."""
    dispersion_p: Annotated[float, Gt(0.5), Le(0.999999)] = 0.999
    """Confidence of that test (a flat field triggers it with probability 1 - p per step)."""
    dwell_s: Annotated[float, Gt(0)] = 1.0
    """Dwell of one reading, s (the Poisson noise of the thresholds); the shipped sets' 1 s."""

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("detect_window", "lose_window", "fit_window", "waypoint_patience", "stuck_window"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be >= 1, got {getattr(self, name)}", name)
        for name in (
            "detect_cpm",
            "lose_cpm",
            "smoothing_cpm",
            "lane_spacing_m",
            "waypoint_tolerance_m",
            "half_width_m",
            "lookahead_m",
            "repulse_m",
        ):
            if not getattr(self, name) > 0:
                raise ConfigError(f"must be > 0, got {getattr(self, name)}", name)
        if self.fit_window < 3:
            raise ConfigError("needs at least 3 pairs for a plane fit", "fit_window")


@dataclass
class _GradientState:
    xs: list[float] = field(default_factory=list)
    ys: list[float] = field(default_factory=list)
    cpm: list[float] = field(default_factory=list)
    climbing: bool = False
    climb_start: int = 0
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    waypoint_steps: int = 0
    heading: float | None = None
    side: int = 0
    step: int = 0
    unstuck_at: int = 0
    sweep_steps: list[int] = field(default_factory=list)
    """Indices of the readings taken while sweeping (the background estimate's sample)."""
    found: FoundSources | None = None
    """The sources found so far and their field (an observation with ``found`` only)."""
    complete: bool = False
    """The search is complete: ``gradient``'s sweep has covered the arena once, or the ``pf_*`` posterior
    holds another source unlikely (with a declaration, the policy declares it)."""


class GradientPolicy:
    """Sweep until the readings rise, then climb the estimated gradient (see the module docstring).

    Deterministic: it draws no random numbers at all (``reset``'s seed is ignored).
    """

    name = "gradient"

    def __init__(
        self,
        config: GradientConfig | None = None,
        obs_config: ObservationConfig | None = None,
        arena_m: Sequence[float] = (20.0, 20.0),
        declare: bool = False,
    ) -> None:
        self.config = config or GradientConfig()
        self.decode = ObservationDecoder(obs_config, arena_m)
        self.declare = bool(declare)
        """Act with the third component of ``EnvConfig.declare``."""
        self.state = _GradientState()
        self.site_background_cpm: float | None = None
        """The site map's background, CPM (``set_site``); None = not given."""
        self.site: SiteMap | None = None
        """The site map (``set_site``; the ``pf_*`` need it before ``reset``)."""

    def set_site(self, site: SiteMap) -> None:
        """The map of the next episodes: ``gradient`` uses its arena, its surveyed background and, with
        several sources, its known obstacles (the found sources' fields)."""
        self.site_background_cpm = site.background_cpm
        self.decode.arena_m = site.arena_m
        self.site = site

    def reset(self, seed: int | None) -> None:
        self.state = _GradientState()

    # ------------------------------------------------------------------ planning
    def _plan_sweep(self, x: float, y: float) -> list[tuple[float, float]]:
        """Lanes along x from the start's side of the arena to the far wall."""
        c = self.config
        w, h = self.decode.arena_m
        m = c.wall_margin_m
        lo, hi = m, max(m, h - m)
        start_low = y <= h / 2
        lanes = list(np.arange(lo, hi + 1e-9, c.lane_spacing_m))
        if hi - lanes[-1] > c.lane_spacing_m / 2:
            lanes.append(hi)
        if not start_low:
            lanes = [h - v for v in lanes]
        # First lane: go to the x end farther from the start, then alternate.
        go_right = x < w / 2
        points: list[tuple[float, float]] = []
        for lane in lanes:
            xs = (m, w - m) if go_right else (w - m, m)
            points.extend([(xs[0], float(lane)), (xs[1], float(lane))] if points else [(xs[1], float(lane))])
            go_right = not go_right
        return points

    def _sweep_direction(self, x: float, y: float) -> float:
        s, c = self.state, self.config
        if not s.waypoints:
            s.waypoints = self._plan_sweep(x, y)
            s.waypoint_steps = 0
        while s.waypoints:
            wx, wy = s.waypoints[0]
            if math.hypot(wx - x, wy - y) > c.waypoint_tolerance_m and s.waypoint_steps < c.waypoint_patience:
                break
            s.waypoints.pop(0)
            s.waypoint_steps = 0
        if not s.waypoints:  # swept everything: start again from here
            s.complete = True
            s.waypoints = self._plan_sweep(x, y)
        wx, wy = s.waypoints[0]
        s.waypoint_steps += 1
        return math.atan2(wy - y, wx - x)

    def _gradient_direction(self) -> float | None:
        s, c = self.state, self.config
        n = min(c.fit_window, len(s.cpm) - s.climb_start)
        if n < 3:
            return None
        px = np.asarray(s.xs[-n:])
        py = np.asarray(s.ys[-n:])
        z = np.log(np.maximum(self._residuals(n), 0.0) + c.smoothing_cpm)
        if c.fit_radius_m is not None:  # a local fit: the field is far from planar near the source
            near = np.hypot(px - px[-1], py - py[-1]) <= c.fit_radius_m
            if near.sum() >= 3:
                px, py, z = px[near], py[near], z[near]
        a = np.stack([px - px.mean(), py - py.mean()], axis=1)
        ata = a.T @ a + c.ridge * np.eye(2)
        g = np.linalg.solve(ata, a.T @ (z - z.mean()))
        if not np.all(np.isfinite(g)) or float(np.hypot(*g)) < 1e-6:
            return None
        return math.atan2(g[1], g[0])

    def _blocked(self, angle: float, hits: np.ndarray) -> bool:
        """Whether a corridor ``2 * half_width_m`` wide and ``lookahead_m`` long along ``angle`` holds a
        range hit point (relative to the robot, m)."""
        if hits.size == 0:
            return False
        c = self.config
        ca, sa = math.cos(angle), math.sin(angle)
        along = hits[:, 0] * ca + hits[:, 1] * sa
        lateral = -hits[:, 0] * sa + hits[:, 1] * ca
        return bool(np.any((along > 0.0) & (along < c.lookahead_m) & (np.abs(lateral) < c.half_width_m)))

    def _avoid(self, wanted: float, d: Decoded) -> float:
        """Steer ``wanted`` (rad) away from walls and obstacles seen by the range rays.

        A repulsion from every ray closer than ``repulse_m`` bends the wanted direction; if the result
        still runs into a hit point, the free direction nearest to ``wanted`` is taken instead, keeping to
        the side chosen last time (so the robot follows an obstacle's edge instead of dithering).
        """
        s, c = self.state, self.config
        ranges = d.ranges_m
        if ranges.size == 0:
            return wanted
        angles = d.yaw_rad + self.decode.ray_offsets_rad
        units = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        hits = self._hit_points(d)
        push = np.clip((c.repulse_m - ranges) / c.repulse_m, 0.0, None)
        v = _unit(wanted) - c.repulse_gain * (push[:, None] * units).sum(axis=0)
        bent = math.atan2(v[1], v[0]) if float(np.hypot(*v)) > 1e-3 else wanted
        if not self._blocked(bent, hits):
            if not self._blocked(wanted, hits):
                s.side = 0
            return bent
        step = math.radians(15.0)
        candidates = [k * step for k in range(1, 12)] + [math.pi]
        order = [(o, sign) for o in candidates for sign in ((s.side,) if s.side else (1, -1))]
        if s.side:  # the other side only when the chosen side is blocked all the way round
            order += [(o, -s.side) for o in candidates]
        for offset, sign in order:
            angle = wanted + sign * offset
            if not self._blocked(angle, hits):
                s.side = sign
                return angle
        return float(angles[int(np.argmin(ranges))] + math.pi)  # boxed in: back off the nearest hit

    def _hit_points(self, d: Decoded) -> np.ndarray:
        """(M, 2) range hits relative to the robot, m (rays that reached their cap are not hits)."""
        angles = d.yaw_rad + self.decode.ray_offsets_rad
        near = d.ranges_m < self.decode.cfg.range_max_m - 1e-6
        if not np.any(near):
            return np.zeros((0, 2))
        return np.stack([np.cos(angles[near]), np.sin(angles[near])], axis=1) * d.ranges_m[near, None]

    def _stuck(self) -> bool:
        """After each position is recorded: True (and the wall-following side flipped) when the last
        ``stuck_window`` steps made less than ``stuck_distance_m`` of progress."""
        s, c = self.state, self.config
        n = c.stuck_window
        if len(s.xs) > n and s.step - s.unstuck_at > n:
            if math.hypot(s.xs[-1] - s.xs[-1 - n], s.ys[-1] - s.ys[-1 - n]) < c.stuck_distance_m:
                s.side = -s.side if s.side else 1
                s.unstuck_at = s.step
                return True
        return False

    # ------------------------------------------------------------------ background
    def background_cpm(self) -> float:
        """The background, CPM: the site map's (``background`` = ``site`` and a map given), else the
        estimate from the sweep's readings so far (0 before any), lowered by one
        standard error of the quantile (about 1.36 sigma / sqrt(n) for the 25% one): with few readings, near
        a source at the start, it is not yet taken for the background."""
        s, c = self.state, self.config
        if c.background == "site" and self.site_background_cpm is not None:
            return self.site_background_cpm
        # The sweep's readings once there are enough; before that (a climb started early) all of them, so
        # that a climb on background noise still ends when the estimate matures.
        readings = self._residuals(len(s.cpm))
        if len(s.sweep_steps) >= c.fit_window:
            readings = readings[s.sweep_steps]
        b = background_cpm(readings, c.dwell_s, _BACKGROUND_QUANTILE)
        q = _BACKGROUND_QUANTILE
        z = NormalDist().inv_cdf(q)
        se = math.sqrt(q * (1.0 - q) / max(len(readings), 1)) / NormalDist().pdf(z)
        return max(0.0, b - se * reading_sigma_cpm(b, c.dwell_s))

    def thresholds_cpm(self) -> tuple[float, float]:
        """(detect, lose) thresholds on the mean reading (less the found sources' fields), CPM: the
        configured ones, raised to the background estimate plus 3 / 1 standard deviations of the window's
        mean (with the found fields' noise and model error). At the paper's 20 CPM, with nothing found, the
        configured 180 / 60 CPM are the larger, so nothing changes there."""
        c = self.config
        if not c.adapt_to_background:
            return c.detect_cpm, c.lose_cpm
        b = self.background_cpm()
        detect = b + _DETECT_SIGMA * self._window_sigma_cpm(b, c.detect_window)
        lose = b + _LOSE_SIGMA * self._window_sigma_cpm(b, c.lose_window)
        return max(c.detect_cpm, detect), max(c.lose_cpm, lose)

    def _window_sigma_cpm(self, background: float, n: int) -> float:
        """Standard deviation of the mean of the last ``n`` residual readings, CPM."""
        found = self._found_fields(n)
        if not found.any():
            return reading_sigma_cpm(background, self.config.dwell_s, n)
        noise = reading_sigma_cpm(background + float(found.mean()), self.config.dwell_s, n)
        return math.hypot(noise, FOUND_MODEL_ERROR * float(found.mean()))

    def _found_fields(self, n: int) -> np.ndarray:
        """The found sources' field at the last ``n`` readings, CPM (zeros before any find)."""
        found = self.state.found
        return (
            np.asarray(found.fields_cpm[-n:])
            if found is not None and n
            else np.zeros(min(n, len(self.state.cpm)))
        )

    def _residuals(self, n: int) -> np.ndarray:
        """The last ``n`` readings less the found sources' fields at their positions, CPM."""
        r = np.asarray(self.state.cpm[-n:] if n else [], dtype=float)
        return r - self._found_fields(n)

    def _overdispersed(self) -> bool:
        """Whether the last ``dispersion_window`` residual readings spread more than Poisson noise (and the
        found fields' model error) allows (chi-square with n - 1 degrees of freedom at ``dispersion_p``)."""
        c = self.config
        n = c.dispersion_window
        if not c.adapt_to_background or n < 3 or len(self.state.cpm) < n:
            return False
        r = self._residuals(n)
        mean = float(np.mean(self.state.cpm[-n:]))
        if mean <= 0.0:
            return False
        variance = mean * 60.0 / c.dwell_s + (FOUND_MODEL_ERROR * self._found_fields(n)) ** 2
        chi2 = float(((r - r.mean()) ** 2 / variance).sum())
        return chi2 > _chi2_quantile(c.dispersion_p, n - 1)

    # ------------------------------------------------------------------ several sources
    def _track_finds(self, d: Decoded) -> None:
        """With the ``found`` entry: the reading into the found sources' record, each new find fitted (and
        refitted while the robot stays near it); after a find, back to the sweep."""
        s = self.state
        if self.site is None:
            raise RuntimeError(f"{self.name} with several sources needs the site map: call set_site first")
        if s.found is None:
            s.found = FoundSources(self.site)
        new = d.found > len(s.found.sources)
        s.found.add((d.x_m, d.y_m), d.reading_cpm)
        s.found.update(d.found, self.background_cpm())
        if new:
            s.climbing = False

    def _action(self, heading: float) -> np.ndarray:
        """The unit direction, and with a declaration its third component."""
        if not self.declare:
            return _unit(heading)
        return np.array([math.cos(heading), math.sin(heading), 1.0 if self.state.complete else -1.0])

    # ------------------------------------------------------------------ act
    def act(self, obs: np.ndarray) -> np.ndarray:
        d = self.decode(obs)
        s, c = self.state, self.config
        s.xs.append(d.x_m)
        s.ys.append(d.y_m)
        s.cpm.append(d.reading_cpm)
        if not s.climbing:
            s.sweep_steps.append(len(s.cpm) - 1)
        s.step += 1
        if self.decode.cfg.found:
            self._track_finds(d)
        detect_cpm, lose_cpm = self.thresholds_cpm()
        recent = float(np.mean(self._residuals(c.detect_window)))
        if not s.climbing and (recent >= detect_cpm or self._overdispersed()):
            s.climbing = True
            s.climb_start = max(0, len(s.cpm) - c.detect_window)
        elif s.climbing and len(s.cpm) - s.climb_start >= c.lose_window:
            if float(np.mean(self._residuals(c.lose_window))) < lose_cpm:
                s.climbing = False  # resume the sweep where it was left

        if self._stuck() and not s.climbing and s.waypoints:
            s.waypoints.pop(0)
            s.waypoint_steps = 0

        wanted: float | None = None
        if s.climbing:
            g = self._gradient_direction()
            if g is not None:
                wanted = g + (c.zigzag_rad if s.step % 2 else -c.zigzag_rad)
            elif s.heading is not None:
                wanted = s.heading
        if wanted is None:
            wanted = self._sweep_direction(d.x_m, d.y_m)
        heading = self._avoid(wrap_angle(wanted), d)
        s.heading = wrap_angle(heading)
        return self._action(s.heading)


# ---------------------------------------------------------------------------------------------- particle filter
class PFGreedyPolicy(GradientPolicy):
    """Drive toward the posterior mean of a particle filter over the source (see the module docstring).

    It keeps ``GradientPolicy``'s obstacle avoidance and its stuck detection (which flips the side of the
    wall follower). Reproducible: the filter's generator is seeded by ``reset(seed)``.
    """

    name = "pf_greedy"

    def __init__(
        self,
        estimator: EstimatorConfig | None = None,
        obs_config: ObservationConfig | None = None,
        arena_m: Sequence[float] = (20.0, 20.0),
        speed: SpeedConfig | None = None,
        seed: int = 0,
        declare: bool = False,
    ) -> None:
        super().__init__(obs_config=obs_config, arena_m=arena_m, declare=declare)
        self.estimator_config = estimator or EstimatorConfig()
        self.speed = speed or SpeedConfig()
        self._base_seed = int(seed)
        self.filter: ParticleFilter | None = None
        """The filter over the (next) source."""
        self.search: NextSource | None = None
        """With the ``found`` entry: the found sources and the filter over the next one."""

    def reset(self, seed: int | None) -> None:
        super().reset(seed)
        if self.site is None:
            raise RuntimeError(f"{self.name} needs the site map: call set_site(SiteMap) before reset")
        rng = np.random.default_rng([self._base_seed if seed is None else int(seed), 0x9F])
        self.search = NextSource(self.site, self.estimator_config, rng) if self.decode.cfg.found else None
        self.filter = (
            self.search.filter if self.search else ParticleFilter(self.site, self.estimator_config, rng)
        )

    def _absorb(self, d: Decoded) -> None:
        s = self.state
        s.xs.append(d.x_m)
        s.ys.append(d.y_m)
        s.step += 1
        self._stuck()
        if self.search is None:  # one source: the filter as it always was
            self.filter.update((d.x_m, d.y_m), round(d.reading_cpm * self.site.dwell_s / 60.0))
        else:  # several: the filter over the next source (saccl.estimation.sequential)
            self.search.absorb((d.x_m, d.y_m), d.reading_cpm, d.found)
            self.filter = self.search.filter
        p = self.filter.p_source()  # complete once another source is unlikely (never with B unknown)
        s.complete = p is not None and p < _COMPLETE_P

    def _toward_mean(self, d: Decoded) -> float:
        """Along the first leg of the shortest path to the posterior mean around the known obstacles."""
        est = self.filter.estimate()
        leg, _ = first_leg((d.x_m, d.y_m), est.mean_xy, self.site.boxes, PATH_CLEARANCE_M, self.site.arena_m)
        return math.atan2(leg[1], leg[0])

    def _wanted(self, d: Decoded) -> float:
        return self._toward_mean(d)

    def act(self, obs: np.ndarray) -> np.ndarray:
        d = self.decode(obs)
        self._absorb(d)
        heading = self._avoid(wrap_angle(self._wanted(d)), d)
        self.state.heading = wrap_angle(heading)
        return self._action(self.state.heading)


class PFInfotaxisPolicy(PFGreedyPolicy):
    """Move where the next reading is expected to tell the most about the source (infotaxis).

    Candidates: ``n_directions`` headings, each one control period of the speed rule long (shortened to
    the free range). For each, with ``n_samples`` particles drawn by weight, the mutual information between
    the next reading and the source position is estimated by Monte Carlo (one Poisson draw per particle,
    the marginal as the mixture over the same particles), in nats. The score adds the probability that
    the source lies within ``find_radius_m`` of the candidate times the current entropy proxy
    ``ln(area of the 95% region / area of the find disc)`` (the entropy that finding it removes). Once
    ``concentrated`` of the posterior mass lies within 1 m of its mean the policy drives to the mean.
    """

    name = "pf_infotaxis"

    def __init__(
        self,
        *args,
        n_directions: int = 8,
        n_samples: int = 256,
        find_radius_m: float = 0.5,
        concentrated: float = 0.8,
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.n_directions = int(n_directions)
        self.n_samples = int(n_samples)
        self.find_radius_m = float(find_radius_m)
        self.concentrated = float(concentrated)
        self._plan_rng = np.random.default_rng(0)

    def reset(self, seed: int | None) -> None:
        super().reset(seed)
        self._plan_rng = np.random.default_rng([self._base_seed if seed is None else int(seed), 0x1F0])

    def _wanted(self, d: Decoded) -> float:
        f = self.filter
        est = f.estimate()
        if est.mass_within_1m >= self.concentrated:
            return self._toward_mean(d)
        # Hypotheses drawn from the posterior, then equally weighted.
        sample_xy, sample_i, sample_b = f.sample(self.n_samples, self._plan_rng)
        dwell_min = self.site.dwell_s / 60.0
        step = self.speed.speed(d.reading_cpm)
        angles = 2.0 * np.pi * np.arange(self.n_directions) / self.n_directions
        hits = self._hit_points(d)
        major, minor, _ = est.region_axes()
        entropy = max(0.0, math.log(max(major * minor, 1e-12) / self.find_radius_m**2))
        best, best_score = None, -math.inf
        for a in angles:
            if self._blocked(float(a), hits):
                continue
            p = np.array([d.x_m + step * math.cos(a), d.y_m + step * math.sin(a)])
            lam = np.maximum((sample_i * f.geometry(p, sample_xy) + sample_b) * dwell_min, 1e-12)
            counts = self._plan_rng.poisson(lam)
            # log p(c_i | i) - log p(c_i), with lgamma(c + 1) cancelling; the marginal is the mixture.
            log_cond = counts * np.log(lam) - lam
            table = counts[:, None] * np.log(lam)[None, :] - lam[None, :]
            top = table.max(axis=1)
            log_marg = top + np.log(np.mean(np.exp(table - top[:, None]), axis=1))
            info = float(np.mean(log_cond - log_marg))
            found = float(
                np.mean(np.hypot(sample_xy[:, 0] - p[0], sample_xy[:, 1] - p[1]) <= self.find_radius_m)
            )
            score = found * entropy + (1.0 - found) * info
            if score > best_score:
                best, best_score = float(a), score
        return self._toward_mean(d) if best is None else best


# ---------------------------------------------------------------------------------------------- registry
BASELINES = ("random", "gradient", "gradient_online", "pf_greedy", "pf_infotaxis")

SEVERAL_SOURCES_ENV = EnvConfig(declare=True, observation=ObservationConfig(found=True))
"""The env the baselines search for several sources in: they see how many are found and may declare the
search complete (``gradient`` does when its sweep has covered the arena; the ``pf_*`` never do)."""


def make_baseline(
    name: str,
    *,
    seed: int = 0,
    env_config: EnvConfig | None = None,
    arena_m: Sequence[float] = (20.0, 20.0),
):
    """A baseline ``Policy`` by name; ``env_config`` gives the observation layout it decodes (and the
    speed rule that the infotaxis planner assumes)."""
    env_config = env_config or EnvConfig()
    obs_cfg = env_config.observation
    if name == "random":
        return RandomPolicy(seed, declare=env_config.declare)
    declare = env_config.declare
    if name in ("gradient", "gradient_online"):
        background = "site" if name == "gradient" else "estimate"
        config = GradientConfig(background=background)
        return GradientPolicy(config, obs_config=obs_cfg, arena_m=arena_m, declare=declare)
    if name in ("pf_greedy", "pf_infotaxis"):
        cls = PFGreedyPolicy if name == "pf_greedy" else PFInfotaxisPolicy
        speed = env_config.speed
        return cls(
            obs_cfg.estimator, obs_config=obs_cfg, arena_m=arena_m, speed=speed, seed=seed, declare=declare
        )
    raise ConfigError(f"unknown baseline {name!r}; valid: {', '.join(BASELINES)}")


@functools.cache
def _chi2_quantile(p: float, dof: int) -> float:
    from scipy.stats import chi2

    return float(chi2.ppf(p, dof))
