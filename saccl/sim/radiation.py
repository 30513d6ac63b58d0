"""Point-source gamma radiation physics: chords through obstacles, expected count rate, Poisson readings.

The model is the paper's Eq. (2) with the exposure rate expressed directly as a detector count rate::

    rate(p) = sum_s I_s * (r0 / max(R_s, r_min))**2 * exp(-sum_i mu_i * l_i(s -> p)) + background

where ``R_s`` is the source-detector distance and ``l_i`` the chord of the straight source-detector
segment through obstacle geom ``i``. Readings are Poisson with mean ``rate * dwell / 60``.

Units (SI throughout): metres, seconds, counts per minute (CPM), attenuation coefficients in m^-1
(the paper's 0.1 cm^-1 is 10 m^-1, see :func:`mu_per_m_from_per_cm`).

This module knows MuJoCo geometry (for the chords) and nothing of RL, gym or rewards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Protocol, runtime_checkable

import mujoco
import numpy as np

from saccl.config import Finite, NonNegativeFloat, PositiveFloat, check_fields, convert

PER_CM_TO_PER_M = 100.0  # an attenuation of 1 cm^-1 is 100 m^-1
PAPER_MU_PER_CM = 0.1  # the paper's obstacle attenuation coefficient, cm^-1
PAPER_INTENSITY_CPM = 5520.0  # default source strength: count rate at r0 = 1 m without obstacles, CPM


def mu_per_m_from_per_cm(mu_per_cm: float) -> float:
    """Convert a linear attenuation coefficient from cm^-1 to m^-1 (0.1 cm^-1 -> 10 m^-1)."""
    return float(mu_per_cm) * PER_CM_TO_PER_M


def _vec3(v: Sequence[float] | np.ndarray, what: str) -> tuple[float, float, float]:
    """Three finite floats, or ValueError naming ``what``."""
    try:
        x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be 3 numbers (m), got {v!r}") from e
    if not (x - x == 0.0 and y - y == 0.0 and z - z == 0.0):  # NaN or inf (faster than 3 isfinite calls)
        raise ValueError(f"{what} must be finite, got {(x, y, z)}")
    return x, y, z


# ---------------------------------------------------------------------------------------------- sources
@dataclass(frozen=True)
class PointSource:
    """An isotropic point source.

    Attributes:
        position_m: (x, y, z) in the world frame, m.
        intensity_cpm: count rate the detector would read at distance ``r0_m`` with no obstacles and no
            background, CPM.
        r0_m: reference distance for ``intensity_cpm``, m.
    """

    position_m: Annotated[tuple[float, float, float], Finite]
    intensity_cpm: NonNegativeFloat = PAPER_INTENSITY_CPM
    r0_m: PositiveFloat = 1.0

    __post_init__ = check_fields


# ---------------------------------------------------------------------------------------------- oracle
def box_chord_analytic(
    center: Sequence[float] | np.ndarray,
    half_size: Sequence[float] | np.ndarray,
    rotmat: Sequence[float] | np.ndarray,
    p0: Sequence[float] | np.ndarray,
    p1: Sequence[float] | np.ndarray,
) -> float:
    """Length (m) of the part of segment p0 -> p1 inside an oriented box (slab method).

    Args:
        center: box centre in the world frame, m.
        half_size: half extents along the box's own axes, m (MuJoCo's ``geom_size`` for a box).
        rotmat: box orientation, 3x3 or 9 values row-major with world = R @ local (MuJoCo's ``geom_xmat``).
        p0, p1: segment endpoints in the world frame, m.

    Independent of MuJoCo's ray code, so it serves as the test oracle for :class:`ChordTracer`.
    """
    c = np.asarray(center, dtype=float).reshape(3)
    h = np.asarray(half_size, dtype=float).reshape(3)
    r = np.asarray(rotmat, dtype=float).reshape(3, 3)
    a = np.asarray(p0, dtype=float).reshape(3)
    b = np.asarray(p1, dtype=float).reshape(3)
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        return 0.0
    o = r.T @ (a - c)  # segment start in the box frame
    d = r.T @ (b - a)  # segment vector in the box frame; parameter t in [0, 1]
    t_lo, t_hi = 0.0, 1.0
    for k in range(3):
        if d[k] == 0.0:
            if abs(o[k]) > h[k]:
                return 0.0  # parallel to this slab and outside it
            continue
        t1 = (-h[k] - o[k]) / d[k]
        t2 = (h[k] - o[k]) / d[k]
        if t1 > t2:
            t1, t2 = t2, t1
        t_lo, t_hi = max(t_lo, t1), min(t_hi, t2)
        if t_lo >= t_hi:
            return 0.0
    return (t_hi - t_lo) * length


# ---------------------------------------------------------------------------------------------- chords
_PRIMITIVES = frozenset(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_BOX,
    )
)


class ChordTracer:
    """Chord lengths of a segment through the geoms of one geom group, by marching ``mujoco.mj_ray``.

    Every ray is cast from the start point along the segment, restricted to the group. It returns the
    nearest surface ahead and its outward normal: ``normal . dir < 0`` is an entry; ``> 0`` is an exit, so
    the start is inside that geom and its chord begins at 0. After an entry, the exit comes from one
    ``mujoco.mju_rayGeom`` call on that geom alone. The geom is then hidden from the following rays, so the
    next ray reports the next geom by its first surface. No ray starts on a surface: nothing needs a nudge.

    Why hide rather than march on with a nudge past each hit: a nudge steps over faces that coincide (boxes
    placed flush side by side), and a middle box whose two faces both tie with its neighbours' is lost (with
    3 flush boxes that happened on 92% of rays for 2 of the 6 geom orders); restarting at the hit point
    without a nudge loses a box whose exit face rounds to just behind it. Hiding sets ``model.geom_group``
    of the hit geoms to another group for the duration of the call, restored before it returns (also on
    errors). So a model must not be traced from two threads at once, and anything reading ``geom_group``
    from another thread mid-call would see those geoms moved.

    Geoms that contain the end point exit beyond it, so the rays go on past the end until no geom that
    contains the end can remain (2 bounding radii past it). Cost: one ``mj_ray`` per geom hit (including
    those just past the end) plus one, and one ``mju_rayGeom`` per geom entered on the segment.

    Exact for boxes and the other convex primitives. Overlapping geoms each get their own full chord
    (attenuation adds per geom). Geoms with alpha 0 (inactive slots) are skipped, as ``mj_ray`` skips
    them. The caller must have run ``mj_kinematics``/``mj_forward`` on ``data`` (geom poses), and keep
    ``geom_rbound`` right after resizing geoms: ``mj_ray`` culls by it too.

    Args:
        model: the compiled ``mujoco.MjModel``.
        geom_group: the geom group holding the attenuating obstacles (0..5).
    """

    def __init__(self, model: mujoco.MjModel, geom_group: int = 3) -> None:
        if not 0 <= int(geom_group) < mujoco.mjNGROUP:
            raise ValueError(f"geom_group must be in 0..{mujoco.mjNGROUP - 1}, got {geom_group}")
        self.model = model
        self.geom_group = int(geom_group)
        ids = np.flatnonzero(model.geom_group == self.geom_group)
        bad = [int(g) for g in ids if int(model.geom_type[g]) not in _PRIMITIVES]
        if bad:
            raise ValueError(
                f"geoms {bad} in group {geom_group} are not convex primitives (box/sphere/capsule/"
                "cylinder/ellipsoid); chords are only defined for those"
            )
        self.geom_ids = ids.astype(np.int64)
        self._n = len(ids)
        self._first = int(ids[0]) if len(ids) else -1
        # A slice reads rbound faster than fancy indexing; usable when the ids are contiguous.
        contiguous = len(ids) > 0 and int(ids[-1]) - int(ids[0]) + 1 == len(ids)
        self._sel = slice(int(ids[0]), int(ids[-1]) + 1) if contiguous else self.geom_ids
        self._groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        self._groups[self.geom_group] = 1
        self._hide_to = (self.geom_group + 1) % mujoco.mjNGROUP  # any group the mask leaves out
        self._geom_group_view = model.geom_group  # a view on the model: writes reach mj_ray
        # Preallocated buffers: mj_ray / mju_rayGeom write geomid and normal in place.
        self._gid = np.zeros(1, dtype=np.int32)
        self._nrm = np.zeros(3)
        self._nrm2 = np.zeros(3)
        self._vec = np.zeros(3)
        self._rvec = np.zeros(3)
        self._start = np.zeros(3)
        self._far = np.zeros(3)

    # -- one geom alone (mju_rayGeom) ---------------------------------------------------------------------
    def _ray_one(self, data: mujoco.MjData, g: int, pnt: np.ndarray, vec: np.ndarray) -> tuple[float, float]:
        """(distance in units of |vec| or -1, normal . vec) of the ray pnt + x vec against geom g alone."""
        m = self.model
        x = mujoco.mju_rayGeom(
            data.geom_xpos[g], data.geom_xmat[g], m.geom_size[g], pnt, vec, int(m.geom_type[g]), self._nrm2
        )
        n = self._nrm2
        return x, n[0] * vec[0] + n[1] * vec[1] + n[2] * vec[2]

    def _exit(self, data: mujoco.MjData, g: int, a: float, length: float) -> float:
        """Segment fraction where the line leaves g, given that it enters g at fraction a.

        Casts back from a point beyond g (2 bounding radii past the entry), so no nudge is involved.
        """
        far = a + (2.0 * float(self.model.geom_rbound[g]) + 1e-6) / length
        s, v, p = self._start, self._vec, self._far
        p[0], p[1], p[2] = s[0] + far * v[0], s[1] + far * v[1], s[2] + far * v[2]
        x, _ = self._ray_one(data, g, p, self._rvec)
        return a if x < 0.0 else far - x

    # -- public -------------------------------------------------------------------------------------------
    def chords(
        self, data: mujoco.MjData, start_m: Sequence[float] | np.ndarray, end_m: Sequence[float] | np.ndarray
    ) -> dict[int, float]:
        """Chord length (m) of the segment start_m -> end_m through each geom of the group.

        Returns {geom id: chord m}, only for nonzero chords. Segments shorter than 1e-9 m give {}.
        """
        sx, sy, sz = _vec3(start_m, "start_m")
        ex, ey, ez = _vec3(end_m, "end_m")
        vx, vy, vz = ex - sx, ey - sy, ez - sz
        length = math.sqrt(vx * vx + vy * vy + vz * vz)
        # mj_ray aborts the whole process on a (near) zero direction; a tiny segment has a tiny chord anyway.
        if length < 1e-9 or not self._n:
            return {}
        xmat = data.geom_xmat[self._first]
        if xmat[0] == 0.0 and xmat[1] == 0.0 and xmat[2] == 0.0:
            raise RuntimeError("geom poses are unset: run mujoco.mj_kinematics or mj_forward on data first")
        m = self.model
        start, vec, gid, nrm = self._start, self._vec, self._gid, self._nrm
        start[0], start[1], start[2] = sx, sy, sz
        vec[0], vec[1], vec[2] = vx, vy, vz
        rv = self._rvec
        rv[0], rv[1], rv[2] = -vx, -vy, -vz

        spans: dict[int, tuple[float, float]] = {}  # geom -> (entry, exit) as segment fractions
        groups_of = self._geom_group_view
        hidden: list[int] = []
        ray = mujoco.mj_ray
        mask = self._groups
        limit = -1.0  # fraction past which no geom containing the end can still exit; set on demand
        try:
            for _ in range(self._n + 1):  # each call hides one geom
                t = ray(m, data, start, vec, mask, 1, -1, gid, nrm)  # in units of |vec|: a segment fraction
                if t < 0.0:
                    break
                g = int(gid[0])
                leaving = nrm[0] * vx + nrm[1] * vy + nrm[2] * vz > 0.0
                if leaving and self._ray_one(data, g, start, rv)[0] < 0.0:
                    # A ray that grazes a corner or an edge reports an arbitrary normal there. The start is
                    # inside g only if the ray backwards from it leaves g too; else this is a touch (chord 0).
                    leaving = False
                if t < 1.0:
                    # Leaving g at its first surface ahead: the start is inside g.
                    spans[g] = (0.0, t) if leaving else (t, self._exit(data, g, t, length))
                else:
                    if limit < 0.0:
                        limit = 1.0 + 2.0 * float(m.geom_rbound[self._sel].max()) / length
                    if t > limit:
                        break
                    if leaving:  # both endpoints are inside g
                        spans[g] = (0.0, 1.0)
                groups_of[g] = self._hide_to
                hidden.append(g)
        finally:
            for g in hidden:
                groups_of[g] = self.geom_group

        out: dict[int, float] = {}
        for g, (a, b) in spans.items():
            chord = (min(b, 1.0) - max(a, 0.0)) * length
            if chord > 0.0:
                out[g] = chord
        return out

    def optical_depth(
        self,
        data: mujoco.MjData,
        start_m: Sequence[float] | np.ndarray,
        end_m: Sequence[float] | np.ndarray,
        mu_per_m_by_geom: np.ndarray,
    ) -> float:
        """Optical depth sum_i mu_i * l_i (dimensionless) of the segment start_m -> end_m.

        Args:
            mu_per_m_by_geom: attenuation coefficient per geom id, m^-1 (length ``model.ngeom``); ``inf``
                is allowed (an opaque geom gives depth ``inf`` when crossed).
        """
        depth = 0.0
        for g, chord in self.chords(data, start_m, end_m).items():
            mu = float(mu_per_m_by_geom[g])
            if not mu >= 0.0:  # also catches NaN
                raise ValueError(f"attenuation of geom {g} must be >= 0 m^-1 (inf allowed), got {mu}")
            depth += mu * chord  # chords are > 0, so an inf mu gives inf, never NaN
        return depth


# ---------------------------------------------------------------------------------------------- fields
@runtime_checkable
class FieldModel(Protocol):
    """Anything that gives the expected detector count rate (CPM) at a point (m, world frame)."""

    def expected_cpm(self, point_m: Sequence[float] | np.ndarray) -> float: ...


class AnalyticField:
    """Inverse-square point sources attenuated along straight lines through obstacle geoms, plus background.

    ``expected_cpm(p) = sum_s I_s * (r0_s / max(R_s, r_min_m))**2 * exp(-depth_s(p)) + background_cpm``

    Args:
        sources: the point sources.
        background_cpm: uniform background rate, CPM.
        tracer: chord tracer for the obstacles, or None for free space (then ``data``/mu are unused).
        data: the ``mujoco.MjData`` the tracer reads geom poses from (kept by reference; keep it posed).
        mu_per_m_by_geom: attenuation coefficient per geom id, m^-1. Kept by reference, not copied: the
            world edits it in place when obstacles change.
        r_min_m: distances below this are clamped to it, m (keeps the rate finite at the source).
    """

    def __init__(
        self,
        sources: Sequence[PointSource],
        background_cpm: float,
        tracer: ChordTracer | None = None,
        data: mujoco.MjData | None = None,
        mu_per_m_by_geom: np.ndarray | None = None,
        r_min_m: float = 0.1,
    ) -> None:
        self.sources = tuple(sources)
        if not all(isinstance(s, PointSource) for s in self.sources):
            raise TypeError("sources must be PointSource instances")
        bg = convert(NonNegativeFloat, float(background_cpm), "background_cpm")
        r_min = convert(PositiveFloat, float(r_min_m), "r_min_m")
        if tracer is not None:
            if data is None or mu_per_m_by_geom is None:
                raise ValueError("a tracer needs data and mu_per_m_by_geom")
            mu = mu_per_m_by_geom
            if not isinstance(mu, np.ndarray) or mu.ndim != 1 or mu.shape[0] != tracer.model.ngeom:
                raise ValueError(
                    f"mu_per_m_by_geom must be a 1-D numpy array of length ngeom={tracer.model.ngeom}"
                )
            if np.any(np.isnan(mu)) or np.any(mu < 0.0):
                raise ValueError("mu_per_m_by_geom must be >= 0 m^-1 (inf allowed), no NaN")
        self.background_cpm = bg
        self.tracer = tracer
        self.data = data
        self.mu_per_m_by_geom = mu_per_m_by_geom
        self.r_min_m = r_min
        # Plain tuples for the hot loop.
        self._src = [(s.position_m, s.intensity_cpm, s.r0_m) for s in self.sources]

    def expected_cpm(self, point_m: Sequence[float] | np.ndarray) -> float:
        """Expected count rate at point_m (m, world frame), CPM."""
        px, py, pz = _vec3(point_m, "point_m")
        total = self.background_cpm
        tracer = self.tracer
        for (sx, sy, sz), intensity, r0 in self._src:
            r = max(math.sqrt((px - sx) ** 2 + (py - sy) ** 2 + (pz - sz) ** 2), self.r_min_m)
            rate = intensity * (r0 / r) ** 2
            if tracer is not None and rate > 0.0:
                depth = tracer.optical_depth(self.data, (sx, sy, sz), (px, py, pz), self.mu_per_m_by_geom)
                rate *= math.exp(-depth)  # exp(-inf) = 0: an opaque obstacle blocks this source
            total += rate
        return total

    def expected_cpm_grid(self, xs: Sequence[float], ys: Sequence[float], z: float) -> np.ndarray:
        """Rates (CPM) on a grid at height z (m): ``out[j, i]`` is the rate at (xs[i], ys[j], z)."""
        xs_l = [float(x) for x in xs]
        ys_l = [float(y) for y in ys]
        out = np.empty((len(ys_l), len(xs_l)))
        for j, y in enumerate(ys_l):
            for i, x in enumerate(xs_l):
                out[j, i] = self.expected_cpm((x, y, z))
        return out

    def chords(self, point_m: Sequence[float] | np.ndarray) -> list[dict[int, float]]:
        """Per source (in order): {geom id: chord m} of the source -> point_m segment ({} each if no tracer)."""
        p = _vec3(point_m, "point_m")
        if self.tracer is None:
            return [{} for _ in self._src]
        return [self.tracer.chords(self.data, pos, p) for pos, _, _ in self._src]


# ---------------------------------------------------------------------------------------------- readings
@dataclass(frozen=True)
class Measurement:
    """One detector reading.

    Attributes:
        counts: counts recorded during the dwell.
        cpm: the same reading as a rate, counts * 60 / dwell_s, CPM.
        dwell_s: counting time, s.
    """

    counts: int
    cpm: float
    dwell_s: float


def measure(expected_cpm: float, dwell_s: float, rng: np.random.Generator) -> Measurement:
    """Draw a Poisson reading: counts ~ Poisson(expected_cpm * dwell_s / 60).

    Args:
        expected_cpm: expected count rate, CPM (finite, >= 0).
        dwell_s: counting time, s (finite, > 0).
        rng: the random generator to draw from.
    """
    rate = float(expected_cpm)
    dwell = float(dwell_s)
    if not (math.isfinite(rate) and rate >= 0.0):
        raise ValueError(f"expected_cpm must be finite and >= 0 CPM, got {expected_cpm}")
    if not (math.isfinite(dwell) and dwell > 0.0):
        raise ValueError(f"dwell_s must be finite and > 0 s, got {dwell_s}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    counts = int(rng.poisson(rate * dwell / 60.0))
    return Measurement(counts=counts, cpm=counts * 60.0 / dwell, dwell_s=dwell)
