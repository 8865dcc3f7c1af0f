"""Graph-search and sampling planners: A*, Dijkstra, Theta*, RRT*.

Optimality is checked against data nobody here wrote (the MovingAI benchmark's ``.scen``
optima, when ``../shared`` is present) and against a small map shipped in ``test/data`` whose
optima this file recomputes with a plain-Python Dijkstra, independent of the compiled code.
"""
from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest

from auv_planner_ros.core.geometry import path_is_free, path_length, resample
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.grid_search import distance_field, grid_path
from auv_planner_ros.core.terrain import Terrain

DATA = Path(__file__).resolve().parent / 'data'
SHARED = Path(__file__).resolve().parents[2] / 'shared'
MOVINGAI = SHARED / 'data' / 'movingai'


# --------------------------------------------------------------------------- helpers
def load_movingai(path: Path) -> Terrain:
    """A MovingAI ``.map`` as a terrain (passable: ``.`` and ``G``), parsed here on purpose."""
    lines = path.read_text().splitlines()
    h = int(lines[1].split()[1])
    w = int(lines[2].split()[1])
    rows = [r[:w] for r in lines[4:4 + h]]
    chars = np.array([list(r) for r in rows])
    return Terrain.from_occupancy(~np.isin(chars, ['.', 'G']), name=path.name)


def load_scen(path: Path) -> list[tuple[tuple[float, float], tuple[float, float], float, int]]:
    """(start, goal, optimal length, printed decimals) per ``.scen`` row."""
    out = []
    for line in path.read_text().splitlines()[1:]:
        f = line.split()
        if len(f) < 9:
            continue
        opt = f[8]
        decimals = len(opt.split('.')[1]) if '.' in opt else 0
        out.append(((float(f[4]), float(f[5])), (float(f[6]), float(f[7])), float(opt),
                    decimals))
    return out


def brute_force_lengths(blocked: np.ndarray, start: tuple[int, int]) -> dict:
    """Plain-Python Dijkstra on the MovingAI graph: {(x, y): length} from ``start``."""
    h, w = blocked.shape

    def free(x: int, y: int) -> bool:
        return 0 <= x < w and 0 <= y < h and not blocked[y, x]

    dist = {start: 0.0}
    queue = [(0.0, start)]
    while queue:
        d, (x, y) = heapq.heappop(queue)
        if d > dist[(x, y)]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if (dx, dy) == (0, 0) or not free(x + dx, y + dy):
                    continue
                if dx and dy and not (free(x + dx, y) and free(x, y + dy)):
                    continue
                nd = d + (math.sqrt(2.0) if dx and dy else 1.0)
                if nd < dist.get((x + dx, y + dy), math.inf):
                    dist[(x + dx, y + dy)] = nd
                    heapq.heappush(queue, (nd, (x + dx, y + dy)))
    return dist


def assert_optimal_on(terrain: Terrain, queries, planners) -> None:
    for start, goal, opt, decimals in queries:
        tol = 10.0 ** -decimals + 1e-9 * opt  # one unit of the printed precision
        for p in planners:
            res = p.plan(terrain, start, goal)
            assert res.success, (p.name, start, goal, res.reason)
            assert abs(path_length(res.path) - opt) <= tol, (p.name, start, goal, opt)
            assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
            assert path_is_free(terrain.unsafe_u8, res.path)
            assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0


@pytest.fixture(scope='module')
def small_map() -> tuple[Terrain, list]:
    return (load_movingai(DATA / 'movingai_small.map'),
            load_scen(DATA / 'movingai_small.map.scen'))


@pytest.fixture(scope='module')
def grid_planners():
    return [make_planner('astar'), make_planner('dijkstra')]


# --------------------------------------------------------------------------- A* and Dijkstra
def test_shipped_scen_optima_match_a_brute_force_search(small_map):
    terrain, queries = small_map
    assert len(queries) >= 30
    for start, goal, opt, _ in queries:
        dist = brute_force_lengths(terrain.unsafe, (int(start[0]), int(start[1])))
        assert dist[(int(goal[0]), int(goal[1]))] == pytest.approx(opt, abs=1e-7)


