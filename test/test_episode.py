"""The episode controller without ROS: goals, map changes, odometry faults and stops, driven
tick by tick the way the node's timer drives it."""
from __future__ import annotations

import time

import numpy as np
import pytest

from auv_planner_ros.core.episode import EpisodeController, plan_affected, safe_components
from auv_planner_ros.core.episode_types import GoalRequest, State
from auv_planner_ros.core.errors import OdometryError
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.node_config import DriveOptions, node_param_specs
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.base import StepStatus
from auv_planner_ros.core.pose_source import validate_odometry
from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.core.vehicle import VehicleConfig
from auv_planner_ros.core.warmup import warm_up

RATE = 20.0


def ridge(resolution: float = 1.0, origin=(0.0, 0.0)) -> Terrain:
    z = np.full((40, 40), 0.2)
    z[18:22, 0:26] = 0.95
    return Terrain(z, tau=0.6, resolution=resolution, origin=origin)


def walled() -> Terrain:
    z = np.full((40, 40), 0.2)
    z[20:40, 18:21] = 0.95
    z[18:21, 18:40] = 0.95           # (30, 30) is walled in
    return Terrain(z, tau=0.6)


def options(**kw) -> DriveOptions:
    values = {s.name: s.default for s in node_param_specs()}
    values.update({'start': [3.0, 3.0], 'rate_hz': RATE, 'time_scale': 8.0, 'max_surge': 2.0,
                   **kw})
    return DriveOptions.from_values(values)


class Rig:
    """A controller plus the commands it sent."""

    def __init__(self, planner: str = 'astar', **kw) -> None:
        self.warnings: list[str] = []
        self.ctrl = EpisodeController(options(**kw), VehicleConfig(max_surge=2.0),
                                      warn=self.warnings.append, info=lambda m: None)
        self.ctrl.warm_up = False
        p = make_planner(planner)
        warm_up(p)   # compile here (a cold numba cache takes seconds), not inside a timed wait
        self.ctrl.set_planner(p)
        self.cmds: list[tuple[float, float]] = []

    def tick(self, goal: GoalRequest | None = None) -> None:
        out = self.ctrl.tick(time.monotonic(), goal)
        if out.command is not None:
            self.cmds.append(out.command)

    def run_until(self, pred, timeout: float = 60.0) -> bool:
        # wall-clock bound: a cold numba cache compiles kernels on the worker for seconds
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            self.tick()
            time.sleep(0.0005)
        return pred()

    def goal(self, x: float, y: float) -> None:
        self.tick(GoalRequest('map', x, y))

    def close(self) -> None:
        self.ctrl.shutdown()


@pytest.fixture
def rig():
    r = Rig()
    r.ctrl.set_terrain(ridge(), 'map')
    yield r
    r.close()


def running(r: Rig) -> bool:
    return r.ctrl.state is State.RUNNING


def test_goal_is_reached_with_one_zero_twist_at_the_end(rig):
    rig.goal(35.0, 35.0)
    assert rig.ctrl.state in (State.PLANNING, State.RUNNING)   # the worker may be done already
    assert rig.run_until(lambda: rig.ctrl.state is State.REACHED), rig.ctrl.errors.last
    assert rig.cmds[-1] == (0.0, 0.0) and rig.cmds[-2] != (0.0, 0.0)
    n = len(rig.cmds)
    for _ in range(10):
        rig.tick()
    assert len(rig.cmds) == n        # silence after the stop
    track = rig.ctrl.track.points
    assert np.hypot(*(track[-1] - (35, 35))) <= 2.0


def test_an_episode_knows_when_it_was_adopted_the_tick_that_publishes_its_plan(rig):
    t_goal = time.monotonic()
    rig.goal(35.0, 35.0)
    plans = []
    end = time.monotonic() + 60.0
    while not plans and time.monotonic() < end:
        out = rig.ctrl.tick(time.monotonic(), None)
        if out.plan:
            plans.append(time.monotonic())
    assert plans, rig.ctrl.errors.last
    ep = rig.ctrl.active
    assert t_goal <= ep.adopted_at <= plans[0]
    first = ep.adopted_at
    rig.goal(5.0, 35.0)   # a new goal: a new episode, adopted later
    assert rig.run_until(lambda: rig.ctrl.active.generation > ep.generation)
    assert rig.ctrl.active.adopted_at > first


