"""Theta* in an ocean current: any-angle paths of least travel time or energy.

``theta_star`` with ``cost='time'`` or ``'energy'`` (:mod:`.theta_star` hands the query here).
The search is Theta* (Nash, Daniel, Koenig & Felner, AAAI 2007) on the 8-connected grid of
:mod:`.grid_search` (safe cells, no corner cutting, the same ``clearance`` option), with the
edge cost of :mod:`.flow_search` made exact for straight segments: the time to cross the
segment at through-water speed ``V`` crabbing against the current, integrated along it in
half-cell pieces, each piece seeing the current at its midpoint when the vehicle gets there
(:func:`core.currents.segment_time`, the function that flies every path in
:func:`core.currents.path_travel_time`); a segment with any piece the vehicle cannot make
good costs ``inf`` and is never taken. A node's cost is therefore the true travel time of its
polyline, in a steady or (under FIFO, see :mod:`.flow_search`) a time-varying current.

Against distance Theta* two things change. A straight segment is not the fastest way between
two points in a current, so each neighbour takes the cheaper of the two candidates (the move
from the expanded cell, and the segment from that cell's parent when it has line of sight),
not the parent segment whenever it is visible. And a segment's cost is integrated along its
length, so parent segments are tried only up to ``_REACH`` cells: beyond, a node starts a new
segment. The line of sight is :func:`.theta_star.line_of_sight` (the shared supercover test,
sped up over open water), so every segment is free. The heuristic, Euclidean distance over the
fastest possible ground speed ``V + max |current|``, is admissible and consistent. The result
is then string-pulled in the current (:func:`.flow_search.time_shortcut`: only ever faster).

Theta* is not optimal even for distance; in a current its paths are checked against the
time-cost Dijkstra of :mod:`.flow_search` (``test/test_currents_theta.py``).
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from ._grid import SearchGrid
from ._heap import heap_grow, heap_new, heap_push
from .base import failure
from .flow_search import COST_MODELS, current_field, next_open, open_move, time_shortcut
from .theta_star import free_radius, line_of_sight
from ..currents import path_travel_time, SAMPLE_STEP, segment_time
from ..errors import CurrentsError
from ..terrain import Terrain

__all__ = ['flow_theta_plan']

# Cells: the longest parent segment tried (its cost is integrated along its length, so the
# search's time grows with it). The string pulling afterwards joins the short segments: on the
# five 992^2 scenarios in the steady gyre, 16 against 48 is 2-3 x faster at travel times
# within 0.02 % (either way).
_REACH = 16.0


@njit(cache=True, nogil=True)
def _expand(blocked, radius, flow, speed, res, factor, hscale, reach, target, g, parent,
            closed, keys, nodes, size, counters):
    """The Theta* loop; returns ``(size, found)``, ``counters`` = [expansions, LOS tests].

    ``flow`` = (frames_u, frames_v, knots, period, start_time); ``factor`` turns seconds into
    the cost (1 or V^3). Returns early (not found, heap non-empty) when the next expansion
    could overflow the heap, so the caller grows it outside the loop.
    """
    fu, fv, knots, period, start = flow
    h, w = blocked.shape
    b = blocked.reshape(h * w)
    tx = target % w
    ty = target // w
    limit = keys.shape[0] - 8
    while True:
        u, ux, uy, size, found = next_open(keys, nodes, size, closed, limit, target, w,
                                           counters)
        if u < 0:
            return size, found
        p = parent[u]
        py = p // w
        px = p - py * w
        gu = g[u]
        gp = g[p]
        for k in range(8):
            v, vx, vy = open_move(b, h, w, ux, uy, k, closed)
            if v < 0:
                continue
            best = gu + factor * segment_time(fu, fv, knots, period, start, speed, ux, uy, vx,
                                              vy, gu / factor, res, SAMPLE_STEP)
            via = u
            dx = vx - px
            dy = vy - py
            if p != u and dx * dx + dy * dy <= reach * reach:
                counters[1] += 1
                if line_of_sight(blocked, radius, px, py, vx, vy):
                    c = gp + factor * segment_time(fu, fv, knots, period, start, speed, px,
                                                   py, vx, vy, gp / factor, res, SAMPLE_STEP)
                    if c < best:
                        best = c
                        via = p
            if best < g[v]:
                g[v] = best
                parent[v] = via
                ex = vx - tx
                ey = vy - ty
                size = heap_push(keys, nodes, size, best + hscale * math.sqrt(ex * ex + ey * ey),
                                 v)


@njit(cache=True, nogil=True)
def _theta(blocked, radius, flow, speed, res, factor, hscale, reach, source, target):
    """``(found, cost, parent, expansions, los tests)``; ``parent[v]`` is the flat cell ``v``'s
    segment starts from (the source its own)."""
    n = blocked.shape[0] * blocked.shape[1]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    keys, nodes = heap_new(4096)
    counters = np.zeros(2, dtype=np.int64)
    g[source] = 0.0
    parent[source] = source
    size = heap_push(keys, nodes, 0, 0.0, source)
    while True:
        size, found = _expand(blocked, radius, flow, speed, res, factor, hscale, reach, target,
                              g, parent, closed, keys, nodes, size, counters)
        if found or size == 0:
            return found, g[target], parent, counters[0], counters[1]
        keys, nodes = heap_grow(keys, nodes)


def _vertices(parent: np.ndarray, width: int, source: int, target: int) -> np.ndarray:
    """The segment ends (x, y) from source to target, by the parent links."""
    chain = [target]
    while chain[-1] != source:
        chain.append(int(parent[chain[-1]]))
    cells = np.array(chain[::-1], dtype=np.int64)
    return np.stack([cells % width, cells // width], axis=1).astype(np.float64)


def flow_theta_plan(terrain: Terrain, grid: SearchGrid, start: np.ndarray, goal: np.ndarray, *,
                    cost: str, vehicle_speed: float,
                    clearance: float = 0.0) -> tuple[np.ndarray, bool, dict]:
    """Theta* for ``cost`` time/energy in the terrain's currents: ``(path, success, info)``.

    ``info['cost']`` is the search's cost of its polyline (s, or V^3 s); ``travel_time_s`` and
    ``energy`` those of the returned (pulled) path.
    """
    if cost not in COST_MODELS[1:]:
        raise ValueError(f'flow_theta_plan cost must be time or energy, got {cost!r}')
    field = current_field(terrain)
    if grid.risk_weight > 0.0:
        raise CurrentsError("theta_star with cost 'time'/'energy' needs risk_weight 0: its "
                            'cost is the travel time of each segment')
    speed = float(vehicle_speed)
    factor = speed ** 3 if cost == 'energy' else 1.0
    res = float(terrain.resolution)
    hscale = res * factor / (speed + field.max_speed)
    source, target = grid.cell_index(start), grid.cell_index(goal)
    found, value, parent, expanded, los = _theta(
        grid.blocked, free_radius(terrain, clearance), field.kernel_args(), speed, res, factor,
        hscale, _REACH, source, target)
    info = {'expansions': int(expanded), 'iterations': int(expanded), 'los_checks': int(los),
            'cost': float(value), 'clearance_relaxed_at': list(grid.relaxed)}
    if not found:
        return failure(start, f'goal unreachable in the current: the {int(expanded)} cells '
                       'reachable from the start do not include it (segments the current '
                       f'(up to {field.max_speed:.3g} m/s) does not let the vehicle make good '
                       f'at vehicle_speed {speed:g} m/s are refused)', **info)
    # Exact endpoints; each lies in its own safe cell, so the joins to the centres are free.
    path = np.concatenate([start.reshape(1, 2), _vertices(parent, grid.shape[1], source, target),
                           goal.reshape(1, 2)])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
    path = time_shortcut(grid.blocked, field, path[keep], vehicle_speed=speed, resolution=res)
    t, e = path_travel_time(field, path, vehicle_speed=speed, resolution=res)
    info.update(travel_time_s=t, energy=e, currents=field.name, time_varying=not field.steady)
    return path, True, info
