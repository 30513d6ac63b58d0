"""The paper's regional curriculum (section III, Fig. 1): sources first near the entrance, then farther.

The source area (the scenario's ``source_region``, by default the whole arena) is split into regions
U1..Uk, ordered by the distance of their centres from the entrance wall (y = 0). The agent trains with
sources drawn in U1 until ``episodes_per_region`` episodes have passed or the success rate over the
last ``window`` episodes of the stage reaches ``success_threshold``; then U2, ... Uk; then the whole
area until the episode budget ends.

Regions are given as fractions of the source area (so one config serves a 20 m and a 6 m arena):
``((fx0, fx1), (fy0, fy1))`` with 0 = the area's low edge and 1 = its high edge. The default is the
four equal bands in y, which the paper's Fig. 1 suggests. For a site family (``saccl.task.family``) the
area is its difficulty square, so the same regions are stages of site size (x) and clutter (y).

**Over the number of sources** (``source_counts``, for scenarios of several sources): stage k draws cases
of at most ``source_counts[k]`` sources from the whole area, then the scenario's own range ("all").
The same rules advance it.

``RegionCurriculum`` knows nothing of the env: the trainer asks for ``region`` and ``max_sources`` and
applies them with ``env.unwrapped.set_source_region(region)`` (None = the whole area) and
``set_max_sources(max_sources)`` (None = the scenario's count), and reports each finished episode with
``record(success)``. ``state_dict()`` / ``load_state_dict()`` hold plain ints and lists (safe for
``torch.load(weights_only=True)`` and JSON).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from saccl.config import ConfigError, Ge, Gt, Le, check_fields
from saccl.task.family import DIFFICULTY
from saccl.task.scenario import Region

__all__ = ["WHOLE_AREA", "CurriculumConfig", "RegionCurriculum"]

WHOLE_AREA = "all"
"""Name of the final stage (sources anywhere in the source area)."""

FracRegion = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class CurriculumConfig:
    """Regional curriculum. ``enabled`` is set by the variant (off only for plain ``sac``)."""

    enabled: bool = True
    """Train region by region; False = sources anywhere from the first episode."""
    regions: tuple[FracRegion, ...] = (
        ((0.0, 1.0), (0.0, 0.25)),
        ((0.0, 1.0), (0.25, 0.5)),
        ((0.0, 1.0), (0.5, 0.75)),
        ((0.0, 1.0), (0.75, 1.0)),
    )
    """Regions U1..Uk as ((fx0, fx1), (fy0, fy1)), fractions of the source area (0 = its low edge,
    1 = its high edge; y = 0 is the entrance side)."""
    order: tuple[int, ...] | None = None
    """Order in which the regions are visited, as indices into ``regions``; None = by the distance of
    the region centre from the entrance (y), ties by x."""
    episodes_per_region: Annotated[int, Ge(1)] = 200
    """N: episodes per region at most (the paper: 500, ``train/configs/paper.yaml``)."""
    success_threshold: Annotated[float, Gt(0), Le(1)] | None = 0.8
    """Advance early once the success rate over the last ``window`` episodes of the stage reaches this;
    None = advance only after ``episodes_per_region``."""
    window: Annotated[int, Ge(1)] = 50
    """Moving window of the success-rate rule, episodes (the stage needs this many before it can
    advance early)."""
    mode: Literal["partition", "expanding"] = "expanding"
    """``partition`` (the paper): stage k draws sources from Uk alone. ``expanding`` (default): stage k
    draws from the bounding box of U1..Uk, so earlier regions stay in the mix and are not forgotten (with
    the default y-bands this is exactly their union)."""
    source_counts: Annotated[tuple[int, ...], Ge(0)] = ()
    """Stages over the number of sources instead of regions: stage k draws cases of at most
    ``source_counts[k]`` sources (increasing), anywhere; then the scenario's own count. Empty: the
    regional stages."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.regions:
            raise ConfigError("needs at least one region", "regions")
        for i, ((x0, x1), (y0, y1)) in enumerate(self.regions):
            for lo, hi in ((x0, x1), (y0, y1)):
                if not (0.0 <= lo < hi <= 1.0):
                    raise ConfigError(
                        f"fractions must satisfy 0 <= lo < hi <= 1, got {((x0, x1), (y0, y1))}",
                        f"regions[{i}]",
                    )
        if any(b <= a for a, b in zip(self.source_counts, self.source_counts[1:], strict=False)):
            raise ConfigError(f"must increase, got {list(self.source_counts)}", "source_counts")
        if self.order is not None and sorted(self.order) != list(range(len(self.regions))):
            raise ConfigError(
                f"must be a permutation of 0..{len(self.regions) - 1}, got {list(self.order)}", "order"
            )

    def visit_order(self) -> tuple[int, ...]:
        """Indices into ``regions`` in visiting order."""
        if self.order is not None:
            return tuple(self.order)

        def key(i: int) -> tuple[float, float]:
            (x0, x1), (y0, y1) = self.regions[i]
            return ((y0 + y1) / 2, (x0 + x1) / 2)

        return tuple(sorted(range(len(self.regions)), key=key))


