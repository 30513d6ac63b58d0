"""Scenarios: a typed, validated site description (``Scenario``) and one concrete episode (``Case``).

A ``Scenario`` says what may vary: source intensity and background ranges, known (fixed) obstacles,
how many unknown obstacles are drawn and from which ranges, where the robot starts and where the
source may be. ``Scenario.sample_case(rng)`` turns it into a ``Case``: every number fixed, which is what
an episode runs and what a test set stores (``Case.to_dict()`` / ``Case.from_dict(d)`` replay exactly).

Units: metres, radians, CPM (counts per minute; intensity is the rate at 1 m from the source),
attenuation ``mu`` in m^-1 (files may give ``mu_per_cm``; 0.1 cm^-1 = 10 m^-1; ``inf`` = full block).
Frame: origin at the corner of the entrance wall, x in [0, W], y in [0, H], the entrance is y = 0.

Built-ins ``free``, ``fixed`` and ``unknown`` (the paper's section IV) are YAML files in
``saccl/scenarios/``, loaded by ``saccl.task.catalog.load_scenario(name)``; the format is described in
``docs/scenarios.md``. No MuJoCo here.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal
from typing import Annotated, Any, NamedTuple

import numpy as np

from saccl.config import (
    ConfigError,
    Finite,
    FiniteFloat,
    Ge,
    Gt,
    Le,
    MuPerM,
    NonEmpty,
    NonNegativeFloat,
    PositiveFloat,
    UserError,
    check_fields,
    convert,
    from_dict,
    to_dict,
)
from saccl.task.fieldspec import FieldSpec

__all__ = [
    "ROBOT_RADIUS_M",
    "MAX_SOURCES",
    "Case",
    "CaseSource",
    "Obstacle",
    "Range",
    "Region",
    "SamplingError",
    "Scenario",
    "SourceComponent",
    "SourceSpec",
    "UnknownObstacles",
    "point_box_distance",
]

Point = tuple[float, float]

#: How many unknown-obstacle layouts ``sample_case`` tries before giving up (each gets ``max_tries``
#: source/start draws).
LAYOUT_TRIES = 20
_TOL = 1e-9  # m; slack for "inside the arena" checks of rotated boxes

#: Physically sensible bounds (beyond them numpy's Poisson sampler or the physics break, e.g. "lam value
#: too large"): the source and background rates, CPM; the dwell, s; an arena side, m; episode steps.
MAX_INTENSITY_CPM = 1e9
MAX_BACKGROUND_CPM = 1e7
MAX_DWELL_S = 3600.0
MAX_ARENA_M = 1000.0
MAX_STEPS = 100_000
#: The most sources a case may hold (a scenario's ``source.count`` stays within it).
MAX_SOURCES = 8
#: Radius of the circle (about the robot's root, the pose ``start_xy`` places) that holds the robot's whole
#: footprint in ``assets/mjcf/robot.xml``, at any yaw, m: the chassis corner (-0.24, +-0.13) m is 0.273 m
#: out, the wheels 0.25 m; rounded up. ``tests/test_world.py`` checks it against the compiled model. A start
#: closer than this to a wall or an obstacle overlaps it, and MuJoCo then pushes (or throws) the robot out.
ROBOT_RADIUS_M = 0.28
#: Cases ``check_sampling`` draws (per source region) when a scenario is loaded, each with the usual budget.
PROBE_CASES = 3
#: Draws of each further source of a case before the first source and the start are drawn again (so an
#: unattainable separation fails in max_tries * FURTHER_TRIES draws, not max_tries squared).
FURTHER_TRIES = 50


class SamplingError(RuntimeError, UserError):
    """``Scenario.sample_case`` found no valid case: a region is blocked or the constraints conflict."""


# ---------------------------------------------------------------------------------------------- field types
Arena = Annotated[tuple[float, float], Gt(0), Le(MAX_ARENA_M)]
"""(W, H), m."""
IntensityCPM = Annotated[float, Gt(0), Le(MAX_INTENSITY_CPM)]
BackgroundCPM = Annotated[float, Ge(0), Le(MAX_BACKGROUND_CPM)]
DwellS = Annotated[float, Gt(0), Finite, Le(MAX_DWELL_S)]
Steps = Annotated[int, Ge(1), Le(MAX_STEPS)]
FinitePair = Annotated[tuple[float, float], Finite]


# ---------------------------------------------------------------------------------------------- helpers
def _fmt(x: float) -> str:
    return f"{x:g}"


def _fmt_xy(p: Sequence[float]) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f}) m"


def _per_cm_to_per_m(value: Any, path: str) -> float:
    """cm^-1 -> m^-1 through the decimal text, so ``0.1`` gives exactly ``10.0`` (not 10.000000000000002)."""
    mu = convert(MuPerM, value, path)
    return mu if math.isinf(mu) else float(Decimal(repr(mu)) * 100)


def _gives_mu_per_cm(value: Any) -> bool:
    """Whether a raw mapping states mu in cm^-1; giving both units is an error."""
    if not (isinstance(value, Mapping) and "mu_per_cm" in value):
        return False
    if "mu_per_m" in value:
        raise ConfigError("give exactly one of mu_per_m (m^-1) and mu_per_cm (cm^-1), not both", "mu_per_cm")
    return True


def _int_pair(value: Any) -> Any:
    """``count: 2`` means ``(2, 2)``."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return (int(value), int(value))
    return value


