"""GA, PSO, BCO and ACO, and the shared encoding they search (core.planners.encoded)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_planner_ros.core.errors import ParameterError
from auv_planner_ros.core.geometry import first_blocked_segment
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.encoded import (
    bspline_basis, initial_population, PathEncoding, PathEvaluator)
from auv_planner_ros.core.smoothing import densify, round_corners, tighten_polyline
from auv_planner_ros.core.terrain import Terrain

METAHEURISTICS = ('ga', 'pso', 'bco', 'aco')
# Small budgets keep every run well under a second; no time budget, so runs are seed-exact.
FAST = {
    'ga': dict(population=16, max_iterations=40, time_budget_s=0.0),
    'pso': dict(population=16, max_iterations=40, time_budget_s=0.0),
    'bco': dict(population=16, max_iterations=40, time_budget_s=0.0),
    'aco': dict(ants=3, iterations=20, time_budget_s=0.0),
}


def disc_terrain(size: int = 100, radius: float = 18.0) -> Terrain:
    """One round obstacle in the middle of an open square."""
    yy, xx = np.mgrid[:size, :size]
    c = (size - 1) / 2.0
    return Terrain.from_occupancy((xx - c) ** 2 + (yy - c) ** 2 <= radius ** 2)


def cluttered_terrain(size: int = 120, seed: int = 3) -> Terrain:
    """Scattered square blocks, with a clear margin around the start and goal corners."""
    rng = np.random.default_rng(seed)
    blocked = np.zeros((size, size), dtype=bool)
    for _ in range(14):
        r, c = rng.integers(15, size - 20, size=2)
        s = rng.integers(6, 14)
        blocked[r:r + s, c:c + s] = True
    blocked[:15, :15] = False
    blocked[-15:, -15:] = False
    return Terrain.from_occupancy(blocked)


# ------------------------------------------------------------------ encoding and decoding
def test_collinear_control_points_decode_to_the_straight_segment():
    start, goal = np.array([5.0, 7.0]), np.array([80.0, 52.0])
    for k in (1, 2, 5, 12):
        enc = PathEncoding(start, goal, k, (100, 100), degree=3)
        curve = enc.decode(enc.straight_line(0.0), 300)[0]
        assert np.array_equal(curve[0], start) and np.array_equal(curve[-1], goal)
        d = goal - start
        off = np.abs(d[0] * (curve[:, 1] - start[1]) - d[1] * (curve[:, 0] - start[0]))
        assert off.max() / np.hypot(*d) < 1e-9
        along = (curve - start) @ d
        assert np.all(np.diff(along) > 0)          # in order, no backtracking
        path = enc.decode_path(enc.straight_line(0.0)[0], 1.0)
        assert evaluate_path(disc_terrain(), path, goal).length == pytest.approx(np.hypot(*d))


def test_basis_partition_of_unity_and_compiled_curve_matches_scipy():
    b = bspline_basis(9, 200)
    assert np.allclose(b.sum(axis=1), 1.0)
    t = disc_terrain()
    enc = PathEncoding(np.array([5.0, 5.0]), np.array([94.0, 90.0]), 6, t.shape)
    ev = PathEvaluator(t, enc, decoder='spline')
    g = initial_population(enc, 8, np.random.default_rng(1))
    polys = ev.polylines(g)
    dense = enc.decode(g, len(polys[0]))
    assert np.abs(np.stack(polys) - dense).max() < 1e-9


def test_genome_frame_round_trip_and_clip_keeps_points_on_the_grid():
    enc = PathEncoding(np.array([10.0, 90.0]), np.array([90.0, 10.0]), 4, (100, 100))
    g = np.random.default_rng(0).uniform(-500, 500, (5, enc.dim))
    pts = enc.to_points(g)
    assert np.allclose(enc.from_points(pts), g)
    clipped = enc.to_points(enc.clip(g))
    assert clipped.min() > -1e-9 and clipped.max() < 99.0 + 1e-9


# ------------------------------------------------------------------ batch scoring
@pytest.mark.parametrize('decoder', ['spline', 'waypoints'])
def test_batch_scores_equal_per_path_metrics(decoder):
    t = cluttered_terrain()
    start, goal = np.array([5.0, 5.0]), np.array([114.0, 112.0])
    enc = PathEncoding(start, goal, 6, t.shape, degree=3)
    ev = PathEvaluator(t, enc, decoder=decoder, margin=3.0)
    g = initial_population(enc, 12, np.random.default_rng(2))
    score = ev.score(g)
    for i, poly in enumerate(ev.polylines(g)):
        m = evaluate_path(t, poly, goal)
        assert score.length[i] == pytest.approx(m.length, rel=1e-12)
        assert score.collision_rate[i] == pytest.approx(m.collision_rate, abs=1e-12)
        # The scored turning is of the control polygon (spline) or of the polyline's vertices;
        # the metric's 1-cell resampling is inscribed in either, so it turns no more.
        assert m.turning <= score.turning[i] + 1e-6
    assert ev.evaluations == len(g)
    if decoder == 'spline':
        assert score.unsafe.max() > 0                 # the test does exercise collisions


def test_any_collision_scores_worse_than_any_detour():
    t = Terrain.from_occupancy(np.pad(np.ones((1, 1), bool), ((50, 49), (50, 49))))
    start, goal = np.array([5.0, 50.0]), np.array([95.0, 50.0])
    enc = PathEncoding(start, goal, 5, t.shape)
    ev = PathEvaluator(t, enc, decoder='spline', margin=3.0)
    straight = enc.straight_line(0.0)
    zigzag = enc.clip(enc.straight_line(np.array([[40.0, -45.0, 45.0, -45.0, 40.0]])))
    s, z = ev.score(straight), ev.score(zigzag)
    assert s.unsafe[0] > 0 and z.unsafe[0] == 0
    assert s.fitness[0] > z.fitness[0]
    assert z.length[0] > 1.5 * s.length[0]
    # The bound behind it: the worst collision-free score stays below one unsafe sample.
    # (deficit: at most the margin per 0.5-cell sample, integrated: margin * (L + 1)).
    worst_free = np.array([[enc.max_length, 0.0, 1.0, ev.margin * (enc.max_length + 1),
                            math.pi * enc.k]])
    one_hit = np.array([[0.0, 1.0, 1.0, 0.0, 0.0]])
    assert ev.fitness_of(worst_free)[0] < ev.fitness_of(one_hit)[0]


def test_round_corners_keeps_a_free_path_free_and_smooth():
    t = disc_terrain()
    poly = np.array([[5.0, 50.0], [50.0, 20.0], [95.0, 50.0]])
    assert first_blocked_segment(t.unsafe_u8, poly) < 0
    out = round_corners(t.unsafe_u8, poly, fillet=12.0)
    assert first_blocked_segment(t.unsafe_u8, out) < 0
    assert np.array_equal(out[0], poly[0]) and np.array_equal(out[-1], poly[-1])
    assert evaluate_path(t, out, poly[-1]).max_turn < evaluate_path(t, poly, poly[-1]).max_turn


def test_densify_keeps_vertices_and_bounds_segments():
    poly = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 7.5], [3.0, 3.0]])
    out = densify(poly, 1.0)
    assert all(any(np.allclose(v, q) for q in out) for v in poly)
    assert np.hypot(*np.diff(out, axis=0).T).max() <= 1.0 + 1e-12
    assert evaluate_path(disc_terrain(), out, poly[-1]).length == pytest.approx(
        evaluate_path(disc_terrain(), poly, poly[-1]).length)


def test_tighten_polyline_shortens_and_stays_free():
    t = disc_terrain()
    zig = np.array([[5.0, 50.0], [20.0, 80.0], [40.0, 95.0], [60.0, 90.0], [75.0, 60.0],
                    [94.0, 49.0]])
    assert first_blocked_segment(t.unsafe_u8, zig) < 0
    out = tighten_polyline(t.unsafe_u8, zig)
    assert first_blocked_segment(t.unsafe_u8, out) < 0
    assert np.array_equal(out[0], zig[0]) and np.array_equal(out[-1], zig[-1])
    before = evaluate_path(t, zig, zig[-1]).length
    after = evaluate_path(t, out, zig[-1]).length
    assert after < before - 5.0
    # Around the 18-cell disc from (5, 50) to (94, 49) the taut path is about 103 cells.
    assert after < 1.1 * 103.0


# ------------------------------------------------------------------ the planners
@pytest.mark.parametrize('name', METAHEURISTICS)
def test_finds_a_collision_free_path_around_one_obstacle(name):
    t = disc_terrain()
    start, goal = (5.0, 50.0), (94.0, 49.0)
    r = make_planner(name, **FAST[name]).plan(t, start, goal, seed=0)
    m = evaluate_path(t, r.path, goal, start=start)
    assert r.success and m.success
    assert m.collision_rate == 0.0
    assert first_blocked_segment(t.unsafe_u8, r.path) < 0
    # Around an 18-cell disc the shortest path is about 1.1 x the straight line.
    assert m.length < 1.25 * m.euclid
    assert m.smoothness < 0.5      # the paper's GA/PSO/BCO/ACO scored 15-93
    for key in ('generations', 'evaluations', 'history'):
        assert key in r.info


@pytest.mark.parametrize('name', METAHEURISTICS)
def test_deterministic_for_a_seed(name):
    t = cluttered_terrain()
    a = make_planner(name, **FAST[name]).plan(t, (5, 5), (114, 112), seed=7)
    b = make_planner(name, **FAST[name]).plan(t, (5, 5), (114, 112), seed=7)
    assert np.array_equal(a.path, b.path)
    assert a.info['history'] == b.info['history']


@pytest.mark.parametrize('name', METAHEURISTICS)
def test_improves_its_best_fitness_on_a_small_map(name):
    t = cluttered_terrain()
    r = make_planner(name, **FAST[name]).plan(t, (5, 5), (114, 112), seed=0)
    h = np.asarray(r.info['history'])
    assert r.success
    assert np.all(np.diff(h) <= 1e-9 * np.abs(h[:-1]))   # best-so-far never worsens
    assert h[-1] < h[0]
    assert evaluate_path(t, r.path, (114, 112)).collision_rate == 0.0


@pytest.mark.parametrize('name', ['ga', 'pso', 'bco'])
def test_a_path_that_still_collides_is_a_failure_unless_asked_for(name):
    """A wall cuts the goal off: every search's best collides, so after its restarts the
    planner fails and says why; ``return_colliding`` hands back that path (the paper's way)."""
    z = np.zeros((60, 60))
    z[:, 30:33] = 1.0
    t = Terrain(z, tau=0.5)
    start, goal = (5.0, 30.0), (55.0, 30.0)
    fast = dict(FAST[name], max_iterations=6, unblock_rounds=2, polish_rounds=2)
    r = make_planner(name, restarts=1, **fast).plan(t, start, goal, seed=0)
    assert not r.success and 'collision-free' in r.reason
    assert r.info['attempts'] == 2 and not r.info['collision_free']
    np.testing.assert_array_equal(r.path, [start])
    r = make_planner(name, restarts=0, return_colliding=True, **fast).plan(t, start, goal, seed=0)
    assert r.success and r.info['attempts'] == 1 and not r.info['collision_free']
    np.testing.assert_array_equal(r.path[-1], goal)
    assert evaluate_path(t, r.path, goal).collision_rate > 0


def test_aco_refines_its_lattice_through_a_narrow_gap_and_says_when_none_connects():
    """A wall with a 2-cell gap: the 6-cell lattice has no node in it, so ACO rebuilds the
    lattice finer until start and goal connect; without any gap it fails at once, saying why."""
    z = np.zeros((60, 60))
    z[:, 29:32] = 1.0
    z[40:42, 29:32] = 0.0
    t = Terrain(z, tau=0.5)
    start, goal = (5.0, 10.0), (55.0, 10.0)
    r = make_planner('aco', **FAST['aco']).plan(t, start, goal, seed=0)
    m = evaluate_path(t, r.path, goal, start=start)
    assert r.success and m.success and m.collision_rate == 0.0
    assert r.info['lattice_step'] < 6
    assert m.length < 1.2 * (np.hypot(25, 30.5) + np.hypot(25, 30.5))  # through the gap
    r = make_planner('aco', min_lattice_step=6, **FAST['aco']).plan(t, start, goal, seed=0)
    assert not r.success and 'not connected on the lattice (spacing 6 cells)' in r.reason
    walled = np.zeros((60, 60))
    walled[:, 29:32] = 1.0
    r = make_planner('aco', **FAST['aco']).plan(Terrain(walled, tau=0.5), start, goal, seed=0)
    assert not r.success
    assert r.reason == 'start and goal are not connected on the lattice (spacing 6, 4, 2 cells)'


@pytest.mark.parametrize('name', ['ga', 'pso', 'bco'])
def test_spline_decoder_still_plans(name):
    t = disc_terrain()
    r = make_planner(name, decoder='spline', **FAST[name]).plan(t, (5, 50), (94, 49), seed=0)
    m = evaluate_path(t, r.path, (94, 49))
    assert r.success and m.collision_rate == 0.0 and m.smoothness < 0.5


def test_parameters_are_validated():
    with pytest.raises(ParameterError):
        make_planner('ga', min_control_points=10, max_control_points=4)
    with pytest.raises(ParameterError):
        make_planner('pso', decoder='bezier')
    with pytest.raises(ParameterError):
        make_planner('aco', rho=1.5)


def test_decoder_options_are_flat_parameters_held_by_their_decoder():
    planner = make_planner('ga', decoder='spline', repair_gain=2.5, snap_clearance=1.0)
    cfg = planner.config
    assert cfg.spline.repair_gain == 2.5 and cfg.waypoints.snap_clearance == 1.0
    assert cfg.decoder_options is cfg.spline
    names = [s.name for s in planner.param_specs()]
    assert {'repair_gain', 'snap_clearance', 'unblock_ring', 'local_shrink'} <= set(names)
    assert 'spline' not in names and 'waypoints' not in names
    with pytest.raises(ParameterError, match='above its maximum'):
        make_planner('pso', max_depth=11)
