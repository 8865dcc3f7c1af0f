"""``optimal_any_angle`` with ``cost='time'`` / ``'energy'``: the fastest path over the
visibility graph of obstacle corners, checked against the analytic optimum around a block in
uniform currents (every sequence of the block's corners, each segment timed in closed form),
against flow Theta*, and with its distance behaviour unchanged.

Tolerances: in a uniform current the corner graph holds the time-optimal path, so it is never
slower than flow Theta* (1e-9); in the vortex and the shear of this map it is within 2 % of
flow Theta* (measured -0.3 % and +1.5 %). In a double gyre the optimum curves in open water,
away from every corner, and this planner is then an upper bound (measured 11.7 % slower than
flow Theta* in the steady gyre here, 2.9 % in the time-varying one): not a tolerance, what
the planner is."""
from __future__ import annotations

from itertools import permutations
import math

import numpy as np
import pytest

from auv_planner_ros.core.currents import double_gyre, ground_speed, path_travel_time, shear, \
    uniform, vortex
from auv_planner_ros.core.geometry import path_is_free, segment_is_free
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.terrain import Terrain

V = 1.0
R0, R1, C0, C1 = 15, 45, 40, 50  # the block: rows R0..R1-1, columns C0..C1-1
_blocked = np.zeros((60, 90), dtype=bool)
_blocked[R0:R1, C0:C1] = True
BLOCK = Terrain.from_occupancy(_blocked)
START, GOAL = np.array([5.0, 33.0]), np.array([85.0, 27.0])


def _plan(name, field, cost='time', **kw):
    return make_planner(name, cost=cost, vehicle_speed=V, **kw).plan(
        BLOCK.with_currents(field), START, GOAL)


def _analytic_optimum(c) -> float:
    """The least time over start -> (up to 3 block corners) -> goal with every segment free,
    each segment's time its length over the uniform-current ground speed."""
    eps = 1e-6
    corners = [(C0 - 0.5 - eps, R0 - 0.5 - eps), (C1 - 0.5 + eps, R0 - 0.5 - eps),
               (C0 - 0.5 - eps, R1 - 0.5 + eps), (C1 - 0.5 + eps, R1 - 0.5 + eps)]
    best = math.inf
    for k in range(4):
        for seq in permutations(corners, k):
            pts = [tuple(START), *seq, tuple(GOAL)]
            total = 0.0
            for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
                if not segment_is_free(BLOCK.unsafe_u8, x0, y0, x1, y1):
                    total = math.inf
                    break
                d = math.hypot(x1 - x0, y1 - y0)
                s = ground_speed((x1 - x0) / d, (y1 - y0) / d, c[0], c[1], V)
                total += d / s if s > 0 else math.inf
            best = min(best, total)
    return best


@pytest.mark.parametrize('speed,direction', [(0.5, 30.0), (0.9, 100.0), (0.7, 200.0)])
def test_uniform_current_gives_the_analytic_optimum_around_a_block(speed, direction):
    field = uniform(BLOCK.shape, speed, direction)
    r = _plan('optimal_any_angle', field)
    assert r.success and path_is_free(BLOCK.unsafe_u8, r.path)
    expect = _analytic_optimum((float(field.u[0, 0]), float(field.v[0, 0])))
    assert r.info['travel_time_s'] == pytest.approx(expect, rel=1e-6)
    assert r.info['cost'] == pytest.approx(r.info['travel_time_s'], rel=1e-12)
    theta = _plan('theta_star', field)
    assert r.info['travel_time_s'] <= theta.info['travel_time_s'] * (1 + 1e-9)


@pytest.mark.parametrize('field', [vortex(BLOCK.shape, 0.7, 12.0), shear(BLOCK.shape, 0.8)],
                         ids=['vortex', 'shear'])
def test_curved_flows_within_two_percent_of_flow_theta_star(field):
    r = _plan('optimal_any_angle', field)
    theta = _plan('theta_star', field)
    assert r.success and theta.success and path_is_free(BLOCK.unsafe_u8, r.path)
    t, _ = path_travel_time(field, r.path, vehicle_speed=V)
    assert t == pytest.approx(r.info['travel_time_s'], rel=1e-12)
    assert t <= theta.info['travel_time_s'] * 1.02, (t, theta.info['travel_time_s'])


def test_energy_time_varying_and_unreachable():
    gyre = double_gyre(BLOCK.shape, 0.5, 100.0)
    e = make_planner('optimal_any_angle', cost='energy', vehicle_speed=1.5).plan(
        BLOCK.with_currents(gyre), START, GOAL)
    assert e.success and e.info['time_varying'] and path_is_free(BLOCK.unsafe_u8, e.path)
    assert e.info['energy'] == pytest.approx(1.5 ** 3 * e.info['travel_time_s'])
    assert e.info['cost'] == pytest.approx(e.info['energy'], rel=1e-9)
    r = _plan('optimal_any_angle', uniform(BLOCK.shape, 1.5, 180.0))
    assert not r.success and 'make good' in r.reason and r.info['refused_segments'] > 0


def test_distance_cost_ignores_the_current():
    plain = make_planner('optimal_any_angle').plan(BLOCK, START, GOAL)
    wet = make_planner('optimal_any_angle', cost='distance').plan(
        BLOCK.with_currents(uniform(BLOCK.shape, 0.9, 0.0)), START, GOAL)
    assert plain.success and np.array_equal(plain.path, wet.path)
    assert 'travel_time_s' not in wet.info and wet.info['cost'] == plain.info['cost']
