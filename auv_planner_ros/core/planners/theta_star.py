"""Theta*: any-angle search on the grid, as Lazy Theta*, compiled with numba.

Theta* (Nash, Daniel, Koenig & Felner, "Theta*: Any-Angle Path Planning on Grids", AAAI 2007;
JAIR 39, 2010) is A* on the 8-connected grid graph whose nodes may take any earlier node with
line of sight as parent, so paths are polylines between cell centres instead of chains of
unit moves. Lazy Theta* (Nash, Koenig & Tovey, "Lazy Theta*: Any-Angle Path Planning and Path
Length Analysis in 3D", AAAI 2010) assumes the grandparent is visible when a node is generated
and checks it once, when the node is expanded, falling back to the best expanded neighbour
otherwise; that is one line-of-sight test per expansion instead of one per generated edge.

The line-of-sight test decides the package's shared :func:`core.geometry.segment_is_free` (a
conservative supercover) exactly, in integers on the mask's bit lines, skipping the lines a
segment crosses in open water (:func:`._bitlines.centre_line_of_sight`), so every segment of a
returned path is free and its ``collision_rate`` is exactly 0; the paper's Theta* (collision
rate 0.378) evidently used a weaker test. A final greedy string pulling
(:func:`core.geometry.shortcut`) removes vertices the search left in (it only ever shortens).
The heuristic is the Euclidean distance, admissible for any-angle paths; ``risk_weight`` and
``clearance`` behave as for A* (:mod:`._grid`): a segment's cost is its length times
``1 + w * mean Z`` along it.

Lengths lie between the straight-line distance and the 8-connected optimum (A*'s length).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import ClassVar

from numba import njit
import numpy as np

from ._bitlines import bit_lines, centre_line_of_sight, free_field
from ._grid import GridOptions, MOVE_DX, MOVE_DY, norm2, padded_cell, padded_mask, \
    prepare_grid, SearchGrid, segment_risk_factor
from ._heap import heap_grow, heap_new, heap_pop, heap_push
from .base import BasePlanner, failure
from .flow_search import CostOptions
from ..geometry import first_blocked_segment, segment_is_free, shortcut
from ..terrain import Terrain

__all__ = ['ThetaStarPlanner', 'theta_star_search', 'line_of_sight', 'free_radius']

_SQRT2 = math.sqrt(2.0)
_DX = MOVE_DX
_DY = MOVE_DY


@njit(cache=True, nogil=True)
def _cost(elevation, risk_weight, ax, ay, bx, by):
    factor = segment_risk_factor(elevation, risk_weight, ax, ay, bx, by)
    return norm2(bx - ax, by - ay) * factor


# Cells traversed exactly where the clearance allows no longer jump: one jump (a scattered read
# plus a square root) costs about as much as tracing 15 cells exactly, measured on the seabed.
_EXACT_CHUNK = 16.0


@njit(cache=True, nogil=True)
def line_of_sight(blocked, radius, x0, y0, x1, y1):
    """``segment_is_free(blocked, x0, y0, x1, y1)``, sped up by jumps over open water.

    ``radius[r, c]`` is a safe radius around the centre of cell (r, c): every cell whose
    centre lies closer than ``radius + sqrt(1/2)`` to it is free (see :func:`free_radius`).
    A point x on the segment with nearest cell centre q touches only cells whose centres lie
    within ``sqrt(1/2)`` of x, so every segment point within ``radius[q] - |x - q|`` of x
    touches only free cells and the trace jumps that far (sphere tracing; Hart, "Sphere
    tracing", The Visual Computer 12, 1996). Where the jump would be short, the next
    ``_EXACT_CHUNK`` cells are decided by the shared supercover test itself; the union of those
    pieces' cells is the segment's, so the answer agrees with the shared test.
    """
    dx = x1 - x0
    dy = y1 - y0
    length = norm2(dx, dy)
    if length == 0.0:
        return segment_is_free(blocked, x0, y0, x1, y1)
    h, w = blocked.shape
    ux = dx / length
    uy = dy / length
    t = 0.0
    x = x0
    y = y0
    while True:
        r = int(math.floor(y + 0.5))
        c = int(math.floor(x + 0.5))
        if r < 0 or c < 0 or r >= h or c >= w:
            return False
        jump = radius[r, c] - norm2(x - c, y - r)
        if jump > _EXACT_CHUNK:
            t += jump
            if t >= length:
                return True
        else:
            t_next = t + _EXACT_CHUNK
            if t_next >= length:
                return segment_is_free(blocked, x, y, x1, y1)
            nx = x0 + ux * t_next
            ny = y0 + uy * t_next
            if not segment_is_free(blocked, x, y, nx, ny):
                return False
            t = t_next
        # Recompute from the start point (not incrementally) so axis-aligned segments keep
        # their exact coordinate and drift never accumulates.
        x = x0 + ux * t if dx != 0.0 else x0
        y = y0 + uy * t if dy != 0.0 else y0


def free_radius(terrain: Terrain, clearance: float = 0.0) -> np.ndarray:
    """The safe radius field :func:`line_of_sight` jumps by, for a given ``clearance`` option.

    ``Terrain.clearance`` is the distance from each centre to the nearest unsafe centre; a
    clearance option ``c`` additionally blocks centres closer than ``c`` to unsafe terrain, so
    centres within ``D - c`` of a centre with clearance ``D`` are free either way (the relaxed
    discs around endpoints only free more cells). Subtracting ``sqrt(1/2)`` turns "centres
    closer than" into "cells touched by points closer than". The field is rounded down to
    whole cells and stored as uint8 (capped at 255): a trace reads it at scattered cells, and
    a one-byte field stays in cache where a float64 one (8 bytes a cell) does not.
    """
    d = terrain.clearance - (float(clearance) + math.sqrt(0.5))
    np.floor(d, out=d)  # in place: on large grids each float64 temporary is 8 B a cell
    np.clip(d, 0.0, 255.0, out=d)
    return d.astype(np.uint8)


@njit(cache=True, nogil=True, inline='always')
def _row(u, pw, inv_pw):
    """``u // pw`` by a multiplication with the reciprocal (a 64-bit division costs tens of
    cycles; the rounded quotient is off by at most one and corrected)."""
    r = int(u * inv_pw)
    if r * pw > u:
        r -= 1
    elif (r + 1) * pw <= u:
        r += 1
    return r


@njit(cache=True, nogil=True, inline='always')
def _g_of(vcell, vg, elevation, risk_weight, pw, inv_pw, j, v):
    """The cost of reaching padded cell ``v`` from vertex ``j``: exactly the float64 a full
    cost array held for it (the same sum of the same operands)."""
    p = vcell[j]
    py = _row(p, pw, inv_pw)
    vy = _row(v, pw, inv_pw)
    return vg[j] + _cost(elevation, risk_weight, p - py * pw - 1, py - 1, v - vy * pw - 1,
                         vy - 1)


@njit(cache=True, nogil=True)
def _expand(rows, cols, field, bp, elevation, risk_weight, target, parent, vcell, vg, keys,
            nodes, size, counters, max_expansions):
    """The Lazy Theta* loop on the padded grid; returns ``(size, found)``. ``counters`` =
    [expansions, LOS tests, vertices].

    Cell state, indexed by padded flat cell: ``parent``, the index + 1 of the parent's entry
    in the vertex table (``vcell``: its cell, ``vg``: its cost; 0 = never reached, negative =
    closed). A cell's cost is never stored: it is its parent's plus the segment's
    (:func:`_g_of`), as it was computed when the parent was set, and a vertex is a cell some
    other cell's parent is (the source, and each neighbour a failed line of sight falls back
    to): 4 bytes a cell and 16 a vertex instead of 12 bytes a cell. Stops early (not found,
    heap non-empty) when the next expansion could overflow the heap or the vertex table, or
    once ``counters[0]`` reaches ``max_expansions``; the caller grows them (see
    ``grid_search._expand`` for why outside) or reads the clock, and calls again: the search
    resumes exactly where it stopped.
    """
    ph, pw = bp.shape
    b = bp.reshape(ph * pw)
    inv_pw = 1.0 / pw
    off_x = _DX
    off_y = _DY * pw
    off = off_x + off_y
    ty = _row(target, pw, inv_pw)
    tx = target - ty * pw
    limit = keys.shape[0] - 8
    n_vert = counters[2]
    while size > 0:
        if size > limit or counters[0] >= max_expansions or n_vert >= vcell.shape[0]:
            counters[2] = n_vert
            return size, False
        _, u, size = heap_pop(keys, nodes, size)
        if parent[u] < 0:
            continue  # a stale entry: u was pushed again with a lower key and settled
        uy = _row(u, pw, inv_pw)
        ux = u - uy * pw
        i = parent[u] - 1
        p = vcell[i]
        if p != u:
            py = _row(p, pw, inv_pw)
            px = p - py * pw
            counters[1] += 1
            if not centre_line_of_sight(rows, cols, field, ux - 1, uy - 1, px - 1, py - 1):
                # The assumed grandparent is hidden: take the best expanded neighbour (there is
                # one, the node that generated u), which becomes a vertex.
                best = np.inf
                best_v = -1
                best_g = 0.0
                for k in range(8):
                    v = u + off[k]
                    if parent[v] >= 0 or b[v] != 0:
                        continue
                    if k >= 4 and (b[u + off_x[k]] != 0 or b[u + off_y[k]] != 0):
                        continue
                    gv = _g_of(vcell, vg, elevation, risk_weight, pw, inv_pw, -parent[v] - 1,
                               v)
                    c = gv + _cost(elevation, risk_weight, ux + off_x[k] - 1,
                                   uy + _DY[k] - 1, ux - 1, uy - 1)
                    if c < best:
                        best = c
                        best_v = v
                        best_g = gv
                vcell[n_vert] = best_v
                vg[n_vert] = best_g
                i = n_vert
                n_vert += 1
                p = best_v
        parent[u] = -(i + 1)
        counters[0] += 1
        if u == target:
            counters[2] = n_vert
            return size, True
        py = _row(p, pw, inv_pw)
        px = p - py * pw
        gp = vg[i]
        for k in range(8):
            v = u + off[k]
            pv = parent[v]
            if pv < 0 or b[v] != 0:
                continue
            if k >= 4 and (b[u + off_x[k]] != 0 or b[u + off_y[k]] != 0):
                continue  # a cut corner
            if pv == i + 1:
                continue  # the same parent gives the same cost, which is not lower
            vx = ux + off_x[k]
            vy = uy + _DY[k]
            gv = gp + _cost(elevation, risk_weight, px - 1, py - 1, vx - 1, vy - 1)
            if pv == 0 or gv < _g_of(vcell, vg, elevation, risk_weight, pw, inv_pw, pv - 1, v):
                parent[v] = i + 1
                size = heap_push(keys, nodes, size, gv + norm2(vx - tx, vy - ty), v)
    counters[2] = n_vert
    return size, False


@njit(cache=True, nogil=True)
def _vertices(parent, vcell, vg, elevation, risk_weight, pw, source, target):
    """The closed parent chain from ``source`` to ``target`` as (N, 2) x/y of the grid, and
    the target's cost."""
    cost = _g_of(vcell, vg, elevation, risk_weight, pw, 1.0 / pw, -parent[target] - 1, target)
    count = 1
    u = target
    while u != source:
        u = vcell[-parent[u] - 1]
        count += 1
    out = np.empty((count, 2))
    u = target
    for i in range(count - 1, -1, -1):
        out[i, 0] = u % pw - 1
        out[i, 1] = u // pw - 1
        u = vcell[-parent[u] - 1]
    return out, cost


