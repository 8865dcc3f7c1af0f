"""Time- and energy-cost A* and Dijkstra in an ocean current, compiled with numba.

The graph is the 8-connected grid graph of :mod:`.grid_search` (safe cells, no corner
cutting, the same ``clearance`` and ``risk_weight`` options); only the edge cost changes:

- ``cost='time'``: the seconds to make good the move at through-water speed ``V``
  (``vehicle_speed``), crabbing against the current sampled (bilinearly) at the move's
  midpoint: ``length * resolution / ground_speed`` (:func:`core.currents.ground_speed`). A move
  the vehicle cannot make good (cross-current above ``V``, or a head current it cannot stem) is
  not an edge. The edges are directed: with the current is cheaper than against it.
- ``cost='energy'``: thrust power ``|V_water|^3`` times that time. ``V`` is fixed, so this is
  ``V^3`` times the time cost and gives the same paths (a variable-speed energy model is not
  implemented).

The currents come from the terrain: ``terrain.with_currents(field)`` (still water when it has
none). In a steady field every edge cost is computed once per field, speed and cost and
kept (:func:`.flow_edges.edge_costs`), and the heuristic is the *move bound*: the least cost of
making good the displacement to the goal with moves each no cheaper than the cheapest move of
its direction anywhere on the grid (:mod:`.flow_edges`; the exact open-grid cost in a uniform
current). In a time-varying field the costs are evaluated as the search reaches them and the
heuristic is the octile distance over the fastest possible ground speed, ``octile *
resolution / (V + max |current|)``. Both are admissible and consistent, so A* returns the same
optimal cost as Dijkstra. With ``goal_field`` the heuristic is instead the exact cost-to-go of
a backward Dijkstra from the goal (:func:`goal_time_field`, steady fields only), built once
per goal, map and field; with ``landmarks`` the larger of the move bound and the ALT bound of
:mod:`.flow_landmarks` (steady fields only), whose Dijkstras are built once per map and field
for every goal.

Time-varying fields (time-dependent Dijkstra / A*, Kaufman & Smith 1993): a move leaving cell
``u`` sees the current at the time the vehicle is there, ``g(u)`` (the search's cost is the
arrival time, so ``risk_weight`` must be 0). This is exact under the FIFO assumption, which
we make: leaving a cell later never means arriving at the next one earlier, i.e. waiting never
helps. It holds when the current changes little while one move is crossed
(``L |ds/dt| / s^2 < 1`` for a move of length ``L`` and ground speed ``s``), which any ocean
field and the double gyre at periods above a few seconds satisfy on metre cells.

The graph path zigzags between the 8 move directions. It is then shortened by time-aware
string pulling (:func:`time_shortcut`): a run of vertices is replaced by one straight segment
when the segment is free (the shared supercover test) and no slower in the current, so the
result stays collision-free and never takes longer than the graph path. In a uniform current
the time-optimal path is the straight line (the set reachable in time ``t`` is a disc drifting
with the current, convex), and on an open map the pulled path is that line. In a time-varying
field the pieces are timed from the moment the vehicle reaches them; by FIFO, arriving earlier
at a vertex never delays the rest, so the same local tests keep the path no slower.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
import weakref

from numba import njit
import numpy as np

from ._grid import MOVE_DX, MOVE_DY, move_target, SearchGrid
from ._heap import heap_grow, heap_new, heap_pop, heap_push
from .base import failure
from .flow_edges import cell_current, edge_costs, gauge, move_cost, MOVE_UX, MOVE_UY, \
    octile_facets, query_edge_costs, REVERSE
from .flow_landmarks import goal_marks, landmark_bound, landmark_fields, MAX_LANDMARKS, NO_MARKS
from ..currents import CurrentField, frame_weight, path_travel_time, SAMPLE_STEP, \
    segment_time
from ..errors import CurrentsError
from ..geometry import segment_is_free
from ..params import param
from ..smoothing import densify
from ..terrain import Terrain

__all__ = ['COST_MODELS', 'CostOptions', 'FlowOptions', 'current_field', 'flow_plan',
           'flow_search', 'goal_time_field', 'next_open', 'open_move', 'time_shortcut',
           'time_smooth']

COST_MODELS = ('distance', 'time', 'energy')
# Vertices a shortcut may skip in one pass (passes repeat on the shortened path), and the
# longest shortcut tried (cells): the time of a try is integrated along its whole length, so
# an unbounded reach makes the later passes, on few far-apart vertices, quadratic in length.
_WINDOW = 64
_REACH = 256.0
# The vertex moves stop once a round's moves each gain less than this share of their legs'
# time at the finest step: the pattern search creeps, and its last rounds gain ~1e-4 of it.
_RELAX_GAIN = 1e-3
_RELAX_FINEST = 0.1
_NO_FIELD = np.empty(0)


@dataclass(frozen=True)
class CostOptions:
    """The cost model of a planner that can plan in a current (A*, Dijkstra, Theta*)."""

    cost: str = param(
        'distance', "what the path minimises: 'distance' (cells), 'time' (s) or 'energy' "
        "(V^3 x time) in the terrain's currents (Terrain.with_currents; still water without)",
        choices=COST_MODELS)
    vehicle_speed: float = param(
        1.0, 'm/s: speed through the water for the time and energy costs', low=0.01,
        high=100.0)


@dataclass(frozen=True)
class FlowOptions(CostOptions):
    """The cost-model options of A* and Dijkstra."""

    goal_field: bool = param(
        False, "A* with cost 'time'/'energy' in a steady current: use the exact time-to-goal "
        'field as heuristic, one backward Dijkstra over the whole grid per goal, map and '
        'current (kept for the next query to that goal, which then only traces it); off: '
        'the move bound (least move costs of the field), cheaper for a single query')
    landmarks: int = param(
        0, "A* with cost 'time'/'energy' in a steady current, without goal_field: landmarks of "
        'the ALT heuristic (the larger of its bound and the move bound), two Dijkstras over '
        'the whole grid each, built once per map and current and kept for every later goal '
        '(16 bytes a cell each); 0: none', low=0, high=MAX_LANDMARKS)


@njit(cache=True, nogil=True, inline='always')
def next_open(keys, nodes, size, closed, limit, target, w, counters):
    """``(u, x, y, size, found)``: the best heap entry not yet closed (flat cell ``u`` at
    column x, row y of a grid ``w`` wide), now closed and counted
    (``counters[0]``; stale entries of cells pushed again with a lower key are dropped), to be
    expanded. ``u`` -1 ends the search loop: ``found`` when that cell is ``target``; else the
    heap ran empty, or is near full (``size > limit``: the caller grows it and calls again).
    The opening of each flow search loop."""
    if size > limit:
        return -1, 0, 0, size, False
    while size > 0:
        _, u, size = heap_pop(keys, nodes, size)
        if closed[u] == 0:
            closed[u] = 1
            counters[0] += 1
            if u == target:
                return -1, 0, 0, size, True
            y = u // w
            return u, u - y * w, y, size, False
    return -1, 0, 0, size, False


@njit(cache=True, nogil=True, inline='always')
def open_move(b, h, w, ux, uy, k, closed):
    """``(v, vx, vy)``: the cell move ``k`` reaches from (ux, uy) and its coordinates, ``v``
    -1 when the move is not allowed (:func:`._grid.move_target`) or ``v`` is closed."""
    v = move_target(b, h, w, ux, uy, k)
    if v >= 0 and closed[v] != 0:
        v = -1
    return v, ux + MOVE_DX[k], uy + MOVE_DY[k]


@njit(cache=True, nogil=True)
def _expand(b, z, risk_weight, flow, edges, speed, scale, facets, hfield, marks, sign, w, h,
            target, use_heuristic, g, came, closed, keys, nodes, size, counters):
    """The search loop; returns ``(size, found)``, ``counters`` = [expanded, refused moves].

    ``flow`` = (frames_u, frames_v as (K, cells), knots, period, start_time, seconds per unit
    of g); ``edges`` the steady field's move costs (:func:`edge_costs`), empty to evaluate
    them as searched (a time-varying field). ``hfield`` (one value per cell, or empty for the
    bound of ``facets``, :func:`_gauge`) is the heuristic; with landmarks in ``marks``
    (:mod:`.flow_landmarks`) the larger of their bound and that one; ``sign`` -1 searches
    backwards (the cost of a move is that of its reverse, so g is the time *to* the source;
    steady fields only). Returns early (not found, heap non-empty) when the next expansion
    could overflow the heap, so the caller grows it outside the hot loop (see
    :mod:`.grid_search`).
    """
    fu, fv, knots, period, start, per_g = flow
    use_edges = edges.shape[0] > 0
    use_field = hfield.shape[0] > 0
    fwd, back, at_goal = marks
    use_marks = fwd.shape[0] > 0
    tx = target % w if target >= 0 else 0
    ty = target // w if target >= 0 else 0
    limit = keys.shape[0] - 8
    j, fa = 0, 0.0
    cuu, cvu = 0.0, 0.0
    while True:
        u, ux, uy, size, found = next_open(keys, nodes, size, closed, limit, target, w,
                                           counters)
        if u < 0:
            return size, found
        gu = g[u]
        if not use_edges:
            if knots.shape[0] > 1:  # the field as the vehicle leaves u
                j, fa = frame_weight(knots, period, start, gu * per_g)
            cuu, cvu = cell_current(fu, fv, j, fa, u)
        for k in range(8):
            v, vx, vy = open_move(b, h, w, ux, uy, k, closed)
            if v < 0:
                continue
            if not use_edges:
                cost = move_cost(fu, fv, j, fa, w, ux, uy, k, cuu, cvu, sign, speed, scale)
            elif sign > 0.0:
                cost = edges[u * 8 + k]
            else:  # the reverse move, v to u
                cost = edges[v * 8 + REVERSE[k]]
            if cost == np.inf:
                counters[1] += 1
                continue
            if risk_weight > 0.0:
                cost *= 1.0 + risk_weight * 0.5 * (z[u] + z[v])
            gv = gu + cost
            if gv < g[v]:
                g[v] = gv
                came[v] = k + 1
                f = gv
                if use_field:
                    f += hfield[v]
                elif use_heuristic:
                    hv = gauge(facets, tx - vx, ty - vy)
                    if use_marks:
                        hv = max(hv, landmark_bound(fwd, back, at_goal, v))
                        if hv == np.inf:
                            continue  # it cannot reach the goal
                    f += hv
                size = heap_push(keys, nodes, size, f, v)


@njit(cache=True, nogil=True)
def _search(blocked, elevation, risk_weight, flow, edges, speed, scale, facets, hfield, marks,
            sign, source, target, use_heuristic):
    """``(g, came, expanded, refused, found)`` of a best-first search from ``source``.

    ``flow``: (frames_u, frames_v (K, H, W), knots, period, start_time, seconds per unit of g).
    """
    h, w = blocked.shape
    n = h * w
    b = blocked.reshape(n)
    z = elevation.reshape(n)
    fu, fv, knots, period, start, per_g = flow
    flat = (fu.reshape(fu.shape[0], n), fv.reshape(fv.shape[0], n), knots, period, start,
            per_g)
    g = np.full(n, np.inf)
    came = np.zeros(n, dtype=np.uint8)
    closed = np.zeros(n, dtype=np.uint8)
    keys, nodes = heap_new(1024 + n // 16)
    g[source] = 0.0
    size = heap_push(keys, nodes, 0, 0.0, source)
    counters = np.zeros(2, dtype=np.int64)
    while True:
        size, found = _expand(b, z, risk_weight, flat, edges, speed, scale, facets, hfield,
                              marks, sign, w, h, target, use_heuristic, g, came, closed, keys,
                              nodes, size, counters)
        if found or size == 0:
            return g, came, counters[0], counters[1], found
        keys, nodes = heap_grow(keys, nodes)


@njit(cache=True, nogil=True)
def _shortcut_pass(blocked, fu, fv, knots, period, start, speed, path, window, reach, res,
                   step):
    """Indices of the vertices kept by one greedy pass of time-aware string pulling: from
    each kept vertex, the farthest of the next ``window`` vertices within ``reach`` cells whose
    straight segment is free and no slower."""
    n = path.shape[0]
    along = np.zeros(n)  # arrival time at each vertex
    for i in range(n - 1):
        along[i + 1] = along[i] + segment_time(fu, fv, knots, period, start, speed, path[i, 0],
                                               path[i, 1], path[i + 1, 0], path[i + 1, 1],
                                               along[i], res, step)
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        best = i + 1
        for j in range(i + 2, min(n, i + window + 1)):
            dx = path[j, 0] - path[i, 0]
            dy = path[j, 1] - path[i, 1]
            if dx * dx + dy * dy > reach * reach:  # each try costs its length in samples
                break
            if not segment_is_free(blocked, path[i, 0], path[i, 1], path[j, 0], path[j, 1]):
                break
            t = segment_time(fu, fv, knots, period, start, speed, path[i, 0], path[i, 1],
                             path[j, 0], path[j, 1], along[i], res, step)
            if t <= along[j] - along[i]:
                best = j
        keep[m] = best
        m += 1
        i = best
    return keep[:m]


@njit(cache=True, nogil=True)
def _legs(fu, fv, knots, period, start, speed, ax, ay, x, y, bx, by, depart, res, step):
    """Time of the two legs a -> (x, y) -> b leaving a at ``depart``."""
    t1 = segment_time(fu, fv, knots, period, start, speed, ax, ay, x, y, depart, res, step)
    return t1 + segment_time(fu, fv, knots, period, start, speed, x, y, bx, by, depart + t1,
                             res, step)


@njit(cache=True, nogil=True)
def _relax(blocked, fu, fv, knots, period, start, speed, path, rounds, res, step, gain,
           finest):
    """In place: move interior vertices (pattern search, shrinking steps) while the time of
    their two legs drops and both legs stay free; returns the number of moves.

    Only vertices whose last move gained more than ``gain`` times their legs' time are tried
    again (a vertex whose neighbours stood still would find the same answer; one that crept
    by less would creep on for many rounds, gaining ~1e-4 of the time in all), until none did:
    then the step halves and all are tried, until the step is below ``finest`` cells. Every
    move still applies, so the path is never slower. ``arrive`` keeps the arrival time at each
    vertex up to the one being moved, so a time-varying field is read when the vehicle is
    there.
    """
    n = path.shape[0]
    moves = 0
    delta = 1.0
    active = np.ones(n, dtype=np.uint8)
    nxt = np.zeros(n, dtype=np.uint8)
    arrive = np.zeros(n)
    for _ in range(rounds):
        moved = 0
        nxt[:] = 0
        for i in range(1, n - 1):
            ax, ay = path[i - 1, 0], path[i - 1, 1]
            x, y = path[i, 0], path[i, 1]
            t0 = arrive[i - 1]
            if active[i] != 0:
                bx, by = path[i + 1, 0], path[i + 1, 1]
                before = _legs(fu, fv, knots, period, start, speed, ax, ay, x, y, bx, by, t0,
                               res, step)
                best = before
                for k in range(8):
                    nx = x + delta * MOVE_UX[k]
                    ny = y + delta * MOVE_UY[k]
                    t = _legs(fu, fv, knots, period, start, speed, ax, ay, nx, ny, bx, by, t0,
                              res, step)
                    if t < best - 1e-12 and segment_is_free(blocked, ax, ay, nx, ny) and \
                            segment_is_free(blocked, nx, ny, bx, by):
                        best = t
                        path[i, 0] = nx
                        path[i, 1] = ny
                if path[i, 0] != x or path[i, 1] != y:
                    moves += 1
                    if before - best > gain * before:
                        moved += 1
                        nxt[i - 1] = 1
                        nxt[i] = 1
                        nxt[i + 1] = 1
            arrive[i] = t0 + segment_time(fu, fv, knots, period, start, speed, ax, ay,
                                          path[i, 0], path[i, 1], t0, res, step)
        if moved == 0:
            if delta < finest:
                break
            delta *= 0.5
            active[:] = 1
        else:
            active[:] = nxt
    return moves


def time_shortcut(blocked: np.ndarray, currents: CurrentField, path: np.ndarray, *,
                  vehicle_speed: float, resolution: float = 1.0, passes: int = 6) -> np.ndarray:
    """The polyline with runs of vertices replaced by free straight segments that are no
    slower in the current (greedy, up to ``passes`` passes until nothing changes)."""
    p = np.ascontiguousarray(path, dtype=np.float64)
    for _ in range(passes):
        if len(p) < 3:
            break
        keep = _shortcut_pass(blocked, *currents.kernel_args(), float(vehicle_speed), p,
                              _WINDOW, _REACH, float(resolution), SAMPLE_STEP)
        if len(keep) == len(p):
            break
        p = np.ascontiguousarray(p[keep])
    return p


def time_smooth(blocked: np.ndarray, currents: CurrentField, path: np.ndarray, *,
                vehicle_speed: float, resolution: float = 1.0, spacing: float = 3.0,
                rounds: int = 60) -> np.ndarray:
    """Pulled (:func:`time_shortcut`), then densified to ``spacing`` cells and each vertex
    moved while that shortens the time (the graph's 8 headings cannot follow a curved
    optimum), then pulled again. Every accepted change keeps the path free and makes it no
    slower, so the result is never slower than the graph path."""
    speed = float(vehicle_speed)
    res = float(resolution)
    p = time_shortcut(blocked, currents, path, vehicle_speed=speed, resolution=res)
    if len(p) < 2:
        return p
    p = np.ascontiguousarray(densify(p, spacing))
    if len(p) > 2:
        _relax(blocked, *currents.kernel_args(), speed, p, int(rounds), res, SAMPLE_STEP,
               _RELAX_GAIN, _RELAX_FINEST)
    return time_shortcut(blocked, currents, p, vehicle_speed=speed, resolution=res)


def current_field(terrain: Terrain) -> CurrentField:
    """The terrain's currents checked against its grid (still water when it has none)."""
    field = terrain.currents
    if field is None:
        zero = np.zeros(terrain.shape, dtype=np.float32)
        return CurrentField(zero, zero, name='still water')
    field.check_terrain(terrain)
    return field


