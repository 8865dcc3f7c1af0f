"""``hybrid_planner`` as a user meets it: a real process on its own ROS domain, a map, a
start, a goal; it publishes a plan to the goal, cmd_vel at rate_hz, and drives there without
touching unsafe terrain — first on its own vehicle model, then closed loop on odometry."""
from __future__ import annotations

import math
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from node_harness import cmd_rate, NodeProcess, obstacle_terrain, plan_points, Probe
import numpy as np
import pytest

from auv_planner_ros.core.errors import PlannerNotAvailable
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner, planner_class
from auv_planner_ros.core.vehicle import UnicycleModel
from auv_planner_ros.ros.conversions import yaw_to_quaternion

EXE = 'hybrid_planner'
RATE = 40.0
TOL = 2.0

try:
    planner_class('hybrid_apf_st')
except PlannerNotAvailable as e:  # pragma: no cover - depends on what is built
    pytest.skip(f'hybrid_apf_st is not built yet: {e}', allow_module_level=True)


def planner_overrides() -> dict:
    try:
        make_planner('hybrid_apf_st')
        return {}
    except OSError:  # trained weights not shipped yet: the node runs the untrained model
        return {'planner.untrained': True}


@pytest.fixture(scope='module')
def node(tmp_path_factory, ros_domains):
    domain = ros_domains.take()
    proc = NodeProcess(EXE, domain, tmp_path_factory.mktemp('hybrid'),
                       {'start': [3.0, 3.0], 'rate_hz': RATE, 'time_scale': 8.0,
                        'max_surge': 2.0, 'goal_tolerance': TOL, **planner_overrides()})
    probe = Probe(domain, EXE)
    try:
        assert probe.wait_for_target(40.0), proc.output()
        yield proc, probe
    finally:
        probe.close()
        proc.stop()


def running_window(probe: Probe) -> tuple[float, float]:
    """Wall-clock span of the non-zero commands."""
    moving = [t for t, m in probe.cmds if m.linear.x != 0.0 or m.angular.z != 0.0]
    return moving[0], moving[-1]


def test_drives_to_the_goal_on_its_model_collision_free_at_rate(node):
    proc, probe = node
    terrain = obstacle_terrain()
    goal = (35.0, 35.0)
    probe.publish_map(terrain)
    assert probe.wait_status(lambda s: s.get('state') == 'waiting for goal', 10.0), \
        probe.status()
    probe.send_goal(*goal)
    # generous: a cold numba cache compiles the hybrid's kernels first (minutes under load)
    assert probe.wait_status(lambda s: s['state'] == 'reached', 180.0), \
        (probe.status(), proc.output()[-2000:])
    probe.spin_for(0.6)
    # a plan (while running) already predicted the whole way to the goal
    ends = [np.hypot(*(plan_points(p)[-1] - goal)) for p in probe.plans[:-1] if p.poses]
    assert ends and min(ends) <= TOL
    # the final plan is the executed track: from the start to within tolerance, no collision
    track = plan_points(probe.plans[-1])
    assert np.allclose(track[0], (3.0, 3.0), atol=1e-6)
    m = evaluate_path(terrain, track, np.array(goal), goal_tolerance=TOL)
    assert m.success, m
    assert m.collision_rate == 0.0, m
    assert probe.plans[-1].header.frame_id == 'map'
    # cmd_vel at rate_hz while driving, and one zero twist at the end, then silence
    t0, t1 = running_window(probe)
    assert t1 - t0 > 1.0
    rate = cmd_rate(probe.cmds, t0, t1)
    assert 0.8 * RATE <= rate <= 1.2 * RATE, rate
    last_t, last = probe.cmds[-1]
    assert last.linear.x == 0.0 and last.angular.z == 0.0
    assert last_t - t1 < 1.0
    st = probe.status()
    for key in ('tick_compute_p99_ms', 'ticks_on_time_pct', 'ticks_late', 'law_step_p99_ms'):
        assert key in st, st
    assert int(st['track_unsafe_points']) == 0


def test_closed_loop_on_odometry_with_a_current(node):
    """The probe simulates the vehicle from cmd_vel with a 0.3 m/s cross current and publishes
    odometry; the node must take its pose from it and still arrive."""
    proc, probe = node
    terrain = obstacle_terrain()
    sim = UnicycleModel(max_surge=2.0, max_yaw_rate=1.0)
    y = float(probe.status().get('position_m', '35 35').split()[1])
    start, goal = ((35.0, 35.0), (3.0, 3.0)) if y > 20 else ((3.0, 3.0), (35.0, 35.0))
    sim.reset(*start, yaw=0.0)
    cmd = [0.0, 0.0]
    dt = 0.05
    scale = 8.0

    def on_cmd(m: Twist) -> None:
        cmd[0], cmd[1] = m.linear.x, m.angular.z

    def publish_odom() -> None:
        s = sim.step(cmd[0], cmd[1], dt * scale)
        s.y += 0.3 * dt * scale      # the current
        o = Odometry()
        o.header.frame_id = 'map'
        o.header.stamp = probe.node.get_clock().now().to_msg()
        o.pose.pose.position.x, o.pose.pose.position.y = s.x, s.y
        o.pose.pose.orientation = yaw_to_quaternion(s.yaw)
        o.twist.twist.linear.x, o.twist.twist.angular.z = s.surge, s.yaw_rate
        odom_pub.publish(o)
        track.append((s.x, s.y))

    track: list[tuple[float, float]] = []
    odom_pub = probe.node.create_publisher(Odometry, 'odom', 10)
    probe.node.create_subscription(Twist, 'cmd_vel', on_cmd, 10)
    timer = probe.node.create_timer(dt, publish_odom)
    try:
        probe.spin_for(0.5)
        probe.send_goal(*goal)
        assert probe.wait_status(lambda s: s['pose_source'] == 'odom' and
                                 s['state'] == 'running', 20.0), probe.status()
        assert probe.wait_status(lambda s: s['state'] == 'reached', 60.0), probe.status()
    finally:
        probe.node.destroy_timer(timer)
    pts = np.asarray(track)
    assert math.hypot(*(pts[-1] - goal)) <= TOL + 0.5
    assert evaluate_path(terrain, pts, np.array(goal), goal_tolerance=TOL + 0.5).collision_rate \
        == 0.0


