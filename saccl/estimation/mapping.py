"""An occupancy grid of the obstacles the range finder has seen, and shortest paths on it.

The searcher does not know the unknown obstacles, but its range finder hits them. ``ObstacleMap`` marks
each hit (a point, m) in a grid of ``cell_m`` cells, grows the marks by a clearance (the robot's half
width plus a margin), and answers "which way does the shortest path to the goal start?" with Dijkstra
over the free cells (8-connected, ``scipy.sparse.csgraph``). Cells never seen are taken as free: the
planner is optimistic, and a box it has not seen yet does not exist for it.

Units: m. Knows nothing of MuJoCo, gym or RL.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

__all__ = ["ObstacleMap"]

_STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


class ObstacleMap:
    """Obstacle cells seen so far, and the first leg of the shortest path around them.

    Args:
        arena_m: (W, H) of the area x in [0, W], y in [0, H], m.
        cell_m: side of a grid cell, m.
        clearance_m: how far a path keeps from a seen hit, m (rounded up to whole cells).
        lookahead_m: the leg points at the path's point this far along it, m.
    """

    def __init__(
        self,
        arena_m: Sequence[float],
        cell_m: float = 0.25,
        clearance_m: float = 0.45,
        lookahead_m: float = 1.0,
    ) -> None:
        w, h = (float(v) for v in arena_m)
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise ValueError(f"arena_m must be two finite sides > 0 m, got {arena_m!r}")
        if not (cell_m > 0 and clearance_m >= 0 and lookahead_m > 0):
            raise ValueError("cell_m and lookahead_m must be > 0 m and clearance_m >= 0 m")
        self.arena_m = (w, h)
        self.cell_m = float(cell_m)
        self.shape = (max(1, math.ceil(w / cell_m)), max(1, math.ceil(h / cell_m)))
        self.hits = np.zeros(self.shape, dtype=bool)
        """(nx, ny) cells holding at least one range hit."""
        r = math.ceil(clearance_m / cell_m - 1e-9)
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        self._kernel = xx**2 + yy**2 <= r * r + r  # a disc of radius ~clearance
        self._lookahead_cells = max(1, round(lookahead_m / cell_m))
        self._blocked: np.ndarray | None = None  # the grown hits, rebuilt lazily after new hits
        self._version = 0  # counts the changes of ``hits``
        self._graph_key: tuple | None = None
        self._graph = None  # the free cells' graph of the last query (the map changes rarely)

    def cell(self, xy: Sequence[float]) -> tuple[int, int]:
        """The grid cell holding ``xy`` (m), clamped into the grid."""
        i = min(max(int(xy[0] / self.cell_m), 0), self.shape[0] - 1)
        j = min(max(int(xy[1] / self.cell_m), 0), self.shape[1] - 1)
        return i, j

    def center(self, cell: tuple[int, int]) -> np.ndarray:
        """The centre of a grid cell, m."""
        return (np.asarray(cell, dtype=float) + 0.5) * self.cell_m

    def add_hits(self, points_xy: np.ndarray) -> None:
        """Mark range hits, (n, 2) m (points outside the arena are dropped)."""
        p = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        w, h = self.arena_m
        p = p[np.isfinite(p).all(axis=1) & (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)]
        if len(p) == 0:
            return
        idx = (p / self.cell_m).astype(int)
        idx[:, 0] = np.minimum(idx[:, 0], self.shape[0] - 1)
        idx[:, 1] = np.minimum(idx[:, 1], self.shape[1] - 1)
        if not self.hits[idx[:, 0], idx[:, 1]].all():
            self.hits[idx[:, 0], idx[:, 1]] = True
            self._blocked = None
            self._version += 1

    def blocked(self) -> np.ndarray:
        """(nx, ny) cells closer than the clearance to a hit."""
        if self._blocked is None:
            self._blocked = ndimage.binary_dilation(self.hits, structure=self._kernel)
        return self._blocked

    def first_leg(self, start_xy: Sequence[float], goal_xy: Sequence[float]) -> tuple[np.ndarray, float]:
        """The direction of the first leg of the shortest grid path from start to goal around the seen hits.

        Returns:
            (unit vector (2,), path length m). The straight line (and its length) when nothing was seen,
            start and goal share a cell, or no path exists. The start's and the goal's own cells count as
            free (a robot against a wall, a goal behind a hit).
        """
        a = np.asarray(start_xy, dtype=float).reshape(2)
        g = np.asarray(goal_xy, dtype=float).reshape(2)
        straight = g - a
        dist = float(np.hypot(*straight))
        unit = straight / dist if dist > 1e-9 else np.zeros(2)
        if not self.hits.any():
            return unit, dist
        sc, gc = self.cell(a), self.cell(g)
        if sc == gc:
            return unit, dist
        free = ~self.blocked()
        free[sc] = free[gc] = True
        if self._clear(free, a, g):
            return unit, dist
        nx, ny = self.shape
        ids = np.arange(nx * ny).reshape(nx, ny)
        key = (self._version, sc if self._blocked[sc] else None, gc if self._blocked[gc] else None)
        if key != self._graph_key:
            self._graph, self._graph_key = _grid_graph(free), key
        cost, pred = dijkstra(self._graph, indices=ids[sc], return_predecessors=True)
        if not math.isfinite(cost[ids[gc]]):
            return unit, dist
        path = [ids[gc]]
        while path[-1] != ids[sc]:
            path.append(pred[path[-1]])
        path.reverse()  # start ... goal, as cell ids
        k = min(self._lookahead_cells, len(path) - 1)
        # Aim at the path's cell ``lookahead_m`` ahead (the goal itself when it is nearer).
        target = g if k == len(path) - 1 else self.center(divmod(int(path[k]), ny))
        leg = target - a
        n = float(np.hypot(*leg))
        return (leg / n if n > 1e-9 else unit), float(cost[ids[gc]]) * self.cell_m

    def _clear(self, free: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the segment a-b crosses free cells only (sampled at a quarter cell)."""
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / (0.25 * self.cell_m)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        p = a + t * (b - a)
        i = np.clip((p[:, 0] / self.cell_m).astype(int), 0, self.shape[0] - 1)
        j = np.clip((p[:, 1] / self.cell_m).astype(int), 0, self.shape[1] - 1)
        return bool(free[i, j].all())


def _grid_graph(free: np.ndarray):
    """The 8-connected graph (CSR, edge lengths in cells) of the ``free`` cells, no corner cutting."""
    nx, ny = free.shape
    ids = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, lens = [], [], []
    for di, dj in _STEPS:
        src = free[max(0, -di) : nx - max(0, di), max(0, -dj) : ny - max(0, dj)]
        dst = free[max(0, di) : nx + min(0, di) or None, max(0, dj) : ny + min(0, dj) or None]
        ok = src & dst
        if di and dj:  # no corner cutting between two blocked cells
            ok &= free[max(0, di) : nx + min(0, di) or None, max(0, -dj) : ny - max(0, dj)]
            ok &= free[max(0, -di) : nx - max(0, di), max(0, dj) : ny + min(0, dj) or None]
        s = ids[max(0, -di) : nx - max(0, di), max(0, -dj) : ny - max(0, dj)][ok]
        rows.append(s)
        cols.append(s + di * ny + dj)
        lens.append(np.full(len(s), math.hypot(di, dj)))
    return coo_matrix(
        (np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny)
    ).tocsr()