# (blocked, u, v) weak references and the key of a cached time-to-goal field, newest last.
_GOAL_FIELDS: list[tuple[tuple, tuple, np.ndarray]] = []
_GOAL_FIELDS_KEPT = 4


def goal_time_field(grid: SearchGrid, field: CurrentField, target: int, *, speed: float,
                    scale: float) -> np.ndarray:
    """The exact cost-to-go to flat cell ``target`` from every cell (inf where the goal cannot
    be reached): a Dijkstra backwards over the reversed moves, each costing what its forward
    move costs. As an A* heuristic it is exact, so A* expands only cells of optimal paths. Kept
    per (grid, current, goal, speed, scale) while the grid and the current live."""
    key = (target, speed, scale, grid.risk_weight)
    refs = (grid.blocked, field.u, field.v)
    for wrefs, k, value in _GOAL_FIELDS:
        if k == key and all(r() is a for r, a in zip(wrefs, refs)):
            return value
    g = steady_dijkstra(grid, field, target, sign=-1.0, speed=speed, scale=scale)
    if not any(a.flags.writeable for a in refs):  # a writeable array could change under it
        _GOAL_FIELDS.append((tuple(weakref.ref(a) for a in refs), key, g))
        del _GOAL_FIELDS[:-_GOAL_FIELDS_KEPT]
    return g


