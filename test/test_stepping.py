"""The stepping-law base (core.planners.stepping), checked on every reactive planner's stepper.

What a node relies on: a step before ``reset`` is refused with the stepper's name; after a
reset the stepper stands at the start, at rest; handing each step's own position and velocity
back in (closed loop on a perfect pose) walks exactly the path ``plan()`` rolls out; and a
stepper reset for a second episode walks it again (nothing of the first episode is left).
"""
from __future__ import annotations

import numpy as np
import pytest

from auv_planner_ros.core.planners import make_planner, PLANNERS
from auv_planner_ros.core.planners.base import StepStatus
from auv_planner_ros.core.planners.hybrid import HybridConfig, HybridStepper, PaperLaw
from auv_planner_ros.core.planners.hybrid_shield import ShieldedLaw
from auv_planner_ros.core.planners.stepping import candidate_heading
from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
from auv_planner_ros.core.seabed import generate_seabed

REACTIVE = [name for name in PLANNERS if make_planner(name).reactive]


@pytest.fixture(scope='module')
def seabed():
    return generate_seabed(128, 0)


def test_every_reactive_planner_is_covered():
    assert set(REACTIVE) == {'st_transformer', 'hybrid_apf_st', 'apf', 'apf_astar',
                             'theta_star_apf', 'greedy_heading'}


@pytest.mark.parametrize('name', REACTIVE)
def test_a_step_before_reset_is_refused(name):
    stepper = make_planner(name).make_stepper()
    with pytest.raises(RuntimeError, match=rf'{type(stepper).__name__}\.step\(\) called '
                                           r'before reset\(\)'):
        stepper.step()


@pytest.mark.parametrize('name', REACTIVE)
def test_closed_loop_on_its_own_outputs_is_the_rollout_twice(name, seabed):
    planner = make_planner(name)
    s = scaled_scenario(SCENARIOS['medium'], seabed.shape)
    ref = planner.plan(seabed, s.start, s.goal, seed=0)
    stepper = planner.make_stepper()
    for _ in range(2):
        stepper.reset(seabed, s.start, s.goal, seed=0)
        np.testing.assert_array_equal(stepper.position, s.start)
        np.testing.assert_array_equal(stepper.velocity, (0.0, 0.0))
        assert stepper.status is StepStatus.RUNNING
        points = [stepper.position]
        pos, vel = stepper.position, stepper.velocity
        for _ in range(planner.config.max_steps):
            out = stepper.step(pos, vel)
            assert out.status is stepper.status
            np.testing.assert_array_equal(out.position, stepper.position)
            points.append(out.position)
            pos, vel = out.position, out.velocity
            if out.status is not StepStatus.RUNNING:
                break
        path = np.array(points)
        # plan() appends the goal itself when the last step stopped within reach of it.
        assert len(ref.path) - len(path) in (0, 1)
        np.testing.assert_array_equal(path, ref.path[:len(path)])
        # The same counters too (plan() reports the unprepared guide's own length).
        stats = {k: v for k, v in stepper.stats().items() if k != 'guide_length'}
        assert stats == {k: ref.info[k] for k in stats}


@pytest.mark.parametrize('shield, law', [(True, ShieldedLaw), (False, PaperLaw)])
def test_the_hybrid_runs_one_law_object_per_episode(shield, law, seabed):
    stepper = HybridStepper(HybridConfig(shield=shield, w2=0.0))
    s = scaled_scenario(SCENARIOS['cross'], seabed.shape)
    stepper.reset(seabed, s.start, s.goal)
    first = stepper.law
    assert type(first) is law
    stepper.step()
    stepper.reset(seabed, s.start, s.goal)
    assert stepper.law is not first and stepper.stats()['hybrid_steps'] == 0


def test_the_heading_search_order():
    """Straight on first, then +-1, +-2, ... increments, the positive turn first."""
    step = np.radians(10.0)
    angles = [np.degrees(np.arctan2(*candidate_heading(1.0, 0.0, j, step)[::-1]))
              for j in range(5)]
    np.testing.assert_allclose(angles, [0.0, 10.0, -10.0, 20.0, -20.0], atol=1e-12)