# ---------------------------------------------------------------------------------------------- geometry
class _Box(NamedTuple):
    """An oriented rectangle: centre, half extents along its own axes, cos/sin of its yaw."""

    cx: float
    cy: float
    hx: float
    hy: float
    c: float
    s: float

    @classmethod
    def of(cls, center: Sequence[float], size: Sequence[float], yaw: float = 0.0) -> _Box:
        return cls(float(center[0]), float(center[1]), size[0] / 2, size[1] / 2, math.cos(yaw), math.sin(yaw))

    def point_distance(self, px: float, py: float) -> float:
        dx, dy = px - self.cx, py - self.cy
        qx = abs(self.c * dx + self.s * dy) - self.hx
        qy = abs(-self.s * dx + self.c * dy) - self.hy
        if qx <= 0 and qy <= 0:
            return max(qx, qy)  # inside: minus the depth
        return math.hypot(max(qx, 0.0), max(qy, 0.0))

    def corners(self) -> tuple[Point, ...]:
        ax, ay = self.c * self.hx, self.s * self.hx  # half of the box's own x edge, in the world
        bx, by = -self.s * self.hy, self.c * self.hy  # half of its own y edge
        return (
            (self.cx + ax + bx, self.cy + ay + by),
            (self.cx - ax + bx, self.cy - ay + by),
            (self.cx - ax - bx, self.cy - ay - by),
            (self.cx + ax - bx, self.cy + ay - by),
        )

    def half_extents_world(self) -> tuple[float, float]:
        """Half extents of the axis-aligned bounding box."""
        ac, as_ = abs(self.c), abs(self.s)
        return ac * self.hx + as_ * self.hy, as_ * self.hx + ac * self.hy

    def overlaps(self, other: _Box) -> bool:
        """Separating-axis test; touching counts as overlapping."""
        dx, dy = other.cx - self.cx, other.cy - self.cy
        for ax, ay in ((self.c, self.s), (-self.s, self.c), (other.c, other.s), (-other.s, other.c)):
            r1 = self.hx * abs(self.c * ax + self.s * ay) + self.hy * abs(-self.s * ax + self.c * ay)
            r2 = other.hx * abs(other.c * ax + other.s * ay) + other.hy * abs(-other.s * ax + other.c * ay)
            if abs(dx * ax + dy * ay) > r1 + r2:
                return False
        return True

    def box_distance(self, other: _Box) -> float:
        """Euclidean distance between two boxes, 0 when they overlap or touch."""
        if self.overlaps(other):
            return 0.0
        # For disjoint convex polygons the closest pair always includes a vertex of one of them.
        d = min(other.point_distance(*p) for p in self.corners())
        return max(0.0, min(d, min(self.point_distance(*p) for p in other.corners())))


def point_box_distance(
    point: Sequence[float],
    center: Sequence[float],
    size: Sequence[float],
    yaw: float = 0.0,
    *,
    signed: bool = False,
) -> float:
    """Distance (m) from ``point`` to an oriented rectangle.

    Args:
        point: (x, y), m.
        center: the box centre (x, y), m.
        size: full extents along the box's own x and y axes, m.
        yaw: the box's rotation about z, rad (counter-clockwise).
        signed: if True, a point inside gives minus its depth (distance to the nearest edge);
            otherwise 0 inside and on the boundary.
    """
    d = _Box.of(center, size, yaw).point_distance(float(point[0]), float(point[1]))
    return d if signed else max(d, 0.0)


