"""A* and Dijkstra on the 8-connected grid graph, compiled with numba.

Graph (the package contract, and the MovingAI benchmark convention so lengths can be checked
against ``.scen`` optima): every safe cell is a node; moves go to the 8 neighbours, straight
moves cost 1 and diagonal ones sqrt(2); a diagonal move needs both orthogonal neighbours free
(no corner cutting); unsafe cells are never entered. Such paths pass the shared line-of-sight
test, so their ``collision_rate`` is exactly 0. Optional ``risk_weight`` and ``clearance``
reshape the graph the same way for all graph/sampling planners (see :mod:`._grid`).

Algorithms: Dijkstra, "A note on two problems in connexion with graphs", Numer. Math. 1, 1959;
A*: Hart, Nilsson & Raphael, "A formal basis for the heuristic determination of minimum cost
paths", IEEE Trans. SSC 4(2), 1968, with the octile-distance heuristic (consistent for this
graph, so each node is expanded once).

Speed: the loop is one ``@njit`` kernel over flat arrays (g-values, a one-byte arrival
direction and a closed flag per cell, and the array heap of :mod:`._heap`), so no Python
object is touched per node. Memory is about 10 bytes per cell plus 16 per heap entry;
uniform-cost Dijkstra (:mod:`.dijkstra_ring`) holds one byte per cell plus its wavefront.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import ClassVar, Sequence

from numba import njit
import numpy as np

from ._grid import GridOptions, MOVE_DX, MOVE_DY, move_target, padded_cell, padded_mask, \
    prepare_grid, SearchGrid
from ._heap import heap_grow, heap_new, heap_pop, heap_push
from .base import BasePlanner, check_endpoints, failure
from .dijkstra_ring import CLOSED, dial_search
from .flow_search import flow_plan, FlowOptions
from .jps import jps_search
from ..terrain import Terrain

__all__ = ['AStarPlanner', 'DijkstraPlanner', 'GridSearchResult', 'grid_path',
           'shortest_grid_path', 'distance_field', 'octile_distance']

_SQRT2 = math.sqrt(2.0)
_DX = MOVE_DX
_DY = MOVE_DY


def octile_distance(a: Sequence[float], b: Sequence[float]) -> float:
    """Shortest 8-connected length between two cells on an empty grid."""
    dx = abs(float(a[0]) - float(b[0]))
    dy = abs(float(a[1]) - float(b[1]))
    return dx + dy + (_SQRT2 - 2.0) * min(dx, dy)


@njit(cache=True, nogil=True)
def _expand(b, z, risk_weight, w, h, target, use_heuristic, g, came, closed, keys, nodes, size,
            expanded):
    """The search loop proper; returns ``(size, expanded, found)``.

    It stops early, with ``found`` False and a non-empty heap, when the heap could overflow on
    the next expansion (which pushes at most 8 entries), so the caller can grow it and call
    again. Keeping the growth out of this function matters: a heap array reassigned inside the
    hot loop defeats the compiler's optimisation of it and doubles the run time.
    """
    tx = target % w if target >= 0 else 0
    ty = target // w if target >= 0 else 0
    limit = keys.shape[0] - 8
    while size > 0:
        if size > limit:
            return size, expanded, False
        _, u, size = heap_pop(keys, nodes, size)
        if closed[u]:
            continue  # a stale entry: u was pushed again with a lower key and settled
        closed[u] = 1
        expanded += 1
        if u == target:
            return size, expanded, True
        uy = u // w
        ux = u - uy * w
        gu = g[u]
        for k in range(8):
            v = move_target(b, h, w, ux, uy, k)
            if v < 0 or closed[v] != 0:
                continue
            vx = ux + _DX[k]
            vy = uy + _DY[k]
            cost = _SQRT2 if k >= 4 else 1.0
            if risk_weight > 0.0:
                cost *= 1.0 + risk_weight * 0.5 * (z[u] + z[v])
            gv = gu + cost
            if gv < g[v]:
                g[v] = gv
                came[v] = k + 1
                f = gv
                if use_heuristic:
                    dx = abs(vx - tx)
                    dy = abs(vy - ty)
                    f += dx + dy + (_SQRT2 - 2.0) * min(dx, dy)
                size = heap_push(keys, nodes, size, f, v)
    return size, expanded, False


@njit(cache=True, nogil=True)
def _unpad(g, came, h, w):
    """The padded search's fields on the grid proper (arrival codes without the closed bit)."""
    pw = w + 2
    g_out = np.empty(h * w)
    c_out = np.empty(h * w, dtype=np.uint8)
    for y in range(h):
        for x in range(w):
            q = (y + 1) * pw + x + 1
            g_out[y * w + x] = g[q]
            c_out[y * w + x] = came[q] & (CLOSED - 1)
    return g_out, c_out


