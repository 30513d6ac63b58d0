"""A robot's drive or survey log, checked, and fed through the searcher's estimator.

The log is CSV with a header (docs/deploy.md, "Logs"). Columns, in any order:

| column | unit | required | meaning |
|---|---|---|---|
| ``time_s`` | s | yes | time of the reading, strictly increasing |
| ``x_m``, ``y_m`` | m | yes | where the reading was taken, site frame |
| ``heading_rad`` | rad | yes | the robot's yaw, counter-clockwise from +x |
| ``cpm`` | CPM | yes | count rate over the dwell, >= 0 |
| ``dwell_s`` | s | no | the reading's dwell (default: the site's ``dwell_s``) |
| ``range_<k>_m`` | m | no | range ray k (ahead first, counter-clockwise), >= 0 or ``inf`` |

Other columns are refused (a typo such as ``dwell`` would otherwise fall back to the site's dwell); blank
lines, lines that start with ``#`` and a leading byte-order mark are skipped. A reading of ``cpm`` over ``dwell_s`` is ``round(cpm * dwell_s / 60)`` counts.
Each bad row is refused with its line: a missing column, a value that is not a finite number, a negative
CPM, time that does not increase, a position more than ``POSE_TOLERANCE_M`` outside the site. Reading is
one pass over the file, bounded in size (``MAX_LOG_BYTES``).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saccl.deploy.searcher import POSE_TOLERANCE_M
from saccl.errors import ConfigError
from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap
from saccl.safeio import read_text_bounded

__all__ = ["MAX_LOG_BYTES", "REQUIRED", "DriveLog", "read_log", "replay_estimates", "write_estimates"]

REQUIRED = ("time_s", "x_m", "y_m", "heading_rad", "cpm")
MAX_LOG_BYTES = 256 * 1024 * 1024
ESTIMATE_COLUMNS = (
    "time_s",
    "x_m",
    "y_m",
    "cpm",
    "estimate_x_m",
    "estimate_y_m",
    "semi_major_m",
    "semi_minor_m",
    "angle_rad",
    "intensity_cpm",
    "background_cpm",
    "mass_within_1m",
)


@dataclass(frozen=True)
class DriveLog:
    """A checked log: one row per reading."""

    time_s: np.ndarray
    xy_m: np.ndarray
    """(n, 2) where each reading was taken, m."""
    heading_rad: np.ndarray
    cpm: np.ndarray
    dwell_s: np.ndarray
    ranges_m: np.ndarray | None
    """(n, k) ranges, m, when the log has ``range_0_m`` ...; else None."""

    def __len__(self) -> int:
        return len(self.time_s)


def _number(text: str, column: str, where: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {column}: not a number: {text[:40]!r}") from None
    if math.isnan(value) or (math.isinf(value) and not column.startswith("range_")):
        raise ConfigError(f"{where}: {column}: must be finite, got {text[:40]!r}")
    return value


def read_log(path: str | Path, site: SiteMap) -> DriveLog:
    """Read and check a log against ``site`` (module docstring); ``ConfigError`` naming the file and line."""
    path = Path(path)
    text = read_text_bounded(path, MAX_LOG_BYTES).removeprefix(
        "\ufeff"
    )  # the byte-order mark some editors write
    try:
        return _parse(text, site)
    except ConfigError as err:
        raise err.in_file(path) from None
    except csv.Error as err:
        raise ConfigError(f"not CSV: {err}", source=str(path)) from None


def _lines(text: str):
    """(line number, fields) of every line that is not blank or a ``#`` comment."""
    for number, raw in enumerate(text.splitlines(), start=1):
        if raw.strip() and not raw.lstrip().startswith("#"):
            yield number, next(csv.reader([raw]))


def _parse(text: str, site: SiteMap) -> DriveLog:
    lines = _lines(text)
    first, header = next(lines, (0, None))
    if not header:
        raise ConfigError("empty log: the first line must be the header " + ", ".join(REQUIRED))
    header = [h.strip() for h in header]
    dupes = sorted({h for h in header if header.count(h) > 1})
    if dupes:
        raise ConfigError(f"line {first}: column {', '.join(repr(d) for d in dupes)} appears twice")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ConfigError(
            f"missing column {', '.join(repr(c) for c in missing)} (need {', '.join(REQUIRED)})"
        )
    known = {*REQUIRED, "dwell_s"}
    unknown = [h for h in header if h not in known and not re.fullmatch(r"range_\d+_m", h)]
    if unknown:
        raise ConfigError(
            f"line {first}: unknown column {', '.join(repr(u) for u in unknown[:5])} (known: "
            f"{', '.join(REQUIRED)}, dwell_s, range_0_m, range_1_m, ...)"
        )
    col = {name: i for i, name in enumerate(header)}
    ranges = []
    while f"range_{len(ranges)}_m" in col:
        ranges.append(col[f"range_{len(ranges)}_m"])
    n_range_columns = sum(1 for h in header if h.startswith("range_"))
    if n_range_columns != len(ranges):
        raise ConfigError(f"line {first}: range columns must be range_0_m, range_1_m, ... with none left out")
    dwell_col = col.get("dwell_s")
    w, h = site.arena_m
    rows: list[list[float]] = []
    last_t = -math.inf
    for line, row in lines:
        where = f"line {line}"
        if len(row) != len(header):
            raise ConfigError(f"{where}: {len(row)} fields, the header has {len(header)}")
        t, x, y, yaw, cpm = (_number(row[col[c]], c, where) for c in REQUIRED)
        if cpm < 0:
            raise ConfigError(f"{where}: cpm: a count rate is >= 0 CPM, got {cpm:g}")
        if t <= last_t:
            raise ConfigError(f"{where}: time_s {t!r} s does not increase (the row before: {last_t!r} s)")
        if not site.holds(x, y, POSE_TOLERANCE_M):
            raise ConfigError(
                f"{where}: position ({x:g}, {y:g}) m lies outside the site [0, {w:g}] x [0, {h:g}] m"
            )
        dwell = site.dwell_s if dwell_col is None else _number(row[dwell_col], "dwell_s", where)
        if dwell <= 0:
            raise ConfigError(f"{where}: dwell_s must be > 0 s, got {dwell:g}")
        r = [_number(row[i], f"range_{k}_m", where) for k, i in enumerate(ranges)]
        if any(v < 0 for v in r):
            raise ConfigError(f"{where}: ranges must be >= 0 m (inf for no return)")
        rows.append([t, x, y, yaw, cpm, dwell, *r])
        last_t = t
    if not rows:
        raise ConfigError("the log has a header but no readings")
    a = np.asarray(rows, dtype=np.float64)
    return DriveLog(a[:, 0], a[:, 1:3], a[:, 3], a[:, 4], a[:, 5], a[:, 6:] if ranges else None)


