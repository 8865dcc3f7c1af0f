"""Ocean currents: fields, travel time, and time-cost A*/Dijkstra against independent truths.

References used here, each computed without the package's planner:

- uniform current: the time-optimal path is the straight line (the set reachable within a time
  is a disc drifting with the current, convex), travel time ``d / ground_speed`` with the
  crab-angle ground speed ``c.d + sqrt(V^2 - (c x d)^2)`` written out again below;
- Rankine vortex and linear shear: a time-cost Dijkstra on a grid twice as fine with the
  32 neighbours of Chebyshev radius 3 (headings every ~9 degrees or better), edge times
  integrated at 8 points per edge from the analytic flow, solved by scipy's csgraph Dijkstra.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from auv_planner_ros.cli import main
from auv_planner_ros.core.currents import CurrentField, parse_currents, path_travel_time, \
    shear, vortex
from auv_planner_ros.core.errors import CurrentsError
from auv_planner_ros.core.geometry import path_is_free, path_length
from auv_planner_ros.core.metrics import evaluate_path, PathMetrics
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.terrain import Terrain

V = 1.0


def _analytic_time(start, goal, c, speed=V):
    d = np.subtract(goal, start)
    dist = float(np.hypot(*d))
    ux, uy = d / dist
    c_perp = c[0] * uy - c[1] * ux
    return dist / (c[0] * ux + c[1] * uy + math.sqrt(speed ** 2 - c_perp ** 2))


def _plan(terrain, start, goal, name='astar', cost='time'):
    return make_planner(name, cost=cost, vehicle_speed=V).plan(terrain, start, goal)


@pytest.mark.parametrize('speed,direction', [(0.9, 0.0), (0.9, 90.0), (0.9, 135.0),
                                             (0.5, 200.0), (0.9, 300.0), (0.3, 37.0)])
def test_uniform_current_time_optimal_path_is_straight(speed, direction):
    t = Terrain(np.zeros((90, 130)), resolution=2.0)
    f = parse_currents(f'uniform:{speed}:{direction}', t)
    start, goal = (6.0, 9.0), (121.0, 77.0)
    r = _plan(t.with_currents(f), start, goal)
    assert r.success
    expect = 2.0 * _analytic_time(start, goal, (f.u[0, 0], f.v[0, 0]))
    assert r.info['travel_time_s'] == pytest.approx(expect, rel=0.01)
    # Straight: no longer than the chord, and the reported time is the path's own.
    assert path_length(r.path) == pytest.approx(math.dist(start, goal), rel=1e-3)
    m = evaluate_path(t, r.path, goal, start=start, currents=f, vehicle_speed=V)
    assert m.success and m.collision_rate == 0.0
    assert m.travel_time_s == pytest.approx(r.info['travel_time_s'], rel=1e-9)
    assert m.energy == pytest.approx(V ** 3 * m.travel_time_s)
    # The graph optimum itself is an upper bound of the straight path's time.
    assert r.info['cost'] >= expect * (1 - 1e-9)


def test_strong_head_current_is_routed_around_or_reported():
    h, w = 60, 100
    t = Terrain(np.zeros((h, w)))
    start, goal = (5.0, 30.0), (94.0, 30.0)
    u = np.zeros((h, w))
    u[20:41, 40:60] = -1.5 * V  # against the straight line, stronger than the vehicle
    f = CurrentField(u, np.zeros((h, w)), name='head block')
    straight = np.array([start, goal])
    assert path_travel_time(f, straight, vehicle_speed=V)[0] == math.inf
    r = _plan(t.with_currents(f), start, goal)
    assert r.success and path_is_free(t.unsafe_u8, r.path)
    ttime = r.info['travel_time_s']
    assert math.isfinite(ttime)
    # It leaves the block: no point of the path lies inside it.
    inside = (r.path[:, 1] > 20) & (r.path[:, 1] < 40) & (r.path[:, 0] > 40) & \
        (r.path[:, 0] < 59)
    assert not inside.any()
    # A wall of head current across the whole map: unreachable, and the reason says why.
    u2 = np.zeros((h, w))
    u2[:, 40:60] = -1.5 * V
    r2 = _plan(t.with_currents(CurrentField(u2, np.zeros((h, w)))), start, goal)
    assert not r2.success
    assert 'unreachable in the current' in r2.reason and 'cannot be stemmed' in r2.reason
    assert r2.info['refused_moves'] > 0


def _random_map_and_flow(seed: int) -> tuple[Terrain, np.ndarray, np.ndarray]:
    """A 40 x 50 map of smooth random obstacles (corners free) and a smooth random (u, v)."""
    rng = np.random.default_rng(seed)
    h, w = 40, 50
    blocked = ndimage.gaussian_filter(rng.random((h, w)), 2.0) > 0.55
    blocked[:3, :3] = blocked[-3:, -3:] = False
    u = ndimage.gaussian_filter(rng.normal(size=(h, w)), 3.0)
    v = ndimage.gaussian_filter(rng.normal(size=(h, w)), 3.0)
    return Terrain.from_occupancy(blocked), u, v


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_time_cost_astar_equals_dijkstra_on_random_fields(seed):
    t, u, v = _random_map_and_flow(seed)
    h, w = t.shape
    peak = 1.2 * V / float(np.hypot(u, v).max())  # some water faster than the vehicle
    tc = t.with_currents(CurrentField(u * peak, v * peak))
    for cost in ('time', 'energy'):
        a = _plan(tc, (1.0, 1.0), (w - 2.0, h - 2.0), 'astar', cost)
        d = _plan(tc, (1.0, 1.0), (w - 2.0, h - 2.0), 'dijkstra', cost)
        assert a.success == d.success
        if a.success:
            assert a.info['cost'] == pytest.approx(d.info['cost'], rel=1e-9)
            assert a.info['expansions'] <= d.info['expansions']
            assert a.info['heuristic'] == 'move bound'
            # The first query evaluates the moves as it searches, the next builds and reads
            # the kept array (flow_edges.query_edge_costs): the same numbers, the same search.
            again = [_plan(tc, (1.0, 1.0), (w - 2.0, h - 2.0), 'astar', cost) for _ in '12']
            for b in again:
                assert b.info['cost'] == a.info['cost']
                assert b.info['expansions'] == a.info['expansions']
                assert np.array_equal(b.path, a.path)
            assert path_is_free(t.unsafe_u8, a.path)
            # The pulled path is never slower than the graph path it came from.
            assert a.info['travel_time_s'] <= a.info['cost'] * (1.0 + 0.02)
        for marks in (2, 8):  # ALT: still optimal, never more cells than the octile bound
            lm = make_planner('astar', cost=cost, vehicle_speed=V, landmarks=marks).plan(
                tc, (1.0, 1.0), (w - 2.0, h - 2.0))
            assert lm.success == d.success
            if lm.success:
                assert lm.info['cost'] == pytest.approx(d.info['cost'], rel=1e-9)
                assert lm.info['expansions'] <= a.info['expansions']
                assert lm.info['heuristic'] == f'move bound + {marks} landmarks'


def test_move_bound_is_admissible_and_exact_in_a_uniform_crossflow():
    from auv_planner_ros.core.planners._grid import prepare_grid
    from auv_planner_ros.core.planners.flow_edges import edge_costs, gauge
    from auv_planner_ros.core.planners.flow_search import goal_time_field

    t, u, v = _random_map_and_flow(5)
    h, w = t.shape
    peak = 0.8 * V / float(np.hypot(u, v).max())
    open_map = Terrain(np.zeros((h, w)))
    for t, f in ((t, CurrentField(u * peak, v * peak)),
                 (open_map, parse_currents('uniform:0.9:90', open_map))):
        grid = prepare_grid(t, [])
        goal = (h - 2) * w + (w - 2)
        _, facets = edge_costs(f, speed=V, scale=1.0)
        to_goal = goal_time_field(grid, f, goal, speed=V, scale=1.0)
        ys, xs = np.nonzero(np.isfinite(to_goal.reshape(h, w)))
        bound = np.array([gauge(facets, float(w - 2 - x), float(h - 2 - y))
                          for x, y in zip(xs, ys)])
        assert np.all(bound <= to_goal.reshape(h, w)[ys, xs] * (1 + 1e-12))
    # On an open map in a 0.9 V crossflow the straight run along the goal's row is optimal, and
    # the bound is its exact time (the octile bound / (V + max current) would be 4.4 x lower).
    row = h - 2
    exact = to_goal[row * w + 3]
    assert math.isfinite(exact)
    assert gauge(facets, float(w - 5), 0.0) == pytest.approx(exact, rel=1e-9)
    assert exact == pytest.approx((w - 5) / math.sqrt(1.0 - 0.81), rel=1e-6)


# ----------------------------------------------------------------------------- references
_OFFSETS = [(dx, dy) for dx in range(-3, 4) for dy in range(-3, 4)
            if max(abs(dx), abs(dy)) >= 1 and math.gcd(abs(dx), abs(dy)) == 1]


def _rankine(x, y, speed, radius, cx, cy):
    dx, dy = x - cx, y - cy
    r = np.hypot(dx, dy)
    vt = np.where(r <= radius, speed * r / radius, speed * radius / np.maximum(r, 1e-12))
    rs = np.maximum(r, 1e-12)
    return -vt * dy / rs, vt * dx / rs


def _linear_shear(x, y, speed, height):
    return speed * (2.0 * y / (height - 1) - 1.0), np.zeros_like(x)


def _reference_time(flow, shape, start, goal, refine=2, n_samples=8):
    """Fastest time (coarse-cell units / V) on a ``refine``-times finer 32-neighbour graph."""
    h, w = shape
    fh, fw = (h - 1) * refine + 1, (w - 1) * refine + 1
    step = 1.0 / refine
    ys, xs = np.mgrid[0:fh, 0:fw]
    src_all, dst_all, wt_all = [], [], []
    for dx, dy in _OFFSETS:
        x0, y0 = xs.ravel(), ys.ravel()
        x1, y1 = x0 + dx, y0 + dy
        ok = (x1 >= 0) & (x1 < fw) & (y1 >= 0) & (y1 < fh)
        x0, y0, x1, y1 = x0[ok], y0[ok], x1[ok], y1[ok]
        length = math.hypot(dx, dy) * step
        ux, uy = dx * step / length, dy * step / length
        total = np.zeros(len(x0))
        for k in range(n_samples):
            f = (k + 0.5) / n_samples
            cu, cv = flow((x0 + f * dx) * step, (y0 + f * dy) * step)
            c_perp = cu * uy - cv * ux
            rest = V ** 2 - c_perp ** 2
            gs = cu * ux + cv * uy + np.sqrt(np.maximum(rest, 0.0))
            gs = np.where((rest >= 0) & (gs > 0), gs, 0.0)
            with np.errstate(divide='ignore'):
                total += (length / n_samples) / gs
        good = np.isfinite(total)
        src_all.append((y0 * fw + x0)[good])
        dst_all.append((y1 * fw + x1)[good])
        wt_all.append(total[good])
    g = csr_matrix((np.concatenate(wt_all), (np.concatenate(src_all), np.concatenate(dst_all))),
                   shape=(fh * fw, fh * fw))
    s = int(round(start[1] * refine)) * fw + int(round(start[0] * refine))
    e = int(round(goal[1] * refine)) * fw + int(round(goal[0] * refine))
    return float(csgraph_dijkstra(g, directed=True, indices=s)[e])


@pytest.mark.parametrize('case', ['vortex', 'shear'])
def test_vortex_and_shear_travel_time_match_fine_reference(case):
    h, w = 61, 81
    t = Terrain(np.zeros((h, w)))
    if case == 'vortex':
        speed, radius, cx, cy = 0.7 * V, 10.0, 40.0, 30.0
        field = vortex((h, w), speed, radius, (cx, cy))
        start, goal = (6.0, 30.0), (74.0, 30.0)

        def flow(x, y):
            return _rankine(x, y, speed, radius, cx, cy)
    else:
        speed = 0.8 * V
        field = shear((h, w), speed)
        start, goal = (6.0, 6.0), (74.0, 54.0)

        def flow(x, y):
            return _linear_shear(x, y, speed, h)
    r = _plan(t.with_currents(field), start, goal)
    assert r.success
    ref = _reference_time(flow, (h, w), start, goal)
    straight = path_travel_time(field, np.array([start, goal]), vehicle_speed=V)[0]
    assert r.info['travel_time_s'] == pytest.approx(ref, rel=0.02), (r.info, ref, straight)


# ----------------------------------------------------------------------------- fields and IO
def test_builtin_fields_and_bad_specs():
    t = Terrain(np.zeros((41, 61)))
    f = parse_currents('uniform:0.5:90', t)
    assert f.u.dtype == np.float32 and f.shape == (41, 61)
    np.testing.assert_allclose(f.sample(np.array([[3.3, 7.7]]))[0], [0.0, 0.5], atol=1e-6)
    vx = parse_currents('vortex:1.0:5:30:20', t)
    assert vx.max_speed == pytest.approx(1.0, rel=1e-6)
    np.testing.assert_allclose(vx.sample(np.array([[35.0, 20.0]]))[0], [0.0, 1.0], atol=1e-6)
    dg = parse_currents('double_gyre:0.5', t)
    assert dg.max_speed == pytest.approx(0.5, rel=1e-6)
    moved = parse_currents('double_gyre:0.5:10:2.5', t)
    assert not np.allclose(moved.u, dg.u)
    for bad in ('uniform:1', 'uniform:a:b', 'vortex:1:2:3', 'gyre:1', 'missing.nc',
                'double_gyre:1:0', 'vortex:1:-2'):
        with pytest.raises(CurrentsError):
            parse_currents(bad, t)
    with pytest.raises(CurrentsError):
        t.with_currents(parse_currents('shear:1', Terrain(np.zeros((5, 5)))))


def test_netcdf_plain_grid_and_errors(tmp_path):
    xr = pytest.importorskip('xarray')
    t = Terrain(np.zeros((20, 30)))
    u = np.linspace(0, 1, 600).reshape(20, 30)
    ds = xr.Dataset({'uo': (('time', 'y', 'x'), u[None]), 'vo': (('time', 'y', 'x'), -u[None])})
    p = tmp_path / 'c.nc'
    ds.to_netcdf(p)
    f = parse_currents(str(p), t)
    np.testing.assert_allclose(f.u, u, atol=1e-6)
    np.testing.assert_allclose(f.v, -u, atol=1e-6)
    with pytest.raises(CurrentsError, match='own'):
        parse_currents(str(p), Terrain(np.zeros((10, 30))))
    xr.Dataset({'temp': (('y', 'x'), u)}).to_netcdf(tmp_path / 'n.nc')
    with pytest.raises(CurrentsError, match='uo/vo'):
        parse_currents(str(tmp_path / 'n.nc'), t)
    (tmp_path / 'junk.nc').write_bytes(b'not netcdf')
    with pytest.raises(CurrentsError, match='not a readable'):
        parse_currents(str(tmp_path / 'junk.nc'), t)


def test_netcdf_lat_lon_on_georeferenced_terrain(tmp_path):
    xr = pytest.importorskip('xarray')
    from auv_planner_ros.core.georef import local_crs
    res = 500.0
    crs = local_crs(-30.0, 40.0)
    h, w = 40, 50
    t = Terrain(np.zeros((h, w)), resolution=res, crs=crs,
                geotransform=(res, 0.0, -res * (w - 1) / 2, 0.0, res, -res * (h - 1) / 2))
    lat = np.linspace(39.7, 40.3, 31)
    lon = np.linspace(-30.5, -29.5, 41)
    east = np.full((1, 1, 31, 41), 0.3)
    north = np.full((1, 1, 31, 41), -0.2)
    ds = xr.Dataset({'uo': (('time', 'depth', 'latitude', 'longitude'), east),
                     'vo': (('time', 'depth', 'latitude', 'longitude'), north)},
                    coords={'latitude': lat, 'longitude': lon, 'depth': [0.5],
                            'time': [0.0]})
    p = tmp_path / 'cmems.nc'
    ds.to_netcdf(p)
    f = parse_currents(str(p), t)
    # Near the projection centre grid x is east and y is north; the speed is kept everywhere.
    np.testing.assert_allclose([f.u[h // 2, w // 2], f.v[h // 2, w // 2]], [0.3, -0.2],
                               atol=2e-3)
    np.testing.assert_allclose(np.hypot(f.u, f.v), math.hypot(0.3, 0.2), rtol=1e-3)
    small = ds.sel(latitude=slice(39.95, 40.05))
    small.to_netcdf(tmp_path / 'small.nc')
    with pytest.raises(CurrentsError, match='cover'):
        parse_currents(str(tmp_path / 'small.nc'), t)


def test_metrics_contract_unchanged_without_currents():
    t = Terrain(np.zeros((10, 10)))
    m = evaluate_path(t, np.array([[0.0, 0.0], [5.0, 0.0]]), (5.0, 0.0))
    assert type(m) is PathMetrics and 'travel_time_s' not in m.to_dict()


def test_cli_plan_with_currents_json(tmp_path, capsys):
    grid = tmp_path / 'open.npy'
    np.save(grid, np.zeros((40, 60)))
    argv = ['plan', '--planner', 'astar', '--terrain', str(grid), '--start', '3', '20',
            '--goal', '56', '20', '--currents', 'uniform:0.5:0', '--param', 'cost=time',
            '--param', 'vehicle_speed=1.0', '--json']
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    m = doc['metrics']
    assert m['length'] == pytest.approx(53.0)
    assert m['travel_time_s'] == pytest.approx(53.0 / 1.5, rel=1e-6)
    assert m['energy'] == pytest.approx(m['travel_time_s'])
    assert main(argv[:-7] + ['--currents', 'vortex:fast']) != 0
    assert 'arguments must be numbers' in capsys.readouterr().err