@pytest.mark.parametrize('goal, words', [((5.0, 20.0), 'unsafe terrain'),
                                         ((80.0, 5.0), 'outside the map')])
def test_a_refused_goal_leaves_the_running_episode_running(rig, goal, words):
    rig.goal(35.0, 35.0)
    assert rig.run_until(lambda: running(rig))
    gen = rig.ctrl.active.generation
    rig.goal(*goal)
    assert words in rig.ctrl.errors.last and rig.ctrl.goals_rejected == 1
    assert running(rig) and rig.ctrl.active.generation == gen
    assert rig.run_until(lambda: rig.ctrl.state is State.REACHED)


def test_an_unreachable_goal_leaves_the_running_episode_running():
    r = Rig()
    try:
        r.ctrl.set_terrain(walled(), 'map')
        r.goal(35.0, 5.0)
        assert r.run_until(lambda: running(r))
        r.goal(30.0, 30.0)               # refused by the worker, after a few ticks
        assert r.run_until(lambda: r.ctrl.goals_rejected == 1)
        assert 'unreachable' in r.ctrl.errors.last
        assert running(r) and r.cmds[-1] != (0.0, 0.0)
        assert r.run_until(lambda: r.ctrl.state is State.REACHED)
        assert np.hypot(*(r.ctrl.track.points[-1] - (35, 5))) <= 2.0
    finally:
        r.close()


def test_a_goal_before_any_map_is_refused():
    r = Rig()
    try:
        r.goal(10.0, 10.0)
        assert r.ctrl.state is State.WAITING_FOR_MAP
        assert 'no map' in r.ctrl.errors.last and r.ctrl.goals_rejected == 1
        r.ctrl.set_terrain(ridge(), 'map')
        for _ in range(20):
            r.tick()
        assert r.ctrl.state is State.WAITING_FOR_GOAL   # nothing was queued
    finally:
        r.close()


@pytest.mark.parametrize('resolution, origin', [(0.5, (0.0, 0.0)), (1.0, (-20.0, -20.0))])
def test_the_goal_keeps_its_world_position_on_a_new_map(rig, resolution, origin):
    rig.goal(15.0, 10.0)
    assert rig.run_until(lambda: running(rig))
    rig.ctrl.set_terrain(ridge(resolution, origin), 'map')
    pend = rig.ctrl.pending
    assert pend is not None and tuple(pend.goal_world) == (15.0, 10.0), rig.ctrl.errors.last
    assert np.allclose(ridge(resolution, origin).to_world(pend.goal), (15.0, 10.0))
    assert rig.run_until(lambda: rig.ctrl.state is State.REACHED), rig.ctrl.errors.last
    here = rig.ctrl.pose_source.model.state
    assert np.hypot(here.x - 15.0, here.y - 10.0) <= 2.0


def test_a_goal_off_the_new_map_ends_the_episode_with_the_reason(rig):
    rig.goal(35.0, 35.0)
    assert rig.run_until(lambda: running(rig))
    out = rig.ctrl.set_terrain(ridge(0.5), 'map')    # 20 m x 20 m: the goal is off it
    assert rig.ctrl.state is State.WAITING_FOR_GOAL and rig.ctrl.active is None
    assert 'outside the map' in rig.ctrl.errors.last
    assert out.command == (0.0, 0.0)


def test_rejected_odometry_stops_the_vehicle_and_the_next_goal_succeeds(rig):
    src = rig.ctrl.pose_source
    rig.goal(35.0, 35.0)
    assert rig.run_until(lambda: running(rig) and len(rig.cmds) > 10)
    with pytest.raises(OdometryError) as e:
        validate_odometry((float('nan'), 1.0), (0, 0, 0, 1), (0.0, 0.0))
    src.reject(time.monotonic(), str(e.value))
    before = src.model.state
    rig.tick()
    assert rig.ctrl.state is State.STUCK and rig.cmds[-1] == (0.0, 0.0)
    assert 'odometry rejected' in rig.ctrl.errors.last
    assert np.isfinite(before.x) and np.isfinite(src.model.state.x)
    time.sleep(0.6)                      # the rejection ages out (odom_timeout 0.5 s)
    rig.goal(35.0, 35.0)
    assert rig.run_until(lambda: rig.ctrl.state is State.REACHED), rig.ctrl.errors.last
    assert rig.ctrl.errors.last == ''    # recovered: no stale error