def test_astar_and_dijkstra_are_optimal_on_the_shipped_map(small_map, grid_planners):
    terrain, queries = small_map
    assert_optimal_on(terrain, queries, grid_planners)


def test_no_corner_cutting(small_map, grid_planners):
    # (6, 7) and (5, 8) touch diagonally, but both orthogonal cells between them are blocked.
    terrain, _ = small_map
    for p in grid_planners:
        res = p.plan(terrain, (6, 7), (5, 8))
        assert path_length(res.path) == pytest.approx(6.0)
        for (x0, y0), (x1, y1) in zip(res.path[:-1].astype(int), res.path[1:].astype(int)):
            assert max(abs(x1 - x0), abs(y1 - y0)) == 1
            if x1 != x0 and y1 != y0:  # a diagonal step: both orthogonal neighbours free
                assert not terrain.unsafe[y0, x1] and not terrain.unsafe[y1, x0]


@pytest.mark.parametrize('map_name, stride', [('den520d.map', 37), ('maze512-1-0.map', 1300),
                                              ('AR0011SR.map', 120)])
def test_astar_and_dijkstra_match_movingai_optima(map_name, stride, grid_planners):
    if not MOVINGAI.is_dir():
        pytest.skip('../shared/data/movingai is not present')
    terrain = load_movingai(MOVINGAI / map_name)
    queries = load_scen(MOVINGAI / f'{map_name}.scen')[::stride]
    assert len(queries) >= 8
    assert_optimal_on(terrain, queries, grid_planners)


def test_fractional_endpoints_are_kept_exactly(small_map, grid_planners):
    terrain, _ = small_map
    start, goal = (0.3, 0.2), (22.8, 14.6)
    for p in grid_planners:
        res = p.plan(terrain, start, goal)
        assert res.success
        assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
        assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0


def _walled_terrain() -> Terrain:
    blocked = np.zeros((40, 50), dtype=bool)
    blocked[10:20, 30] = True   # a closed box around (35, 15)
    blocked[10:20, 40] = True
    blocked[10, 30:41] = True
    blocked[19, 30:41] = True
    return Terrain.from_occupancy(blocked)


@pytest.mark.parametrize('name', ['astar', 'dijkstra'])
def test_unreachable_goal_fails_with_a_reason(name):
    terrain = _walled_terrain()
    res = make_planner(name).plan(terrain, (2, 2), (35, 15))
    assert not res.success
    assert 'unreachable' in res.reason
    # Bounded by the start's component: Dijkstra settles each of its cells once; A* (jump
    # point search on this uniform-cost grid) expands only jump points among them.
    outside = int((~terrain.unsafe).sum()) - 8 * 9  # minus the box interior
    if name == 'dijkstra':
        assert res.info['expansions'] == outside
    else:
        assert 0 < res.info['expansions'] < outside
    assert len(res.path) == 1


@pytest.mark.parametrize('name', ['astar', 'dijkstra'])
def test_unsafe_endpoint_fails_with_a_reason(name):
    terrain = _walled_terrain()
    res = make_planner(name).plan(terrain, (30, 12), (2, 2))
    assert not res.success and 'unsafe' in res.reason


def _ridge_terrain() -> Terrain:
    # A safe but high ridge (Z = 0.5 < tau = 0.6) across the straight line, with a low gap.
    z = np.zeros((60, 60))
    z[:, 28:32] = 0.5
    z[27:33, 28:32] = 0.0
    return Terrain(z, tau=0.6)


def test_risk_weight_trades_length_for_low_terrain():
    terrain = _ridge_terrain()
    start, goal = (5.0, 20.0), (55.0, 20.0)
    plain = make_planner('astar').plan(terrain, start, goal)
    risky = make_planner('astar', risk_weight=4.0).plan(terrain, start, goal)
    assert plain.success and risky.success
    assert path_length(plain.path) == pytest.approx(50.0)
    # The weighted path detours through the gap, so it crosses no high cell.
    z = terrain.elevation_at(risky.path)
    assert z.max() == 0.0
    assert path_length(risky.path) > 50.0
    assert risky.info['cost'] == pytest.approx(path_length(risky.path))
    # Dijkstra agrees with A* on the weighted cost (the heuristic stays admissible).
    dij = make_planner('dijkstra', risk_weight=4.0).plan(terrain, start, goal)
    assert dij.info['cost'] == pytest.approx(risky.info['cost'])


