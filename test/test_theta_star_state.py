"""The compact search state of Theta* and uniform-cost Dijkstra against full-array references.

Both searches once kept a float64 cost for every cell (8 bytes a cell, 134 MB at 4096²);
Theta* now keeps a vertex table and recomputes a cell's cost from its parent, Dijkstra keeps
costs only on its wavefront (:mod:`auv_planner_ros.core.planners.dijkstra_ring`). The
references here are the full-array algorithms written out in plain Python with the same
operations in the same order (the package's heap for Theta*'s open list, so ties pop alike):
paths, costs and expansion counts must agree exactly, not within a tolerance.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_planner_ros.core.planners._bitlines import bit_lines, centre_line_of_sight, free_field
from auv_planner_ros.core.planners._grid import MOVE_DX, MOVE_DY, padded_cell, padded_mask, \
    prepare_grid
from auv_planner_ros.core.planners._heap import heap_new, heap_pop, heap_push
from auv_planner_ros.core.planners.dijkstra_ring import CLOSED, dial_search
from auv_planner_ros.core.planners.theta_star import _lazy_theta_star, theta_star_search
from auv_planner_ros.core.terrain import Terrain

SQRT2 = math.sqrt(2.0)


def random_map(seed: int, h: int = 36, w: int = 44, density: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    blocked[1, 1] = blocked[h - 2, w - 2] = False
    return blocked


def reference_dial(bp: np.ndarray, source: int, target: int):
    """Dial's buckets over a full float64 cost array (the kernel before the wavefront pool):
    (costs, arrival codes, expansions); ``target`` -1 settles every reachable cell."""
    ph, pw = bp.shape
    b = bp.reshape(-1)
    g = np.full(b.size, np.inf)
    came = np.zeros(b.size, dtype=np.int64)
    off = [int(MOVE_DX[k] + MOVE_DY[k] * pw) for k in range(8)]
    buckets: list[list[int]] = [[] for _ in range(4)]
    g[source] = 0.0
    buckets[0].append(source)
    cur, expanded = 0, 0
    while any(buckets):
        bucket = buckets[cur & 3]
        i = 0
        while i < len(bucket):
            u = bucket[i]
            i += 1
            if came[u] & CLOSED:
                continue
            came[u] |= CLOSED
            expanded += 1
            if u == target:
                return g, came, expanded
            for k in range(8):
                v = u + off[k]
                if b[v] or (k >= 4 and (b[u + int(MOVE_DX[k])] or b[u + int(MOVE_DY[k]) * pw])):
                    continue
                gv = g[u] + (SQRT2 if k >= 4 else 1.0)
                if gv < g[v]:
                    g[v] = gv
                    came[v] = k + 1
                    buckets[int(gv) & 3].append(v)
        bucket.clear()
        cur += 1
    return g, came, expanded


@pytest.mark.parametrize('seed', range(6))
def test_dial_wavefront_pool_equals_the_full_array_search(seed):
    blocked = random_map(seed, density=0.25 + 0.03 * seed)
    h, w = blocked.shape
    bp = padded_mask(blocked.view(np.uint8))
    src, dst = padded_cell(1 * w + 1, w), padded_cell((h - 2) * w + w - 2, w)
    g_ref, came_ref, expanded_ref = reference_dial(bp, src, dst)
    # a pool of 8 chunks to start with: the search grows it many times on the way
    came, _, g_target, expanded, found = dial_search(bp, src, dst, False, 8 - h - w)
    assert found == math.isfinite(g_ref[dst])
    assert g_target == g_ref[dst] and expanded == expanded_ref
    np.testing.assert_array_equal(came, came_ref.astype(np.uint8))
    # the whole field (target -1) keeps every settled cost, as distance_field reads it
    g_ref, came_ref, _ = reference_dial(bp, src, -1)
    came, g_all, _, _, _ = dial_search(bp, src, -1, True)
    np.testing.assert_array_equal(g_all, g_ref)
    np.testing.assert_array_equal(came, came_ref.astype(np.uint8))


def reference_lazy_theta(blocked: np.ndarray, source: int, target: int):
    """Lazy Theta* over full float64 cost and parent arrays (the kernel before the vertex
    table), no risk weight: (vertices x/y, cost, expansions)."""
    bp = padded_mask(blocked)
    ph, pw = bp.shape
    b = bp.reshape(-1)
    rows, cols = bit_lines(blocked)
    field = free_field(blocked)
    g = np.zeros(b.size)
    parent = np.zeros(b.size, dtype=np.int64)
    off = [int(MOVE_DX[k] + MOVE_DY[k] * pw) for k in range(8)]
    keys, nodes = heap_new(1 << 16)
    ty, tx = divmod(target, pw)
    g[source] = 0.0
    parent[source] = source + 1
    size = heap_push(keys, nodes, 0, 0.0, source)
    expansions = 0

    def dist(a: int, c: int) -> float:
        ay, ax = divmod(a, pw)
        cy, cx = divmod(c, pw)
        return math.sqrt((cx - ax) * (cx - ax) + (cy - ay) * (cy - ay)) * 1.0

    def corner_ok(u: int, k: int) -> bool:
        return k < 4 or not (b[u + int(MOVE_DX[k])] or b[u + int(MOVE_DY[k]) * pw])

    while size > 0:
        _, u, size = heap_pop(keys, nodes, size)
        if parent[u] < 0:
            continue
        uy, ux = divmod(u, pw)
        p = parent[u] - 1
        if p != u:
            py, px = divmod(p, pw)
            if not centre_line_of_sight(rows, cols, field, ux - 1, uy - 1, px - 1, py - 1):
                best, best_v = math.inf, -1
                for k in range(8):
                    v = u + off[k]
                    if parent[v] >= 0 or b[v] or not corner_ok(u, k):
                        continue
                    c = g[v] + dist(v, u)
                    if c < best:
                        best, best_v = c, v
                p = best_v
                g[u] = best
        parent[u] = -(p + 1)
        expansions += 1
        if u == target:
            cells = [u]
            while u != source:
                u = -parent[u] - 1
                cells.append(u)
            xy = np.array([[c % pw - 1, c // pw - 1] for c in reversed(cells)], dtype=float)
            return xy, g[target], expansions
        for k in range(8):
            v = u + off[k]
            pv = parent[v]
            if pv < 0 or b[v] or not corner_ok(u, k):
                continue
            gv = g[p] + dist(p, v)
            if pv == 0 or gv < g[v]:
                g[v] = gv
                parent[v] = p + 1
                vy, vx = divmod(v, pw)
                size = heap_push(keys, nodes, size, gv + math.sqrt(
                    (vx - tx) * (vx - tx) + (vy - ty) * (vy - ty)), v)
    return np.empty((0, 2)), math.inf, expansions


@pytest.mark.parametrize('seed', range(8))
def test_theta_star_vertex_table_equals_the_full_array_search(seed):
    blocked = random_map(100 + seed, density=0.15 + 0.04 * seed)
    h, w = blocked.shape
    t = Terrain.from_occupancy(blocked)
    start, goal = np.array([1.0, 1.0]), np.array([w - 2.0, h - 2.0])
    grid = prepare_grid(t, (('start', start), ('goal', goal)))
    src, dst = padded_cell(w + 1, w), padded_cell((h - 2) * w + w - 2, w)
    ref_cells, ref_cost, ref_expansions = reference_lazy_theta(grid.blocked, src, dst)
    bp = padded_mask(grid.blocked)
    rows, cols = bit_lines(grid.blocked)
    cells, cost, expansions, _, _ = _lazy_theta_star(
        rows, cols, free_field(grid.blocked), bp, grid.elevation, 0.0, src, dst,
        np.zeros(bp.size, dtype=np.int32), first_vertices=1 + seed % 2)  # grown on the way
    assert expansions == ref_expansions
    assert cost == ref_cost or (math.isinf(cost) and math.isinf(ref_cost))
    np.testing.assert_array_equal(cells, ref_cells)
    path, info, _ = theta_star_search(grid, start, goal)
    assert (path is None) == math.isinf(ref_cost)
