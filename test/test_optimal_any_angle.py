"""The exact any-angle optimum (the benchmark's lower bound) and the greedy reactive baseline."""
from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from auv_planner_ros.core.bench import run_benchmark
from auv_planner_ros.core.geometry import first_blocked_segment, path_length, segment_is_free
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.optimal_any_angle import corner_nodes
from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
from auv_planner_ros.core.seabed import generate_seabed
from auv_planner_ros.core.terrain import Terrain

# Shortest safe any-angle lengths on the default seabed, from a brute-force visibility graph
# over the unsafe-cell corners whose every segment passes the package's line of sight.
DEFAULT_SEABED_OPTIMA = {'diagonal': 1387.47, 'cross': 1288.56, 'medium': 728.95,
                         'reverse': 856.33, 'long': 1505.85}


def test_exact_lengths_on_the_default_seabed():
    t = generate_seabed(992, 0)
    planner = make_planner('optimal_any_angle')
    for name, want in DEFAULT_SEABED_OPTIMA.items():
        sc = SCENARIOS[name]
        r = planner.plan(t, sc.start, sc.goal)
        m = evaluate_path(t, r.path, sc.goal, start=sc.start)
        assert r.success and m.success
        assert m.collision_rate == 0.0 and first_blocked_segment(t.unsafe_u8, r.path) < 0
        assert abs(m.length - want) <= 0.01, (name, m.length)


def _brute_force(t: Terrain, start, goal) -> float:
    """Dijkstra over the full visibility graph of the same nodes (no pruning at all)."""
    corners, _ = corner_nodes(t)
    pts = np.concatenate([corners[~t.is_unsafe_at(corners)], [start, goal]])
    n = len(pts)
    b = t.unsafe_u8
    dist = np.full(n, np.inf)
    dist[n - 2] = 0.0
    queue = [(0.0, n - 2)]
    done = np.zeros(n, dtype=bool)
    while queue:
        d, u = heapq.heappop(queue)
        if done[u]:
            continue
        done[u] = True
        if u == n - 1:
            return d
        for v in range(n):
            if not done[v]:
                nd = d + math.dist(pts[u], pts[v])
                if nd < dist[v] and segment_is_free(b, *pts[u], *pts[v]):
                    dist[v] = nd
                    heapq.heappush(queue, (nd, v))
    return math.inf


@pytest.mark.parametrize('scenario', ['diagonal', 'cross'])
def test_pruned_search_equals_the_unpruned_visibility_graph(scenario):
    t = generate_seabed(64, 5)
    sc = scaled_scenario(SCENARIOS[scenario], t.shape)
    for prune in (True, False):
        r = make_planner('optimal_any_angle', prune_with_theta_star=prune).plan(
            t, sc.start, sc.goal)
        assert r.success
        assert path_length(r.path) == pytest.approx(_brute_force(t, sc.start, sc.goal),
                                                    abs=1e-6)


def test_no_collision_free_path_beats_the_exact_bound():
    res = run_benchmark('seabed:0:128', planners=['optimal_any_angle', 'theta_star', 'astar',
                                                  'rrt_star', 'hybrid_apf_st',
                                                  'greedy_heading'],
                        scenarios='all', seeds=2, progress=False)
    checked = 0
    for row in res.rows:
        exact = res.bounds[row.scenario].exact
        assert math.isfinite(exact)
        assert res.bounds[row.scenario].any_angle >= exact - 1e-9  # Theta*: an upper bound
        if row.success and row.collision_rate == 0.0:
            assert row.length >= exact - 1e-6, (row.planner, row.scenario, row.length, exact)
            assert row.optimality >= 1.0 - 1e-9
            checked += 1
    assert checked >= 20
    assert res.meta['bound_check']['checked'] == checked
    assert res.meta['bound_check']['violations'] == []


def test_greedy_heading_takes_the_safe_heading_closest_to_the_goal():
    z = np.zeros((40, 40))
    z[20, 20] = 1.0  # a rock on the straight line
    t = Terrain(z, tau=0.5)
    r = make_planner('greedy_heading').plan(t, (5.0, 20.0), (35.0, 20.0))
    m = evaluate_path(t, r.path, (35.0, 20.0), start=(5.0, 20.0))
    assert r.success and m.collision_rate == 0.0 and r.info['fallbacks'] == 0
    # It runs straight while the straight step is free, so the first steps head at the goal.
    np.testing.assert_allclose(r.path[1], (7.0, 20.0))
    assert m.length > 30.0 and m.max_turn <= math.radians(60.0) + 1e-9
    # Same path for the same input: no randomness in the rule.
    again = make_planner('greedy_heading').plan(t, (5.0, 20.0), (35.0, 20.0))
    np.testing.assert_array_equal(r.path, again.path)


def test_greedy_heading_falls_back_like_the_st_transformer():
    z = np.zeros((40, 40))
    z[5:35, 12:14] = 1.0  # a wall no heading within 60 degrees of the goal gets past
    t = Terrain(z, tau=0.5)
    r = make_planner('greedy_heading').plan(t, (10.0, 20.0), (30.0, 20.0))
    assert r.info['fallbacks'] > 0  # the unchecked goal direction, as the ST-Transformer's
    assert evaluate_path(t, r.path, (30.0, 20.0), start=(10.0, 20.0)).collision_rate > 0.0
