"""Field models beside ``AnalyticField``: the fitted model and a measured map.

All three satisfy ``saccl.sim.radiation.FieldModel`` (``expected_cpm(point_m) -> CPM``), so the env draws
its Poisson readings around whichever one the scenario selects (``saccl.task.fields``):

* ``AnalyticField`` (``saccl.sim.radiation``): inverse square from the case's source, attenuated through
  the obstacles, plus the case's background.
* :class:`FittedField`: the same physics with the survey's fitted Eq. 18 parameters: ``K / (4 pi)`` as
  the rate at 1 m and ``H_b`` as the background.
* :class:`MeasuredField`: a map interpolated from survey points. It reproduces every survey point
  exactly and is positive everywhere.

How the measured map interpolates: it interpolates ``log(rate / reference)``, where the reference is a
smooth free-space inverse-square model (usually the survey's own Eq. 18 fit), linearly over a Delaunay
triangulation of the points (2-D survey) or linearly in distance (a radial profile about the source,
expanded to 2-D by symmetry, as the paper does). Outside the points' convex hull (or beyond the profile's
ends) the ratio of the nearest point (end) is held. So between points the map follows ``1/R^2`` scaled
by the measured deviations (shadows, scatter), at the points it is the reading, and since it is
``exp(...) * reference`` with a reference > 0, it is > 0 everywhere. Without a reference (``None``) it
interpolates ``log(rate)`` itself.

The measured map knows no obstacles: their effect is what the survey measured. Obstacles added to a case
after the survey (unknown ones) change nothing in it. Heights are ignored: the map is the plane of the
detector.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from saccl.sim.radiation import AnalyticField, ChordTracer, PointSource, _vec3

FOUR_PI = 4.0 * math.pi


class FittedField(AnalyticField):
    """``AnalyticField`` with the fitted Eq. 18 parameters: one source of ``K / (4 pi)`` CPM at 1 m.

    Args:
        source_position_m: (x, y, z) of the source, m.
        k_cpm_m2: K of Eq. 18, CPM m^2.
        background_cpm: H_b of Eq. 18, CPM.
        tracer, data, mu_per_m_by_geom, r_min_m: as ``AnalyticField`` (attenuation through the obstacles).
    """

    def __init__(
        self,
        source_position_m: Sequence[float],
        k_cpm_m2: float,
        background_cpm: float,
        tracer: ChordTracer | None = None,
        data: mujoco.MjData | None = None,
        mu_per_m_by_geom: np.ndarray | None = None,
        r_min_m: float = 0.1,
    ) -> None:
        k = float(k_cpm_m2)
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"k_cpm_m2 must be finite and > 0 CPM m^2, got {k_cpm_m2}")
        super().__init__(
            [PointSource(tuple(source_position_m), intensity_cpm=k / FOUR_PI)],
            background_cpm,
            tracer,
            data,
            mu_per_m_by_geom,
            r_min_m=r_min_m,
        )
        self.k_cpm_m2 = k


class InverseSquare:
    """Free-space Eq. 18, ``K / (4 pi max(R, r_min)^2) + H_b`` about ``source_xy``, vectorised (the reference
    shape of :class:`MeasuredField`)."""

    def __init__(
        self, source_xy: Sequence[float], k_cpm_m2: float, background_cpm: float, r_min_m: float = 0.1
    ) -> None:
        self.source_xy = (float(source_xy[0]), float(source_xy[1]))
        self.k_cpm_m2 = float(k_cpm_m2)
        self.background_cpm = float(background_cpm)
        self.r_min_m = float(r_min_m)
        if not (self.k_cpm_m2 >= 0 and self.background_cpm >= 0 and self.k_cpm_m2 + self.background_cpm > 0):
            raise ValueError("InverseSquare needs K >= 0, H_b >= 0, and not both 0")

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        r = np.hypot(xy[:, 0] - self.source_xy[0], xy[:, 1] - self.source_xy[1])
        return self.at_distance(r)

    def at_distance(self, r_m: np.ndarray) -> np.ndarray:
        r = np.maximum(np.asarray(r_m, dtype=float), self.r_min_m)
        return self.k_cpm_m2 / (FOUR_PI * r * r) + self.background_cpm


class MeasuredField:
    """A count-rate map interpolated from survey readings (see the module docstring).

    Build it with :meth:`from_points` (readings at (x, y)) or :meth:`from_profile` (readings at distances
    from ``source_xy``, symmetric about it).

    ``floor_cpm``: readings below it (a zero count) enter as ``floor_cpm`` (the map must stay > 0); every
    reading >= ``floor_cpm`` is reproduced exactly.
    """

    _EXACT_M = 1e-9  # a query this close to a survey point returns that point's reading

    def __init__(self) -> None:  # use the constructors below
        self.points_xy: np.ndarray | None = None
        self.radii_m: np.ndarray | None = None
        self.cpm: np.ndarray = np.zeros(0)
        self.reference: InverseSquare | None = None
        self.source_xy: tuple[float, float] | None = None
        self._lin = self._near = self._tree = None

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_points(
        cls,
        points_xy: np.ndarray | Sequence[Sequence[float]],
        cpm: np.ndarray | Sequence[float],
        reference: InverseSquare | None = None,
        *,
        dwell_s: np.ndarray | Sequence[float] | float = 1.0,
        floor_cpm: float = 1e-3,
    ) -> MeasuredField:
        """A 2-D map from readings ``cpm`` (CPM) at ``points_xy`` (N, 2) m. Repeated points are pooled (total
        counts over total dwell, with ``dwell_s`` in s). Needs 3 points that span an area."""
        from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator
        from scipy.spatial import QhullError, cKDTree

        p = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        x = np.asarray(cpm, dtype=float).reshape(-1)
        t = np.broadcast_to(np.asarray(dwell_s, dtype=float), x.shape)
        _check_readings(p.size // 2, x, t)
        if not np.all(np.isfinite(p)):
            raise ValueError("survey points must be finite")
        uniq, inv = np.unique(p, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        counts = np.bincount(inv, weights=x * t, minlength=len(uniq))
        dwell = np.bincount(inv, weights=t, minlength=len(uniq))
        pooled = counts / dwell
        if len(uniq) < 3 or np.linalg.matrix_rank(uniq - uniq.mean(axis=0), tol=1e-9) < 2:
            raise ValueError(
                f"a 2-D measured field needs at least 3 distinct points that span an area, got {len(uniq)} "
                "(for readings along one line, give them as a radial profile r_m)"
            )
        self = cls()
        self.points_xy, self.cpm, self.reference = uniq, pooled, reference
        self.source_xy = reference.source_xy if reference is not None else None
        v = cls._log_ratio(pooled, reference(uniq) if reference is not None else None, floor_cpm)
        try:
            self._lin = LinearNDInterpolator(uniq, v, fill_value=np.nan)
        except QhullError as err:
            raise ValueError(f"cannot triangulate the survey points: {err}") from err
        self._near = NearestNDInterpolator(uniq, v)
        self._tree = cKDTree(uniq)
        return self

    @classmethod
    def from_profile(
        cls,
        source_xy: Sequence[float],
        radii_m: np.ndarray | Sequence[float],
        cpm: np.ndarray | Sequence[float],
        reference: InverseSquare | None = None,
        *,
        dwell_s: np.ndarray | Sequence[float] | float = 1.0,
        floor_cpm: float = 1e-3,
    ) -> MeasuredField:
        """A radially symmetric map about ``source_xy`` from readings at distances ``radii_m`` (m); the paper's
        expansion of its one-dimensional survey to the plane. Repeated radii are pooled."""
        r = np.asarray(radii_m, dtype=float).reshape(-1)
        x = np.asarray(cpm, dtype=float).reshape(-1)
        t = np.broadcast_to(np.asarray(dwell_s, dtype=float), x.shape)
        _check_readings(r.size, x, t)
        if not (np.all(np.isfinite(r)) and np.all(r >= 0)):
            raise ValueError("radii must be finite and >= 0 m")
        uniq, inv = np.unique(r, return_inverse=True)
        pooled = np.bincount(inv, weights=x * t) / np.bincount(inv, weights=t)
        if len(uniq) < 1:
            raise ValueError("a radial measured field needs at least one reading")
        self = cls()
        self.source_xy = (float(source_xy[0]), float(source_xy[1]))
        self.radii_m, self.cpm, self.reference = uniq, pooled, reference
        self._v = cls._log_ratio(
            pooled, reference.at_distance(uniq) if reference is not None else None, floor_cpm
        )
        return self

    @staticmethod
    def _log_ratio(cpm: np.ndarray, ref: np.ndarray | None, floor_cpm: float) -> np.ndarray:
        if not floor_cpm > 0:
            raise ValueError(f"floor_cpm must be > 0, got {floor_cpm}")
        v = np.log(np.maximum(cpm, floor_cpm))
        return v - np.log(ref) if ref is not None else v

    # ------------------------------------------------------------------ queries
    def expected_cpm_xy(self, xy: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Rates (CPM) at many points (N, 2) m."""
        q = np.atleast_2d(np.asarray(xy, dtype=float))
        if self.points_xy is not None:
            v = self._lin(q)
            out = np.isnan(v)
            if np.any(out):
                v[out] = self._near(q[out])
            dist, idx = self._tree.query(q)
        else:
            r = np.hypot(q[:, 0] - self.source_xy[0], q[:, 1] - self.source_xy[1])
            v = np.interp(r, self.radii_m, self._v)
            idx = np.abs(self.radii_m[None, :] - r[:, None]).argmin(axis=1)
            dist = np.abs(self.radii_m[idx] - r)
        rate = np.exp(v)
        if self.reference is not None:
            rate = rate * (self.reference(q) if self.points_xy is not None else self.reference.at_distance(r))
        exact = dist <= self._EXACT_M
        if np.any(exact):
            floor_hit = self.cpm[idx[exact]]
            rate[exact] = np.where(floor_hit > 0, floor_hit, rate[exact])
        return rate

    def expected_cpm(self, point_m: Sequence[float] | np.ndarray) -> float:
        """Rate (CPM) at ``point_m`` (x, y, z) m; z is ignored (the map is the detector's plane)."""
        x, y, _ = _vec3(point_m, "point_m")
        return float(self.expected_cpm_xy(np.array([[x, y]]))[0])


def _check_readings(n_points: int, cpm: np.ndarray, dwell: np.ndarray) -> None:
    if cpm.size != n_points:
        raise ValueError(f"{n_points} points but {cpm.size} readings")
    if not (np.all(np.isfinite(cpm)) and np.all(cpm >= 0)):
        raise ValueError("readings must be finite and >= 0 CPM")
    if not (np.all(np.isfinite(dwell)) and np.all(dwell > 0)):
        raise ValueError("dwell times must be finite and > 0 s")
