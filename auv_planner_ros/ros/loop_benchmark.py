"""Measure a planner node live: time to the first full plan, the fixed-rate loop, memory.

Runs a planner node (default ``hybrid_planner``) in this process on a terrain (default the
built-in 992 x 992 seabed; ``seabed:0:4096`` for the large map), waits ``--start-delay``
seconds after the node started (it warms its kernels meanwhile), sends a scenario's goal and
drives in real time (``time_scale`` 1) for ``--seconds`` at ``--rate-hz``, optionally with the
map republished every ``--map-period`` seconds (``--map-change``: every other copy has a
changed block of cells, so the node re-plans; else identical copies). Then it sends a second
goal (back to the start) and prints, as JSON:

- ``goal_to_full_plan_s`` / ``second_goal_to_full_plan_s``: goal sent -> the first ``plan``
  message whose last pose is within ``goal_tolerance`` of the goal (the whole way planned);
- ``node_start_to_first_plan_s``: node constructed -> that first full plan;
- the node's own loop figures while driving: ticks, ticks late / skipped, % on time, tick
  compute p50/p99/max (everything one control tick does), ``tick_cpu_p99_ms`` (thread CPU
  time: on a shared, loaded machine the wall figure also holds other processes' time);
- ``peak_rss_mb``: peak resident memory of this process (node, driver and map copies).

    python -m auv_planner_ros.ros.loop_benchmark --rate-hz 20 --seconds 30
    python -m auv_planner_ros.ros.loop_benchmark --terrain seabed:0:4096 --map-period 1 \\
        --map-change --seconds 60
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import resource
import sys
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .baseline_planner import BaselinePlannerNode
from .conversions import occupancy_grid_from_terrain
from .demo import _hybrid_overrides
from .hybrid_planner import HybridPlannerNode
from .planner_node import MAP_QOS, State
from ..core.maps import load_terrain
from ..core.scenarios import scaled_scenario, SCENARIOS

__all__ = ['main']

_FIGURES = ('planner', 'state', 'rate_hz', 'ticks', 'ticks_late', 'ticks_skipped',
            'ticks_on_time_pct', 'tick_compute_p50_ms', 'tick_compute_p99_ms',
            'tick_compute_max_ms', 'tick_cpu_p99_ms', 'law_step_p99_ms', 'maps_received')


class _Driver:
    """The benchmark's own node: goals and maps out, plans in."""

    def __init__(self, terrain, change: bool) -> None:
        self.node = Node('loop_benchmark')
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', 10)
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.maps = [occupancy_grid_from_terrain(terrain)]
        if change:   # a block of unsafe cells near the map's centre: the node must re-plan
            alt = copy.deepcopy(self.maps[0])
            h, w = terrain.shape
            data = np.frombuffer(alt.data, dtype=np.int8).reshape(h, w).copy()
            data[h // 2 - h // 64:h // 2 + h // 64, w // 4:w // 4 + w // 32] = 100
            alt.data = data.ravel().tobytes()
            self.maps.append(alt)
        self.n_maps = 0
        self.plans: list[tuple[float, np.ndarray]] = []
        self.node.create_subscription(Path, 'plan', self._on_plan, 10)

    def _on_plan(self, msg: Path) -> None:
        if msg.poses:
            p = msg.poses[-1].pose.position
            self.plans.append((time.monotonic(), np.array([p.x, p.y])))

    def publish_map(self) -> None:
        msg = self.maps[self.n_maps % len(self.maps)]
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.map_pub.publish(msg)
        self.n_maps += 1

    def send_goal(self, world: np.ndarray) -> float:
        g = PoseStamped()
        g.header.frame_id = 'map'
        g.pose.position.x, g.pose.position.y = (float(v) for v in world)
        g.pose.orientation.w = 1.0
        self.goal_pub.publish(g)
        return time.monotonic()

    def first_full_plan(self, since: float, goal: np.ndarray, tol: float) -> float | None:
        for t, end in self.plans:
            if t >= since and np.hypot(*(end - goal)) <= tol:
                return t
        return None


def _spin_until(ex, pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        ex.spin_once(timeout_sec=0.02)
    return pred()


def _make_node(planner: str, params: dict[str, Any]):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    if planner == 'hybrid_apf_st':
        return HybridPlannerNode(parameter_overrides=overrides)
    return BaselinePlannerNode(planner, parameter_overrides=overrides)


def _measure(a: argparse.Namespace) -> dict[str, Any]:
    terrain = load_terrain(a.terrain)
    sc = SCENARIOS[a.scenario]
    if terrain.shape != (992, 992):
        sc = scaled_scenario(sc, terrain.shape)
    start_w, goal_w = (terrain.to_world(np.array(p)) for p in (sc.start, sc.goal))
    driver = _Driver(terrain, a.map_change)
    params = {'start': [float(v) for v in start_w], 'tau': float(terrain.tau),
              'rate_hz': a.rate_hz, **(_hybrid_overrides() if a.planner == 'hybrid_apf_st'
                                       else {})}
    t_node = time.monotonic()
    node = _make_node(a.planner, params)
    tol = node.cfg['goal_tolerance']
    ex = SingleThreadedExecutor()
    for n in (node, driver.node):
        ex.add_node(n)
    driver.publish_map()
    _spin_until(ex, lambda: node.terrain is not None
                and driver.goal_pub.get_subscription_count() > 0, 60)
    _spin_until(ex, lambda: False, max(0.0, a.start_delay - (time.monotonic() - t_node)))
    t_goal = driver.send_goal(goal_w)
    if not _spin_until(ex, lambda: driver.first_full_plan(t_goal, goal_w, tol) is not None,
                       120):
        raise RuntimeError(f'no full plan: {node.state.value} {node.last_error}')
    t_plan = driver.first_full_plan(t_goal, goal_w, tol)
    _spin_until(ex, lambda: node.state is State.RUNNING, 30)
    node.stats.reset()   # measure the running loop only
    t_run = time.monotonic()
    next_map = t_run + a.map_period if a.map_period > 0 else float('inf')
    while time.monotonic() - t_run < a.seconds:
        ex.spin_once(timeout_sec=0.01)
        if time.monotonic() >= next_map:
            driver.publish_map()
            next_map += a.map_period
    d = node.diagnostics_values()
    out = {k: d.get(k, '') for k in _FIGURES}
    out['seconds'] = f'{time.monotonic() - t_run:.1f}'
    out['maps_published'] = driver.n_maps
    t_goal2 = driver.send_goal(start_w)
    _spin_until(ex, lambda: driver.first_full_plan(t_goal2, start_w, tol) is not None, 120)
    t_plan2 = driver.first_full_plan(t_goal2, start_w, tol)
    out.update({
        'terrain': repr(terrain), 'goal_to_full_plan_s': round(t_plan - t_goal, 3),
        'node_start_to_first_plan_s': round(t_plan - t_node, 3),
        'second_goal_to_full_plan_s': None if t_plan2 is None else round(t_plan2 - t_goal2, 3),
        'peak_rss_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        'load_average_1min': f'{os.getloadavg()[0]:.2f}',
    })
    for n in (node, driver.node):
        n.destroy_node()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='loop_benchmark', description=__doc__.split('\n\n')[0])
    ap.add_argument('--planner', default='hybrid_apf_st')
    ap.add_argument('--terrain', default='seabed')
    ap.add_argument('--scenario', default='long', choices=tuple(SCENARIOS))
    ap.add_argument('--rate-hz', type=float, default=20.0)
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--start-delay', type=float, default=5.0,
                    help='seconds between node start and the first goal (default 5)')
    ap.add_argument('--map-period', type=float, default=0.0,
                    help='republish the map every this many seconds while driving (0: never)')
    ap.add_argument('--map-change', action='store_true',
                    help='alternate the republished map with a changed copy')
    ap.add_argument('--json', help='also write the figures to this JSON file')
    a = ap.parse_args(argv)
    rclpy.init()
    try:
        out = _measure(a)
    except RuntimeError as e:
        print(f'loop_benchmark: {e}', file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown()
    print(json.dumps(out, indent=2))
    if a.json:
        with open(a.json, 'w', encoding='utf-8') as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
