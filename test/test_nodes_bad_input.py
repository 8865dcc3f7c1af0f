"""Bad input never kills a planner node: each case is refused, reported on diagnostics, and the
node keeps serving. One ``astar_planner`` process (on its own ROS domain) is shared by these
tests."""
from __future__ import annotations

import array
import math
import time

from nav_msgs.msg import OccupancyGrid
from node_harness import cmd_rate, NodeProcess, obstacle_terrain, plan_points, Probe
import numpy as np
import pytest

from auv_planner_ros.core.geometry import path_is_free
from auv_planner_ros.core.terrain import Terrain

EXE = 'astar_planner'
RATE = 40.0


@pytest.fixture(scope='module')
def node(tmp_path_factory, ros_domains):
    domain = ros_domains.take()
    proc = NodeProcess(EXE, domain, tmp_path_factory.mktemp('bad_input'),
                       {'start': [3.0, 3.0], 'rate_hz': RATE, 'time_scale': 8.0,
                        'max_surge': 2.0})
    probe = Probe(domain, EXE)
    try:
        assert probe.wait_for_target(30.0), proc.output()
        probe.publish_map(obstacle_terrain())
        assert probe.wait_status(lambda s: s.get('state') == 'waiting for goal', 10.0), \
            probe.status()
        yield proc, probe
    finally:
        probe.close()
        proc.stop()


def rejected_with(probe: Probe, key: str, before: int, *words: str, timeout: float = 5.0):
    ok = probe.wait_status(lambda s: int(s.get(key, 0)) > before and all(
        w in s.get('last_error', '') for w in words), timeout)
    return ok, probe.status()


def assert_alive(proc: NodeProcess, probe: Probe) -> None:
    assert proc.alive(), proc.output()
    n = len(probe.diags)
    assert probe.spin_until(lambda: len(probe.diags) > n, 3.0), 'diagnostics stopped'


def counter(probe: Probe, key: str) -> int:
    probe.spin_for(0.1)
    return int(probe.status().get(key, 0))


def bad_map(width=10, height=10, resolution=1.0, n=None) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = 'map'
    msg.info.width, msg.info.height, msg.info.resolution = width, height, resolution
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array('b', bytes(width * height if n is None else n))
    return msg


@pytest.mark.parametrize('msg, words', [
    (bad_map(n=37), ('37 cells', '10 x 10')),
    (bad_map(resolution=0.0), ('resolution',)),
    (bad_map(resolution=math.nan), ('resolution', 'nan')),
    (bad_map(width=0, height=0, n=0), ('empty map',)),
], ids=['data_length', 'zero_resolution', 'nan_resolution', 'empty_map'])
def test_malformed_map_is_rejected_and_the_old_map_kept(node, msg, words):
    proc, probe = node
    before = counter(probe, 'maps_rejected')
    probe.publish_raw_map(msg)
    ok, st = rejected_with(probe, 'maps_rejected', before, 'map rejected', *words)
    assert ok, st
    assert st['map'].startswith('40x40'), st   # the previous map is still in use
    assert_alive(proc, probe)


@pytest.mark.parametrize('goal, frame, words', [
    ((80.0, 5.0), 'map', ('outside the map',)),
    ((5.0, 20.0), 'map', ('unsafe terrain',)),
    ((30.0, 30.0), 'odom', ("goal frame 'odom'", "map frame 'map'")),
    ((math.nan, 30.0), 'map', ('not finite',)),
], ids=['outside', 'unsafe', 'foreign_frame', 'nan'])
def test_bad_goal_is_rejected_with_the_reason(node, goal, frame, words):
    proc, probe = node
    before = counter(probe, 'goals_rejected')
    probe.send_goal(*goal, frame=frame)
    ok, st = rejected_with(probe, 'goals_rejected', before, 'goal rejected', *words)
    assert ok, st
    assert_alive(proc, probe)


