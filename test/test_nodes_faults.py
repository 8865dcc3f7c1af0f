"""Faults a vehicle's graph really produces, against ``astar_planner`` as a process over DDS:
broken odometry, goals across map changes, goals before any map, unreachable goals while
driving, bad start-up parameters. Each case: the node stays alive, cmd_vel is zero where it
must stop, diagnostics name the problem, and a good input afterwards succeeds."""
from __future__ import annotations

import math
import os
import subprocess

from nav_msgs.msg import Odometry
from node_harness import BIN, NodeProcess, obstacle_terrain, Probe
import numpy as np
import pytest

from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.ros.conversions import yaw_to_quaternion

EXE = 'astar_planner'
ENDS = ((35.0, 35.0), (3.0, 3.0))


@pytest.fixture(scope='module')
def node(tmp_path_factory, ros_domains):
    domain = ros_domains.take()
    proc = NodeProcess(EXE, domain, tmp_path_factory.mktemp('faults'),
                       {'start': [3.0, 3.0], 'rate_hz': 40, 'time_scale': 8.0,
                        'max_surge': 2.0})    # rate_hz as an integer: accepted
    probe = Probe(domain, EXE)
    try:
        assert probe.wait_for_target(30.0), proc.output()
        # a goal before any map is refused, not queued
        probe.send_goal(30.0, 30.0)
        assert probe.wait_status(lambda s: 'no map' in s.get('last_error', ''), 5.0), \
            probe.status()
        assert probe.status()['state'] == 'waiting for map'
        probe.publish_map(obstacle_terrain())
        assert probe.wait_status(lambda s: s.get('state') == 'waiting for goal', 10.0), \
            probe.status()
        probe.spin_for(1.0)
        assert probe.status()['state'] == 'waiting for goal'   # nothing was executed
        assert probe.status()['rate_hz'] == '40'
        yield proc, probe
    finally:
        probe.close()
        proc.stop()


def other_end(probe: Probe) -> tuple[float, float]:
    x, y = (float(v) for v in probe.status().get('position_m', '3 3').split())
    return ENDS[0] if math.hypot(x - 3.0, y - 3.0) < 10.0 else ENDS[1]


def drive_to(probe: Probe, goal, timeout: float = 30.0) -> None:
    probe.send_goal(*goal)
    assert probe.wait_status(lambda s: s['state'] == 'reached' and s.get('goal_m') ==
                             f'{goal[0]:.2f} {goal[1]:.2f}', timeout), probe.status()


def home(probe: Probe) -> None:
    """Drive to (3, 3) m on the base map unless the vehicle is there already: the tests that
    change the map need the vehicle where every map of theirs has it."""
    probe.publish_map(obstacle_terrain())
    probe.spin_for(0.3)
    if other_end(probe) == ENDS[1]:
        drive_to(probe, ENDS[1])


def odom(x: float, y: float, *, q=None, u: float = 0.0, r: float = 0.0) -> Odometry:
    o = Odometry()
    o.header.frame_id = 'map'
    o.pose.pose.position.x, o.pose.pose.position.y = x, y
    o.pose.pose.orientation = yaw_to_quaternion(0.0)
    if q is not None:
        (o.pose.pose.orientation.x, o.pose.pose.orientation.y, o.pose.pose.orientation.z,
         o.pose.pose.orientation.w) = q
    o.twist.twist.linear.x, o.twist.twist.angular.z = u, r
    return o


@pytest.mark.parametrize('bad, words', [
    (odom(10.0, 10.0, q=(math.nan, 0.0, 0.0, 1.0)), 'quaternion is not finite'),
    (odom(10.0, 10.0, r=math.inf), 'twist is not finite'),
    (odom(10.0, 10.0, u=1e6), 'twist out of bounds'),
    (odom(500.0, 500.0), 'outside the map'),
], ids=['nan_quaternion', 'inf_yaw_rate', 'huge_surge', 'off_map'])
def test_one_bad_odometry_message_stops_and_the_next_goal_is_reached(node, bad, words):
    proc, probe = node
    pub = probe.node.create_publisher(Odometry, 'odom', 10)
    try:
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        before = int(probe.status().get('odom_rejected', 0))
        probe.send_goal(*other_end(probe))
        assert probe.wait_status(lambda s: s['state'] == 'running', 60.0), probe.status()
        probe.spin_for(0.3)
        pub.publish(bad)
        assert probe.wait_status(lambda s: s['state'] == 'stuck', 5.0), probe.status()
        st = probe.status()
        assert int(st['odom_rejected']) == before + 1 and words in st['last_odom_error'], st
        assert st['_level'] == '1' and 'odometry rejected' in st['_message'], st   # WARN
        probe.spin_for(0.3)
        assert probe.cmds[-1][1].linear.x == 0.0 and probe.cmds[-1][1].angular.z == 0.0
        x, y = (float(v) for v in st['position_m'].split())
        assert math.isfinite(x) and math.isfinite(y) and 0 <= x <= 40 and 0 <= y <= 40
        probe.spin_for(0.5)               # the rejection ages out (odom_timeout 0.5 s)
        drive_to(probe, other_end(probe))
        assert probe.status()['_message'] == 'reached'   # no stale error after recovery
    finally:
        probe.node.destroy_publisher(pub)
    assert proc.alive(), proc.output()


