"""Shortest paths around known obstacles: the first leg toward a goal, for the belief observation.

A visibility graph over the corners of the known boxes, each grown by a clearance (about the robot's half
width plus a margin), with Dijkstra over it. Exact for convex polygonal obstacles; the graph has 4K + 2
nodes for K boxes, so a query costs tens of microseconds for the few boxes of a site.

Units: m, rad. Knows nothing of MuJoCo, gym or RL.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from saccl.estimation.filter import slab_chords

__all__ = ["PATH_CLEARANCE_M", "first_leg"]

PATH_CLEARANCE_M = 0.45
"""Default clearance of a path from the known boxes, m: the robot's half width (~0.25 m) plus a margin."""
_EPS_M = 1e-6


def _corners(boxes: np.ndarray) -> np.ndarray:
    """(4K, 2) corners of (K, 5) boxes ``(cx, cy, hx, hy, yaw)``."""
    out = []
    for cx, cy, hx, hy, yaw in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            lx, ly = sx * hx, sy * hy
            out.append((cx + c * lx - s * ly, cy + s * lx + c * ly))
    return np.asarray(out, dtype=float).reshape(-1, 2)


def _local(boxes: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K,) |x| and |y| of point ``p`` in each box's own frame, m."""
    c, s = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    dx, dy = p[0] - boxes[:, 0], p[1] - boxes[:, 1]
    return np.abs(dx * c + dy * s), np.abs(-dx * s + dy * c)


def _margin(boxes: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(K,) how far each box could grow (both half sides alike) before it holds point ``p``, m (0 inside)."""
    lx, ly = _local(boxes, p)
    return np.maximum(np.maximum(lx - boxes[:, 2], ly - boxes[:, 3]), 0.0)


def _inside(boxes: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(K,) whether point ``p`` lies strictly inside each box."""
    lx, ly = _local(boxes, p)
    return (lx < boxes[:, 2]) & (ly < boxes[:, 3])


def first_leg(
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    boxes: np.ndarray,
    clearance_m: float,
    arena_m: Sequence[float],
    near: Literal["bare", "distance"] = "bare",
) -> tuple[np.ndarray, float]:
    """The direction of the first leg of the shortest path from start to goal around the boxes.

    Args:
        start_xy, goal_xy: m.
        boxes: (K, 5) known obstacles ``(cx, cy, half_x, half_y, yaw)``, m and rad.
        clearance_m: how much the boxes grow (the path keeps this far from them), m.
        arena_m: (W, H); corners outside the arena are not used.
        near: a box whose grown footprint holds the start or the goal: ``bare``, used without the clearance
            (the path may graze its corner, which the robot's body cannot pass); ``distance``, grown as far
            as it can be without holding them, so the path keeps the distance the robot already has.

    Returns:
        (unit vector (2,), path length m); if the goal lies inside a box itself, or no path exists, the
        straight line.
    """
    a = np.asarray(start_xy, dtype=float).reshape(2)
    g = np.asarray(goal_xy, dtype=float).reshape(2)
    straight = g - a
    dist = float(np.hypot(*straight))
    unit = straight / dist if dist > _EPS_M else np.zeros(2)
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 5)
    if boxes.shape[0] == 0 or dist <= _EPS_M or _inside(boxes, g).any():
        return unit, dist
    grow = np.full(len(boxes), float(clearance_m))
    if near == "distance":  # a hair less, so that the start (or goal) stays outside its box
        grow = np.minimum(grow, np.maximum(np.minimum(_margin(boxes, a), _margin(boxes, g)) - 1e-3, 0.0))
    grown = boxes.copy()
    grown[:, 2:4] += grow[:, None]
    held = _inside(grown, a) | _inside(grown, g)
    grown[held, 2:4] = boxes[held, 2:4]
    # Segments may run along the grown boxes' faces and through their corners: test against a hair less.
    test = grown.copy()
    test[:, 2:4] -= 1e-4
    if not (slab_chords(test, a, g) > _EPS_M).any():
        return unit, dist
    w, h = (float(v) for v in arena_m)
    corners = _corners(grown)
    keep = (corners[:, 0] > 0) & (corners[:, 0] < w) & (corners[:, 1] > 0) & (corners[:, 1] < h)
    corners = corners[keep]
    corners = (
        corners[~np.array([_inside(test, c).any() for c in corners], dtype=bool)] if len(corners) else corners
    )
    nodes = np.vstack([a, g, corners])
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    blocked = (slab_chords(test, nodes[i], nodes[j]) > _EPS_M).any(axis=1)
    lengths = np.hypot(*(nodes[j] - nodes[i]).T)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for u, v, ln, b in zip(i, j, lengths, blocked, strict=True):
        if not b:
            adj[u].append((v, ln))
            adj[v].append((u, ln))
    best = [math.inf] * n
    first = [-1] * n  # the first node after the start on the best path
    best[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > best[u]:
            continue
        if u == 1:
            break
        for v, ln in adj[u]:
            if d + ln < best[v]:
                best[v] = d + ln
                first[v] = v if u == 0 else first[u]
                heapq.heappush(heap, (d + ln, v))
    if not math.isfinite(best[1]):
        return unit, dist
    leg = nodes[first[1]] - a
    return leg / float(np.hypot(*leg)), float(best[1])