def test_unreachable_goal_is_rejected(node):
    proc, probe = node
    z = np.full((40, 40), 0.2)
    z[20:40, 18:21] = 0.95
    z[18:21, 18:40] = 0.95           # a walled-in corner: (30, 30) cannot be reached
    probe.publish_map(Terrain(z, tau=0.6))
    assert probe.wait_status(lambda s: int(s.get('maps_received', 0)) >= 2, 5.0)
    before = counter(probe, 'goals_rejected')
    probe.send_goal(30.0, 30.0)
    ok, st = rejected_with(probe, 'goals_rejected', before, 'unreachable', timeout=10.0)
    assert ok, st
    assert_alive(proc, probe)
    probe.publish_map(obstacle_terrain())      # restore for the next tests
    assert probe.wait_status(lambda s: s['state'] == 'waiting for goal' and int(
        s.get('maps_received', 0)) >= 3, 5.0), probe.status()


def test_refused_parameter_gives_the_reason(node):
    proc, probe = node
    results = probe.set_parameters({'rate_hz': -5.0})
    assert not results[0].successful
    assert 'rate_hz' in results[0].reason
    results = probe.set_parameters({'start': [1.0, 2.0, 3.0, 4.0]})
    assert not results[0].successful and '4 values' in results[0].reason
    assert_alive(proc, probe)


def test_goal_flood_does_not_stall_the_loop(node):
    proc, probe = node
    before = counter(probe, 'goals_coalesced')
    n0 = len(probe.cmds)
    t0 = time.monotonic()
    sent = 0
    # 1 kHz for 1.2 s: alternate between two valid goals
    while time.monotonic() - t0 < 1.2:
        k = sent % 2
        probe.send_goal(35.0 - 2 * k, 35.0)
        sent += 1
        target = t0 + sent * 1e-3
        while time.monotonic() < target:
            probe.executor.spin_once(timeout_sec=0)
    t1 = time.monotonic()
    assert sent >= 1000
    rate = cmd_rate(probe.cmds[n0:], t0 + 0.3, t1)
    assert 0.8 * RATE <= rate <= 1.2 * RATE, rate
    assert probe.wait_status(lambda s: int(s.get('goals_coalesced', 0)) > before + 100, 5.0)
    # the latest goal wins and is driven to
    assert probe.wait_status(lambda s: s['state'] == 'reached', 30.0), probe.status()
    assert_alive(proc, probe)


def test_map_replaced_mid_run_replans_on_the_new_map(node):
    proc, probe = node
    first = obstacle_terrain()
    # the second map moves the ridge's gap to the other side
    z = np.array(first.elevation)
    z[18:22, :] = 0.2
    z[18:22, 14:40] = 0.95
    second = Terrain(z, tau=0.6)
    probe.publish_map(first)
    probe.spin_for(0.3)
    # drive across the ridge from wherever earlier tests left the vehicle
    probe.spin_for(1.1)
    y = float(probe.status().get('position_m', '3 3').split()[1])
    goal = (3.0, 3.0) if y > 20 else (35.0, 35.0)
    probe.send_goal(*goal)
    assert probe.wait_status(lambda s: s['state'] == 'running', 10.0), probe.status()
    probe.spin_for(0.3)
    n_plans = len(probe.plans)
    probe.publish_map(second)
    assert probe.wait_status(lambda s: s['state'] == 'reached', 40.0), probe.status()
    assert len(probe.plans) > n_plans
    track = plan_points(probe.plans[-1])
    assert np.hypot(*(track[-1] - goal)) <= 2.0
    # after the switch the vehicle went through the new gap (x < 14), never the old one
    crossing = track[(track[:, 1] > 17.5) & (track[:, 1] < 21.5)]
    assert len(crossing) and np.all(crossing[:, 0] < 13.5), crossing
    assert path_is_free(second.unsafe_u8, track[len(track) // 2:])
    assert_alive(proc, probe)