def test_algorithm_constants_are_validated_parameters(node):
    proc, probe = node
    res = probe.set_parameters({'planner.beta': 1.5})
    assert not res[0].successful and 'beta' in res[0].reason
    res = probe.set_parameters({'planner.eta': 1.5})
    assert res[0].successful, res[0].reason
    assert proc.alive()


@pytest.mark.parametrize('values, words', [
    ({'planner.w2': 0.9}, 'w1'),                           # the planner's own weight rule
    ({'planner.weights': '/nonexistent/model.pt'}, 'not found'),
], ids=['weight_ordering', 'unloadable_weights'])
def test_a_parameter_set_that_breaks_the_planner_is_refused_whole(node, values, words):
    proc, probe = node
    if 'planner.weights' in values and planner_overrides():
        pytest.skip('the node runs the untrained model: it reads no weights file')
    n_before = len(probe.diags)
    res = probe.set_parameters(values)
    assert not any(r.successful for r in res) and words in res[0].reason, res
    assert probe.spin_until(lambda: len(probe.diags) > n_before, 3.0)
    assert probe.status()['state'] != 'error', probe.status()
    # the planner still works: a good goal afterwards is reached
    y = float(probe.status().get('position_m', '3 3').split()[1])
    goal = (3.0, 3.0) if y > 20 else (35.0, 35.0)
    probe.send_goal(*goal)
    assert probe.wait_status(lambda s: s['state'] == 'reached' and s.get('goal_m') ==
                             f'{goal[0]:.2f} {goal[1]:.2f}', 60.0), probe.status()


def test_a_map_republished_at_10_hz_does_not_stop_the_vehicle(node):
    """The same map every 100 ms while driving (what a map_server republishing, or a
    replayed bag, sends): ignored as identical; cmd_vel never drops to zero before the goal."""
    proc, probe = node
    terrain = obstacle_terrain()
    probe.publish_map(terrain)
    probe.spin_for(0.3)
    y = float(probe.status().get('position_m', '3 3').split()[1])
    goal = (3.0, 3.0) if y > 20 else (35.0, 35.0)
    before = probe.status()
    timer = probe.node.create_timer(0.1, lambda: probe.publish_map(terrain))
    try:
        n = len(probe.cmds)
        probe.send_goal(*goal)
        assert probe.wait_status(lambda s: s['state'] == 'reached' and s.get('goal_m') ==
                                 f'{goal[0]:.2f} {goal[1]:.2f}', 60.0), probe.status()
    finally:
        probe.node.destroy_timer(timer)
    st = probe.status()
    assert int(st['maps_received']) - int(before['maps_received']) >= 10, st
    assert st['replans'] == before['replans'], st          # identical maps: nothing re-planned
    cmds = [m for _, m in probe.cmds[n:]]
    moving = [i for i, m in enumerate(cmds) if m.linear.x != 0.0 or m.angular.z != 0.0]
    assert moving, cmds
    stops = [m for m in cmds[moving[0]:moving[-1]] if m.linear.x == 0.0 and m.angular.z == 0.0]
    assert not stops     # no zero twist between the first move and the stop at the goal


def test_the_first_goal_after_start_is_planned_as_fast_as_the_second(tmp_path, ros_domain):
    """A node warms its kernels and model at start (diagnostics ``warm_up``); once warm, its
    first goal costs what its second costs (a cold compile would take seconds, not the
    milliseconds a 40 x 40 plan takes; the bound is generous for a loaded machine)."""
    proc = NodeProcess(EXE, ros_domain, tmp_path,
                       {'start': [3.0, 3.0], 'rate_hz': RATE, 'time_scale': 8.0,
                        'max_surge': 2.0, 'goal_tolerance': TOL, **planner_overrides()})
    probe = Probe(ros_domain, EXE)
    try:
        assert probe.wait_for_target(40.0), proc.output()
        probe.publish_map(obstacle_terrain())
        assert probe.wait_status(lambda s: s.get('warm_up') == 'done', 180.0), probe.status()
        delays = []
        for goal in ((35.0, 35.0), (3.0, 3.0)):
            n = len(probe.plans)
            probe.send_goal(*goal)
            t0 = time.monotonic()
            assert probe.spin_until(lambda: any(
                p.poses and np.hypot(*(plan_points(p)[-1] - goal)) <= TOL
                for p in probe.plans[n:]), 60.0), probe.status()
            delays.append(time.monotonic() - t0)
            assert probe.wait_status(lambda s: s['state'] == 'reached', 60.0), probe.status()
        assert delays[0] <= 3.0 * delays[1] + 1.0, delays
    finally:
        probe.close()
        proc.stop()
