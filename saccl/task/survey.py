"""Radiation surveys: the ``saccl-survey v1`` CSV format (docs/survey.md), reading, writing, fitting.

A survey is a set of readings taken before a search: each at a point (x_m, y_m) of the arena or at a
distance r_m from the source (a radial profile), in CPM, with its dwell time, and a ``profile`` label:
``free`` (nothing between source and detector: these fit Eq. 18), the name of the one obstacle it was
taken behind (these fit that obstacle's mu * thickness), or ``scene`` (taken in the site's own layout:
these make the measured map and do not enter the fit).

Every problem in a file is a ``ConfigError`` naming the file and the line.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saccl.config import ConfigError, convert
from saccl.estimation.fieldfit import FieldFit, fit_survey_model
from saccl.safeio import read_text_bounded
from saccl.task.scenario import Obstacle

FORMAT_LINE = "# saccl-survey v1"
COLUMNS = ("x_m", "y_m", "r_m", "cpm", "dwell_s", "profile")
META_KEYS = ("name", "description", "source_xy", "arena", "dwell_s", "obstacles")
DEFAULT_DWELL_S = 60.0  # a CPM meter's natural count time, s
MAX_SURVEY_BYTES = 8 * 1024 * 1024
_META_RE = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:(.*)$")
FREE, SCENE = "free", "scene"


@dataclass(frozen=True)
class Survey:
    """Readings of one survey (arrays of equal length N; NaN where a row gave no such value).

    Attributes:
        xy_m: (N, 2) positions, m (NaN rows: radial-profile readings, r only).
        r_m: (N,) distance to the source, m (from the row, or from xy and ``source_xy``; NaN if unknown).
        cpm: (N,) readings, CPM.
        dwell_s: (N,) counting times, s.
        profile: per row ``free``, ``scene`` or an obstacle's name.
        lines: the file line of each row (1-based), for messages.
        source_xy: the source position if the file states it, m.
        arena: (W, H) if the file states it, m.
        obstacles: the obstacle layout of the site (scenario format), if stated.
    """

    xy_m: np.ndarray
    r_m: np.ndarray
    cpm: np.ndarray
    dwell_s: np.ndarray
    profile: tuple[str, ...]
    lines: tuple[int, ...] = ()
    name: str = ""
    description: str = ""
    source_xy: tuple[float, float] | None = None
    arena: tuple[float, float] | None = None
    obstacles: tuple[Obstacle, ...] = ()
    path: str = field(default="", compare=False)

    def __len__(self) -> int:
        return int(self.cpm.size)

    @property
    def has_xy(self) -> np.ndarray:
        return np.isfinite(self.xy_m[:, 0])

    @property
    def free(self) -> np.ndarray:
        return np.array([p == FREE for p in self.profile])

    def check_lines(self, lines: Sequence[int]) -> None:
        """Raise ``ValueError`` naming the first ten of ``lines`` that hold no reading, if any."""
        bad = sorted(set(lines) - set(self.lines))
        if bad:
            more = f" and {len(bad) - 10} more" if len(bad) > 10 else ""
            raise ValueError(f"no reading on line(s) {', '.join(map(str, bad[:10]))}{more}")

    def fit(
        self, exclude_within_m: float = 1.0, exclude_rows: Sequence[int] = (), r_min_m: float = 0.1
    ) -> FieldFit:
        """Eq. 18 (and each obstacle profile's tau) by Poisson ML over the rows with a distance.

        Args:
            exclude_within_m: leave out readings closer than this to the source, m.
            exclude_rows: file lines to leave out.
        Raises:
            ValueError: too few usable rows, or ``exclude_rows`` names a line without a reading (the
                message says which).
        """
        usable = np.isfinite(self.r_m) & np.array([p != SCENE for p in self.profile])
        self.check_lines(exclude_rows)
        lines = np.asarray(self.lines)
        ex = np.isin(lines, list(exclude_rows))[usable]
        fit = fit_survey_model(
            self.r_m[usable],
            self.cpm[usable],
            self.dwell_s[usable],
            profile=[p for p, u in zip(self.profile, usable, strict=True) if u],
            exclude_within_m=exclude_within_m,
            exclude=ex,
            r_min_m=r_min_m,
        )
        used = np.zeros(len(self), dtype=bool)
        used[usable] = fit.used
        object.__setattr__(fit, "used", used)
        return fit


# ---------------------------------------------------------------------------------------------- reading
def _err(message: str, source: Path | str, line: int | None = None, column: str = "") -> ConfigError:
    where = f"line {line}" if line is not None else ""
    if column:
        where = f"{where}: {column}" if where else column
    return ConfigError(message, where, str(source))


def _number(text: str, column: str, source: Path, line: int) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _err(f"not a number: {text[:40]!r}", source, line, column) from None
    if math.isnan(v):
        raise _err("is NaN", source, line, column)
    if math.isinf(v):
        raise _err("is infinite", source, line, column)
    return v


def _meta_value(key: str, raw: str, source: Path, line: int) -> Any:
    raw = raw.strip()
    if key in ("name", "description"):
        return raw
    try:
        value = json.loads(raw)
    except json.JSONDecodeError as err:
        raise _err(f"{key}: not valid JSON ({err.msg}): {raw[:60]!r}", source, line) from None
    try:
        if key in ("source_xy", "arena"):
            v = convert(tuple[float, float], value, key)
            if not all(math.isfinite(c) for c in v) or (key == "arena" and min(v) <= 0):
                raise ConfigError(
                    f"must be 2 finite numbers{' > 0' if key == 'arena' else ''}, got {value!r}", key
                )
            return v
        if key == "dwell_s":
            v = convert(float, value, key)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"must be > 0 s, got {value!r}", key)
            return v
        return convert(tuple[Obstacle, ...], value, key)
    except ConfigError as err:
        raise ConfigError(err.message, f"line {line}: {err.path}", str(source)) from None


def _split_file(
    lines: list[str], source: Path
) -> tuple[dict[str, Any], list[str], list[tuple[int, list[str]]]]:
    """The metadata, the checked header and the (line number, cells) data rows of a survey file's lines."""
    meta: dict[str, Any] = {}
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    for i, raw in enumerate(lines[1:], start=2):
        s = raw.strip()
        if not s or s.startswith("##"):
            continue
        if s.startswith("#"):
            m = _META_RE.match(s)
            if m is None:
                continue  # a free comment
            key = m.group(1)
            if key not in META_KEYS:
                raise _err(
                    f"unknown metadata key {key!r}; valid: {', '.join(META_KEYS)} (start free comments with '##')",
                    source,
                    i,
                )
            if key in meta:
                raise _err(f"duplicate metadata key {key!r}", source, i)
            meta[key] = _meta_value(key, m.group(2), source, i)
            continue
        cells = next(csv.reader(io.StringIO(raw)))
        cells = [c.strip() for c in cells]
        if header is None:
            header, header_line = cells, i
            unknown = [c for c in cells if c not in COLUMNS]
            if unknown:
                raise _err(f"unknown column(s) {unknown}; valid: {', '.join(COLUMNS)}", source, i)
            dup = sorted({c for c in cells if cells.count(c) > 1})
            if dup:
                raise _err(f"duplicate column(s) {dup}", source, i)
            if "cpm" not in cells:
                raise _err("missing column 'cpm'", source, i)
            if ("x_m" in cells) != ("y_m" in cells):
                raise _err("x_m and y_m come together", source, i)
            if "x_m" not in cells and "r_m" not in cells:
                raise _err("missing position columns: need x_m and y_m, or r_m (or both)", source, i)
            continue
        rows.append((i, cells))
    if header is None:
        raise _err("no header row (e.g. 'x_m,y_m,cpm,dwell_s')", source)
    if not rows:
        raise _err("no data rows", source, header_line)

    return meta, header, rows


def _check_obstacles_inside(obstacles: Sequence[Any], arena_wh: Any, source: Path) -> None:
    if arena_wh is None:
        return
    for j, ob in enumerate(obstacles):
        for cx, cy in ob.corners():
            if not (-1e-9 <= cx <= arena_wh[0] + 1e-9 and -1e-9 <= cy <= arena_wh[1] + 1e-9):
                raise _err(f"obstacles[{j}] ({ob.name or 'unnamed'}) extends outside the arena", source)


def load_survey(path: str | Path, arena: Sequence[float] | None = None) -> Survey:
    """Read a ``saccl-survey v1`` CSV (docs/survey.md).

    Args:
        path: the file.
        arena: (W, H) m to check the points against, if the file states none.
    Raises:
        ConfigError: naming the file and the line: a missing or wrong version line, an unknown metadata
            key or column, missing columns, a row with the wrong number of cells, a value that is not a
            number, NaN, infinite, a negative reading, a dwell <= 0, a row with neither (x_m, y_m) nor r_m,
            a point outside the arena, no data rows.
    """
    source = Path(path)
    if not source.is_file():
        raise ConfigError("survey file not found", "", str(source))
    text = read_text_bounded(source, MAX_SURVEY_BYTES)
    lines = text.splitlines()
    if not lines or lines[0].strip() != FORMAT_LINE:
        first = lines[0].strip()[:40] if lines else ""
        raise _err(f"the first line must be {FORMAT_LINE!r} (got {first!r})", source, 1)
    meta, header, rows = _split_file(lines, source)
    arena_wh = meta.get("arena") or (tuple(float(v) for v in arena) if arena is not None else None)
    src = meta.get("source_xy")
    default_dwell = meta.get("dwell_s", DEFAULT_DWELL_S)
    n = len(rows)
    xy = np.full((n, 2), np.nan)
    r = np.full(n, np.nan)
    cpm = np.empty(n)
    dwell = np.full(n, default_dwell)
    profile: list[str] = []
    col = {c: k for k, c in enumerate(header)}
    obstacle_names = {ob.name for ob in meta.get("obstacles", ()) if ob.name}
    for k, (line, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise _err(
                f"{len(cells)} cells, the header has {len(header)} ({', '.join(header)})", source, line
            )

        def cell(name: str, cells: list[str] = cells) -> str:
            return cells[col[name]] if name in col else ""

        for name in ("x_m", "y_m", "r_m", "cpm", "dwell_s"):
            txt = cell(name)
            if not txt:
                continue
            v = _number(txt, name, source, line)
            if name == "cpm":
                if v < 0:
                    raise _err(f"negative reading {v!r} CPM (a count rate is >= 0)", source, line, name)
                cpm[k] = v
            elif name == "dwell_s":
                if v <= 0:
                    raise _err(f"must be > 0 s, got {v!r}", source, line, name)
                dwell[k] = v
            elif name == "r_m":
                if v < 0:
                    raise _err(f"must be >= 0 m, got {v!r}", source, line, name)
                r[k] = v
            else:
                xy[k, 0 if name == "x_m" else 1] = v
        if not cell("cpm"):
            raise _err("missing value", source, line, "cpm")
        has_x, has_y = bool(cell("x_m")), bool(cell("y_m"))
        if has_x != has_y:
            raise _err("give both x_m and y_m, or neither", source, line)
        if not has_x and not cell("r_m"):
            raise _err("no position: give x_m and y_m, or r_m", source, line)
        if has_x:
            if arena_wh is not None and not (0 <= xy[k, 0] <= arena_wh[0] and 0 <= xy[k, 1] <= arena_wh[1]):
                raise _err(
                    f"point ({xy[k, 0]:g}, {xy[k, 1]:g}) lies outside the arena [0, {arena_wh[0]:g}] x "
                    f"[0, {arena_wh[1]:g}] m",
                    source,
                    line,
                )
            if src is not None:
                d = math.hypot(xy[k, 0] - src[0], xy[k, 1] - src[1])
                if cell("r_m") and abs(d - r[k]) > 0.01:
                    raise _err(
                        f"r_m = {r[k]:g} m disagrees with the distance {d:.3f} m of (x_m, y_m) to source_xy",
                        source,
                        line,
                    )
                r[k] = d
        label = cell("profile") or (SCENE if has_x else FREE)
        if label not in (FREE, SCENE) and obstacle_names and label not in obstacle_names:
            raise _err(
                f"profile {label!r} names no obstacle of the survey ({', '.join(sorted(obstacle_names))}; "
                f"or '{FREE}', '{SCENE}')",
                source,
                line,
                "profile",
            )
        profile.append(label)
    _check_obstacles_inside(meta.get("obstacles", ()), arena_wh, source)
    return Survey(
        xy_m=xy,
        r_m=r,
        cpm=cpm,
        dwell_s=dwell,
        profile=tuple(profile),
        lines=tuple(line for line, _ in rows),
        name=meta.get("name", ""),
        description=meta.get("description", ""),
        source_xy=src,
        arena=arena_wh,
        obstacles=tuple(meta.get("obstacles", ())),
        path=str(source),
    )


# ---------------------------------------------------------------------------------------------- writing
def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v))


