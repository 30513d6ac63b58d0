"""What the robot does with an action: the direction rule, the slide along obstacles, and the paper's
radiation-aware speed rule.

Shared by the env (``saccl.task.env``) and the deployed searcher (``saccl.deploy``), so both turn a policy's
output into the same command. Imports numpy, the config helpers and the on-line background estimate only: no MuJoCo, no torch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from saccl.config import ConfigError, Gt, Le, NonNegativeFloat, UnitInterval, check_fields
from saccl.estimation.background import background_cpm

__all__ = ["NEAR_ZERO_ACTION", "SlideConfig", "SpeedConfig", "check_slide_rays", "direction_of", "slide"]

NEAR_ZERO_ACTION = 1e-6
"""An action shorter than this means "hold still for this period"."""


def direction_of(action) -> tuple[np.ndarray, float | None]:
    """The unit direction (x, y) of an action in the arena frame and its heading (rad); (0, 0) and None
    for an action shorter than ``NEAR_ZERO_ACTION`` (hold still)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    norm = float(np.hypot(a[0], a[1]))
    if norm > NEAR_ZERO_ACTION:
        direction = a[:2] / norm
        return direction, math.atan2(direction[1], direction[0])
    return np.zeros(2), None


@dataclass(frozen=True)
class SlideConfig:
    """Sliding along what the range rays see close by, so that a direction into an obstacle does not pin the
    robot against it (its body cannot turn where a corner holds it, nor drive on where a wheel rubs a wall)."""

    clearance_m: NonNegativeFloat = 0.0
    """A range ray shorter than this (m, from the robot's centre; the body reaches 0.31 m at its back
    corners) marks an obstacle in its direction; below the rays' cap, ``range_max_m``. 0: off, as in every
    policy trained before 2026-12-25."""
    back_off: UnitInterval = 1.0
    """How much of the obstacle's normal is taken off the slid direction, so that the robot also moves away:
    1 leaves at 45 degrees (chosen on cases outside the shipped sets: the notes log, 2026-12-25)."""

    __post_init__ = check_fields


def check_slide_rays(config: SlideConfig, n_ranges: int, range_max_m: float) -> None:
    """Raise ``ConfigError`` (field ``slide.clearance_m``) where the slide is on but the range rays cannot
    serve it: none to see obstacles, or a cap at or below the clearance, so that every ray reads as close.
    The env's config and the deployed bundle's spec both check this."""
    if config.clearance_m == 0:
        return
    if n_ranges == 0:
        raise ConfigError("needs range rays (observation.n_ranges > 0) to see obstacles", "slide.clearance_m")
    if config.clearance_m >= range_max_m:
        raise ConfigError(
            f"must be below the rays' cap observation.range_max_m ({range_max_m} m), got "
            f"{config.clearance_m}: every ray would read as close",
            "slide.clearance_m",
        )


def slide(
    direction: np.ndarray,
    ranges_m: np.ndarray,
    ray_angles_rad: np.ndarray,
    yaw_rad: float,
    config: SlideConfig,
) -> np.ndarray:
    """The unit direction to drive instead of ``direction`` (arena frame), given the range rays.

    The obstacle's normal n is the sum of the close rays' directions (those shorter than ``clearance_m``),
    each weighted by how far inside the clearance it reads, so that the oblique rays that also reach a flat
    wall tilt it no more than they lean. If the direction points into n, it loses its component along n (it
    slides along the obstacle), then ``back_off`` times n, and is normalised; head-on (within about 12
    degrees) it slides the way the robot faces, and where that is square to the obstacle, the way the
    direction leans. Unchanged when off, when nothing is that close, when the close rays balance out (a
    passage), for a direction away from or along the obstacle, and for a hold (a zero direction).

    Args:
        direction: (2,) unit direction, or zeros (hold still).
        ranges_m: (R,) range readings, m, capped at the observation's ``range_max_m``.
        ray_angles_rad: (R,) their directions in the arena frame, rad.
        yaw_rad: the robot's heading, rad.
    """
    if config.clearance_m <= 0.0 or not direction.any() or len(ranges_m) == 0:
        return direction
    weights = np.maximum(config.clearance_m - np.asarray(ranges_m, dtype=np.float64), 0.0)
    s = np.array([weights @ np.cos(ray_angles_rad), weights @ np.sin(ray_angles_rad)])
    size = math.hypot(s[0], s[1])
    if size <= 0.1 * weights.max(initial=0.0):  # nothing close, or as close on opposite sides
        return direction
    n = s / size
    into = float(direction @ n)
    if into <= 0.0:
        return direction
    t = direction - into * n
    if math.hypot(t[0], t[1]) < 0.2:  # head-on: along the obstacle, the way the robot faces (then leans)
        perp = np.array([-n[1], n[0]])
        side = perp[0] * math.cos(yaw_rad) + perp[1] * math.sin(yaw_rad) + float(t @ perp)
        t = perp if side >= 0.0 else -perp
    d = t / math.hypot(t[0], t[1]) - config.back_off * n
    return d / math.hypot(d[0], d[1])