def test_clearance_keeps_paths_away_from_unsafe_cells():
    blocked = np.zeros((60, 60), dtype=bool)
    blocked[0:40, 28:32] = True
    terrain = Terrain.from_occupancy(blocked)
    start, goal = (10.0, 10.0), (50.0, 10.0)
    res = make_planner('astar', clearance=4.0).plan(terrain, start, goal)
    assert res.success
    m = evaluate_path(terrain, res.path, goal)
    assert m.min_clearance >= 4.0
    assert res.info['clearance_relaxed_at'] == []
    plain = make_planner('astar').plan(terrain, start, goal)
    assert evaluate_path(terrain, plain.path, goal).min_clearance < 4.0


def test_clearance_is_relaxed_around_an_endpoint_near_terrain():
    blocked = np.zeros((60, 60), dtype=bool)
    blocked[0:40, 28:32] = True
    terrain = Terrain.from_occupancy(blocked)
    start, goal = (26.0, 10.0), (50.0, 10.0)   # two cells from the wall
    res = make_planner('dijkstra', clearance=4.0).plan(terrain, start, goal)
    assert res.success
    assert res.info['clearance_relaxed_at'] == ['start']
    assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0


def test_distance_field_is_the_cost_to_go(small_map):
    terrain, queries = small_map
    start, goal, opt, _ = queries[1]
    field = distance_field(terrain, goal)
    assert field.shape == terrain.shape
    assert field[int(start[1]), int(start[0])] == pytest.approx(opt)
    assert field[int(goal[1]), int(goal[0])] == 0.0
    assert np.all(np.isinf(field[terrain.unsafe]))
    reach = brute_force_lengths(terrain.unsafe, (int(goal[0]), int(goal[1])))
    finite = np.argwhere(np.isfinite(field))
    assert len(finite) == len(reach)
    for r, c in finite[::7]:
        assert field[r, c] == pytest.approx(reach[(c, r)])


def test_grid_path_helper(small_map):
    terrain, queries = small_map
    start, goal, opt, _ = queries[3]
    for heuristic in (True, False):
        res = grid_path(terrain, start, goal, heuristic=heuristic)
        assert res.success and res.cost == pytest.approx(opt)
        assert path_length(res.path) == pytest.approx(opt)
    bad = grid_path(terrain, start, (-5.0, 3.0))
    assert not bad.success and 'outside' in bad.reason


# --------------------------------------------------------------------------- Theta*
def assert_theta_bounds(terrain: Terrain, queries, planner) -> None:
    for start, goal, opt, decimals in queries:
        res = planner.plan(terrain, start, goal)
        assert res.success, (start, goal, res.reason)
        length = path_length(res.path)
        euclid = math.hypot(goal[0] - start[0], goal[1] - start[1])
        assert euclid - 1e-9 <= length <= opt + 10.0 ** -decimals, (start, goal, length, opt)
        assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
        assert path_is_free(terrain.unsafe_u8, res.path)
        assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0


def test_theta_star_lies_between_euclid_and_the_grid_optimum(small_map):
    terrain, queries = small_map
    assert_theta_bounds(terrain, queries, make_planner('theta_star'))


@pytest.mark.parametrize('map_name, stride', [('den520d.map', 53), ('random512-40-0.map', 157),
                                              ('Berlin_0_256.map', 97)])
def test_theta_star_bounds_on_movingai(map_name, stride):
    if not MOVINGAI.is_dir():
        pytest.skip('../shared/data/movingai is not present')
    terrain = load_movingai(MOVINGAI / map_name)
    queries = load_scen(MOVINGAI / f'{map_name}.scen')[::stride]
    assert len(queries) >= 8
    assert_theta_bounds(terrain, queries, make_planner('theta_star'))


def test_theta_star_goes_straight_in_open_water():
    terrain = Terrain(np.zeros((50, 80)))
    res = make_planner('theta_star').plan(terrain, (3.0, 4.0), (71.0, 40.0))
    assert len(res.path) == 2
    assert path_length(res.path) == pytest.approx(math.hypot(68.0, 36.0))