def survey_to_text(survey: Survey, comments: Sequence[str] = ()) -> str:
    """The survey as ``saccl-survey v1`` text (loads back to an equal survey)."""
    out = [FORMAT_LINE]
    out += [f"## {c}" for c in comments]
    if survey.name:
        out.append(f"# name: {survey.name}")
    if survey.description:
        out.append(f"# description: {survey.description}")
    if survey.source_xy is not None:
        out.append(f"# source_xy: {json.dumps(list(survey.source_xy))}")
    if survey.arena is not None:
        out.append(f"# arena: {json.dumps(list(survey.arena))}")
    if survey.obstacles:
        from saccl.config import to_dict

        obs = [{k: v for k, v in to_dict(ob).items() if v is not None} for ob in survey.obstacles]
        out.append(f"# obstacles: {json.dumps(obs)}")
    out.append(",".join(COLUMNS))
    for k in range(len(survey)):
        has_xy = bool(np.isfinite(survey.xy_m[k, 0]))
        cells = [
            _fmt(survey.xy_m[k, 0]),
            _fmt(survey.xy_m[k, 1]),
            "" if has_xy else _fmt(survey.r_m[k]),
            _fmt(survey.cpm[k]),
            _fmt(survey.dwell_s[k]),
            survey.profile[k],
        ]
        out.append(",".join(cells))
    return "\n".join(out) + "\n"


def save_survey(survey: Survey, path: str | Path, comments: Sequence[str] = ()) -> Path:
    p = Path(path)
    p.write_text(survey_to_text(survey, comments))
    return p