@njit(cache=True, nogil=True)
def _grown_vertices(vcell, vg):
    n = vcell.shape[0]
    c = np.empty(2 * n, dtype=np.int64)
    g = np.empty(2 * n)
    c[:n] = vcell
    g[:n] = vg
    return c, g


# Expansions between two looks at the clock when a deadline applies: a few milliseconds of
# search, so a deadline is kept to about that, while the calls cost well under 1 %.
_CLOCK_EVERY = 4096
_NO_LIMIT = int(np.iinfo(np.int64).max)


def _lazy_theta_star(rows, cols, field, bp, elevation, risk_weight, source, target, parent,
                     deadline: float | None = None, *, first_vertices: int = 4096
                     ) -> tuple[np.ndarray, float, int, int, bool]:
    """``(vertices (N, 2) x/y from source to target or empty, cost, expansions, los,
    timed_out)``; ``source``, ``target``: padded flat cells; ``parent``: a zeroed
    padded-size array. With a ``deadline`` (``time.perf_counter()`` seconds) the search
    gives up, ``timed_out``, at the first look at the clock past it. The vertex table starts
    with ``first_vertices`` entries and doubles when full."""
    pw = bp.shape[1]
    keys, nodes = heap_new(4096)
    vcell, vg = np.empty(max(1, first_vertices), dtype=np.int64), np.empty(max(1, first_vertices))
    counters = np.zeros(3, dtype=np.int64)
    vcell[0], vg[0] = source, 0.0
    counters[2] = 1
    parent[source] = 1
    size = heap_push(keys, nodes, 0, 0.0, source)
    while True:
        limit = _NO_LIMIT if deadline is None else int(counters[0]) + _CLOCK_EVERY
        size, found = _expand(rows, cols, field, bp, elevation, risk_weight, target, parent,
                              vcell, vg, keys, nodes, size, counters, limit)
        if found or size == 0:
            break
        if deadline is not None and time.perf_counter() > deadline:
            return np.empty((0, 2)), np.inf, int(counters[0]), int(counters[1]), True
        if size > keys.shape[0] - 8:
            keys, nodes = heap_grow(keys, nodes)
        if counters[2] >= vcell.shape[0]:
            vcell, vg = _grown_vertices(vcell, vg)
    if not found:
        return np.empty((0, 2)), np.inf, int(counters[0]), int(counters[1]), False
    cells, cost = _vertices(parent, vcell, vg, elevation, risk_weight, pw, source, target)
    return cells, float(cost), int(counters[0]), int(counters[1]), False