def steady_dijkstra(grid: SearchGrid, field: CurrentField, source: int, *, sign: float,
                    speed: float, scale: float) -> np.ndarray:
    """The cost of the cheapest path from (``sign`` 1) or to (-1) flat cell ``source`` to or
    from every cell in the steady ``field`` (inf: none), by Dijkstra over the whole grid."""
    edges, facets = edge_costs(field, speed=speed, scale=scale)
    return _search(grid.blocked, grid.elevation, grid.risk_weight, _flow(field, 0.0), edges,
                   speed, scale, facets, _NO_FIELD, NO_MARKS, float(sign), source, -1,
                   False)[0]


def _flow(field: CurrentField, per_g: float) -> tuple:
    return field.kernel_args() + (float(per_g),)


def flow_search(terrain: Terrain, grid: SearchGrid, source: int, target: int, *,
                heuristic: bool, cost: str, vehicle_speed: float, goal_field: bool = False,
                landmarks: int = 0, timings: dict | None = None):
    """``(g, came, expanded, refused, found)`` of the time/energy-cost search (flat cells);
    ``timings`` (when given) gets ``edges_s``, ``heuristic_s`` and ``search_s``: the wall time
    of building the steady field's edge costs (:func:`.flow_edges.edge_costs`; 0 when cached),
    of building the heuristic (the goal field or the landmarks; 0 when they came from the cache
    or it is the move bound) and of the search."""
    if cost not in COST_MODELS[1:]:
        raise ValueError(f'flow_search cost must be time or energy, got {cost!r}')
    field = current_field(terrain)
    speed = float(vehicle_speed)
    factor = speed ** 3 if cost == 'energy' else 1.0
    scale = terrain.resolution * factor
    if not field.steady and grid.risk_weight > 0.0:
        raise CurrentsError('a time-varying current needs risk_weight 0: the search reads the '
                            'field at the arrival time, which a risk-weighted cost is not')
    hfield, marks = _NO_FIELD, NO_MARKS
    t0 = time.perf_counter()
    if field.steady and heuristic and (goal_field or landmarks > 0):
        edges, facets = edge_costs(field, speed=speed, scale=scale)  # whole-grid searches
    elif field.steady:
        edges, facets = query_edge_costs(field, speed=speed, scale=scale)
        edges = _NO_FIELD if edges is None else edges
    else:  # the costs change as the search goes: evaluated as it reaches them
        edges, facets = _NO_FIELD, octile_facets(scale / (speed + field.max_speed))
    t_edges = time.perf_counter()
    if heuristic and goal_field and field.steady:
        hfield = goal_time_field(grid, field, target, speed=speed, scale=scale)
    elif heuristic and landmarks > 0 and field.steady:
        marks = goal_marks(landmark_fields(grid, field, landmarks, speed=speed, scale=scale),
                           target)
    t1 = time.perf_counter()
    out = _search(grid.blocked, grid.elevation, grid.risk_weight, _flow(field, 1.0 / factor),
                  edges, speed, scale, facets, hfield, marks, 1.0, source, target, heuristic)
    if timings is not None:
        timings.update(edges_s=t_edges - t0, heuristic_s=t1 - t_edges,
                       search_s=time.perf_counter() - t1)
    return out


