"""Baseline planner executables behave like the hybrid node: plan to the goal, cmd_vel at
rate_hz, a collision-free executed track. Three run at once, each on its own ROS domain:
two one-shot planners (planned on a worker thread, tracked by pure pursuit) and one reactive
(its stepper run ahead of the vehicle)."""
from __future__ import annotations

import time

from nav_msgs.msg import OccupancyGrid
from node_harness import cmd_rate, NodeProcess, obstacle_terrain, plan_points, Probe
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from auv_planner_ros.core.errors import PlannerNotAvailable
from auv_planner_ros.core.maps import save_map_server
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import planner_class
from auv_planner_ros.core.planners.base import BasePlanner, RolloutConfig
from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.ros.baseline_planner import BaselinePlannerNode
from auv_planner_ros.ros.conversions import terrain_from_occupancy_grid
from auv_planner_ros.ros.map_publisher import MapPublisherNode
from auv_planner_ros.ros.planner_node import MAP_QOS, State

RATE = 40.0
SLOW_RATE = 20.0   # the in-process test shares one executor with its probe
TOL = 2.0
# in order of preference; the first three that are built run
CANDIDATES = ['astar', 'theta_star', 'apf_astar', 'dijkstra', 'theta_star_apf', 'rrt_star']


def built() -> list[str]:
    out = []
    for name in CANDIDATES:
        try:
            planner_class(name)
        except PlannerNotAvailable:
            continue
        out.append(name)
        if len(out) == 3:
            break
    return out


def test_three_baseline_executables_reach_the_goal(tmp_path, ros_domains):
    runs = [(name, ros_domains.take()) for name in built()]
    if len(runs) < 3:
        pytest.skip(f'fewer than three baseline planners are built: {runs}')
    terrain = obstacle_terrain()
    goal = (35.0, 35.0)
    procs = [NodeProcess(f'{n}_planner', d, tmp_path,
                         {'start': [3.0, 3.0], 'rate_hz': RATE, 'time_scale': 8.0,
                          'max_surge': 2.0, 'goal_tolerance': TOL}) for n, d in runs]
    probes = [Probe(d, f'{n}_planner') for n, d in runs]
    try:
        for p, pr in zip(procs, probes):
            assert pr.wait_for_target(40.0), p.output()
            pr.publish_map(terrain)
        for pr in probes:
            pr.spin_for(0.2)
            pr.send_goal(*goal)
        pending = set(range(len(runs)))
        for _ in range(1500):                        # round-robin, bounded (~60 s)
            for i in list(pending):
                probes[i].spin_for(0.02)
                if probes[i].status().get('state') in ('reached', 'stuck', 'error'):
                    pending.discard(i)
            if not pending:
                break
        for (name, _), p, pr in zip(runs, procs, probes):
            pr.spin_for(0.3)
            st = pr.status()
            assert st['state'] == 'reached', (name, st, p.output()[-2000:])
            assert st['planner'] == name
            track = plan_points(pr.plans[-1])
            m = evaluate_path(terrain, track, np.array(goal), goal_tolerance=TOL)
            assert m.success and m.collision_rate == 0.0, (name, m)
            moving = [t for t, c in pr.cmds if c.linear.x != 0.0 or c.angular.z != 0.0]
            rate = cmd_rate(pr.cmds, moving[0], moving[-1])
            assert 0.8 * RATE <= rate <= 1.2 * RATE, (name, rate)
            assert p.alive()
    finally:
        for pr in probes:
            pr.close()
        for p in procs:
            p.stop()


def test_unbuilt_planner_node_starts_and_says_why(monkeypatch, ros_domain):
    """A planner whose module is missing: the node starts, reports why, refuses goals."""
    from auv_planner_ros.ros import planner_node

    def missing(name):
        raise PlannerNotAvailable(f'planner {name!r} is not available: no module')
    monkeypatch.setattr(planner_node, 'planner_class', missing)
    probe = Probe(ros_domain, 'pso_planner')
    node = BaselinePlannerNode('pso', context=probe.context,
                               parameter_overrides=[Parameter('start', value=[3.0, 3.0])])
    try:
        probe.executor.add_node(node)
        assert node.state is State.ERROR and 'not available' in node.last_error
        probe.publish_map(obstacle_terrain())
        probe.spin_until(lambda: node.terrain is not None, 5.0)
        probe.send_goal(30.0, 30.0)
        assert probe.spin_until(lambda: 'goal rejected' in node.last_error, 5.0)
        assert 'not available' in node.last_error and node.state is State.ERROR
        assert probe.wait_status(lambda s: s['state'] == 'error', 3.0)
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()
        probe.close()


