"""Measure the planner node's fixed-rate loop: ticks on time and tick compute p99.

Runs a planner node (default ``hybrid_planner``) in this process on a terrain (default the
built-in 992 x 992 seabed), sends a scenario's goal and lets the loop run in real time
(``time_scale`` 1) for ``--seconds`` at ``--rate-hz``, then prints the node's own diagnostics
figures: ticks, ticks late / skipped, % on time, tick compute p50/p99/max (everything one
control tick does: the law's steps, pure pursuit, cmd_vel publication) and the law's per-step
p99. Counting starts once the vehicle is running, so the one-off planning phase is excluded.
``tick_cpu_p99_ms`` is the same per tick in thread CPU time: on a shared, loaded machine the
wall figure also contains the time the scheduler gave to other processes.

    python -m auv_planner_ros.ros.loop_benchmark --rate-hz 20 --seconds 30
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .baseline_planner import BaselinePlannerNode
from .demo import _hybrid_overrides
from .hybrid_planner import HybridPlannerNode
from .map_publisher import MapPublisherNode
from .planner_node import State
from ..core.maps import load_terrain
from ..core.scenarios import scaled_scenario, SCENARIOS

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='loop_benchmark', description=__doc__.split('\n\n')[0])
    ap.add_argument('--planner', default='hybrid_apf_st')
    ap.add_argument('--terrain', default='seabed')
    ap.add_argument('--scenario', default='long', choices=tuple(SCENARIOS))
    ap.add_argument('--rate-hz', type=float, default=20.0)
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--json', help='also write the figures to this JSON file')
    a = ap.parse_args(argv)

    terrain = load_terrain(a.terrain)
    sc = SCENARIOS[a.scenario]
    if terrain.shape != (992, 992):
        sc = scaled_scenario(sc, terrain.shape)
    rclpy.init()
    try:
        mp = MapPublisherNode(terrain=terrain,
                              parameter_overrides=[Parameter('tau', value=terrain.tau)])
        params = {'start': [float(v) for v in terrain.to_world(np.array(sc.start))],
                  'tau': float(terrain.tau), 'rate_hz': a.rate_hz}
        if a.planner == 'hybrid_apf_st':
            params.update(_hybrid_overrides())
            make = HybridPlannerNode
        else:
            def make(**kw):
                return BaselinePlannerNode(a.planner, **kw)
        node = make(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        driver = Node('loop_benchmark')
        pub = driver.create_publisher(PoseStamped, 'goal_pose', 10)
        ex = SingleThreadedExecutor()
        for n in (mp, node, driver):
            ex.add_node(n)
        t0 = time.monotonic()
        while (node.terrain is None or pub.get_subscription_count() == 0) and \
                time.monotonic() - t0 < 30:
            ex.spin_once(timeout_sec=0.05)
        g = PoseStamped()
        g.header.frame_id = 'map'
        g.pose.position.x, g.pose.position.y = (float(v) for v in terrain.to_world(
            np.array(sc.goal)))
        g.pose.orientation.w = 1.0
        pub.publish(g)
        while node.state is not State.RUNNING and time.monotonic() - t0 < 120:
            ex.spin_once(timeout_sec=0.05)
        if node.state is not State.RUNNING:
            print(f'loop_benchmark: the node never ran: {node.state.value} {node.last_error}',
                  file=sys.stderr)
            return 1
        # restart the counters: measure the running loop only
        node.stats.reset()
        t_run = time.monotonic()
        while time.monotonic() - t_run < a.seconds:
            ex.spin_once(timeout_sec=0.05)
        d = node.diagnostics_values()
        out = {k: d[k] for k in ('planner', 'state', 'rate_hz', 'ticks', 'ticks_late',
                                 'ticks_skipped', 'ticks_on_time_pct', 'tick_compute_p50_ms',
                                 'tick_compute_p99_ms', 'tick_compute_max_ms',
                                 'tick_cpu_p99_ms', 'law_step_p99_ms')}
        out['load_average_1min'] = f'{os.getloadavg()[0]:.2f}'
        out['seconds'] = f'{time.monotonic() - t_run:.1f}'
        print(json.dumps(out, indent=2))
        if a.json:
            with open(a.json, 'w', encoding='utf-8') as f:
                json.dump(out, f, indent=2)
        for n in (mp, node, driver):
            n.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
