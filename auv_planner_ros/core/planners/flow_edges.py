"""Edge costs of the time-cost grid graph in a current, and the heuristic they bound.

The graph of :mod:`.flow_search`: a move's cost is its length over the crab-angle ground
speed at its midpoint (:func:`move_cost`, the one definition). In a steady field those costs do
not change between queries, so :func:`edge_costs` evaluates all ``8 x cells`` of them once per
field, speed and cost scale (one compiled pass, 64 bytes a cell) and keeps them: a search then
reads one number per edge instead of sampling the current and solving the crab angle. A single
A* query reaches a fraction of the moves, so the first one on a field evaluates them as it
goes and only the next builds the array (:func:`query_edge_costs`); the whole-grid Dijkstras
(goal field, landmarks) build it at once.

The same array gives a heuristic that knows the current's direction. Let ``T_k`` be the least
cost of move ``k`` anywhere on the grid. Any path of moves to the goal makes good the
displacement ``d`` with ``n_k >= 0`` moves of each kind, ``sum n_k m_k = d``, and costs at least
``sum n_k T_k``; the least such sum over real ``n_k`` is a linear programme whose value is the
*gauge* of the convex hull of the points ``m_k / T_k`` (the fastest velocity of each move):
``max_f n_f . d`` over the hull's facets ``n_f`` (:func:`bound_facets`, :func:`gauge`). It is
a lower bound of every path's cost, and sublinear in ``d`` (a gauge satisfies the triangle
inequality), hence consistent (``h(u) <= T_k + h(v) <= c(u, v) + h(v)``), so A* stays optimal.
In a uniform current it is the exact cost of the open grid; it is never below the octile
distance over ``V + max |current|`` (every ``T_k`` is at least the move's length over that
speed), which it replaces, and which stays the bound of a time-varying field (whose costs
change as it is searched).
"""
from __future__ import annotations

import math
import weakref

from numba import njit
import numpy as np

from ._grid import MOVE_DX, MOVE_DY
from ..currents import CurrentField, ground_speed

__all__ = ['MOVE_LEN', 'MOVE_UX', 'MOVE_UY', 'REVERSE', 'bound_facets', 'cell_current',
           'edge_costs', 'gauge', 'move_cost', 'octile_facets', 'query_edge_costs']

_SQRT2 = math.sqrt(2.0)
MOVE_LEN = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2])
MOVE_UX = MOVE_DX / MOVE_LEN
MOVE_UY = MOVE_DY / MOVE_LEN
# The move back: k and REVERSE[k] join the same two cells in opposite directions.
REVERSE = np.array([1, 0, 3, 2, 7, 6, 5, 4], dtype=np.int64)
# Shrinks a facet bound by a few ulps, so rounding never lifts it above a path's true cost.
_SAFETY = 1.0 - 1e-12


@njit(cache=True, nogil=True, inline='always')
def cell_current(fu, fv, j, a, c):
    """(u, v) at flat cell ``c`` between frames j and j + 1, in float64 (sums of float32
    values would round to float32)."""
    cu = np.float64(fu[j, c])
    cv = np.float64(fv[j, c])
    if a > 0.0:
        cu += a * (fu[j + 1, c] - cu)
        cv += a * (fv[j + 1, c] - cv)
    return cu, cv


@njit(cache=True, nogil=True, inline='always')
def move_cost(fu, fv, j, fa, w, ux, uy, k, cuu, cvu, sign, speed, scale):
    """The cost of move ``k`` from cell (ux, uy) (current (cuu, cvu) there; ``sign`` -1: of
    the reverse move, the same midpoint current): its length over the crab-angle ground speed
    at the move's midpoint (the mean of the 2 or 4 cells it touches), times ``scale``; inf
    when the vehicle cannot make it good. The one edge cost of the time-cost graph, built into
    :func:`edge_costs` for a steady field and evaluated as searched for a time-varying one."""
    vx = ux + MOVE_DX[k]
    vy = uy + MOVE_DY[k]
    cuv, cvv = cell_current(fu, fv, j, fa, vy * w + vx)
    if k < 4:
        mu = 0.5 * (cuu + cuv)
        mv = 0.5 * (cvu + cvv)
    else:
        cua, cva = cell_current(fu, fv, j, fa, uy * w + vx)
        cuc, cvc = cell_current(fu, fv, j, fa, vy * w + ux)
        mu = 0.25 * (cuu + cuv + cua + cuc)
        mv = 0.25 * (cvu + cvv + cva + cvc)
    s = ground_speed(sign * MOVE_UX[k], sign * MOVE_UY[k], mu, mv, speed)
    if s <= 0.0:
        return np.inf
    return MOVE_LEN[k] * scale / s