@dataclass(frozen=True)
class SpeedConfig:
    """The paper's radiation-aware speed rule (section IV): slower where the reading is high."""

    adaptive: bool = True
    """Use the tiered rule; if False the robot always drives at ``constant_speed_m_s``."""
    thresholds_cpm: tuple[float, float] = (1000.0, 5000.0)
    """Tier boundaries, CPM: below the first is 'low', up to and including the second is 'medium'."""
    speeds_m_s: Annotated[tuple[float, float, float], Gt(0), Le(2.0)] = (1.0, 0.8, 0.6)
    """Speed in the low, medium and high tiers, m/s."""
    constant_speed_m_s: Annotated[float, Gt(0), Le(2.0)] = 1.0
    """Speed when ``adaptive`` is False, m/s."""
    reference: Literal["absolute", "case", "estimate"] = "absolute"
    """What the tiers compare with ``thresholds_cpm``: ``absolute`` (the paper) the reading itself;
    ``case`` the reading less the case's background (a surveyed site); ``estimate`` the reading less a
    background estimated on line from the episode's readings so far (``saccl.estimation.background``: their
    25% quantile, corrected for Poisson noise). The relative forms keep the tiers about the source where
    the background alone exceeds 1000 CPM."""

    def __post_init__(self) -> None:
        check_fields(self)  # speeds in (0, 2] m/s: the wheels top out near 1.6 m/s
        lo, hi = self.thresholds_cpm
        if not 0 <= lo <= hi:
            raise ConfigError(f"need 0 <= low <= high, got {self.thresholds_cpm}", path="thresholds_cpm")

    def reference_cpm(
        self, readings_cpm: Sequence[float], dwell_s: float, site_background_cpm: float | None
    ) -> float:
        """The background that ``reference`` names, CPM: 0, the site's surveyed one, or the estimate from
        the episode's readings so far (``readings_cpm``, each over ``dwell_s``)."""
        if self.reference == "case":
            if site_background_cpm is None:
                raise ConfigError("speed.reference 'case' needs the site's surveyed background_cpm")
            return float(site_background_cpm)
        if self.reference == "estimate":
            return background_cpm(readings_cpm, dwell_s)
        return 0.0

    def tier(self, reading_cpm: float, background_cpm: float = 0.0) -> int:
        """0 = low, 1 = medium, 2 = high radiation tier, of ``reading_cpm - background_cpm`` (pass the
        background that ``reference`` names; 0 for ``absolute``)."""
        if not self.adaptive:
            return 0
        lo, hi = self.thresholds_cpm
        value = reading_cpm - background_cpm
        return 0 if value < lo else (1 if value <= hi else 2)

    def speed(self, reading_cpm: float, background_cpm: float = 0.0) -> float:
        """Commanded speed for the next control period, m/s."""
        if not self.adaptive:
            return self.constant_speed_m_s
        return self.speeds_m_s[self.tier(reading_cpm, background_cpm)]