# ---------------------------------------------------------------------------------------------- Range, Region
@dataclass(frozen=True)
class Range:
    """A closed interval [lo, hi], sampled uniformly. In a file: a scalar (lo == hi), ``[lo, hi]`` or
    ``{lo: .., hi: ..}``. Unit: that of the field holding it."""

    lo: float
    """Lower bound, inclusive."""
    hi: float
    """Upper bound, inclusive; >= lo. Infinite only if lo == hi (nothing to sample)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.lo > self.hi:
            raise ConfigError(f"needs lo <= hi, got [{self.lo!r}, {self.hi!r}]")
        if self.lo != self.hi and not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            raise ConfigError(f"an interval with lo < hi must be finite, got [{self.lo!r}, {self.hi!r}]")

    @classmethod
    def _config_input(cls, value: Any) -> Any:
        if isinstance(value, (Mapping, Range)):
            return value
        if isinstance(value, (list, tuple)):
            if len(value) != 2:
                raise ConfigError(f"expected a number or [lo, hi], got {len(value)} items: {value!r}")
            return {"lo": value[0], "hi": value[1]}
        return {"lo": value, "hi": value}

    def _config_items(self) -> tuple[float, float]:
        """What a field's constraint (``Annotated[Range, Gt(0)]``) checks: both ends."""
        return (self.lo, self.hi)

    @classmethod
    def of(cls, value: Range | float | Sequence[float] | Mapping[str, Any], where: str = "") -> Range:
        """A ``Range`` from a Range, a number, ``(lo, hi)`` or ``{"lo":, "hi":}``."""
        return convert(cls, value, where)

    @property
    def width(self) -> float:
        return self.hi - self.lo

    def contains(self, value: float) -> bool:
        return self.lo <= value <= self.hi

    def sample(self, rng: np.random.Generator) -> float:
        """A uniform draw from [lo, hi]; always consumes one draw of ``rng``, even when lo == hi."""
        u = float(rng.random())
        if self.lo == self.hi:
            return self.lo
        return min(self.hi, self.lo + (self.hi - self.lo) * u)


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle ``x`` x ``y`` (closed), m, in the arena frame. A zero width or height is
    allowed (a line or a point). In a file: ``{x: [x0, x1], y: [y0, y1]}`` or ``[[x0, x1], [y0, y1]]``."""

    x: FinitePair
    """(x_min, x_max), m."""
    y: FinitePair
    """(y_min, y_max), m."""

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("x", "y"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"needs min <= max, got [{lo!r}, {hi!r}]", name)

    @classmethod
    def _config_input(cls, value: Any) -> Any:
        if isinstance(value, (list, tuple)) and not isinstance(value, Region):
            if len(value) != 2:
                raise ConfigError(f"expected [[x0, x1], [y0, y1]], got {value!r}")
            return {"x": value[0], "y": value[1]}
        return value

    @classmethod
    def of(cls, value: Region | Sequence[Sequence[float]] | Mapping[str, Any], where: str = "") -> Region:
        """A ``Region`` from a Region, ``((x0, x1), (y0, y1))`` or ``{"x": .., "y": ..}``."""
        return convert(cls, value, where)

    @classmethod
    def whole(cls, arena: Sequence[float]) -> Region:
        """The whole arena ``[0, W] x [0, H]``."""
        return cls((0.0, float(arena[0])), (0.0, float(arena[1])))

    @property
    def width(self) -> float:
        return self.x[1] - self.x[0]

    @property
    def height(self) -> float:
        return self.y[1] - self.y[0]

    @property
    def area(self) -> float:
        """m^2."""
        return self.width * self.height

    def contains(self, point: Sequence[float], tol: float = 0.0) -> bool:
        """Whether ``point`` lies in the closed rectangle grown by ``tol`` (m)."""
        return (self.x[0] - tol <= point[0] <= self.x[1] + tol) and (
            self.y[0] - tol <= point[1] <= self.y[1] + tol
        )

    def contains_region(self, other: Region, tol: float = 0.0) -> bool:
        return (
            self.x[0] - tol <= other.x[0]
            and other.x[1] <= self.x[1] + tol
            and self.y[0] - tol <= other.y[0]
            and other.y[1] <= self.y[1] + tol
        )

    def intersect(self, other: Region) -> Region | None:
        """The overlap of two regions, or None if they are disjoint."""
        x0, x1 = max(self.x[0], other.x[0]), min(self.x[1], other.x[1])
        y0, y1 = max(self.y[0], other.y[0]), min(self.y[1], other.y[1])
        return Region((x0, x1), (y0, y1)) if x0 <= x1 and y0 <= y1 else None

    def shrink(self, margin: float) -> Region | None:
        """The region moved in by ``margin`` (m) on every side, or None if nothing is left."""
        x0, x1 = self.x[0] + margin, self.x[1] - margin
        y0, y1 = self.y[0] + margin, self.y[1] - margin
        return Region((x0, x1), (y0, y1)) if x0 <= x1 and y0 <= y1 else None

    def sample(self, rng: np.random.Generator) -> Point:
        """A uniform point (x, y), m; two draws of ``rng``."""
        u, v = rng.random(2)
        return (
            min(self.x[1], self.x[0] + self.width * float(u)),
            min(self.y[1], self.y[0] + self.height * float(v)),
        )

    def _box(self) -> _Box:
        return _Box(
            (self.x[0] + self.x[1]) / 2,
            (self.y[0] + self.y[1]) / 2,
            self.width / 2,
            self.height / 2,
            1.0,
            0.0,
        )

    def __str__(self) -> str:
        return f"x [{_fmt(self.x[0])}, {_fmt(self.x[1])}] y [{_fmt(self.y[0])}, {_fmt(self.y[1])}] m"


# ---------------------------------------------------------------------------------------------- obstacles
@dataclass(frozen=True)
class Obstacle:
    """A box that attenuates radiation and blocks the robot. In a file give ``mu_per_m`` or
    ``mu_per_cm`` (exactly one, or neither for the default 10 m^-1 = 0.1 cm^-1)."""

    center: FinitePair
    """Centre (x, y) in the arena frame, m."""
    size: Annotated[tuple[float, float], Gt(0), Finite]
    """Full extents along the box's own x and y axes, m; > 0."""
    yaw: FiniteFloat = 0.0
    """Rotation about z, rad, counter-clockwise from the arena's x axis."""
    mu_per_m: MuPerM = 10.0
    """Linear attenuation coefficient, m^-1; >= 0, ``inf`` blocks fully (0.1 cm^-1 = 10 m^-1)."""
    height: PositiveFloat = field(default=1.0, metadata={"optional_in_files": True})
    """Height above the floor, m; > 0."""
    known: bool = True
    """Whether the agent may know this obstacle (its map); False for the unknown, sampled ones."""
    name: str | None = field(default=None, metadata={"optional_in_files": True})
    """Optional label (sampled unknown obstacles are named ``unknown_<i>``)."""

    __post_init__ = check_fields

    @classmethod
    def _config_input(cls, value: Any) -> Any:
        if _gives_mu_per_cm(value):
            value = dict(value)
            value["mu_per_m"] = _per_cm_to_per_m(value.pop("mu_per_cm"), "mu_per_cm")
        return value

    def _box(self) -> _Box:
        return _Box.of(self.center, self.size, self.yaw)

    def corners(self) -> tuple[Point, ...]:
        """The four corners (x, y), m."""
        return self._box().corners()

    def distance_to_point(self, point: Sequence[float], *, signed: bool = False) -> float:
        """Distance (m) from ``point`` to this box (0 inside, or minus the depth if ``signed``)."""
        return point_box_distance(point, self.center, self.size, self.yaw, signed=signed)

    def distance_to(self, other: Obstacle) -> float:
        """Distance (m) between the footprints of two obstacles; 0 if they overlap or touch."""
        return self._box().box_distance(other._box())


def _check_inside_arena(obstacles: Sequence[Obstacle], arena: Point, path: str) -> None:
    w, h = arena
    for i, ob in enumerate(obstacles):
        for x, y in ob.corners():
            if not (-_TOL <= x <= w + _TOL and -_TOL <= y <= h + _TOL):
                raise ConfigError(
                    f"extends outside the arena [0, {_fmt(w)}] x [0, {_fmt(h)}] m (corner ({x:.3f}, {y:.3f}))",
                    f"{path}[{i}]",
                )


