"""The kinematic vehicle model and the pure-pursuit follower, without ROS."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_planner_ros.core.errors import ParameterError
from auv_planner_ros.core.follower import PurePursuit, SteppedReference
from auv_planner_ros.core.geometry import segment_is_free
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners.base import StepOutcome, StepStatus
from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.core.vehicle import UnicycleModel, wrap_angle


def drive(model: UnicycleModel, follower: PurePursuit, terrain: Terrain | None = None,
          dt: float = 0.05, steps: int = 4000) -> tuple[np.ndarray, bool]:
    track = [model.state.position]
    line_free = None
    if terrain is not None:
        blocked = terrain.unsafe_u8

        def free(a, b):
            return segment_is_free(blocked, a[0], a[1], b[0], b[1])
        line_free = free
    for _ in range(steps):
        s = model.state
        cmd = follower.command((s.x, s.y), s.yaw, line_free=line_free)
        if cmd.done:
            return np.asarray(track), True
        model.step(cmd.surge, cmd.yaw_rate, dt)
        track.append(model.state.position)
    return np.asarray(track), False


def test_straight_command_gives_straight_track_at_the_speed_limit():
    m = UnicycleModel(max_surge=2.0, max_surge_accel=100.0)
    m.reset(0.0, 0.0, 0.0)
    for _ in range(100):
        m.step(5.0, 0.0, 0.01)       # asks for more than the limit
    assert m.state.surge == pytest.approx(2.0)
    assert m.state.y == pytest.approx(0.0, abs=1e-12)
    assert m.state.x == pytest.approx(2.0, rel=0.02)


def test_constant_turn_closes_a_circle_of_radius_u_over_r():
    m = UnicycleModel(max_surge=1.0, max_yaw_rate=0.5, max_surge_accel=1e3, max_yaw_accel=1e3)
    m.reset(0.0, 0.0, 0.0)
    m.step(1.0, 0.5, 1e-3)  # reach the rates (negligible distance)
    pts = []
    period = 2 * math.pi / 0.5
    for _ in range(100):
        m.step(1.0, 0.5, period / 100)
        pts.append(m.state.position)
    pts = np.asarray(pts)
    centre = np.array([0.0, 2.0])  # left turn of radius u / r = 2
    assert np.allclose(np.hypot(*(pts - centre).T), 2.0, atol=1e-2)
    assert np.hypot(*(pts[-1] - [0.0, 0.0])) < 0.02


def test_acceleration_limits_ramp_the_rates():
    m = UnicycleModel(max_surge=1.0, max_surge_accel=0.5, max_yaw_accel=1.0)
    m.reset(0.0, 0.0)
    m.step(1.0, 1.0, 0.5)
    assert m.state.surge == pytest.approx(0.25)
    assert m.state.yaw_rate == pytest.approx(0.5)


def test_bad_vehicle_parameters_and_commands_are_refused():
    with pytest.raises(ParameterError):
        UnicycleModel(max_surge=-1.0)
    m = UnicycleModel()
    with pytest.raises(ValueError):
        m.step(float('nan'), 0.0, 0.1)


def test_wrap_angle():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)


def test_follower_tracks_an_l_shaped_path_closely_and_stops_at_its_end():
    path = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 15.0]])
    f = PurePursuit(look_ahead=1.5, max_surge=1.0, max_yaw_rate=1.5, goal_tolerance=0.3)
    f.set_path(path)
    m = UnicycleModel(max_surge=1.0, max_yaw_rate=1.5, max_surge_accel=2.0, max_yaw_accel=6.0)
    m.reset(0.0, 0.0, 0.0)
    track, done = drive(m, f)
    assert done
    assert np.hypot(*(track[-1] - path[-1])) < 0.3
    # cross-track error: distance of every track point to the polyline
    err = np.minimum(np.abs(track[:, 1]) + np.where(track[:, 0] > 20.5, 1e9, 0),
                     np.abs(track[:, 0] - 20.0) + np.where(track[:, 1] < -0.5, 1e9, 0))
    assert err.max() < 0.8


def test_follower_turns_in_place_when_facing_away():
    f = PurePursuit(look_ahead=1.0, max_yaw_rate=0.8)
    f.set_path([[0.0, 0.0], [10.0, 0.0]])
    cmd = f.command((0.0, 0.0), math.pi)
    assert cmd.surge == 0.0
    assert abs(cmd.yaw_rate) == pytest.approx(0.8)


def test_follower_keeps_the_track_collision_free_around_an_obstacle():
    z = np.zeros((30, 40))
    z[0:18, 14:18] = 1.0        # a wall from the top; the path hugs its end
    terrain = Terrain(z, tau=0.5)
    path = np.array([[3.0, 5.0], [12.0, 19.0], [20.0, 19.0], [35.0, 5.0]])
    assert all(segment_is_free(terrain.unsafe_u8, *path[i], *path[i + 1]) for i in range(3))
    f = PurePursuit(look_ahead=3.0, max_surge=1.0, max_yaw_rate=1.0, goal_tolerance=0.4)
    f.set_path(path)
    m = UnicycleModel(max_surge=1.0, max_yaw_rate=1.0)
    m.reset(3.0, 5.0, math.atan2(14.0, 9.0))
    track, done = drive(m, f, terrain)
    assert done
    assert evaluate_path(terrain, track, path[-1], goal_tolerance=0.5).collision_rate == 0.0


def test_follower_follows_a_growing_reference():
    f = PurePursuit(look_ahead=1.0, goal_tolerance=0.2)
    f.set_path([[0.0, 0.0], [1.0, 0.0]])
    f.extend([[2.0, 0.0], [3.0, 0.0]])
    assert f.length == pytest.approx(3.0)
    assert np.allclose(f.point_at(2.5), [2.5, 0.0])
    cmd = f.command((0.5, 0.0), 0.0)
    assert cmd.surge > 0 and cmd.yaw_rate == pytest.approx(0.0)
    assert cmd.progress == pytest.approx(0.5)


class LineStepper:
    """A toy reactive law: unit steps straight towards the goal."""

    step_size = 1.0

    def reset(self, terrain, start, goal, *, seed=0):
        self._p = np.asarray(start, float)
        self._g = np.asarray(goal, float)
        self._status = StepStatus.RUNNING

    def step(self, position=None, velocity=None):
        if position is not None:
            self._p = np.asarray(position, float)
        d = self._g - self._p
        n = np.hypot(*d)
        if n <= 1.0:
            self._p = self._g.copy()
            self._status = StepStatus.REACHED
        else:
            self._p = self._p + d / n
        return StepOutcome(self._p.copy(), d / max(n, 1e-9), self._status)

    @property
    def status(self):
        return self._status


def test_stepped_reference_grows_to_the_goal_within_its_budgets():
    ref = SteppedReference(LineStepper(), max_steps=100)
    ref.reset(Terrain(np.zeros((5, 5))), (0.0, 0.0), (10.0, 0.0))
    new = ref.advance(progress=0.0, trail_length=0.0, lead=3.0, max_steps=50, time_budget=1.0)
    assert len(new) == 3 and not ref.done
    new = ref.advance(progress=0.0, trail_length=3.0, lead=math.inf, max_steps=50,
                      time_budget=1.0)
    assert ref.status is StepStatus.REACHED and ref.done
    assert np.allclose(ref.points[-1], [10.0, 0.0])
    pts = ref.reanchor((4.0, 2.0))
    assert np.allclose(pts[0], [4.0, 2.0]) and ref.reanchors == 1


def test_predict_matches_step_and_leaves_the_state_alone():
    m = UnicycleModel(max_surge=1.0, max_yaw_rate=0.5)
    m.reset(1.0, 2.0, 0.3)
    pts = m.predict(1.0, 0.4, 0.5)
    assert np.allclose(pts[0], [1.0, 2.0]) and m.state.x == 1.0
    m.step(1.0, 0.4, 0.5)
    assert np.allclose(pts[-1], m.state.position)