def test_error_sends_one_zero_twist(rig):
    rig.goal(35.0, 35.0)
    assert rig.run_until(lambda: running(rig) and rig.cmds[-1] != (0.0, 0.0))
    out = rig.ctrl.fail('planner broke', State.ERROR)
    assert out.command == (0.0, 0.0)
    assert rig.ctrl.fail('again', State.ERROR).command is None   # once


@pytest.mark.parametrize('scale', [1.0, 10.0, 100.0])
def test_every_time_scale_of_the_range_reaches_the_goal(scale):
    r = Rig(time_scale=scale)
    try:
        r.ctrl.set_terrain(ridge(), 'map')
        r.goal(35.0, 35.0)
        assert r.run_until(lambda: r.ctrl.state is State.REACHED), (scale, r.ctrl.errors.last)
        assert r.ctrl.unsafe_track_points == 0
    finally:
        r.close()


def test_the_model_track_does_not_depend_on_tick_timing():
    """Same seed, same options: the same executed track, however late the ticks come."""
    tracks = []
    for pause in (0.0, 0.003):
        r = Rig('hybrid_apf_st', time_scale=8.0)
        try:
            r.ctrl.set_terrain(ridge(), 'map')
            r.goal(35.0, 35.0)
            end = time.monotonic() + 60.0
            while r.ctrl.state is not State.REACHED and time.monotonic() < end:
                r.tick()
                time.sleep(pause)
            assert r.ctrl.state is State.REACHED, r.ctrl.errors.last
            tracks.append(r.ctrl.track.points.copy())
        finally:
            r.close()
    assert tracks[0].shape == tracks[1].shape and np.array_equal(tracks[0], tracks[1])


