"""Site families: scenarios whose site itself is drawn for every case.

A ``Scenario`` fixes the arena and draws the rest; a ``SiteFamily`` also draws the arena (5-50 m a side,
corridors up to 1:4 by default), interior walls with doorways, known and unknown boxes and thin plates,
then a source and a start anywhere in the site. What it returns is an ordinary ``Case``, so envs, test
sets and evaluation treat it like any other. Files say ``kind: family`` (docs/scenarios.md, "Site
families"); ``load_scenario`` reads both kinds.

**Difficulty.** ``sample_case(rng, source_region)`` takes, for a family, a region of the *difficulty
square* ``DIFFICULTY`` = [0, 1] x [0, 1] instead of metres: x is the site's size (0 = the smallest long
side, 1 = the largest, on a log scale), y its clutter (0 = each count at its minimum, 1 = at its maximum).
So the regional curriculum (``saccl.training.curriculum``), whose regions are fractions of the source
area, becomes a curriculum over size and clutter with no change: its default y-bands grow the clutter.

**Reachability by construction.** Every box and plate keeps ``min_gap_m`` (at least twice the robot's
radius) from the walls, the interior walls and every other obstacle, and doorways are at least that
wide, so the free space is one connected piece and any start reaches any source
(``tests/test_family.py`` checks it on a grid).

Units: metres, radians, CPM, m^-1. No MuJoCo here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np

from saccl.config import (
    ConfigError,
    Ge,
    Gt,
    Le,
    NonEmpty,
    NonNegativeFloat,
    PositiveFloat,
    check_fields,
    from_dict,
    to_dict,
)
from saccl.task.scenario import (
    MAX_ARENA_M,
    MAX_STEPS,
    PROBE_CASES,
    ROBOT_RADIUS_M,
    Case,
    CaseSource,
    DwellS,
    Obstacle,
    Range,
    Region,
    SamplingError,
    SourceSpec,
    Steps,
    _Box,
    _int_pair,
)

__all__ = ["DIFFICULTY", "InteriorWalls", "ObstacleGroup", "SiteFamily"]

DIFFICULTY = Region((0.0, 1.0), (0.0, 1.0))
"""The difficulty square a family's ``source_region`` stands for: x the site size, y the clutter."""
PLACE_TRIES = 50  # positions tried per obstacle before it is left out (a full small site)
PAIR_TRIES = 2000  # source/start draws per case
DOOR_END_M = 0.3  # least length of wall between a doorway and the wall's end, m


def _check_count(obj: Any) -> None:
    """``check_fields``, then ``count`` as an ordered (min, max) pair."""
    check_fields(obj)
    if obj.count[0] > obj.count[1]:
        raise ConfigError(f"needs 0 <= min <= max, got {obj.count}", "count")


@dataclass(frozen=True)
class ObstacleGroup:
    """One kind of obstacle drawn per case: boxes, plates, known or unknown.

    Each one: its two sides from ``length_m`` and ``width_m`` (a plate: its length and its thickness), capped
    at ``max_side_fraction`` of the arena's shorter side; a yaw uniform in [0, pi); a centre uniform where its
    footprint keeps ``SiteFamily.min_gap_m`` from the walls and every obstacle placed before it. One that finds
    no such place in ``PLACE_TRIES`` draws is left out (small sites hold fewer boxes)."""

    name: Annotated[str, NonEmpty]
    """Label; the obstacles are named ``<name>_<i>``."""
    count: Annotated[tuple[int, int], Ge(0)] = field(default=(0, 0), metadata={"config_coerce": _int_pair})
    """(min, max) per case, inclusive; the clutter level picks where in it (a uniform draw at full range)."""
    length_m: Annotated[Range, Gt(0)] = Range(1.0, 5.0)
    """First side, m."""
    width_m: Annotated[Range, Gt(0)] = Range(1.0, 5.0)
    """Second side, m (a plate's thickness)."""
    mu_per_m: Annotated[Range, Ge(0)] = Range(10.0, 50.0)
    """Attenuation coefficient, m^-1, when not a full block."""
    full_block_fraction: Annotated[float, Ge(0), Le(1)] = 0.0
    """Chance that one is a full block (mu = inf)."""
    known: bool = False
    """Whether the agent's map holds them (the belief's filter and planner see known obstacles only)."""
    max_side_fraction: Annotated[float, Gt(0), Le(1)] = 0.4
    """Cap on each side as a fraction of the arena's shorter side."""

    __post_init__ = _check_count


