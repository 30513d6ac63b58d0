"""The site a deployed searcher works in: a small JSON file, read into ``saccl.estimation.filter.SiteMap``.

The file (format ``saccl-site-v1``; docs/deploy.md)::

    {"format": "saccl-site-v1",
     "arena_m": [6.0, 6.0],                 # the walled area x in [0, W], y in [0, H], m
     "dwell_s": 1.0,                        # detector dwell per reading, s
     "background_cpm": 20.6,                # the surveyed background, CPM; null = estimate it
     "known_obstacles": [                   # what the map shows; unknown ones are left out
       {"center": [1.5, 3.9], "size": [1.0, 0.05], "yaw": 0.0, "mu_per_m": 8.7}]}

``mu_per_m`` is in m^-1 and may be the string ``"inf"`` (a full block); ``yaw`` is in rad. JSON needs only
the standard library; a ``.yaml`` file needs PyYAML.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from saccl.config import (
    Finite,
    FiniteFloat,
    Gt,
    MuPerM,
    NonNegativeFloat,
    PositiveFloat,
    from_dict,
    load_file,
)
from saccl.errors import ConfigError
from saccl.estimation.filter import SiteMap

__all__ = ["SITE_FORMAT", "KnownObstacle", "SiteFile", "as_site", "load_site", "site_to_dict"]

SITE_FORMAT = "saccl-site-v1"


@dataclass(frozen=True)
class KnownObstacle:
    """A box on the site's map."""

    center: tuple[FiniteFloat, FiniteFloat]
    """(x, y) of its centre, m."""
    size: Annotated[tuple[float, float], Gt(0), Finite]
    """Full (x, y) extent before ``yaw``, m."""
    yaw: FiniteFloat = 0.0
    """Rotation about z, rad."""
    mu_per_m: MuPerM = float("inf")
    """Linear attenuation coefficient, m^-1 (``inf``: a full block)."""


@dataclass(frozen=True)
class SiteFile:
    """What the searcher knows of the site (never the source, never the unknown obstacles)."""

    format: Literal["saccl-site-v1"]
    arena_m: Annotated[tuple[float, float], Gt(0), Finite]
    """(W, H) of the walled area x in [0, W], y in [0, H], m."""
    dwell_s: PositiveFloat = 1.0
    """Detector dwell per reading, s."""
    background_cpm: NonNegativeFloat | None = None
    """The surveyed background, CPM; None: estimated with the source."""
    known_obstacles: tuple[KnownObstacle, ...] = ()

    def site_map(self) -> SiteMap:
        return SiteMap.of_obstacles(self.arena_m, self.known_obstacles, self.dwell_s, self.background_cpm)


def load_site(path: str | Path) -> SiteMap:
    """The ``SiteMap`` of a site file; ``ConfigError`` naming the file and the field."""
    data = load_file(path, max_bytes=1 << 20)
    try:
        return from_dict(SiteFile, data, "").site_map()
    except ConfigError as err:
        raise err.in_file(path) from None


def site_to_dict(site: SiteMap) -> dict[str, Any]:
    """A ``SiteMap`` as site-file data (infinities as ``"inf"``)."""

    def num(v: float) -> float | str:
        return float(v) if np.isfinite(v) else "inf"

    return {
        "format": SITE_FORMAT,
        "arena_m": [float(v) for v in site.arena_m],
        "dwell_s": float(site.dwell_s),
        "background_cpm": None if site.background_cpm is None else float(site.background_cpm),
        "known_obstacles": [
            {
                "center": [float(b[0]), float(b[1])],
                "size": [2 * float(b[2]), 2 * float(b[3])],
                "yaw": float(b[4]),
                "mu_per_m": num(mu),
            }
            for b, mu in zip(site.boxes, site.mu_per_m, strict=True)
        ],
    }


def as_site(site: Any) -> SiteMap:
    """A ``SiteMap`` from a ``SiteMap``, site-file data, a site file's path, or a ``saccl.task.scenario.Case``."""
    if isinstance(site, SiteMap):
        return site
    if isinstance(site, (str, Path)):
        return load_site(site)
    if isinstance(site, dict):
        return from_dict(SiteFile, site, "site").site_map()
    if hasattr(site, "known_obstacles") and hasattr(site, "arena"):
        return SiteMap.from_case(site)
    raise TypeError(f"site must be a SiteMap, a site file, its data or a Case, got {type(site).__name__}")
