"""``optimal_any_angle``: the exact shortest safe any-angle path, the benchmark's lower bound.

A shortest polyline among obstacles bends only at obstacle corners (Lozano-Perez & Wesley, "An
algorithm for planning collision-free paths among polyhedral obstacles", CACM 22, 1979), so the
shortest path over the *visibility graph* -- nodes: the start, the goal and the corners of
unsafe cells; edges: the pairs in line of sight -- is the shortest path there is. Here the line
of sight is the package's own supercover test (:func:`..geometry.segment_is_free`, through
:func:`.theta_star.line_of_sight`, which agrees with it and jumps over open water), so every
returned segment passes it and the path's ``collision_rate`` is exactly 0; and, since an
obstacle corner is only ever needed where two or more of the four cells around it are free and
those cells do not make a straight wall, only such *convex* corners whose own point is safe
(the corner's nearest cell, the cell up-right of it, is free) are nodes.

The graph is never built. A* (Euclidean heuristic, consistent) runs over the nodes with the
edges evaluated lazily, as Lazy Theta* does on grids (Nash, Koenig & Tovey, AAAI 2010): a node
is generated from every expanded node as if in sight, and the line of sight is tested once,
when it is expanded; if the assumed parent is hidden, the best expanded node that does see it
becomes its parent and it is queued again with that (exact) cost. Every node therefore closes
with its exact cost-to-come, and the search stops when the goal closes: the length is the
optimum over the graph. A bound (Theta*'s length, any feasible path's length would do) prunes
nodes that cannot lie on a shorter path; if nothing is found under it the search is repeated
without one, so the result never depends on it.

Cost: on the default 992 x 992 seabed about 12 500 corner nodes; one query takes seconds, not
the milliseconds of Theta*: this planner is the yardstick, not a vehicle's planner.

``cost='time'`` or ``'energy'`` (in the terrain's currents, ``vehicle_speed`` V through the
water): the same graph, nodes and tangent rule, each edge costing its crab-angle travel time
integrated along the segment (:func:`core.currents.segment_time`, the integrator of flow
Theta* and of every path's flight; time-dependent in a time-varying field, leaving a node when
the vehicle reaches it), times ``V^3`` for energy; a segment with a piece the vehicle cannot
make good is refused. The heuristic is the Euclidean distance over ``V + max |current|``; the
bound is time-cost A*'s graph cost. What it returns is the fastest path among those that bend
only at convex obstacle corners, tangentially. In a uniform current that is the fastest path
there is (the time to cross a segment is then a strictly convex norm of it, whose shortest
paths among polygons are such corner paths, as for length); in a varying current the fastest
path curves in open water and this is an upper bound of it (``test/test_currents_any_angle.py``:
within 2 % of flow Theta* in a vortex and a shear, 3-12 % slower in a double gyre, whose
optimum bends away from every corner).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import ClassVar

from numba import njit
import numpy as np

from .base import BasePlanner, failure
from .flow_search import CostOptions, current_field
from .theta_star import free_radius, line_of_sight
from ..currents import CurrentField, path_travel_time, SAMPLE_STEP, segment_time
from ..geometry import first_blocked_segment, segment_is_free
from ..params import param
from ..terrain import Terrain

__all__ = ['OptimalAnyAngleConfig', 'OptimalAnyAnglePlanner', 'corner_nodes']


@dataclass(frozen=True)
class OptimalAnyAngleConfig(CostOptions):
    prune_with_theta_star: bool = param(
        True, "prune with Theta*'s length as an upper bound (cost time/energy: the graph cost "
        'of time-cost A*; the result is the same; without it the search explores every '
        'corner that is closer than the optimum)')


# Still-water placeholders for the kernel's current arguments under cost 'distance'.
_STILL = (np.zeros((1, 2, 2), dtype=np.float32), np.zeros((1, 2, 2), dtype=np.float32),
          np.zeros(1), 0.0, 0.0)


# Corner offset into free water: a segment that touches an unsafe cell, even at a corner point,
# fails the line of sight, so the optimum is approached, not attained, by paths grazing the
# corners; nodes this close to them give it to well under 1e-4 cells per bend.
CORNER_OFFSET = 1e-6


def corner_nodes(terrain: Terrain, offset: float = CORNER_OFFSET) -> tuple[np.ndarray, np.ndarray]:
    """The visibility-graph nodes: (K, 2) [x, y] points and (K,) int8 tangent signs.

    A corner point (c + 0.5, r + 0.5) touches cells (r, c), (r, c + 1), (r + 1, c) and
    (r + 1, c + 1); off-grid cells count as unsafe. Only a *convex* corner -- exactly one of the
    four unsafe, or exactly two diagonally opposite ones -- can be a bend of a shortest path.
    Its node lies ``offset`` into each free quadrant that faces the unsafe cell(s) diagonally.
    The sign ``s`` is the product of the unsafe quadrant's axis signs (the same for both of a
    diagonal pair): a straight line through the corner in direction (dx, dy) stays out of the
    unsafe cells, i.e. is tangent to them, exactly when ``s * dx * dy <= 0``.
    """
    b = terrain.unsafe
    h, w = b.shape
    pad = np.ones((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = b
    # The four cells around each corner, as quadrants (unsafe mask, x sign, y sign); quadrant
    # 3 - k is opposite quadrant k.
    quads = ((pad[:-1, :-1], -1, -1), (pad[:-1, 1:], 1, -1), (pad[1:, :-1], -1, 1),
             (pad[1:, 1:], 1, 1))
    n = sum(q[0].astype(np.int8) for q in quads)
    diagonal = (n == 2) & ((quads[0][0] & quads[3][0]) | (quads[1][0] & quads[2][0]))
    pts, sgn = [], []
    for k, (unsafe, fx, fy) in enumerate(quads):
        # A node in free quadrant k: facing a lone unsafe cell across the corner (tangent sign
        # that cell's, = k's own), or between a diagonal pair (the pair's, = minus k's).
        for where, s in (((n == 1) & quads[3 - k][0], fx * fy), (diagonal & ~unsafe, -fx * fy)):
            rows, cols = np.nonzero(where)
            # pad row i is grid row i - 1: corner (i, j) sits at (x, y) = (j - 0.5, i - 0.5).
            pts.append(np.stack([cols - 0.5 + fx * offset, rows - 0.5 + fy * offset], axis=1))
            sgn.append(np.full(len(rows), s, dtype=np.int8))
    return np.concatenate(pts).astype(np.float64), np.concatenate(sgn)


@njit(cache=True, nogil=True)
def _tangent(sgn, xs, ys, u, v):
    """The edge u-v leaves both its corner nodes tangentially (start and goal: sign 0)."""
    dx = xs[v] - xs[u]
    dy = ys[v] - ys[u]
    tol = 1e-5 * (dx * dx + dy * dy)  # the nodes sit 1e-6 off their corners
    p = dx * dy
    return sgn[u] * p <= tol and sgn[v] * p <= tol


@njit(cache=True, nogil=True)
def _sift_up(heap, pos, key, i):
    node = heap[i]
    k = key[node]
    while i > 0:
        parent = (i - 1) >> 1
        if key[heap[parent]] <= k:
            break
        heap[i] = heap[parent]
        pos[heap[i]] = i
        i = parent
    heap[i] = node
    pos[node] = i


@njit(cache=True, nogil=True)
def _pop_min(heap, pos, key, size):
    """Remove and return the node of least key (indexed heap: one entry per node)."""
    top = heap[0]
    pos[top] = -1
    size -= 1
    if size > 0:
        node = heap[size]
        k = key[node]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and key[heap[child + 1]] < key[heap[child]]:
                child += 1
            if key[heap[child]] >= k:
                break
            heap[i] = heap[child]
            pos[heap[i]] = i
            i = child
        heap[i] = node
        pos[node] = i
    return top, size


@njit(cache=True, nogil=True)
def _queue(heap, pos, key, size, v, k):
    """Insert node v with key k, or lower its key to k; returns the size."""
    key[v] = k
    if pos[v] < 0:
        heap[size] = v
        pos[v] = size
        size += 1
    _sift_up(heap, pos, key, pos[v])
    return size


@njit(cache=True, nogil=True)
def _visibility_astar(blocked, radius, xs, ys, sgn, src, dst, bound, flow, timing, counters):
    """Lazy A* over the visibility graph of nodes (xs, ys); returns (parent, g).

    ``counters`` = [expansions, line-of-sight tests, segments refused by the current]. Nodes
    whose f exceeds ``bound`` are not generated; g[dst] is inf when nothing was found under
    it. The open list is an indexed heap (one entry per node, decrease-key in place): nodes are
    few and improve often. ``timing`` = (V, resolution, cost factor, heuristic scale): with V
    above 0 an edge costs the factor times its crab-angle travel time in ``flow`` = (frames_u,
    frames_v, knots, period, start_time), leaving when the vehicle reaches its first node
    (:func:`core.currents.segment_time`), and a lower bound (its length times the heuristic
    scale) prunes it before that is integrated; with V 0 an edge costs its length.
    """
    fu, fv, knots, period, start = flow
    speed, res, factor, hscale = timing
    timed = speed > 0.0
    n = xs.shape[0]
    g = np.full(n, np.inf)
    hh = np.empty(n)
    for i in range(n):
        hh[i] = math.hypot(xs[i] - xs[dst], ys[i] - ys[dst])
        if timed:
            hh[i] *= hscale
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    heap = np.empty(n, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)
    key = np.full(n, np.inf)
    g[src] = 0.0
    parent[src] = src
    size = _queue(heap, pos, key, 0, src, hh[src])
    slack = 1e-9 * (1.0 + bound if math.isfinite(bound) else 1.0)
    while size > 0:
        u, size = _pop_min(heap, pos, key, size)
        closed[u] = 1
        counters[0] += 1
        if u == dst:
            break
        gu = g[u]
        for v in range(n):
            if closed[v] or not _tangent(sgn, xs, ys, u, v):
                continue
            d = math.hypot(xs[v] - xs[u], ys[v] - ys[u])
            ng = gu + d * hscale if timed else gu + d
            if ng < g[v] - 1e-12 and ng + hh[v] <= bound + slack:
                counters[1] += 1
                if line_of_sight(blocked, radius, xs[u], ys[u], xs[v], ys[v]):
                    if timed:
                        t = segment_time(fu, fv, knots, period, start, speed, xs[u], ys[u],
                                         xs[v], ys[v], gu / factor, res, SAMPLE_STEP)
                        if t == math.inf:
                            counters[2] += 1
                            continue
                        ng = gu + factor * t
                        if not (ng < g[v] - 1e-12 and ng + hh[v] <= bound + slack):
                            continue
                    g[v] = ng
                    parent[v] = u
                    size = _queue(heap, pos, key, size, v, ng + hh[v])
    return parent, g


class OptimalAnyAnglePlanner(BasePlanner):
    """The exact any-angle optimum under the shared line of sight (see the module docstring)."""

    name: ClassVar[str] = 'optimal_any_angle'
    Config = OptimalAnyAngleConfig

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        blocked = terrain.unsafe_u8
        timed = self.config.cost != 'distance'
        if not timed and segment_is_free(blocked, start[0], start[1], goal[0], goal[1]):
            return np.stack([start, goal]), True, {'nodes': 2, 'expansions': 0,
                                                   'los_checks': 1, 'bounded': False}
        corners, signs = corner_nodes(terrain)
        keep = ~terrain.is_unsafe_at(corners)
        radius = free_radius(terrain)
        pts = np.concatenate([corners[keep], start.reshape(1, 2), goal.reshape(1, 2)])
        sgn = np.concatenate([signs[keep], np.zeros(2, dtype=np.int8)])
        xs = np.ascontiguousarray(pts[:, 0])
        ys = np.ascontiguousarray(pts[:, 1])
        src, dst = len(pts) - 2, len(pts) - 1
        flow, timing, field = self._cost_model(terrain)
        bound = self._bound(terrain, start, goal)
        counters = np.zeros(3, dtype=np.int64)
        parent, g = _visibility_astar(blocked, radius, xs, ys, sgn, src, dst, bound, flow,
                                      timing, counters)
        bounded = math.isfinite(bound)
        if not math.isfinite(g[dst]) and bounded:
            bounded = False
            parent, g = _visibility_astar(blocked, radius, xs, ys, sgn, src, dst, np.inf, flow,
                                          timing, counters)
        info = {'nodes': int(len(pts)), 'expansions': int(counters[0]),
                'iterations': int(counters[0]), 'los_checks': int(counters[1]),
                'bounded': bounded}
        if timed:
            info['refused_segments'] = int(counters[2])
        if not math.isfinite(g[dst]):
            why = 'no chain of visible corners joins start and goal'
            if timed and counters[2]:
                why += (f' that the vehicle can make good at vehicle_speed '
                        f'{self.config.vehicle_speed:g} m/s against the current (up to '
                        f'{field.max_speed:.3g} m/s; {int(counters[2])} segments refused)')
            return failure(start, f'goal unreachable: {why}', **info)
        chain = [dst]
        while chain[-1] != src:
            chain.append(int(parent[chain[-1]]))
        path = pts[chain[::-1]].copy()
        info['cost'] = float(g[dst])
        if first_blocked_segment(blocked, path) >= 0:  # a guard: every edge was tested
            return failure(start, 'internal error: a path segment failed the line of sight',
                           **info)
        if timed:
            t, e = path_travel_time(field, path, vehicle_speed=self.config.vehicle_speed,
                                    resolution=terrain.resolution)
            info.update(travel_time_s=t, energy=e, currents=field.name,
                        time_varying=not field.steady)
        return path, True, info

    def _cost_model(self, terrain: Terrain) -> tuple[tuple, tuple, CurrentField | None]:
        """The kernel's (flow, timing) arguments and the field: still-water placeholders and
        V 0 (edges cost their length) for ``cost='distance'``."""
        if self.config.cost == 'distance':
            return _STILL, (0.0, 1.0, 1.0, 1.0), None
        field = current_field(terrain)
        speed = float(self.config.vehicle_speed)
        factor = speed ** 3 if self.config.cost == 'energy' else 1.0
        res = float(terrain.resolution)
        return field.kernel_args(), (speed, res, factor,
                                     res * factor / (speed + field.max_speed)), field

    def _bound(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> float:
        if not self.config.prune_with_theta_star:
            return math.inf
        if self.config.cost != 'distance':
            from .grid_search import AStarPlanner

            res = AStarPlanner(cost=self.config.cost,
                               vehicle_speed=self.config.vehicle_speed).plan(terrain, start, goal)
            return float(res.info.get('cost', math.inf)) if res.success else math.inf
        from .theta_star import ThetaStarPlanner
        res = ThetaStarPlanner().plan(terrain, start, goal)
        if not res.success:
            return math.inf
        return float(np.sum(np.hypot(*np.diff(res.path, axis=0).T)))