@dataclass(frozen=True)
class InteriorWalls:
    """Known walls across the arena's long axis, each with one doorway, splitting it into rooms.

    They lie at least ``min_room_m`` from the end walls and from each other; a site too short for ``n``
    of them gets fewer. Walls are known: a building's plan is the boundary information the paper assumes."""

    count: Annotated[tuple[int, int], Ge(0)] = field(default=(0, 0), metadata={"config_coerce": _int_pair})
    """(min, max) per case, inclusive; the clutter level picks where in it."""
    thickness_m: Annotated[float, Gt(0), Le(1)] = 0.2
    """Wall thickness, m."""
    mu_per_m: Annotated[Range, Ge(0)] = Range(10.0, 30.0)
    """Attenuation coefficient, m^-1 (0.2 m at 10-30 m^-1 lets through e^-2 to e^-6)."""
    doorway_m: Annotated[Range, Gt(0)] = Range(1.0, 2.0)
    """Doorway width, m."""
    min_room_m: Annotated[float, Gt(0)] = 3.0
    """Least depth of a room along the long axis, m."""

    __post_init__ = _check_count


@dataclass(frozen=True)
class SiteFamily:
    """A family of walled sites, one drawn per case (see the module docstring).

    Order of the draws in ``sample_case``: the size level and the clutter level (uniform in the given
    region of ``DIFFICULTY``), the long side (log-uniform in ``side_m`` at the size level), the aspect ratio
    and whether the long side is x or y, intensity and background, the interior walls, each obstacle
    group in order, then source and start together by rejection, then the start yaw.
    """

    name: Annotated[str, NonEmpty]
    """Identifier (a built-in's name is its file name)."""
    kind: Literal["family"] = "family"
    """Marks a family in files (scenarios have no ``kind``)."""
    description: str = ""
    """Free text."""
    side_m: Annotated[Range, Gt(0), Le(MAX_ARENA_M)] = Range(5.0, 50.0)
    """The arena's longer side, m, drawn log-uniformly: small and large sites are equally common."""
    aspect: Annotated[Range, Ge(1)] = Range(1.0, 4.0)
    """Long side over short side, uniform; the short side is never under ``min_side_m``."""
    min_side_m: Annotated[float, Gt(0)] = 5.0
    """Least short side, m."""
    source: SourceSpec = SourceSpec()
    """Source intensity and background (ranges or a mix), as in a scenario."""
    walls: InteriorWalls = InteriorWalls()
    """Interior walls with doorways (none by default)."""
    obstacles: tuple[ObstacleGroup, ...] = ()
    """What is drawn inside, in order."""
    min_gap_m: Annotated[float, Ge(2 * ROBOT_RADIUS_M)] = 1.0
    """Least distance between obstacles, and from an obstacle to a wall, m (at least the robot's width)."""
    clearance_m: NonNegativeFloat = 0.35
    """Least distance from a source to any obstacle or wall, m."""
    start_clearance_m: Annotated[float, Ge(ROBOT_RADIUS_M)] = 0.4
    """Least distance from a start to any obstacle or wall, m."""
    min_start_source_distance_m: NonNegativeFloat = 10.0
    """Least start-to-source distance, m, but never more than ``min_start_source_fraction`` of the diagonal."""
    min_start_source_fraction: Annotated[float, Ge(0), Le(1)] = 0.3
    """Cap on the least start-to-source distance, as a fraction of the arena's diagonal."""
    success_radius_m: PositiveFloat = 0.5
    """Success when the robot is within this distance of the source, m."""
    steps_per_m: Annotated[float, Gt(0)] = 3.75
    """Step limit per metre of W + H (150 in 20 m x 20 m, the paper's); see ``steps_for``."""
    m2_per_step: Annotated[float, Gt(0)] = 4.0
    """Area per step, m^2: a large site gets at least the time to sweep it in lanes 4 m apart at 1 m/s
    (625 steps in 50 m x 50 m); see ``steps_for``."""
    min_steps: Steps = 150
    """Least step limit, steps."""
    dwell_s: DwellS = 1.0
    """Detector dwell per step, s."""

    def __post_init__(self) -> None:
        check_fields(self)
        if self.source.count != (1, 1):  # a site family places one source; scenarios place several
            raise ConfigError(f"a site family draws one source, got {self.source.count}", "source.count")
        if self.side_m.lo < self.min_side_m:
            raise ConfigError(
                f"must be >= min_side_m={self.min_side_m:g} m, got {self.side_m.lo:g}", "side_m"
            )
        if 2 * self.clearance_m >= self.min_side_m:
            raise ConfigError(f"must be < half of min_side_m, got {self.clearance_m!r}", "clearance_m")
        if self.walls.count[1] and self.walls.doorway_m.lo < self.min_gap_m:
            raise ConfigError(
                f"must be >= min_gap_m={self.min_gap_m:g} m (the robot must pass), got {self.walls.doorway_m.lo:g}",
                "walls.doorway_m",
            )
        names = [g.name for g in self.obstacles]
        if len(set(names)) != len(names):
            raise ConfigError(f"group names must be unique, got {names}", "obstacles")

    # ------------------------------------------------------------------ what the rest of saccl asks
    @property
    def source_region(self) -> Region:
        """The whole difficulty square (a curriculum stage narrows it)."""
        return DIFFICULTY

    @property
    def max_obstacles(self) -> int:
        """The most obstacles a case can hold (two segments per interior wall): world slots needed."""
        return 2 * self.walls.count[1] + sum(g.count[1] for g in self.obstacles)

    @property
    def max_steps(self) -> int:
        """The step limit of the largest site."""
        return self.steps_for((self.side_m.hi, self.side_m.hi))

    @property
    def field(self) -> None:
        """Families use the analytic field (a survey belongs to one site)."""
        return None

    def steps_for(self, arena: Sequence[float]) -> int:
        """The step limit of an arena (W, H) in m: ``max(min_steps, ceil(steps_per_m (W + H)),
        ceil(W H / m2_per_step))``: 150 up to 20 m x 20 m, 225 in 30 m x 30 m, 625 in 50 m x 50 m."""
        w, h = arena
        steps = max(
            self.min_steps, math.ceil(self.steps_per_m * (w + h)), math.ceil(w * h / self.m2_per_step)
        )
        return int(min(MAX_STEPS, steps))

    # ------------------------------------------------------------------ sampling
    def sample_case(
        self,
        rng: np.random.Generator,
        source_region: Region | Sequence[Sequence[float]] | None = None,
        *,
        max_sources: int | None = None,
    ) -> Case:
        """Draw one ``Case``; ``source_region`` is a region of ``DIFFICULTY`` (None: all of it). A family
        places one source, so a ``max_sources`` cap (``Scenario.sample_case``'s) below one is refused.

        Raises:
            SamplingError: the region misses the difficulty square, no source/start pair was found, or
                ``max_sources`` is 0.
        """
        if max_sources is not None and max_sources < 1:
            raise SamplingError(
                f"family {self.name!r} places one source per case, got max_sources={max_sources}"
            )
        level = DIFFICULTY if source_region is None else Region.of(source_region, "source_region")
        level = level.intersect(DIFFICULTY)
        if level is None:
            raise SamplingError(
                f"family {self.name!r}: difficulty region {source_region} misses {DIFFICULTY}"
            )
        size_u, clutter = level.sample(rng)
        lo, hi = self.side_m.lo, self.side_m.hi
        long_side = lo * (hi / lo) ** size_u
        short_side = min(long_side, max(self.min_side_m, long_side / self.aspect.sample(rng)))
        x_long = bool(rng.random() < 0.5)
        arena = (long_side, short_side) if x_long else (short_side, long_side)
        intensity, background = self.source.sample(rng)
        obstacles = self._walls(rng, arena, x_long, clutter)
        for group in self.obstacles:
            obstacles += self._group(rng, group, arena, clutter, obstacles)
        source, start = self._pair(rng, arena, obstacles)
        return Case(
            arena=arena,
            sources=(CaseSource(source, intensity),),
            background_cpm=background,
            start_xy=start,
            start_yaw=float(rng.uniform(-math.pi, math.pi)),
            success_radius_m=self.success_radius_m,
            max_steps=self.steps_for(arena),
            dwell_s=self.dwell_s,
            obstacles=tuple(obstacles),
            scenario=self.name,
        )

    def _walls(
        self, rng: np.random.Generator, arena: tuple[float, float], x_long: bool, clutter: float
    ) -> list[Obstacle]:
        spec = self.walls
        n = _count(spec.count, clutter)
        length, across = arena if x_long else arena[::-1]
        room, t = spec.min_room_m, spec.thickness_m
        n = min(n, max(0, int((length - room) // (room + t))))  # what fits
        if n == 0:
            return []
        # n positions along the long axis, rooms of at least `room`: spread the slack uniformly.
        slack = length - (n + 1) * room - n * t
        cuts = np.sort(rng.random(n)) * slack
        out: list[Obstacle] = []
        for i in range(n):
            along = room * (i + 1) + t * i + float(cuts[i]) + t / 2
            door = min(spec.doorway_m.sample(rng), across - 2 * DOOR_END_M)
            door_lo = DOOR_END_M + float(rng.random()) * (across - 2 * DOOR_END_M - door)
            mu = spec.mu_per_m.sample(rng)
            for j, (a, b) in enumerate(((0.0, door_lo), (door_lo + door, across))):
                if b - a <= 1e-6:
                    continue
                mid = (a + b) / 2
                center = (along, mid) if x_long else (mid, along)
                size = (t, b - a) if x_long else (b - a, t)
                out.append(
                    Obstacle(center=center, size=size, mu_per_m=mu, known=True, name=f"wall_{i}{'ab'[j]}")
                )
        return out

    def _group(
        self,
        rng: np.random.Generator,
        group: ObstacleGroup,
        arena: tuple[float, float],
        clutter: float,
        placed: Sequence[Obstacle],
    ) -> list[Obstacle]:
        n = _count(group.count, clutter)
        gap = self.min_gap_m
        cap = group.max_side_fraction * min(arena)
        others = [ob._box() for ob in placed]
        out: list[Obstacle] = []
        for i in range(n):
            sx, sy = min(cap, group.length_m.sample(rng)), min(cap, group.width_m.sample(rng))
            yaw = float(rng.uniform(0.0, math.pi))
            mu = group.mu_per_m.sample(rng)
            if group.full_block_fraction > 0 and float(rng.random()) < group.full_block_fraction:
                mu = math.inf
            box = _Box.of((0.0, 0.0), (sx, sy), yaw)
            ex, ey = box.half_extents_world()
            x0, x1, y0, y1 = gap + ex, arena[0] - gap - ex, gap + ey, arena[1] - gap - ey
            if x0 > x1 or y0 > y1:
                continue
            for _ in range(PLACE_TRIES):
                u, v = rng.random(2)
                box = box._replace(cx=x0 + (x1 - x0) * float(u), cy=y0 + (y1 - y0) * float(v))
                if all(box.box_distance(o) >= gap for o in others):
                    break
            else:
                continue
            out.append(
                Obstacle(
                    center=(box.cx, box.cy),
                    size=(sx, sy),
                    yaw=yaw,
                    mu_per_m=mu,
                    known=group.known,
                    name=f"{group.name}_{i}",
                )
            )
            others.append(box)
        return out

    def _pair(
        self, rng: np.random.Generator, arena: tuple[float, float], obstacles: Sequence[Obstacle]
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        boxes = [ob._box() for ob in obstacles]
        dmin = min(self.min_start_source_distance_m, self.min_start_source_fraction * math.hypot(*arena))
        src_area = Region.whole(arena).shrink(self.clearance_m)
        start_area = Region.whole(arena).shrink(self.start_clearance_m)
        assert src_area is not None and start_area is not None  # min_side_m > 2 clearances
        for _ in range(PAIR_TRIES):
            s = src_area.sample(rng)
            p = start_area.sample(rng)
            if math.dist(s, p) < dmin:
                continue
            if any(b.point_distance(*s) < self.clearance_m for b in boxes):
                continue
            if any(b.point_distance(*p) < self.start_clearance_m for b in boxes):
                continue
            return s, p
        raise SamplingError(
            f"family {self.name!r}: no source/start pair {dmin:.2f} m apart and clear of the obstacles in "
            f"{PAIR_TRIES} draws in a {arena[0]:.1f} m x {arena[1]:.1f} m site"
        )

    def check_sampling(self, source_regions: Sequence[Region | None] = (None,), seed: int = 0) -> None:
        """Draw a few cases from each difficulty region; a family that cannot produce one fails here."""
        rng = np.random.default_rng(seed)
        for region in source_regions:
            for _ in range(PROBE_CASES):
                try:
                    self.sample_case(rng, region)
                except SamplingError as err:
                    raise ConfigError(f"cannot produce a case: {err}") from None

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON/YAML-safe dict; ``SiteFamily.from_dict(f.to_dict()) == f``. Its one source is written
        as before several existed (``SourceSpec.single_source_dict``)."""
        out = to_dict(self)
        out["source"] = self.source.single_source_dict(out["source"])
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> SiteFamily:
        return from_dict(cls, data, where)


def _count(bounds: tuple[int, int], clutter: float) -> int:
    """``lo + floor(clutter * (hi - lo + 1))``, at most ``hi``: uniform over [lo, hi] for a uniform clutter."""
    lo, hi = bounds
    return min(hi, lo + int(clutter * (hi - lo + 1)))