def theta_star_search(grid: SearchGrid, start: np.ndarray, goal: np.ndarray, *,
                      deadline: float | None = None) -> tuple[np.ndarray | None, dict, str]:
    """Lazy Theta* on a prepared grid: ``(path or None, info, reason when None)``.

    ``deadline``: a ``time.perf_counter()`` time after which the search gives up (a caller
    with a wall-time budget, e.g. RRT*'s guide); ``info['timed_out']`` then says so.
    """
    source = grid.cell_index(start)
    target = grid.cell_index(goal)
    bp = padded_mask(grid.blocked)
    # Zeroed by the allocator: large blocks are mapped lazily, so the search's memory
    # follows the pages of cells it touches instead of the grid.
    parent = np.zeros(bp.size, dtype=np.int32)  # grids stay below 2**31 cells
    rows, cols = bit_lines(grid.blocked)
    cells, cost, expansions, los, timed_out = _lazy_theta_star(
        rows, cols, free_field(grid.blocked), bp, grid.elevation, grid.risk_weight,
        padded_cell(source, grid.shape[1]), padded_cell(target, grid.shape[1]), parent,
        deadline)
    info = {'expansions': expansions, 'iterations': expansions, 'los_checks': los,
            'clearance_relaxed_at': list(grid.relaxed)}
    if timed_out:
        info['timed_out'] = True
        return None, info, f'stopped by the deadline after {expansions} expansions'
    if len(cells) == 0:
        return None, info, (f'goal unreachable: the {expansions} cells reachable from the '
                            'start do not include it')
    # Exact endpoints: each lies in its own (safe) cell, so the joins to the centres are
    # free; string pulling then drops the centres wherever the exact point sees further.
    path = np.concatenate([start.reshape(1, 2), cells, goal.reshape(1, 2)])
    if grid.risk_weight <= 0.0:
        path = shortcut(grid.blocked, path)
    else:
        # Shortcuts shorten but may cross higher terrain: only drop duplicate centres.
        keep = np.ones(len(path), dtype=bool)
        keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
        path = path[keep]
    info['cost'] = cost
    if first_blocked_segment(grid.blocked, path) >= 0:  # a guard; line_of_sight is exact
        return None, info, 'internal error: a path segment failed the line of sight'
    return path, info, ''


class ThetaStarPlanner(BasePlanner):
    """Lazy Theta* with the shared line of sight: short any-angle paths that never collide."""

    name: ClassVar[str] = 'theta_star'

    @dataclass(frozen=True)
    class Config(CostOptions, GridOptions):
        pass

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        cfg = self.config
        grid = prepare_grid(terrain, (('start', start), ('goal', goal)),
                            risk_weight=cfg.risk_weight, clearance=cfg.clearance)
        if cfg.cost != 'distance':  # time / energy in the terrain's currents
            from .flow_theta_star import flow_theta_plan

            return flow_theta_plan(terrain, grid, start, goal, cost=cfg.cost,
                                   vehicle_speed=cfg.vehicle_speed, clearance=cfg.clearance)
        path, info, reason = theta_star_search(grid, start, goal)
        if path is None:
            return failure(start, reason, **info)
        return path, True, info