def test_fast_line_of_sight_agrees_with_the_shared_test(small_map):
    from auv_planner_ros.core.geometry import segment_is_free
    from auv_planner_ros.core.planners.theta_star import free_radius, line_of_sight
    rng = np.random.default_rng(3)
    blocked = np.zeros((120, 120), dtype=bool)
    blocked[rng.random((120, 120)) < 0.01] = True
    blocked[40:80, 60:63] = True
    terrain = Terrain.from_occupancy(blocked)
    for clearance in (0.0, 2.5):
        mask = terrain.unsafe | (terrain.clearance < clearance)
        mask_u8 = np.ascontiguousarray(mask, dtype=np.uint8)
        radius = free_radius(terrain, clearance)
        pts = rng.uniform(0, 119, (3000, 4))
        pts[:1000] = np.round(pts[:1000])  # centre to centre, the searches' case
        pts[1000:1200, 2] = pts[1000:1200, 0]  # axis-aligned segments
        for x0, y0, x1, y1 in pts:
            assert (line_of_sight(mask_u8, radius, x0, y0, x1, y1)
                    == segment_is_free(mask_u8, x0, y0, x1, y1))


def test_theta_star_unreachable_and_options():
    res = make_planner('theta_star').plan(_walled_terrain(), (2, 2), (35, 15))
    assert not res.success and 'unreachable' in res.reason
    terrain = _ridge_terrain()
    start, goal = (5.0, 20.0), (55.0, 20.0)
    risky = make_planner('theta_star', risk_weight=4.0).plan(terrain, start, goal)
    assert risky.success and terrain.elevation_at(risky.path).max() == 0.0
    blocked = np.zeros((60, 60), dtype=bool)
    blocked[0:40, 28:32] = True
    walled = Terrain.from_occupancy(blocked)
    res = make_planner('theta_star', clearance=4.0).plan(walled, (10.0, 10.0), (50.0, 10.0))
    assert res.success
    assert evaluate_path(walled, res.path, (50.0, 10.0)).min_clearance >= 4.0


# --------------------------------------------------------------------------- RRT*
def _gap_terrain() -> Terrain:
    blocked = np.zeros((120, 160), dtype=bool)
    blocked[:, 78:82] = True
    blocked[90:96, 78:82] = False   # one gap, far from the straight line
    return Terrain.from_occupancy(blocked)


@pytest.mark.parametrize('guide', ['none', 'astar'])
def test_rrt_star_is_deterministic_per_seed(guide):
    terrain = _gap_terrain()
    planner = make_planner('rrt_star', guide=guide, max_iterations=1500, time_budget_s=600.0)
    a = planner.plan(terrain, (10.0, 10.0), (150.0, 20.0), seed=7)
    b = planner.plan(terrain, (10.0, 10.0), (150.0, 20.0), seed=7)
    assert a.success and b.success
    assert a.info['stopped_by'] == 'iterations'
    assert np.array_equal(a.path, b.path)
    assert a.info['tree_nodes'] == b.info['tree_nodes']


@pytest.mark.parametrize('guide', ['none', 'astar'])
def test_rrt_star_paths_are_free_and_short(guide):
    terrain = _gap_terrain()
    start, goal = (10.0, 10.0), (150.0, 20.0)
    res = make_planner('rrt_star', guide=guide, max_iterations=3000).plan(terrain, start, goal)
    assert res.success, res.reason
    assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
    assert path_is_free(terrain.unsafe_u8, res.path)
    assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0
    theta = make_planner('theta_star').plan(terrain, start, goal)
    assert path_length(res.path) <= 1.05 * path_length(theta.path)


def test_rrt_star_on_the_shipped_map(small_map):
    terrain, queries = small_map
    planner = make_planner('rrt_star', guide='none', max_iterations=800)
    for start, goal, opt, _ in queries[::4]:
        res = planner.plan(terrain, start, goal, seed=1)
        assert res.success, (start, goal, res.reason)
        assert path_is_free(terrain.unsafe_u8, res.path)
        assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0
        assert path_length(res.path) >= math.hypot(goal[0] - start[0], goal[1] - start[1]) - 1e-9


