"""What the robot does with an action: the direction rule and the paper's radiation-aware speed rule.

Shared by the env (``saccl.task.env``) and the deployed searcher (``saccl.deploy``), so both turn a policy's
output into the same command. Imports numpy and the config helpers only: no MuJoCo, no torch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from saccl.config import ConfigError, Gt, Le, check_fields
from saccl.estimation.background import background_cpm

__all__ = ["NEAR_ZERO_ACTION", "SpeedConfig", "direction_of"]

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