@njit(cache=True, nogil=True)
def _edge_pass(fu, fv, h, w, speed, scale, out):
    """The least cost of each move direction over frame 0 (8,), and every move's cost
    (:func:`move_cost`; inf off the grid) written into ``out`` (cells * 8,) unless it is
    empty. Each entry of ``out`` is written once (no fill first: it is 64 bytes a cell)."""
    store = out.shape[0] > 0
    least = np.full(8, np.inf)
    for uy in range(h):
        for ux in range(w):
            u = uy * w + ux
            cuu, cvu = cell_current(fu, fv, 0, 0.0, u)
            for k in range(8):
                vx = ux + MOVE_DX[k]
                vy = uy + MOVE_DY[k]
                c = np.inf
                if 0 <= vx < w and 0 <= vy < h:
                    c = move_cost(fu, fv, 0, 0.0, w, ux, uy, k, cuu, cvu, 1.0, speed, scale)
                    if c < least[k]:
                        least[k] = c
                if store:
                    out[u * 8 + k] = c
    return least


@njit(cache=True, nogil=True, inline='always')
def gauge(facets, dx, dy):
    """The heuristic's lower bound for the displacement (dx, dy) to the goal: the largest
    ``n . d`` over the facets ``n`` of :func:`bound_facets`."""
    best = 0.0
    for i in range(facets.shape[0]):
        t = facets[i, 0] * dx + facets[i, 1] * dy
        if t > best:
            best = t
    return best


def octile_facets(scale: float) -> np.ndarray:
    """(8, 2) facets whose :func:`gauge` is the octile distance times ``scale``
    (``max(|dx|, |dy|) + (sqrt 2 - 1) min(|dx|, |dy|)``)."""
    a, b = 1.0, _SQRT2 - 1.0
    rows = [(sx * p, sy * q) for p, q in ((a, b), (b, a)) for sx in (1, -1) for sy in (1, -1)]
    return np.array(rows, dtype=np.float64) * float(scale)


def bound_facets(least: np.ndarray, fallback_scale: float) -> np.ndarray:
    """(F, 2) facets ``n_f`` of the convex hull of ``m_k / least[k]`` (scaled so ``n_f . x =
    1`` on the facet): ``gauge(d) = max_f n_f . d`` is the least cost of making good ``d``
    with moves no cheaper than ``least`` (module docstring). When a move is impossible
    everywhere (the hull does not hold the origin), the octile facets times
    ``fallback_scale`` instead."""
    from scipy.spatial import ConvexHull

    least = np.asarray(least, dtype=np.float64)
    if not np.all(np.isfinite(least)) or np.any(least <= 0.0):
        return octile_facets(fallback_scale)
    pts = np.stack([MOVE_DX / least, MOVE_DY / least], axis=1)
    eq = ConvexHull(pts).equations  # rows (nx, ny, offset): nx x + ny y + offset <= 0 inside
    if np.any(eq[:, 2] >= 0.0):
        return octile_facets(fallback_scale)
    return np.ascontiguousarray(eq[:, :2] / -eq[:, 2:3] * _SAFETY)


# (frames_u, frames_v) weak references, (speed, scale), and (edges or None, facets), newest last.
_EDGES: list[tuple[tuple, tuple, tuple[np.ndarray | None, np.ndarray]]] = []
_EDGES_KEPT = 2


def _kept(field: CurrentField, key: tuple) -> tuple[np.ndarray | None, np.ndarray] | None:
    refs = (field.frames_u, field.frames_v)
    for wrefs, k, value in _EDGES:
        if k == key and all(r() is a for r, a in zip(wrefs, refs)):
            return value
    return None


def edge_costs(field: CurrentField, *, speed: float, scale: float,
               build: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """(edges, facets) of a steady ``field``: ``edges[8 u + k]`` the cost of move ``k`` from
    flat cell ``u`` (:func:`move_cost`; inf off the grid or where it cannot be made good),
    ``facets`` its heuristic (:func:`bound_facets`). Built once per field, speed and scale and
    kept while the field lives (its arrays are read-only). With ``build`` False and no array
    kept yet, edges is None and only the facets are computed (one pass without storing, kept):
    for a single search, which evaluates a fraction of the moves, the array costs more than
    it saves."""
    key = (float(speed), float(scale))
    kept = _kept(field, key)
    if kept is not None and (kept[0] is not None or not build):
        return kept
    h, w = field.shape
    fu = field.frames_u.reshape(field.frames_u.shape[0], h * w)
    fv = field.frames_v.reshape(field.frames_v.shape[0], h * w)
    edges = np.empty(h * w * 8) if build else np.empty(0)
    least = _edge_pass(fu, fv, h, w, float(speed), float(scale), edges)
    facets = bound_facets(least, scale / (speed + field.max_speed))
    if build:
        edges.setflags(write=False)
    value = (edges if build else None, facets)
    refs = (field.frames_u, field.frames_v)
    _EDGES[:] = [e for e in _EDGES if not (e[1] == key and all(r() is a for r, a in
                                                               zip(e[0], refs)))]
    _EDGES.append((tuple(weakref.ref(a) for a in refs), key, value))
    del _EDGES[:-_EDGES_KEPT]
    return value


def query_edge_costs(field: CurrentField, *, speed: float,
                     scale: float) -> tuple[np.ndarray | None, np.ndarray]:
    """:func:`edge_costs` for one A* query: the first query on a field, speed and scale gets
    the facets only (its search evaluates the moves it reaches, a fraction of them); the next
    builds the array, which every later query reads."""
    seen = _kept(field, (float(speed), float(scale))) is not None
    return edge_costs(field, speed=speed, scale=scale, build=seen)
