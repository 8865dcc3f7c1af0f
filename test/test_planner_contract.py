"""The planner contract, checked on every name the registry holds (core.planners.PLANNERS).

On a small procedural seabed, every planner returns a typed PlanResult whose path starts at the
start and, on success, ends at the goal (within the goal tolerance); a failure says why. Every
planner but the unshielded reactive ones (the paper's ``apf`` and ``st_transformer`` rows and
the ``greedy_heading`` baseline, which may cross unsafe ground by design) returns only
collision-free paths (the supercover line of sight of core.geometry, and no unsafe 0.5-cell
sample). With its time budget off, every planner returns the same path for the same seed.
"""
from __future__ import annotations

import numpy as np
import pytest

from auv_planner_ros.core.geometry import first_blocked_segment
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner, PLANNERS, PlanResult
from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
from auv_planner_ros.core.seabed import generate_seabed

MAY_COLLIDE = {'apf', 'st_transformer', 'greedy_heading'}
# Small seed-exact budgets (no wall-time budget), so the test is quick and deterministic.
OPTIONS = {
    'ga': dict(time_budget_s=0.0, max_iterations=30, population=16),
    'pso': dict(time_budget_s=0.0, max_iterations=30, population=16),
    'bco': dict(time_budget_s=0.0, max_iterations=30, population=16),
    'aco': dict(time_budget_s=0.0, iterations=10, ants=8),
    'rrt_star': dict(max_iterations=800, time_budget_s=3600.0),
}


@pytest.fixture(scope='module')
def seabed():
    return generate_seabed(128, 0)


def test_the_registry_holds_the_thirteen_planners():
    assert len(PLANNERS) == len(set(PLANNERS)) == 15
    assert PLANNERS[13:] == ('optimal_any_angle', 'greedy_heading')


@pytest.mark.parametrize('name', PLANNERS)
@pytest.mark.parametrize('scenario', ['diagonal', 'cross'])
def test_planner_contract(seabed, name, scenario):
    sc = scaled_scenario(SCENARIOS[scenario], seabed.shape)
    planner = make_planner(name, **OPTIONS.get(name, {}))
    r = planner.plan(seabed, sc.start, sc.goal, seed=3)
    assert isinstance(r, PlanResult) and isinstance(r.success, bool)
    assert isinstance(r.info, dict) and isinstance(r.reason, str)
    assert isinstance(r.time_s, float) and r.time_s >= 0.0
    assert r.path.dtype == np.float64 and r.path.ndim == 2 and r.path.shape[1] == 2
    np.testing.assert_allclose(r.path[0], sc.start)
    m = evaluate_path(seabed, r.path, sc.goal, start=sc.start)
    if r.success:
        assert m.success, f'{name} reports success {m.final_distance:.2f} cells from the goal'
        if name not in MAY_COLLIDE:
            assert first_blocked_segment(seabed.unsafe_u8, r.path) < 0
            assert m.collision_rate == 0.0
    else:
        assert r.reason, f'{name} failed without saying why'
    again = make_planner(name, **OPTIONS.get(name, {})).plan(seabed, sc.start, sc.goal, seed=3)
    np.testing.assert_array_equal(again.path, r.path)
    assert again.success == r.success