@dataclass(frozen=True)
class UnknownObstacles:
    """Obstacles drawn anew for every case, unknown to the agent (``known=False``).

    Each one: both sides drawn independently from ``size``, a yaw from ``yaw``, then a centre uniformly
    such that the whole footprint lies in ``region``, at least ``min_gap_m`` from the walls and from
    every other obstacle, and (if ``avoid_start_region``) not touching the start region; ``mu_per_m`` and
    ``height`` are drawn last. In a file ``mu_per_cm`` may replace ``mu_per_m`` (exactly one).
    """

    count: Annotated[tuple[int, int], Ge(0)] = field(default=(0, 0), metadata={"config_coerce": _int_pair})
    """(min, max) number per case, inclusive, drawn uniformly; a single integer n means (n, n)."""
    size: Annotated[Range, Gt(0)] = Range(1.0, 3.0)
    """Range of each side length, m; lo > 0."""
    mu_per_m: Annotated[Range, Ge(0)] = Range(10.0, 20.0)
    """Range of the attenuation coefficient, m^-1 (the paper's 0.1-0.2 cm^-1)."""
    height: Annotated[Range, Gt(0), Finite] = Range(1.0, 1.0)
    """Range of the height, m; lo > 0."""
    yaw: Annotated[Range, Finite] = Range(0.0, math.pi / 2)
    """Range of the yaw, rad. [0, pi/2] covers every orientation, since both sides come from ``size``."""
    region: Region | None = None
    """Where the footprints must lie, m; None (the default) = the whole arena."""
    min_gap_m: NonNegativeFloat = 0.6
    """Least distance from a footprint to the walls and to any other obstacle, m (so the robot, about
    0.5 m wide, is never walled into a pocket)."""
    avoid_start_region: bool = True
    """Keep footprints off the start region (the entrance zone is taken as surveyed)."""
    full_block_fraction: Annotated[float, Ge(0), Le(1)] = 0.0
    """Chance that a drawn obstacle is a full block (``mu_per_m`` = inf, RAD-A2C's opaque obstructions)
    instead of drawing ``mu_per_m``; 0 (the default) draws no coin at all, so other scenarios' draws are
    unchanged."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.count[0] > self.count[1]:
            raise ConfigError(f"needs 0 <= min <= max, got {self.count}", "count")

    @classmethod
    def _config_input(cls, value: Any) -> Any:
        if _gives_mu_per_cm(value):
            value = dict(value)
            r = Range.of(value.pop("mu_per_cm"), "mu_per_cm")
            value["mu_per_m"] = Range(
                _per_cm_to_per_m(r.lo, "mu_per_cm.lo"), _per_cm_to_per_m(r.hi, "mu_per_cm.hi")
            )
        return value


@dataclass(frozen=True)
class SourceComponent:
    """One component of a ``SourceSpec.mix``: a weight and its own intensity and background ranges."""

    weight: Annotated[float, Gt(0), Finite]
    """Relative weight (the components' weights need not sum to 1)."""
    intensity_cpm: Annotated[Range, Gt(0), Le(MAX_INTENSITY_CPM)]
    """Count rate at 1 m from the source, CPM; lo > 0."""
    background_cpm: Annotated[Range, Ge(0), Le(MAX_BACKGROUND_CPM)]
    """Background rate, CPM; >= 0."""

    __post_init__ = check_fields


_PAPER_INTENSITY = Range(5520.0, 5520.0)
_PAPER_BACKGROUND = Range(20.0, 20.0)


@dataclass(frozen=True)
class SourceSpec:
    """The point source. The paper's values are the defaults."""

    intensity_cpm: Annotated[Range, Gt(0), Le(MAX_INTENSITY_CPM)] = _PAPER_INTENSITY
    """Count rate at 1 m from the source (no attenuation), CPM; lo > 0."""
    background_cpm: Annotated[Range, Ge(0), Le(MAX_BACKGROUND_CPM)] = _PAPER_BACKGROUND
    """Environmental background rate, CPM; >= 0."""
    mix: tuple[SourceComponent, ...] = ()
    """A mixture instead of the two ranges (domain randomisation over physics, e.g. the paper's 5520 / 20
    CPM beside a bright site): each case picks one component by weight, then draws its intensity and
    background. Empty (the default) = the two ranges above, which must then be left at their defaults."""
    count: Annotated[tuple[int, int], Ge(0), Le(MAX_SOURCES)] = field(
        default=(1, 1), metadata={"config_coerce": _int_pair}
    )
    """How many sources a case holds, (min, max), drawn uniformly; ``count: 2`` means (2, 2). 0 = a case
    with background alone (a false-alarm test)."""
    min_separation_m: NonNegativeFloat = 2.0
    """Least distance between two sources of a case, m; at least twice the success radius when a case can
    hold several (a find must tell them apart)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.mix and (self.intensity_cpm != _PAPER_INTENSITY or self.background_cpm != _PAPER_BACKGROUND):
            raise ConfigError("give either intensity_cpm / background_cpm or mix, not both", "mix")
        if self.count[0] > self.count[1]:
            raise ConfigError(f"needs 0 <= min <= max, got {self.count}", "count")

    def single_source_dict(self, out: dict[str, Any]) -> dict[str, Any]:
        """``out`` (this spec's plain dict) without ``count`` and ``min_separation_m`` when they are the one
        source's defaults: the dict a scenario had before several sources existed, so its files keep their
        bytes."""
        if self.count == (1, 1) and self.min_separation_m == SourceSpec.min_separation_m:
            out = {k: v for k, v in out.items() if k not in ("count", "min_separation_m")}
        return out

    def sample(self, rng: np.random.Generator) -> tuple[float, float]:
        """(intensity, background) CPM of a single-source case (``sample_all``'s first source)."""
        intensities, background = self.sample_all(rng, 1)
        return intensities[0], background

    def sample_all(self, rng: np.random.Generator, n: int) -> tuple[list[float], float]:
        """(an intensity per source, the background), CPM, for ``n >= 1`` sources. Without ``mix``: one
        draw each (always, even for a fixed value), the first intensity before the background. With ``mix``:
        one draw picks the component, which all of the case's sources share, then one draw each."""
        if not self.mix:
            comp = self
        else:
            weights = np.array([c.weight for c in self.mix])
            k = int(np.searchsorted(np.cumsum(weights) / weights.sum(), float(rng.random()), side="right"))
            comp = self.mix[min(k, len(self.mix) - 1)]
        first, background = comp.intensity_cpm.sample(rng), comp.background_cpm.sample(rng)
        return [first] + [comp.intensity_cpm.sample(rng) for _ in range(n - 1)], background

    def sample_count(self, rng: np.random.Generator, at_most: int | None = None) -> int:
        """The number of sources of a case, at most ``at_most`` (a curriculum's cap; None: ``count``'s own):
        no draw when the range is one value (so single-source scenarios draw their cases as before it
        existed)."""
        lo, hi = self.count
        if at_most is not None:
            hi = min(hi, at_most)
            lo = min(lo, hi)
        return lo if lo == hi else int(rng.integers(lo, hi + 1))


# ---------------------------------------------------------------------------------------------- Case
@dataclass(frozen=True)
class CaseSource:
    """One point source of a case."""

    xy: FinitePair
    """Position, m."""
    intensity_cpm: IntensityCPM
    """Count rate at 1 m from it, CPM; > 0."""

    __post_init__ = check_fields


@dataclass(frozen=True)
class Case:
    """One fully specified episode: what an env resets to and what a test set stores.

    Validation: positions and obstacles lie in the arena and the start is not inside an obstacle. The
    clearance rules of ``Scenario`` are *not* re-checked, so a hand-written single-source case (e.g. a
    shielded source inside a box) is allowed. A case with several sources refuses two whose success discs
    overlap and a source inside an obstacle: each must be found on its own.

    Files: a single-source case reads and writes the keys ``source_xy`` and ``intensity_cpm`` (the format
    before several sources, unchanged); any other number of sources is a list ``sources`` of ``{"xy":,
    "intensity_cpm":}``.
    """

    arena: Arena
    """(W, H), m."""
    sources: tuple[CaseSource, ...]
    """The point sources, 0 to ``MAX_SOURCES``."""
    background_cpm: BackgroundCPM
    """Background rate, CPM; >= 0."""
    start_xy: tuple[float, float]
    """Robot start position, m."""
    start_yaw: FiniteFloat
    """Robot start heading, rad (sampled in [-pi, pi))."""
    success_radius_m: PositiveFloat
    """A source is found when the robot comes within this distance of it, m."""
    max_steps: Steps
    """Episode length limit, steps (decisions)."""
    dwell_s: DwellS
    """Detector dwell per measurement (one step), s."""
    obstacles: tuple[Obstacle, ...] = ()
    """All obstacles, known and unknown (``known`` tells which)."""
    scenario: str = field(default="", metadata={"optional_in_files": True})
    """Name of the scenario it was sampled from (provenance only)."""

    @classmethod
    def _config_input(cls, value: Any) -> Any:
        if isinstance(value, Mapping) and ("source_xy" in value or "intensity_cpm" in value):
            if "sources" in value:
                raise ConfigError("give either source_xy / intensity_cpm (one source) or sources, not both")
            value = dict(value)
            required, known = _single_source_keys()
            missing = [k for k in required if k not in value]
            if missing:
                for key in value:  # a misspelt key is the likelier mistake: name it, as the builder would
                    if key not in known:
                        close = difflib.get_close_matches(str(key), known, n=1)
                        hint = f" (did you mean {close[0]!r}?)" if close else ""
                        raise ConfigError(
                            f"unknown key{hint}; valid keys for Case: {', '.join(known)}", str(key)
                        )
                raise ConfigError(f"missing required field(s) of Case: {', '.join(missing)}")
            xy = convert(FinitePair, value.pop("source_xy"), "source_xy")  # errors name the file's keys
            value["sources"] = (
                CaseSource(xy, convert(IntensityCPM, value.pop("intensity_cpm"), "intensity_cpm")),
            )
        return value

    def __post_init__(self) -> None:
        check_fields(self)
        arena = self.arena
        whole = Region.whole(arena)
        n = len(self.sources)
        where = f" (case of scenario {self.scenario!r})" if self.scenario else ""
        if n > MAX_SOURCES:
            raise ConfigError(f"at most {MAX_SOURCES} sources, got {n}{where}", "sources")
        points = [(f"sources[{i}].xy" if n > 1 else "source_xy", s.xy) for i, s in enumerate(self.sources)]
        for name, p in [*points, ("start_xy", self.start_xy)]:
            if not whole.contains(p):
                raise ConfigError(
                    f"must lie in the arena [0, {_fmt(arena[0])}] x [0, {_fmt(arena[1])}] m, got {p!r}", name
                )
        _check_inside_arena(self.obstacles, arena, "obstacles")
        if n > 1:
            self._check_sources_apart(where)
        r = ROBOT_RADIUS_M
        x, y = self.start_xy
        for i, ob in enumerate(self.obstacles):
            d = ob.distance_to_point(self.start_xy, signed=True)
            if d < 0:
                raise ConfigError(f"lies inside obstacles[{i}] ({ob.name or 'unnamed'}){where}", "start_xy")
            if d < r:
                raise ConfigError(
                    f"the robot's footprint (radius {_fmt(r)} m) overlaps obstacles[{i}] ({ob.name or 'unnamed'}): "
                    f"the start {_fmt_xy(self.start_xy)} is {d:.3f} m from it{where}",
                    "start_xy",
                )
        for wall, d in (
            ("x = 0", x),
            (f"x = {_fmt(arena[0])}", arena[0] - x),
            ("y = 0", y),
            (f"y = {_fmt(arena[1])}", arena[1] - y),
        ):
            if d < r:
                raise ConfigError(
                    f"the robot's footprint (radius {_fmt(r)} m) overlaps the wall {wall}: the start "
                    f"{_fmt_xy(self.start_xy)} is {d:.3f} m from it{where}",
                    "start_xy",
                )

    def _check_sources_apart(self, where: str) -> None:
        r = self.success_radius_m
        for i, a in enumerate(self.sources):
            for j in range(i):
                d = math.dist(a.xy, self.sources[j].xy)
                if d <= 2 * r:
                    raise ConfigError(
                        f"overlaps sources[{j}]: {d:.3f} m apart, within twice the success radius "
                        f"({_fmt(2 * r)} m), so one find could count both{where}",
                        f"sources[{i}].xy",
                    )
            for k, ob in enumerate(self.obstacles):
                if ob.distance_to_point(a.xy, signed=True) < 0:
                    raise ConfigError(
                        f"lies inside obstacles[{k}] ({ob.name or 'unnamed'}): with several sources each must "
                        f"be found by coming within {_fmt(r)} m of it{where}",
                        f"sources[{i}].xy",
                    )

    # A single-source view: the task, the filter and the reports of one source read these.
    @property
    def source_xy(self) -> tuple[float, float]:
        """The position of the case's one source, m (a case with another number of sources raises)."""
        return self._single().xy

    @property
    def intensity_cpm(self) -> float:
        """The intensity of the case's one source, CPM at 1 m (a case with another number raises)."""
        return self._single().intensity_cpm

    def _single(self) -> CaseSource:
        if len(self.sources) != 1:
            raise ValueError(f"this case holds {len(self.sources)} sources, not one: read case.sources")
        return self.sources[0]

    @property
    def start_distance_m(self) -> float:
        """Start to the nearest source, m (inf without a source)."""
        return min((math.dist(self.start_xy, s.xy) for s in self.sources), default=math.inf)

    @property
    def snr(self) -> float:
        """Signal-to-noise ratio at the start: the sources' free-space rate there over the background,
        ``sum intensity_cpm / max(d, 1 m)^2 / background_cpm`` (dimensionless; obstacles are left out, so it
        describes the site, not the line of sight; 0 without a source, else inf without background). See
        docs/scenarios.md."""
        if not self.sources:
            return 0.0
        signal = sum(s.intensity_cpm / max(math.dist(self.start_xy, s.xy), 1.0) ** 2 for s in self.sources)
        return signal / self.background_cpm if self.background_cpm > 0 else math.inf

    @property
    def known_obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(ob for ob in self.obstacles if ob.known)

    @property
    def unknown_obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(ob for ob in self.obstacles if not ob.known)

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON/YAML-safe dict; ``Case.from_dict(case.to_dict()) == case`` exactly. One source is
        written as ``source_xy`` and ``intensity_cpm``, in their old places, so single-source files keep
        their bytes."""
        out = to_dict(self)
        if len(self.sources) != 1:
            return out
        one = out.pop("sources")[0]
        return {
            "arena": out.pop("arena"),
            "source_xy": one["xy"],
            "intensity_cpm": one["intensity_cpm"],
            **out,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Case:
        """A validated ``Case`` from a plain dict (raises ``ConfigError`` naming the field)."""
        return from_dict(cls, data, where)


@functools.cache
def _single_source_keys() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the required keys, every key) of a case file in the single-source format."""
    one = ("source_xy", "intensity_cpm")
    fields = dataclasses.fields(Case)
    required = tuple(
        k
        for f in fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        for k in (one if f.name == "sources" else (f.name,))
    )
    return required, tuple(f.name for f in fields) + one


# ---------------------------------------------------------------------------------------------- Scenario
@dataclass(frozen=True)
class Scenario:
    """A site: the arena, the source's ranges, known and unknown obstacles, start and source regions.

    ``None`` regions are resolved in ``__post_init__``: ``start_region`` to x [0, W], y [0, min(5, H)]
    (the paper's entrance zone), ``source_region`` and ``unknown_obstacles.region`` to the whole arena;
    after construction they are always ``Region``s.
    """

    name: Annotated[str, NonEmpty]
    """Identifier (a built-in's name is its file name)."""
    description: str = ""
    """Free text."""
    arena: Arena = (20.0, 20.0)
    """(W, H), m: the walled area x in [0, W], y in [0, H]; the entrance is the wall y = 0."""
    source: SourceSpec = SourceSpec()
    """Source intensity and background ranges."""
    obstacles: tuple[Obstacle, ...] = ()
    """Fixed obstacles, present in every case (usually ``known``)."""
    unknown_obstacles: UnknownObstacles = UnknownObstacles()
    """Obstacles drawn per case (none by default)."""
    start_region: Region | None = None
    """Where the robot may start, m; None = x [0, W], y [0, min(5, H)]."""
    source_region: Region | None = None
    """Where the source may be, m; None = the whole arena. ``sample_case`` may override it."""
    min_start_source_distance_m: NonNegativeFloat = 0.0
    """Least start-to-source distance, m."""
    success_radius_m: PositiveFloat = 0.5
    """Success when the robot is within this distance of the source, m."""
    max_steps: Steps = 150
    """Episode length limit, steps."""
    dwell_s: DwellS = 1.0
    """Detector dwell per step, s (the paper's fixed time step)."""
    clearance_m: NonNegativeFloat = 0.35
    """Least distance from a sampled start or source to any obstacle or wall, m (robot radius ~0.25 m)."""
    field: FieldSpec | None = None
    """The detector's field model (``saccl.task.fieldspec``, docs/survey.md); None = analytic."""

    def __post_init__(self) -> None:
        check_fields(self)
        arena = w, h = self.arena
        whole = Region.whole(arena)
        arena_txt = f"the arena [0, {_fmt(w)}] x [0, {_fmt(h)}] m"
        if 2 * self.clearance_m >= min(arena):
            raise ConfigError(
                f"must be < half the arena's smaller side, got {self.clearance_m!r}", "clearance_m"
            )
        if self.field is not None and self.field.model != "analytic" and self.source.count != (1, 1):
            raise ConfigError(
                f"a {self.field.model} field is of the one source that was surveyed, got {self.source.count}",
                "source.count",
            )
        if self.source.count[1] > 1 and self.source.min_separation_m <= 2 * self.success_radius_m:
            raise ConfigError(
                f"must exceed twice success_radius_m ({_fmt(2 * self.success_radius_m)} m) when a case can hold "
                f"several sources, got {self.source.min_separation_m!r}",
                "source.min_separation_m",
            )
        if self.min_start_source_distance_m > math.hypot(w, h):
            raise ConfigError(
                f"exceeds the arena's diagonal, got {self.min_start_source_distance_m!r}",
                "min_start_source_distance_m",
            )
        obstacles = self.obstacles
        _check_inside_arena(obstacles, arena, "obstacles")
        seen: set[str] = set()
        for i, ob in enumerate(obstacles):
            if ob.name is not None and ob.name in seen:
                raise ConfigError(f"duplicate obstacle name {ob.name!r}", f"obstacles[{i}].name")
            seen.add(ob.name)

        walls_ok = whole.shrink(self.clearance_m)
        start = Region((0.0, w), (0.0, min(5.0, h))) if self.start_region is None else self.start_region
        source = whole if self.source_region is None else self.source_region
        for name, region in (("start_region", start), ("source_region", source)):
            if not whole.contains_region(region):
                raise ConfigError(f"{region} must lie inside {arena_txt}", name)
            if walls_ok is None or region.intersect(walls_ok) is None:
                raise ConfigError(
                    f"{region} has no point at least clearance_m={_fmt(self.clearance_m)} m from the walls",
                    name,
                )
        object.__setattr__(self, "start_region", start)
        object.__setattr__(self, "source_region", source)

        unknown = self.unknown_obstacles
        if unknown.region is None:
            unknown = dataclasses.replace(unknown, region=whole)
        if not whole.contains_region(unknown.region):
            raise ConfigError(f"{unknown.region} must lie inside {arena_txt}", "unknown_obstacles.region")
        if unknown.count[1] > 0:
            usable = whole.shrink(unknown.min_gap_m)
            usable = usable.intersect(unknown.region) if usable is not None else None
            if usable is None or min(usable.width, usable.height) < unknown.size.lo:
                raise ConfigError(
                    f"{unknown.region}, less min_gap_m={_fmt(unknown.min_gap_m)} m from the walls, cannot hold "
                    f"a {_fmt(unknown.size.lo)} m square",
                    "unknown_obstacles.region",
                )
        object.__setattr__(self, "unknown_obstacles", unknown)

    # ------------------------------------------------------------------ properties
    @property
    def arena_region(self) -> Region:
        return Region.whole(self.arena)

    @property
    def max_obstacles(self) -> int:
        """The most obstacles a case can hold (known + the maximum unknown count): world slots needed."""
        return len(self.obstacles) + self.unknown_obstacles.count[1]

    # ------------------------------------------------------------------ sampling
    def sample_case(
        self,
        rng: np.random.Generator,
        source_region: Region | Sequence[Sequence[float]] | None = None,
        *,
        max_sources: int | None = None,
        max_tries: int = 1000,
    ) -> Case:
        """Draw one ``Case``. Deterministic given the state of ``rng`` (draw order may change between
        versions, so test sets store cases, not seeds).

        Order: the number of sources (a draw only when ``source.count`` is a range), intensity,
        background, the other sources' intensities, the unknown obstacles, then the first source and the
        start together by rejection: both at least ``clearance_m`` from every obstacle (known and unknown)
        and from the walls, and at least ``min_start_source_distance_m`` apart; then each further source by
        rejection, also ``source.min_separation_m`` from the others and ``min_start_source_distance_m``
        from the start; the start yaw is uniform in [-pi, pi). A case without a source still draws one
        intensity and the first position (unused), so the draws keep their order.

        Args:
            rng: the only source of randomness.
            source_region: overrides ``self.source_region`` for this case (e.g. a curriculum zone),
                as a ``Region`` or ``((x0, x1), (y0, y1))``; clipped to the arena.
            max_sources: at most this many sources (a curriculum's stage; None: ``source.count``).
            max_tries: source/start draws per unknown-obstacle layout (up to ``LAYOUT_TRIES`` layouts).

        Raises:
            SamplingError: the source region misses the arena or the walls' clearance, an unknown
                obstacle does not fit, or no valid source/start pair was found (e.g. a region is
                blocked by obstacles); the message gives the rejection counts.
        """
        w, h = self.arena
        c = self.clearance_m
        walls_ok = self.arena_region.shrink(c)
        assert walls_ok is not None  # checked in __post_init__
        region = self.source_region if source_region is None else Region.of(source_region, "source_region")
        clipped = region.intersect(self.arena_region)
        if clipped is None:
            raise SamplingError(
                f"source_region {region} does not overlap the arena [0, {_fmt(w)}] x [0, {_fmt(h)}] m"
            )
        src_box = clipped.intersect(walls_ok)
        if src_box is None:
            raise SamplingError(
                f"source_region {clipped} has no point at least clearance_m={_fmt(c)} m from the walls"
            )
        # The start keeps the robot's whole footprint clear, even with a clearance_m below its radius.
        c_start = max(c, ROBOT_RADIUS_M)
        start_walls = self.arena_region.shrink(c_start)
        start_box = self.start_region.intersect(start_walls) if start_walls is not None else None
        if start_box is None:
            raise SamplingError(
                f"start_region {self.start_region} has no point {_fmt(c_start)} m from the walls "
                "(the robot's footprint)"
            )

        n_sources = self.source.sample_count(rng, at_most=max_sources)
        intensities, background = self.source.sample_all(rng, max(n_sources, 1))
        dmin = self.min_start_source_distance_m
        n_layouts = LAYOUT_TRIES if self.unknown_obstacles.count[1] > 0 else 1
        rejected_source = rejected_start = rejected_distance = rejected_separation = 0
        placement_error: SamplingError | None = None
        for _ in range(n_layouts):
            try:
                unknown = self._sample_unknown(rng, max_tries)
            except SamplingError as err:  # a crowded layout (e.g. 7 big boxes): draw a new one
                placement_error = err
                continue
            obstacles = self.obstacles + unknown
            boxes = [ob._box() for ob in obstacles]
            for _ in range(max_tries):
                sx, sy = src_box.sample(rng)
                if any(b.point_distance(sx, sy) < c for b in boxes):
                    rejected_source += 1
                    continue
                px, py = start_box.sample(rng)
                if any(b.point_distance(px, py) < c_start for b in boxes):
                    rejected_start += 1
                    continue
                if n_sources > 0 and math.hypot(px - sx, py - sy) < dmin:
                    rejected_distance += 1
                    continue
                placed = [(sx, sy)][:n_sources]
                for _ in range(1, n_sources):
                    xy = self._sample_further_source(rng, src_box, boxes, placed, (px, py), FURTHER_TRIES)
                    if xy is None:
                        break
                    placed.append(xy)
                if len(placed) < n_sources:
                    rejected_separation += 1
                    continue
                yaw = float(rng.uniform(-math.pi, math.pi))
                return Case(
                    arena=self.arena,
                    sources=tuple(CaseSource(xy, i) for xy, i in zip(placed, intensities, strict=False)),
                    background_cpm=background,
                    start_xy=(px, py),
                    start_yaw=yaw,
                    success_radius_m=self.success_radius_m,
                    max_steps=self.max_steps,
                    dwell_s=self.dwell_s,
                    obstacles=obstacles,
                    scenario=self.name,
                )
        rejected = rejected_source + rejected_start + rejected_distance + rejected_separation
        if placement_error is not None and rejected == 0:
            raise placement_error
        further = (
            f", a further source not placed {_fmt(self.source.min_separation_m)} m from the others "
            f"{rejected_separation} times"
            if n_sources > 1
            else ""
        )
        raise SamplingError(
            f"scenario {self.name!r}: no valid case in {n_layouts * max_tries} tries "
            f"({n_layouts} obstacle layout(s)): source within clearance_m={_fmt(c)} m of an obstacle "
            f"{rejected_source} times (source_region {src_box}), start within clearance {rejected_start} times "
            f"(start_region {start_box}), start-source distance < {_fmt(dmin)} m {rejected_distance} times{further}; "
            "a region may be blocked by obstacles or the distance unattainable"
        )

    def _sample_further_source(self, rng, src_box, boxes, placed, start, max_tries) -> Point | None:
        """A source ``clearance_m`` from every obstacle, ``source.min_separation_m`` from ``placed`` and
        ``min_start_source_distance_m`` from ``start``, by rejection; None after ``max_tries``."""
        c, sep, dmin = self.clearance_m, self.source.min_separation_m, self.min_start_source_distance_m
        for _ in range(max_tries):
            xy = src_box.sample(rng)
            if any(b.point_distance(*xy) < c for b in boxes):
                continue
            if any(math.dist(xy, q) < sep for q in placed) or math.dist(xy, start) < dmin:
                continue
            return xy
        return None

    def _sample_unknown(self, rng: np.random.Generator, max_tries: int) -> tuple[Obstacle, ...]:
        u = self.unknown_obstacles
        lo, hi = u.count
        if hi == 0:
            return ()
        n = int(rng.integers(lo, hi + 1))
        usable = self.arena_region.shrink(u.min_gap_m)
        usable = usable.intersect(u.region) if usable is not None else None
        assert usable is not None  # checked in __post_init__
        start_box = self.start_region._box() if u.avoid_start_region else None
        others = [ob._box() for ob in self.obstacles]
        placed: list[Obstacle] = []
        for i in range(n):
            for _ in range(max_tries):
                sx, sy, yaw = u.size.sample(rng), u.size.sample(rng), u.yaw.sample(rng)
                box = _Box.of((0.0, 0.0), (sx, sy), yaw)
                ex, ey = box.half_extents_world()
                x0, x1 = usable.x[0] + ex, usable.x[1] - ex
                y0, y1 = usable.y[0] + ey, usable.y[1] - ey
                if x0 > x1 or y0 > y1:
                    continue
                u1, u2 = rng.random(2)
                cx, cy = x0 + (x1 - x0) * float(u1), y0 + (y1 - y0) * float(u2)
                box = box._replace(cx=cx, cy=cy)
                if any(box.overlaps(o) or box.box_distance(o) < u.min_gap_m for o in others):
                    continue
                if start_box is not None and box.overlaps(start_box):
                    continue
                mu = u.mu_per_m.sample(rng)
                if u.full_block_fraction > 0 and float(rng.random()) < u.full_block_fraction:
                    mu = math.inf
                ob = Obstacle(
                    center=(cx, cy),
                    size=(sx, sy),
                    yaw=yaw,
                    mu_per_m=mu,
                    height=u.height.sample(rng),
                    known=False,
                    name=f"unknown_{i}",
                )
                placed.append(ob)
                others.append(box)
                break
            else:
                raise SamplingError(
                    f"scenario {self.name!r}: could not place unknown obstacle {i} (of {n}) in {max_tries} tries "
                    f"inside unknown_obstacles.region {u.region}, {_fmt(u.min_gap_m)} m from walls and other obstacles"
                )
        return tuple(placed)

    def check_sampling(self, source_regions: Sequence[Region | None] = (None,), seed: int = 0) -> None:
        """Draw ``PROBE_CASES`` cases from each source region (None: the scenario's own) with the usual
        attempt budget; a scenario that cannot produce a case fails here, before anything is written.

        Raises:
            ConfigError: a region yields no case (the message is ``sample_case``'s, with the counts).
        """
        rng = np.random.default_rng(seed)
        for region in source_regions:
            for _ in range(PROBE_CASES):
                try:
                    self.sample_case(rng, region)
                except SamplingError as err:
                    where = "" if region is None else f" (source region {region})"
                    raise ConfigError(f"cannot produce a case{where}: {err}") from None

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON/YAML-safe dict; ``Scenario.from_dict(s.to_dict()) == s``. Without a field model the
        ``field`` key is left out, so the dicts of the scenarios that predate it are unchanged."""
        out = to_dict(self)
        if self.field is None:
            out.pop("field")
        out["source"] = self.source.single_source_dict(out["source"])
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Scenario:
        """A validated ``Scenario`` from a plain dict (raises ``ConfigError`` naming the field)."""
        return from_dict(cls, data, where)