def _search(blocked: np.ndarray, elevation: np.ndarray, risk_weight: float, source: int,
            target: int, use_heuristic: bool) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Best-first search from flat cell ``source``; ``target < 0`` settles every reachable cell.

    Returns ``(g, came, expanded, found)``: g-values (inf = not reached), the move index + 1 by
    which each cell was reached (0 = not reached / source), the number of expansions, and
    whether ``target`` was settled. Uniform-cost Dijkstra runs on the bucket ring
    (:mod:`.dijkstra_ring`), keeping every settled distance.
    """
    if use_heuristic or risk_weight > 0.0:
        return _heap_search(blocked, elevation, risk_weight, source, target, use_heuristic)
    h, w = blocked.shape
    came, g, _, expanded, found = dial_search(
        padded_mask(blocked), padded_cell(source, w),
        padded_cell(target, w) if target >= 0 else -1, True)
    g, came = _unpad(g, came, h, w)
    return g, came, int(expanded), bool(found)


@njit(cache=True, nogil=True)
def _heap_search(blocked, elevation, risk_weight, source, target, use_heuristic):
    """:func:`_search` on the binary heap (A* or Dijkstra under a risk weight)."""
    h, w = blocked.shape
    n = h * w
    b = blocked.reshape(n)
    z = elevation.reshape(n)
    g = np.full(n, np.inf)
    came = np.zeros(n, dtype=np.uint8)
    closed = np.zeros(n, dtype=np.uint8)
    keys, nodes = heap_new(1024 + n // 16)
    g[source] = 0.0
    size = heap_push(keys, nodes, 0, 0.0, source)
    expanded = 0
    while True:
        size, expanded, found = _expand(b, z, risk_weight, w, h, target, use_heuristic, g, came,
                                        closed, keys, nodes, size, expanded)
        if found or size == 0:
            return g, came, expanded, found
        keys, nodes = heap_grow(keys, nodes)


@njit(cache=True, nogil=True)
def _trace(came, width, source, target):
    """Cell centres (x, y) from source to target, following the arrival moves backwards
    (``came``'s high bit, a closed mark, is ignored)."""
    count = 1
    u = target
    while u != source:
        k = (came[u] & 0x7F) - 1
        u -= _DY[k] * width + _DX[k]
        count += 1
    out = np.empty((count, 2))
    u = target
    for i in range(count - 1, -1, -1):
        out[i, 0] = u % width
        out[i, 1] = u // width
        if i > 0:
            k = (came[u] & 0x7F) - 1
            u -= _DY[k] * width + _DX[k]
    return out


def _with_endpoints(cells: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Cell path with the exact start and goal points at its ends.

    A point and the centre of its nearest cell lie in that one (convex, safe) cell, so the extra
    end segments are as free as the cell path itself.
    """
    parts = []
    if np.any(cells[0] != start):
        parts.append(start.reshape(1, 2))
    parts.append(cells)
    if np.any(cells[-1] != goal):
        parts.append(goal.reshape(1, 2))
    return np.concatenate(parts) if len(parts) > 1 else cells


@dataclass
class GridSearchResult:
    """One grid search: ``path`` (None when there is none), its cost, and the effort spent."""

    path: np.ndarray | None
    cost: float
    expansions: int
    reason: str = ''
    relaxed: tuple[str, ...] = ()

    @property
    def success(self) -> bool:
        return self.path is not None


def shortest_grid_path(grid: SearchGrid, start: np.ndarray, goal: np.ndarray, *,
                       heuristic: bool = True) -> GridSearchResult:
    """A* (``heuristic``) or Dijkstra on a prepared grid, endpoints exact (checked before)."""
    source = grid.cell_index(start)
    target = grid.cell_index(goal)
    if heuristic and grid.risk_weight <= 0.0:
        # Uniform step costs: jump point search finds the same optimal length.
        cells, cost, expanded = jps_search(grid.blocked, source, target)
        if len(cells) == 0:
            return GridSearchResult(
                None, math.inf, int(expanded),
                'goal unreachable: no jump point reachable from the start reaches it',
                grid.relaxed)
        return GridSearchResult(_with_endpoints(cells, start, goal), float(cost), int(expanded),
                                '', grid.relaxed)
    if heuristic or grid.risk_weight > 0.0:
        g, came, expanded, found = _heap_search(grid.blocked, grid.elevation, grid.risk_weight,
                                                source, target, heuristic)
        width, shift = grid.shape[1], 0
        cost = g[target]
    else:
        # Traced on the padded grid itself: unpadding the fields would cost a pass over them.
        width, shift = grid.shape[1] + 2, 1
        source = padded_cell(source, grid.shape[1])
        target = padded_cell(target, grid.shape[1])
        came, _, cost, expanded, found = dial_search(padded_mask(grid.blocked), source, target,
                                                     False)
    if not found:
        return GridSearchResult(
            None, math.inf, int(expanded),
            f'goal unreachable: the {int(expanded)} cells reachable from the start do not '
            'include it', grid.relaxed)
    cells = _trace(came, width, source, target) - shift
    return GridSearchResult(_with_endpoints(cells, start, goal), float(cost), int(expanded),
                            '', grid.relaxed)


def grid_path(terrain: Terrain, start: Sequence[float], goal: Sequence[float],
              heuristic: bool = True, *, risk_weight: float = 0.0,
              clearance: float = 0.0) -> GridSearchResult:
    """Shortest 8-connected path (A* when ``heuristic``, else Dijkstra), for other planners.

    The path runs through cell centres from ``start`` to ``goal`` (both exact); ``cost`` is the
    (risk-weighted) graph cost. Unsafe or off-grid endpoints give a result with a reason.
    """
    s = np.asarray(start, dtype=np.float64).reshape(2)
    gl = np.asarray(goal, dtype=np.float64).reshape(2)
    reason = check_endpoints(terrain, s, gl)
    if reason:
        return GridSearchResult(None, math.inf, 0, reason)
    grid = prepare_grid(terrain, (('start', s), ('goal', gl)), risk_weight=risk_weight,
                        clearance=clearance)
    return shortest_grid_path(grid, s, gl, heuristic=heuristic)


def distance_field(terrain: Terrain, goal: Sequence[float], *, risk_weight: float = 0.0,
                   clearance: float = 0.0) -> np.ndarray:
    """Cost-to-go to ``goal`` from every cell: float64 (H, W), inf where unreachable.

    Dijkstra from the goal over the same graph as :func:`grid_path` (moves are symmetric, so
    distance from the goal is distance to it). Blocked cells are inf.
    """
    gl = np.asarray(goal, dtype=np.float64).reshape(2)
    if not terrain.is_safe_point(gl):
        raise ValueError(f'goal ({gl[0]:.2f}, {gl[1]:.2f}) is off the grid or unsafe')
    grid = prepare_grid(terrain, (('goal', gl),), risk_weight=risk_weight, clearance=clearance)
    g, _, _, _ = _search(grid.blocked, grid.elevation, grid.risk_weight, grid.cell_index(gl), -1,
                         False)
    return g.reshape(terrain.shape)


class _GridSearchPlanner(BasePlanner):
    heuristic: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Config(FlowOptions, GridOptions):
        pass

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        cfg = self.config
        grid = prepare_grid(terrain, (('start', start), ('goal', goal)),
                            risk_weight=cfg.risk_weight, clearance=cfg.clearance)
        if cfg.cost != 'distance':  # time / energy in the terrain's currents
            return flow_plan(terrain, grid, start, goal, heuristic=self.heuristic,
                             cost=cfg.cost, vehicle_speed=cfg.vehicle_speed,
                             goal_field=cfg.goal_field, landmarks=cfg.landmarks)
        res = shortest_grid_path(grid, start, goal, heuristic=self.heuristic)
        info = {'expansions': res.expansions, 'iterations': res.expansions, 'cost': res.cost,
                'clearance_relaxed_at': list(res.relaxed)}
        if res.path is None:
            return failure(start, res.reason, **info)
        return res.path, True, info


class AStarPlanner(_GridSearchPlanner):
    """A* with the octile heuristic: optimal 8-connected paths, fewest expansions."""

    name: ClassVar[str] = 'astar'
    heuristic: ClassVar[bool] = True


class DijkstraPlanner(_GridSearchPlanner):
    """Dijkstra (A* with h = 0): the same optimal lengths, uninformed search order."""

    name: ClassVar[str] = 'dijkstra'
    heuristic: ClassVar[bool] = False
