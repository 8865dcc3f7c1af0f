"""Jump point search and the bucket-queue Dijkstra against the plain heap A* they replace."""
from __future__ import annotations

import numpy as np
import pytest

from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.grid_search import _search
from auv_planner_ros.core.planners.jps import jps_search
from auv_planner_ros.core.terrain import Terrain


def _random_grid(rng: np.random.Generator) -> np.ndarray:
    h, w = (int(v) for v in rng.integers(3, 70, 2))
    if rng.random() < 0.5:
        b = rng.random((h, w)) < rng.uniform(0.0, 0.45)
    else:  # rectangles: long straight runs, corners and narrow gaps
        b = np.zeros((h, w), dtype=bool)
        for _ in range(int(rng.integers(1, 10))):
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            b[y:y + int(rng.integers(1, 12)), x:x + int(rng.integers(1, 12))] = True
    b = b.astype(np.uint8)
    b.setflags(write=False)
    return b


def _check_moves(b: np.ndarray, cells: np.ndarray) -> None:
    """Unit moves through free cells, diagonals only between two free orthogonal cells."""
    for (x0, y0), (x1, y1) in zip(cells[:-1].astype(int), cells[1:].astype(int)):
        assert max(abs(x1 - x0), abs(y1 - y0)) == 1 and not b[y1, x1]
        if x1 != x0 and y1 != y0:
            assert not b[y0, x1] and not b[y1, x0]


def test_jump_point_search_finds_the_heap_astar_optimum():
    rng = np.random.default_rng(2026)
    compared = 0
    for _ in range(250):
        b = _random_grid(rng)
        free = np.flatnonzero(b.ravel() == 0)
        if len(free) < 2:
            continue
        z = np.zeros(b.shape)
        z.setflags(write=False)
        for s, t in rng.choice(free, (4, 2)):
            g, _, _, found = _search(b, z, 0.0, int(s), int(t), True)
            cells, cost, _ = jps_search(b, int(s), int(t))
            assert found == (len(cells) > 0)
            if found:
                compared += 1
                assert cost == pytest.approx(g[t], abs=1e-9)
                w = b.shape[1]
                assert cells[0, 0] + w * cells[0, 1] == s and cells[-1, 0] + w * cells[-1, 1] == t
                _check_moves(b, cells)
    assert compared > 500


def test_bucket_dijkstra_matches_the_heap_search_with_a_risk_weight():
    rng = np.random.default_rng(7)
    for _ in range(40):
        b = _random_grid(rng)
        free = np.flatnonzero(b.ravel() == 0)
        if len(free) < 2:
            continue
        z = rng.random(b.shape)
        z.setflags(write=False)
        for weight in (0.0, 3.0):
            s, t = (int(v) for v in rng.choice(free, 2))
            heap_g, _, _, found = _search(b, z, weight, s, t, True)   # A*, binary heap
            dial_g, _, _, found_d = _search(b, z, weight, s, -1, False)  # every cell
            assert found == np.isfinite(dial_g[t])
            if found:
                assert dial_g[t] == pytest.approx(heap_g[t], rel=1e-12)


def test_astar_uses_jumps_and_keeps_lengths_on_open_water():
    terrain = Terrain(np.zeros((400, 300)))
    res = make_planner('astar').plan(terrain, (3.0, 5.0), (290.0, 391.0))
    assert res.success
    # an open grid: a handful of jump points instead of tens of thousands of cells
    assert res.info['expansions'] < 20
    dx, dy = 287, 386
    assert res.info['cost'] == pytest.approx(max(dx, dy) + (np.sqrt(2) - 1) * min(dx, dy))
