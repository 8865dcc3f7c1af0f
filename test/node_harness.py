"""Helpers of the node tests: start a console script in its own ROS domain, probe its topics.

Each test owns a ``ROS_DOMAIN_ID`` (from conftest's ``ros_domains``); the probe runs in its own
rclpy Context bound to that domain, so tests never hear each other.
"""
from __future__ import annotations

import math
from pathlib import Path
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
import numpy as np
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain
from auv_planner_ros.ros.launch import ChildProcess
from auv_planner_ros.ros.planner_node import MAP_QOS

BIN = Path(sys.executable).parent


def spin_until(executor: Any, pred: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``pred()`` holds or ``timeout`` seconds pass; the final verdict."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        executor.spin_once(timeout_sec=0.02)
    return pred()


class NodeProcess(ChildProcess):
    """A console script run as a subprocess with ``--ros-args -p`` overrides; it gets SIGTERM
    should the test process die, so none outlives a crashed or killed test run."""

    def __init__(self, exe: str, domain: int, log_dir: Path, params: dict[str, Any]) -> None:
        super().__init__(exe, params, domain_id=domain, log=log_dir / f'{exe}.log')
        self.exe = exe

    def stop(self, *, grace: float = 10.0) -> int:
        return super().stop(grace=grace)


class Probe:
    """A test node on a domain: publishes map and goals, records plan, cmd_vel, diagnostics."""

    def __init__(self, domain: int, target: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.target = target
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', 10)
        self.plans: list[PathMsg] = []
        self.cmds: list[tuple[float, Twist]] = []
        self.diags: list[DiagnosticArray] = []
        self.node.create_subscription(PathMsg, 'plan', self.plans.append, 10)
        self.node.create_subscription(
            Twist, 'cmd_vel', lambda m: self.cmds.append((time.monotonic(), m)), 100)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self.diags.append, 10)
        self.param_client = self.node.create_client(SetParameters, f'/{target}/set_parameters')

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, pred, timeout)

    def wait_for_target(self, timeout: float = 20.0) -> bool:
        """Until the node under test subscribes to goal_pose (it is up and discovered)."""
        return self.spin_until(lambda: self.goal_pub.get_subscription_count() > 0
                               and self.map_pub.get_subscription_count() > 0, timeout)

    def publish_map(self, terrain: Terrain) -> None:
        msg = occupancy_grid_from_terrain(terrain, stamp=self.node.get_clock().now().to_msg())
        self.map_pub.publish(msg)

    def publish_raw_map(self, msg: OccupancyGrid) -> None:
        self.map_pub.publish(msg)

    def send_goal(self, x: float, y: float, frame: str = 'map') -> None:
        g = PoseStamped()
        g.header.frame_id = frame
        g.header.stamp = self.node.get_clock().now().to_msg()
        g.pose.position.x = float(x)
        g.pose.position.y = float(y)
        g.pose.orientation.w = 1.0
        self.goal_pub.publish(g)

    def status(self) -> dict[str, str]:
        """Key/values of the newest diagnostics status ('' keys absent)."""
        if not self.diags:
            return {}
        st = self.diags[-1].status[0]
        d = {kv.key: kv.value for kv in st.values}
        d['_message'] = st.message
        d['_level'] = str(int.from_bytes(st.level, 'little') if isinstance(st.level, bytes)
                          else st.level)
        return d

    def wait_status(self, pred: Callable[[dict[str, str]], bool], timeout: float) -> bool:
        return self.spin_until(lambda: bool(self.diags) and pred(self.status()), timeout)

    def set_parameters(self, values: dict[str, Any], timeout: float = 10.0):
        assert self.param_client.wait_for_service(timeout_sec=timeout)
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        fut = self.param_client.call_async(req)
        self.spin_until(fut.done, timeout)
        assert fut.done(), 'set_parameters did not answer'
        return fut.result().results

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def plan_points(msg: PathMsg) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])


def cmd_rate(cmds: list[tuple[float, Twist]], t_from: float, t_to: float) -> float:
    n = sum(1 for t, _ in cmds if t_from <= t <= t_to)
    return n / max(t_to - t_from, 1e-9)


def obstacle_terrain(size: int = 40) -> Terrain:
    """A small seabed: a flat floor with a ridge across the middle that leaves a gap, and a
    smooth hill; start (3, 3) m and goal (size - 5, size - 5) m are safe and connected."""
    yy, xx = np.mgrid[0:size, 0:size]
    z = 0.2 + 0.3 * np.exp(-((xx - 28) ** 2 + (yy - 10) ** 2) / 30.0)
    z[size // 2 - 2:size // 2 + 2, 0:int(size * 0.65)] = 0.95
    return Terrain(np.clip(z, 0, 1), tau=0.6, name='ridge')


def settle(seconds: float = 0.0) -> None:
    time.sleep(seconds)


__all__ = ['NodeProcess', 'Probe', 'plan_points', 'cmd_rate', 'obstacle_terrain', 'math']