def test_rrt_star_unreachable_fails_at_once():
    res = make_planner('rrt_star').plan(_walled_terrain(), (2, 2), (35, 15))
    assert not res.success and 'unreachable' in res.reason
    assert res.info['iterations'] == 0


def test_rrt_star_options():
    terrain = _ridge_terrain()
    start, goal = (5.0, 20.0), (55.0, 20.0)
    plain = make_planner('rrt_star').plan(terrain, start, goal)
    risky = make_planner('rrt_star', risk_weight=4.0).plan(terrain, start, goal)
    assert plain.success and risky.success

    def high_fraction(path: np.ndarray) -> float:
        rows, cols = terrain.nearest_cells(resample(path, 0.5))
        return float(np.mean(terrain.elevation[rows, cols] > 0.25))

    # Straight across the ridge (4 of 50 cells) versus through the gap; segment costs sample
    # about once a cell, so a corner may graze a high cell.
    assert high_fraction(plain.path) > 0.06
    assert high_fraction(risky.path) < 0.04
    blocked = np.zeros((60, 60), dtype=bool)
    blocked[0:40, 28:32] = True
    walled = Terrain.from_occupancy(blocked)
    for guide in ('none', 'astar'):
        planner = make_planner('rrt_star', clearance=4.0, guide=guide)
        res = planner.plan(walled, (10.0, 10.0), (50.0, 10.0))
        assert res.success
        assert evaluate_path(walled, res.path, (50.0, 10.0)).min_clearance >= 4.0


# --------------------------------------------------------------------------- the seabed
@pytest.fixture(scope='module')
def seabed():
    from auv_planner_ros.core.seabed import generate_seabed
    return generate_seabed(992, 0)


def test_all_four_on_the_seabed_scenarios(seabed):
    from auv_planner_ros.core.scenarios import SCENARIOS
    planners = {n: make_planner(n) for n in ('astar', 'dijkstra', 'theta_star', 'rrt_star')}
    for sc in SCENARIOS.values():
        lengths = {}
        for name, p in planners.items():
            res = p.plan(seabed, sc.start, sc.goal, seed=0)
            assert res.success, (name, sc.name, res.reason)
            m = evaluate_path(seabed, res.path, sc.goal, start=sc.start)
            assert m.success and m.collision_rate == 0.0, (name, sc.name)
            lengths[name] = m.length
        assert lengths['astar'] == pytest.approx(lengths['dijkstra'], abs=1e-6)
        assert sc.euclid - 1e-9 <= lengths['theta_star'] <= lengths['astar']
        # The benchmark target is 1.05; this guards against gross regressions only.
        assert lengths['rrt_star'] <= 1.10 * lengths['theta_star'], sc.name


def test_rrt_star_on_dense_random_obstacles():
    # 40 % random blocked cells: paths squeeze through cell corners, where a careless
    # post-processing step would leave a segment that fails the line of sight.
    if not MOVINGAI.is_dir():
        pytest.skip('../shared/data/movingai is not present')
    terrain = load_movingai(MOVINGAI / 'random512-40-0.map')
    wanted = {((188.0, 491.0), (68.0, 293.0)), ((353.0, 225.0), (343.0, 485.0))}
    queries = [q for q in load_scen(MOVINGAI / 'random512-40-0.map.scen') if q[:2] in wanted]
    assert len(queries) == 2
    planner = make_planner('rrt_star')
    for start, goal, opt, decimals in queries:
        res = planner.plan(terrain, start, goal, seed=0)
        assert res.success, (start, goal, res.reason)
        assert evaluate_path(terrain, res.path, goal).collision_rate == 0.0
        assert path_length(res.path) <= opt + 10.0 ** -decimals


def test_rrt_star_on_a_synthetic_maze_of_corners():
    rng = np.random.default_rng(11)
    blocked = rng.random((90, 90)) < 0.35
    blocked[:3, :3] = False
    blocked[-3:, -3:] = False
    terrain = Terrain.from_occupancy(blocked)
    for guide in ('astar', 'none'):
        res = make_planner('rrt_star', guide=guide, max_iterations=2000).plan(
            terrain, (1.0, 1.0), (88.0, 88.0))
        if not res.success:
            assert 'unreachable' in res.reason or guide == 'none'
            continue
        assert path_is_free(terrain.unsafe_u8, res.path)