def replay_estimates(
    log: DriveLog, site: SiteMap, config: EstimatorConfig | None = None, seed: int | Sequence[int] = 0
) -> np.ndarray:
    """The estimate after every reading: an (n, len(ESTIMATE_COLUMNS)) array (the searcher's filter)."""
    pf = ParticleFilter(site, config or EstimatorConfig(), np.random.default_rng(seed))
    out = np.empty((len(log), len(ESTIMATE_COLUMNS)))
    for i in range(len(log)):
        dwell = float(log.dwell_s[i])
        pf.update(log.xy_m[i], round(float(log.cpm[i]) * dwell / 60.0), dwell)
        est = pf.estimate()
        out[i] = (
            log.time_s[i],
            *log.xy_m[i],
            log.cpm[i],
            *est.mean_xy,
            *est.region_axes(),
            est.intensity_cpm,
            est.background_cpm,
            est.mass_within_1m,
        )
    return out


def write_estimates(track: np.ndarray, path: Path) -> Path:
    """The estimate track as CSV (``ESTIMATE_COLUMNS``), written through a temporary file."""
    from saccl.safeio import atomic_write_text

    lines = [",".join(ESTIMATE_COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in track]  # exact: epoch times keep their digits
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def plot_estimates(track: np.ndarray, site: SiteMap, path: Path) -> Path:
    """The path coloured by CPM, the estimate track and the final 95% ellipse over the site (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse, Polygon, Rectangle

    from saccl.safeio import atomic_path

    w, h = site.arena_m
    fig, ax = plt.subplots(figsize=(6, 6 * h / w if w >= h else 6))
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=2, color="k"))
    for cx, cy, hx, hy, yaw in site.boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [
            (cx + c * dx - s * dy, cy + s * dx + c * dy)
            for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
        ]
        ax.add_patch(Polygon(corners, color="0.5"))
    sc = ax.scatter(
        track[:, 1], track[:, 2], c=np.log10(1 + track[:, 3]), s=12, cmap="viridis", label="readings"
    )
    fig.colorbar(sc, ax=ax, label="log10(1 + CPM)", shrink=0.8)
    ax.plot(track[:, 4], track[:, 5], "-", color="tab:red", lw=1, label="estimate track")
    ex, ey, a, b, ang = track[-1, 4], track[-1, 5], track[-1, 6], track[-1, 7], track[-1, 8]
    ax.add_patch(
        Ellipse((ex, ey), 2 * a, 2 * b, angle=math.degrees(ang), fill=False, color="tab:red", ls="--")
    )
    ax.plot([ex], [ey], "x", color="tab:red", ms=10, label=f"final estimate ({ex:.2f}, {ey:.2f}) m")
    ax.set(xlim=(-0.5, w + 0.5), ylim=(-0.5, h + 0.5), aspect="equal", xlabel="x (m)", ylabel="y (m)")
    ax.legend(loc="upper right", fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return path


def record_estimates(track: np.ndarray, site: SiteMap, path: Path) -> Path:
    """A rerun recording: the path (static), and over time the reading's position, the estimate with its 95%
    ellipse and the CPM series (time from the first reading). Linear in the log's length."""
    import rerun as rr

    from saccl.safeio import atomic_path

    rec = rr.RecordingStream("saccl-replay-log", recording_id=str(path.resolve()))
    memory = rec.memory_recording()  # written below in one atomic step (as saccl.review.recording does)
    w, h = site.arena_m
    rec.log("site/walls", rr.LineStrips2D([[(0, 0), (w, 0), (w, h), (0, h), (0, 0)]]), static=True)
    rec.log("site/path", rr.LineStrips2D([track[:, 1:3]], colors=[(150, 150, 150)]), static=True)
    angles = np.linspace(0, 2 * np.pi, 49)
    for row in track:
        rec.set_time("time", duration=float(row[0] - track[0, 0]))
        rec.log("site/reading", rr.Points2D([row[1:3]], radii=0.05))
        rec.log("site/estimate", rr.Points2D([row[4:6]], radii=0.08, colors=[(220, 40, 40)]))
        a, b, ang = row[6], row[7], row[8]
        c, s = math.cos(ang), math.sin(ang)
        ring = np.stack(
            [
                row[4] + a * np.cos(angles) * c - b * np.sin(angles) * s,
                row[5] + a * np.cos(angles) * s + b * np.sin(angles) * c,
            ],
            1,
        )
        rec.log("site/region_95", rr.LineStrips2D([ring], colors=[(220, 40, 40)]))
        rec.log("reading/cpm", rr.Scalars(float(row[3])))
    rec.flush()
    data = memory.drain_as_bytes()
    rec.disconnect()
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path