def test_map_publisher_serves_a_map_server_file_latched(tmp_path, ros_domain):
    terrain = obstacle_terrain()
    yaml_path = tmp_path / 'ridge.yaml'
    save_map_server(terrain, yaml_path)
    probe = Probe(ros_domain, 'map_publisher')
    got: list[OccupancyGrid] = []
    pub = MapPublisherNode(context=probe.context, parameter_overrides=[
        Parameter('terrain', value=str(yaml_path)), Parameter('tau', value=0.6)])
    try:
        probe.executor.add_node(pub)
        probe.spin_for(0.5)
        assert pub.publications == 1
        # subscribe only after the map was published: transient_local must still deliver it
        late = Node('late_subscriber', context=probe.context)
        late.create_subscription(OccupancyGrid, 'map', got.append, MAP_QOS)
        probe.executor.add_node(late)
        assert probe.spin_until(lambda: bool(got), 10.0)
        back = terrain_from_occupancy_grid(got[0], tau=0.6)
        assert np.array_equal(back.unsafe, terrain.unsafe)
        assert got[0].header.frame_id == 'map'
        # a bad terrain parameter is reported, the node keeps its map
        pub.set_parameters([Parameter('terrain', value=str(tmp_path / 'missing.yaml'))])
        assert pub.terrain is not None and pub.publications == 1
    finally:
        probe.executor.remove_node(pub)
        pub.destroy_node()
        probe.close()


class _SlowPlanner(BasePlanner):
    """A one-shot planner that takes 1.5 s and returns the straight segment."""

    name = 'slow'
    Config = RolloutConfig

    def _plan(self, terrain, start, goal, seed):
        time.sleep(1.5)
        return np.array([start, goal]), True, {}


def test_one_shot_planning_runs_off_the_executor_thread(monkeypatch, ros_domain):
    """While a slow plan is computed, the loop keeps ticking (zero twists at rate_hz) and the
    node keeps reporting 'planning' on diagnostics; then it drives the plan."""
    from auv_planner_ros.ros import planner_node
    monkeypatch.setattr(planner_node, 'planner_class', lambda name: _SlowPlanner)
    monkeypatch.setattr(planner_node, 'make_planner', lambda name, **kw: _SlowPlanner(**kw))
    probe = Probe(ros_domain, 'astar_planner')
    node = BaselinePlannerNode('astar', context=probe.context, parameter_overrides=[
        Parameter('start', value=[3.0, 3.0]), Parameter('rate_hz', value=SLOW_RATE),
        Parameter('time_scale', value=8.0), Parameter('max_surge', value=2.0),
        Parameter('warm_up', value=False)])   # no warm-up plan: time only the real one
    try:
        rng = node.describe_parameter('rate_hz').floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (0.1, 1000.0)
        assert node.describe_parameter('planner.max_steps').integer_range[0].from_value == 1
        probe.executor.add_node(node)
        z = np.full((30, 30), 0.1)
        probe.publish_map(Terrain(z, tau=0.6))
        assert probe.spin_until(lambda: node.state is State.WAITING_FOR_GOAL, 5.0)
        probe.send_goal(25.0, 25.0)
        assert probe.spin_until(lambda: node.state is State.PLANNING, 5.0)
        t0, n0, k0 = time.monotonic(), len(probe.cmds), node.stats.ticks
        probe.spin_until(lambda: node.state is not State.PLANNING, 5.0)
        t1, k1 = time.monotonic(), node.stats.ticks
        assert t1 - t0 > 1.0
        during = probe.cmds[n0:]
        assert during and all(c.linear.x == 0.0 and c.angular.z == 0.0 for _, c in during)
        # the loop kept ticking (the exact rate is checked on the executables above; here the
        # probe shares the process and its executor)
        assert (k1 - k0) / (t1 - t0) >= 0.5 * SLOW_RATE
        assert any(d.status[0].values[0].value == 'planning' for d in probe.diags)
        assert probe.spin_until(lambda: node.state is State.REACHED, 20.0), node.last_error
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()
        probe.close()