class RegionCurriculum:
    """Which region the next episode's source comes from.

    Args:
        cfg: the schedule.
        area: the source area in metres (normally ``scenario.source_region``); the regions are
            fractions of it.

    Stages are numbered 0..k: 0..k-1 are the regions in visiting order (named "U1".."Uk"), or the source
    counts (named "K<=n"), k is the whole area with the scenario's count ("all"). With ``cfg.enabled``
    False the curriculum starts (and stays) at stage k.
    """

    def __init__(self, cfg: CurriculumConfig, area: Region) -> None:
        self.cfg = cfg
        self.area = area
        self.regions: tuple[Region, ...] = tuple(self._to_metres(cfg.regions[i]) for i in cfg.visit_order())
        self.counts = cfg.source_counts
        self.n_stages = len(self.counts) if self.counts else len(self.regions)
        self.stage = 0 if cfg.enabled else self.n_stages
        self.episodes_in_stage = 0
        self.episodes_total = 0
        self.history: list[dict[str, Any]] = [{"stage": self.stage, "episode": 0, "reason": "start"}]
        self._window: deque[bool] = deque(maxlen=cfg.window)

    def _to_metres(self, frac: FracRegion) -> Region:
        (fx0, fx1), (fy0, fy1) = frac
        a = self.area
        return Region(
            x=(a.x[0] + fx0 * a.width, a.x[0] + fx1 * a.width),
            y=(a.y[0] + fy0 * a.height, a.y[0] + fy1 * a.height),
        )

    # ------------------------------------------------------------------ queries
    @property
    def finished(self) -> bool:
        """True in the whole-area stage."""
        return self.stage >= self.n_stages

    @property
    def max_sources(self) -> int | None:
        """The current stage's cap on the number of sources (None: the scenario's count)."""
        return None if self.finished or not self.counts else self.counts[self.stage]

    @property
    def region(self) -> Region | None:
        """The current source region (m), or None for the whole area."""
        if self.finished or self.counts:
            return None
        if self.cfg.mode == "partition":
            return self.regions[self.stage]
        seen = self.regions[: self.stage + 1]
        return Region(
            x=(min(r.x[0] for r in seen), max(r.x[1] for r in seen)),
            y=(min(r.y[0] for r in seen), max(r.y[1] for r in seen)),
        )

    @property
    def stage_name(self) -> str:
        """ "U1".."Uk", "K<=n" or "all"."""
        if self.finished:
            return WHOLE_AREA
        return f"K<={self.counts[self.stage]}" if self.counts else f"U{self.stage + 1}"

    @property
    def success_rate(self) -> float:
        """Success rate over the stage's moving window (NaN before the first episode of the stage)."""
        return sum(self._window) / len(self._window) if self._window else math.nan

    # ------------------------------------------------------------------ updates
    def record(self, success: bool) -> bool:
        """Count one finished episode; returns True if this moved the curriculum to the next stage."""
        self.episodes_total += 1
        if self.finished:
            return False
        self.episodes_in_stage += 1
        self._window.append(bool(success))
        cfg = self.cfg
        reason = None
        if (
            cfg.success_threshold is not None
            and len(self._window) >= cfg.window
            and self.success_rate >= cfg.success_threshold
        ):
            reason = (
                f"success {self.success_rate:.2f} >= {cfg.success_threshold:g} over {cfg.window} episodes"
            )
        elif self.episodes_in_stage >= cfg.episodes_per_region:
            reason = f"{cfg.episodes_per_region} episodes"
        if reason is None:
            return False
        self.stage += 1
        self.episodes_in_stage = 0
        self._window.clear()
        self.history.append({"stage": self.stage, "episode": self.episodes_total, "reason": reason})
        return True

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "episodes_in_stage": self.episodes_in_stage,
            "episodes_total": self.episodes_total,
            "window": [bool(s) for s in self._window],
            "history": [dict(h) for h in self.history],
            "n_regions": self.n_stages,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["n_regions"]) != self.n_stages:
            raise ValueError(f"curriculum state has {state['n_regions']} stages, this config {self.n_stages}")
        self.stage = int(state["stage"])
        self.episodes_in_stage = int(state["episodes_in_stage"])
        self.episodes_total = int(state["episodes_total"])
        self._window = deque((bool(s) for s in state["window"]), maxlen=self.cfg.window)
        self.history = [dict(h) for h in state["history"]]

    def describe(self) -> str:
        """One line per stage, for logs."""
        if self.counts:
            return "; ".join(f"K<={n}: at most {n} source(s)" for n in self.counts) + f"; then {WHOLE_AREA}"
        show = _difficulty if self.area == DIFFICULTY else str
        parts = [f"U{i + 1}: {show(r)}" for i, r in enumerate(self.regions)]
        mode = "" if self.cfg.mode == "partition" else " (expanding: stage k draws from U1..Uk)"
        return "; ".join(parts) + f"; then {WHOLE_AREA}: {show(self.area)}{mode}"


def _difficulty(r: Region) -> str:
    """A region of a site family's difficulty square, in its own words."""
    return f"size {r.x[0]:g}-{r.x[1]:g}, clutter {r.y[0]:g}-{r.y[1]:g}"