def flow_plan(terrain: Terrain, grid: SearchGrid, start: np.ndarray, goal: np.ndarray, *,
              heuristic: bool, cost: str, vehicle_speed: float, goal_field: bool = False,
              landmarks: int = 0) -> tuple[np.ndarray, bool, dict]:
    """A* (``heuristic``) or Dijkstra for ``cost`` time/energy: ``(path, success, info)``.

    ``info['cost']`` is the graph optimum (s, or V^3 s); ``travel_time_s`` and ``energy`` are
    those of the returned (pulled) path, integrated in the current; ``heuristic_s``,
    ``search_s`` and ``smoothing_s`` where the wall time went.
    """
    from .grid_search import _trace, _with_endpoints

    source = grid.cell_index(start)
    target = grid.cell_index(goal)
    field = current_field(terrain)
    if not field.steady and grid.risk_weight > 0.0:
        return failure(start, 'a time-varying current needs risk_weight 0 (the search reads '
                       'the field at the arrival time, which a risk-weighted cost is not)')
    timings: dict = {}
    g, came, expanded, refused, found = flow_search(
        terrain, grid, source, target, heuristic=heuristic, cost=cost,
        vehicle_speed=vehicle_speed, goal_field=goal_field, landmarks=landmarks,
        timings=timings)
    info = {'expansions': int(expanded), 'iterations': int(expanded),
            'cost': float(g[target]), 'refused_moves': int(refused),
            'clearance_relaxed_at': list(grid.relaxed), **timings}
    if not found:
        why = (f'goal unreachable in the current: the {int(expanded)} cells reachable from the '
               f'start do not include it')
        if refused:
            why += (f'; {int(refused)} moves were refused because the current (up to '
                    f'{field.max_speed:.3g} m/s) cannot be stemmed at vehicle_speed '
                    f'{vehicle_speed:g} m/s')
        return failure(start, why, **info)
    cells = _trace(came, grid.shape[1], source, target)
    path = _with_endpoints(cells, start, goal)
    t0 = time.perf_counter()
    path = time_smooth(grid.blocked, field, path, vehicle_speed=vehicle_speed,
                       resolution=terrain.resolution)
    info['smoothing_s'] = time.perf_counter() - t0
    t, e = path_travel_time(field, path, vehicle_speed=vehicle_speed,
                            resolution=terrain.resolution)
    info.update(travel_time_s=t, energy=e, currents=field.name,
                time_varying=not field.steady,
                heuristic=_heuristic_name(heuristic, goal_field, landmarks, field.steady))
    return path, True, info


def _heuristic_name(heuristic: bool, goal_field: bool, landmarks: int, steady: bool) -> str:
    if not heuristic:
        return 'none'
    if not steady:
        return 'octile'
    if goal_field:
        return 'goal field'
    return f'move bound + {landmarks} landmarks' if landmarks > 0 else 'move bound'