def paced_until(r: Rig, pred, timeout: float = 60.0) -> bool:
    """Ticks at the loop's own period, as the node's timer does: a re-plan then lands while
    the vehicle has moved what it would at rate."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not pred():
        r.tick()
        time.sleep(1.0 / RATE)
    return pred()


def zero_commands(cmds: list[tuple[float, float]]) -> int:
    return sum(1 for u, w in cmds if u == 0.0 and w == 0.0)


def with_block(terrain: Terrain, centre: np.ndarray, half: int) -> Terrain:
    z = terrain.elevation.copy()
    c, r = (int(round(v)) for v in centre)
    z[max(0, r - half):r + half + 1, max(0, c - half):c + half + 1] = 0.95
    return Terrain(z, tau=terrain.tau)


@pytest.fixture
def driving():
    """The hybrid running from (3, 3) to (35, 35) on the ridge, a few ticks under way."""
    r = Rig('hybrid_apf_st')
    r.ctrl.set_terrain(ridge(), 'map')
    r.goal(35.0, 35.0)
    assert r.run_until(lambda: running(r)), r.ctrl.errors.last
    for _ in range(3):
        r.tick()
    yield r
    r.close()


def test_a_changed_map_away_from_the_plan_keeps_the_plan(driving):
    r = driving
    plan = r.ctrl.planned_points()
    # the safe cell farthest from the whole plan gets a small block
    yy, xx = np.mgrid[0:40, 0:40]
    far = np.min(np.hypot(xx[..., None] - plan[:, 0], yy[..., None] - plan[:, 1]), axis=-1)
    far[ridge().unsafe] = 0
    row, col = np.unravel_index(int(np.argmax(far)), far.shape)
    assert far[row, col] > 6
    r.ctrl.set_terrain(with_block(ridge(), np.array((col, row)), 1), 'map')
    assert r.ctrl.maps_kept == 1 and r.ctrl.pending is None and running(r)
    assert np.array_equal(r.ctrl.planned_points()[r.ctrl.track.n:], plan[r.ctrl.track.n:])
    n = len(r.cmds)
    assert r.run_until(lambda: r.ctrl.state is State.REACHED), r.ctrl.errors.last
    assert zero_commands(r.cmds[n:]) == 1 and r.ctrl.replans == 0


def test_an_obstacle_added_ahead_is_avoided_without_stopping(driving):
    r = driving
    rest = r.ctrl.planned_points()[r.ctrl.track.n:]
    ahead = rest[np.searchsorted(np.cumsum(np.hypot(*np.diff(rest, axis=0).T)), 12.0)]
    blocked = with_block(ridge(), ahead, 1)
    assert blocked.is_safe_point((35.0, 35.0))
    n = len(r.cmds)
    r.ctrl.set_terrain(blocked, 'map')
    assert r.ctrl.pending is not None and running(r)    # re-planning while it drives on
    assert paced_until(r, lambda: r.ctrl.state is State.REACHED), r.ctrl.errors.last
    assert r.ctrl.replans == 1 and r.ctrl.maps_kept == 0
    assert zero_commands(r.cmds[n:]) == 1               # the stop at the goal only
    assert r.ctrl.unsafe_track_points == 0
    assert evaluate_path(blocked, r.ctrl.track.points, np.array((35.0, 35.0)),
                         goal_tolerance=2.0).collision_rate == 0.0


def test_an_identical_map_again_keeps_the_plan(driving):
    r = driving
    plan = r.ctrl.planned_points()
    r.ctrl.set_terrain(ridge(), 'map')   # same values, a new object (the node's digest aside)
    assert r.ctrl.maps_kept == 1 and r.ctrl.pending is None
    assert np.array_equal(r.ctrl.planned_points(), plan)


def test_a_map_of_another_grid_replans_from_the_current_pose(driving):
    r = driving
    r.ctrl.set_terrain(ridge(origin=(1.0, 1.0)), 'map')
    assert r.ctrl.state is State.PLANNING and r.ctrl.pending is not None
    assert r.run_until(lambda: r.ctrl.state is State.REACHED), r.ctrl.errors.last


def test_plan_affected_reads_only_cells_near_the_plan():
    t = ridge()
    path = np.array(((3.0, 3.0), (30.0, 3.0)))
    assert not plan_affected(t, with_block(t, np.array((15.0, 30.0)), 1), path, np.array(
        (30.0, 3.0)))
    assert plan_affected(t, with_block(t, np.array((15.0, 6.0)), 1), path, np.array(
        (30.0, 3.0)))                                  # 2 cells off the segment: the margin
    assert plan_affected(t, with_block(t, np.array((15.0, 3.0)), 1), path, np.array(
        (30.0, 3.0)))                                  # across it
    assert plan_affected(t, with_block(t, np.array((30.0, 3.0)), 0), path[:1], np.array(
        (30.0, 3.0)))                                  # the goal itself is unsafe now


def test_safe_components_fall_back_to_wide_labels_when_there_are_many():
    free = np.zeros((600, 600), dtype=bool)
    free[::2, ::2] = True                      # 90 000 one-cell components
    t = Terrain(np.where(free, 0.2, 0.95), tau=0.6)
    lab = safe_components(t)
    assert lab.dtype.itemsize == 4 and lab.max() == 90000
    assert safe_components(ridge()).dtype == np.uint16


def test_after_the_warm_up_an_episode_compiles_nothing():
    """The warm-up plans on a grid too small to be coarsened; an episode on a coarsened map
    must still find every kernel compiled for its argument types (else the first goal pays
    the compiler: seconds on a large map)."""
    import gc

    from numba.core.registry import CPUDispatcher

    from auv_planner_ros.core.episode import prepare_episode, Reachability
    from auv_planner_ros.core.warmup import warm_drive

    def signatures() -> set:
        return {(o.py_func.__qualname__, s) for o in gc.get_objects()
                if isinstance(o, CPUDispatcher) for s in o.signatures}

    p = make_planner('hybrid_apf_st', nav_cells=16, untrained=True)
    warm_drive()
    warm_up(p)
    before = signatures()
    z = np.full((64, 64), 0.2)
    z[30:34, 0:50] = 0.95
    res = prepare_episode(Terrain(z), p, np.array((3.0, 3.0)), np.array((60.0, 60.0)),
                          seed=0, reachability=Reachability())
    assert res.reference.stepper.stats()['nav_factor'] == 4
    assert signatures() - before == set()


def test_a_replan_superseded_by_a_map_that_does_not_touch_it_still_lands(driving):
    """Maps arriving faster than a re-plan takes: the re-plan on the older map is adopted
    when the newer map leaves its plan alone, instead of starting over each time."""
    r = driving
    jobs = []
    real = r.ctrl._prepare

    def counted(*a):
        jobs.append(1)
        time.sleep(0.2)              # a slow planner: the second map comes while it runs
        return real(*a)

    r.ctrl._prepare = counted
    rest = r.ctrl.planned_points()[r.ctrl.track.n:]
    ahead = rest[np.searchsorted(np.cumsum(np.hypot(*np.diff(rest, axis=0).T)), 12.0)]
    blocked = with_block(ridge(), ahead, 1)
    r.ctrl.set_terrain(blocked, 'map')
    assert r.ctrl.pending is not None
    # the same obstacle plus a block in the far corner, off any way to the goal
    r.ctrl.set_terrain(with_block(blocked, np.array((2.0, 37.0)), 1), 'map')
    assert paced_until(r, lambda: r.ctrl.pending is None), r.ctrl.errors.last
    assert len(jobs) == 1 and r.ctrl.replans == 1 and running(r)
    assert paced_until(r, lambda: r.ctrl.state is State.REACHED), r.ctrl.errors.last
    assert r.ctrl.unsafe_track_points == 0


def test_a_finished_rollout_frees_its_terrain_without_the_cyclic_collector():
    """A released stepper and the map it planned on go at once (reference counting): on
    4096^2 a map and its fields are hundreds of MB, and the cyclic collector runs rarely."""
    import gc
    import weakref

    from auv_planner_ros.core.episode import prepare_episode, Reachability

    p = make_planner('hybrid_apf_st', untrained=True)
    warm_up(p)
    t = ridge()
    alive = weakref.ref(t)
    gc.disable()
    try:
        res = prepare_episode(t, p, np.array((3.0, 3.0)), np.array((35.0, 35.0)), seed=0,
                              reachability=Reachability())
        assert res.reference.status is StepStatus.REACHED
        del res, t
        assert alive() is None
    finally:
        gc.enable()


def test_a_new_goal_replanned_for_a_new_map_still_starts_its_own_track(driving):
    r = driving
    r.ctrl._prepare = (lambda real: lambda *a: (time.sleep(0.2), real(*a))[1])(r.ctrl._prepare)
    r.tick(GoalRequest('map', 35.0, 3.0))
    assert r.ctrl.pending is not None and r.ctrl.pending.why == 'new goal'
    rest = r.ctrl.planned_points()[r.ctrl.track.n:]
    r.ctrl.set_terrain(with_block(ridge(), rest[len(rest) // 2], 1), 'map')   # touches it
    assert r.ctrl.pending.why == 'new map' and not r.ctrl.pending.keep_track
    here = r.ctrl.terrain.to_grid(r.ctrl.pose_source.pose(time.monotonic(), 1.0).position)
    assert paced_until(r, lambda: r.ctrl.pending is None), r.ctrl.errors.last
    assert np.hypot(*(r.ctrl.track.points[0] - here)) < 1.0   # from where it was, not (3, 3)


def test_a_plan_check_made_off_the_tick_decides_while_it_holds(driving, monkeypatch):
    """The node checks a new map against the plan on its map thread; the adopting tick reads
    the verdict and compares no cells, unless the plan or the map in use changed since."""
    import auv_planner_ros.core.episode as episode
    r = driving
    rest = r.ctrl.planned_points()[r.ctrl.track.n:]
    ahead = rest[np.searchsorted(np.cumsum(np.hypot(*np.diff(rest, axis=0).T)), 12.0)]
    blocked = with_block(ridge(), ahead, 1)
    check = r.ctrl.check_plan(blocked)
    assert check is not None and check.affected
    assert not r.ctrl.check_plan(ridge()).affected
    calls = []
    real = episode.plan_affected
    monkeypatch.setattr(episode, 'plan_affected', lambda *a, **k: calls.append(1) or real(*a))
    r.ctrl.set_terrain(ridge(), 'map', r.ctrl.check_plan(ridge()))    # checked: kept
    assert calls == [1] and r.ctrl.maps_kept == 1 and r.ctrl.pending is None
    stale = check                # made against the map in use before the one just adopted
    r.ctrl.set_terrain(blocked, 'map', stale)
    assert calls == [1, 1] and r.ctrl.pending is not None    # recomputed in the tick: re-plan
    assert r.ctrl.check_plan(ridge(origin=(1.0, 1.0))) is None   # another grid: not checked