def test_a_stream_of_nan_odometry_stops_the_vehicle_and_reports_once_per_second(node):
    proc, probe = node
    pub = probe.node.create_publisher(Odometry, 'odom', 10)
    try:
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
        probe.send_goal(*other_end(probe))
        assert probe.wait_status(lambda s: s['state'] == 'running', 60.0), probe.status()
        errors0 = int(probe.status()['errors'])
        timer = probe.node.create_timer(0.02, lambda: pub.publish(odom(math.nan, 5.0)))
        probe.spin_for(0.5)
        n0 = len(probe.cmds)
        probe.spin_for(1.5)
        probe.node.destroy_timer(timer)
        st = probe.status()
        assert st['state'] == 'stuck' and 'position is not finite' in st['last_odom_error'], st
        assert int(st['odom_rejected']) >= 50
        assert int(st['errors']) - errors0 <= 4, st      # once per second, not per message
        # stopped within 0.5 s of the first bad message, and never driving again
        assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for _, m in probe.cmds[n0:])
        probe.spin_for(0.6)
        drive_to(probe, other_end(probe))
    finally:
        probe.node.destroy_publisher(pub)
    assert proc.alive(), proc.output()


@pytest.mark.parametrize('resolution, origin', [(0.5, (0.0, 0.0)), (1.0, (-10.0, -10.0))])
def test_a_new_map_keeps_the_goal_where_it_is_in_the_world(node, resolution, origin):
    proc, probe = node
    home(probe)
    base = obstacle_terrain()
    goal = (15.0, 5.0)
    probe.send_goal(*goal)
    assert probe.wait_status(lambda s: s['state'] == 'running', 60.0), probe.status()
    probe.publish_map(Terrain(np.array(base.elevation), tau=0.6, resolution=resolution,
                              origin=origin))
    assert probe.wait_status(lambda s: s['map'].endswith(f'@ {resolution:g} m, tau 0.6')
                             and s.get('map_origin_m', '').startswith(f'{origin[0]:.3f}'),
                             5.0), probe.status()
    assert probe.status()['goal_m'] == '15.00 5.00'
    assert probe.wait_status(lambda s: s['state'] == 'reached', 30.0), probe.status()
    x, y = (float(v) for v in probe.status()['position_m'].split())
    assert math.hypot(x - goal[0], y - goal[1]) <= 2.0
    probe.publish_map(base)
    assert probe.wait_status(lambda s: s['map'].startswith('40x40 @ 1 m'), 5.0)
    drive_to(probe, other_end(probe))     # the original map is in use again
    assert proc.alive(), proc.output()


def test_an_unreachable_goal_leaves_the_running_episode_running(node):
    proc, probe = node
    home(probe)
    z = np.full((40, 40), 0.2)
    z[20:40, 18:21] = 0.95
    z[18:21, 18:40] = 0.95           # a walled-in corner: (30, 30) cannot be reached
    probe.publish_map(Terrain(z, tau=0.6))
    assert probe.wait_status(lambda s: s['map'].startswith('40x40') and s['state'] in (
        'waiting for goal', 'reached'), 5.0)
    target = (35.0, 5.0) if float(probe.status()['position_m'].split()[0]) < 20 else (3.0, 3.0)
    probe.send_goal(*target)
    assert probe.wait_status(lambda s: s['state'] == 'running', 60.0), probe.status()
    before = int(probe.status()['goals_rejected'])
    probe.send_goal(30.0, 30.0)
    assert probe.wait_status(lambda s: int(s['goals_rejected']) > before, 5.0), probe.status()
    st = probe.status()
    assert 'unreachable' in st['last_error'] and st['state'] == 'running', st
    assert st['goal_m'] == f'{target[0]:.2f} {target[1]:.2f}'
    assert probe.wait_status(lambda s: s['state'] == 'reached', 30.0), probe.status()
    assert probe.status()['_message'] == 'reached'
    probe.publish_map(obstacle_terrain())
    assert proc.alive(), proc.output()


@pytest.mark.parametrize('value', ['fast', '-5.0'])
def test_a_bad_start_up_parameter_is_one_line_and_a_failure(tmp_path, ros_domain, value):
    res = subprocess.run([str(BIN / EXE), '--ros-args', '-p', f'rate_hz:={value}'],
                         capture_output=True, text=True, timeout=60,
                         env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode != 0
    assert len(lines) == 1 and 'rate_hz' in lines[0], res.stderr


def test_maps_republished_at_10_hz_while_driving_never_stop_the_vehicle(node):
    """Identical copies change nothing; changed copies (a far cell toggled) are re-planned
    while the vehicle keeps following its current plan: cmd_vel is never zero on the way."""
    proc, probe = node
    home(probe)
    base = obstacle_terrain()
    z = np.array(base.elevation)
    z[0, 39] = 0.95                    # a corner cell: not on any route
    changed = Terrain(z, tau=0.6)
    goal = other_end(probe)
    probe.send_goal(*goal)
    assert probe.wait_status(lambda s: s['state'] == 'running', 60.0), probe.status()
    n0, maps0 = len(probe.cmds), int(probe.status()['maps_received'])
    k = 0
    while probe.status()['state'] == 'running' and k < 60:
        probe.publish_map(changed if k % 4 == 3 else base)   # mostly identical copies
        k += 1
        probe.spin_for(0.1)
    assert probe.wait_status(lambda s: s['state'] == 'reached', 30.0), probe.status()
    assert int(probe.status()['maps_received']) >= maps0 + min(k, 10)
    during = [m for _, m in probe.cmds[n0:]][:-1]      # the last one is the arrival stop
    assert during and all(m.linear.x != 0.0 or m.angular.z != 0.0 for m in during), \
        sum(m.linear.x == 0.0 and m.angular.z == 0.0 for m in during)
    probe.publish_map(base)
    assert proc.alive(), proc.output()
