"""Landmark (ALT) heuristic for the time-cost A* of :mod:`.flow_search`.

Goldberg & Harrelson, "Computing the shortest path: A* search meets graph theory" (SODA 2005):
with the exact travel times to and from a few landmark cells ``L``, the triangle inequality
bounds the time from any cell ``v`` to the goal ``t`` from below, on a directed graph too::

    T(v, t) >= T(v, L) - T(t, L)        T(v, t) >= T(L, t) - T(L, v)

The bound is admissible and consistent, so A* stays optimal. Unlike the time-to-goal field it
does not depend on the goal: the 2 K full Dijkstras (forward from and backward to each
landmark) are built once per map, current, speed and cost, and serve every later goal. A
landmark that a cell or the goal cannot reach adds no term (a cell that cannot reach a landmark
the goal reaches cannot reach the goal: its bound is infinite and it is never pushed).
Landmarks sit at the cells of the largest free region nearest the grid's corners, then its
edge midpoints: behind most goals as seen from most starts, where the bounds are tight.

Memory: 16 bytes a cell per landmark (float64, so the differences stay exact enough to keep
the bound below the true time).
"""
from __future__ import annotations

import math
import weakref

from numba import njit
import numpy as np

from ._grid import SearchGrid
from ..currents import CurrentField
from ..map_kernels import label_free

__all__ = ['NO_MARKS', 'landmark_bound', 'landmark_fields', 'goal_marks', 'MAX_LANDMARKS']

MAX_LANDMARKS = 8
# (forward (0, 1), backward (0, 1), goal terms (2, 0)): no landmarks.
NO_MARKS = (np.empty((0, 1)), np.empty((0, 1)), np.empty((2, 0)))


@njit(cache=True, nogil=True, inline='always')
def landmark_bound(fwd, back, at_goal, v):
    """The ALT lower bound on the cost from flat cell ``v`` to the goal (inf: unreachable).

    ``fwd[i, v]`` = cost from landmark i to v, ``back[i, v]`` = from v to landmark i,
    ``at_goal[0, i]`` = from landmark i to the goal, ``at_goal[1, i]`` = goal to landmark i.
    """
    best = 0.0
    for i in range(fwd.shape[0]):
        to_mark = at_goal[1, i]
        if to_mark < math.inf:
            a = back[i, v]
            if a == math.inf:
                return math.inf
            if a - to_mark > best:
                best = a - to_mark
        from_mark = at_goal[0, i]
        d = fwd[i, v]
        if from_mark < math.inf and d < math.inf and from_mark - d > best:
            best = from_mark - d
    return best


def _anchors(h: int, w: int) -> list[tuple[float, float]]:
    return [(0, 0), (w - 1, h - 1), (w - 1, 0), (0, h - 1), ((w - 1) / 2, 0),
            ((w - 1) / 2, h - 1), (0, (h - 1) / 2), (w - 1, (h - 1) / 2)]


def _landmark_cells(blocked: np.ndarray, count: int) -> list[int]:
    """Cells of the largest free region nearest the anchors: a landmark in a pocket the queries
    cannot reach bounds nothing. The grid graph's regions are the 4-connected ones (a diagonal
    move needs both orthogonal neighbours free)."""
    h, w = blocked.shape
    labels = label_free(blocked)
    if not labels.any():   # every cell blocked
        return []
    sizes = np.bincount(labels.reshape(-1))
    sizes[0] = 0
    free = np.flatnonzero(labels.reshape(-1) == int(np.argmax(sizes)))
    fy, fx = np.divmod(free, w)
    cells: list[int] = []
    for ax, ay in _anchors(h, w)[:count]:
        c = int(free[np.argmin((fx - ax) ** 2 + (fy - ay) ** 2)])
        if c not in cells:
            cells.append(c)
    return cells


# (blocked, u, v) weak references, the key, and the (forward, backward) fields, newest last.
_FIELDS: list[tuple[tuple, tuple, tuple[np.ndarray, np.ndarray]]] = []
_FIELDS_KEPT = 2


def landmark_fields(grid: SearchGrid, field: CurrentField, count: int, *, speed: float,
                    scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward, backward) costs, (K, cells) each, of up to ``count`` landmarks (steady
    ``field``); kept per (grid, current, count, speed, scale) while the grid and current live
    and are read-only."""
    from .flow_search import steady_dijkstra

    key = (int(count), speed, scale, grid.risk_weight)
    refs = (grid.blocked, field.u, field.v)
    for wrefs, k, value in _FIELDS:
        if k == key and all(r() is a for r, a in zip(wrefs, refs)):
            return value
    cells = _landmark_cells(grid.blocked, min(int(count), MAX_LANDMARKS))
    fwd, back = (np.stack([steady_dijkstra(grid, field, c, sign=sign, speed=speed, scale=scale)
                           for c in cells]) for sign in (1.0, -1.0))
    if not any(a.flags.writeable for a in refs):  # a writeable array could change under it
        _FIELDS.append((tuple(weakref.ref(a) for a in refs), key, (fwd, back)))
        del _FIELDS[:-_FIELDS_KEPT]
    return fwd, back


def goal_marks(fields: tuple[np.ndarray, np.ndarray], target: int) -> tuple:
    """The kernel's landmark argument for one goal: (forward, backward, goal terms)."""
    fwd, back = fields
    return fwd, back, np.ascontiguousarray(np.stack([fwd[:, target], back[:, target]]))
