"""The map thread's take (``ros.map_take``): the bytes rclpy would have handed the executor,
taken without it, and a subscription the executor never runs."""
from __future__ import annotations

import time

from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message

from auv_planner_ros.core.seabed import generate_seabed
from auv_planner_ros.ros.conversions import map_from_cdr, occupancy_grid_from_terrain
from auv_planner_ros.ros.map_take import NeverExecuted, SerializedTake
from auv_planner_ros.ros.planner_node import MAP_QOS

if not SerializedTake.available():  # pragma: no cover - depends on the ROS install
    pytest.skip('rcl cannot be bound through ctypes here', allow_module_level=True)


def test_the_map_thread_takes_the_newest_map_and_the_executor_never_does(ros_domains):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domains.take())
    try:
        node = rclpy.create_node('map_take_test', context=ctx)
        called = []
        sub = node.create_subscription(OccupancyGrid, 'map', called.append, MAP_QOS,
                                       raw=True, callback_group=NeverExecuted())
        take = SerializedTake(sub)
        pub = node.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        assert take.take() is None          # nothing published yet
        maps = [occupancy_grid_from_terrain(generate_seabed(size=64, seed=s)) for s in (1, 2)]
        for m in maps:
            pub.publish(m)

        def cells(raw) -> np.ndarray:
            return map_from_cdr(raw)[1].view(np.int8)

        newest = np.frombuffer(maps[-1].data, dtype=np.int8)
        last = None
        end = time.monotonic() + 20.0
        while (last is None or not np.array_equal(cells(last), newest)) and \
                time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
            got = take.take()
            if got is not None:
                last = bytes(got)
        # the newest map (a depth-1 history keeps no older one once it arrived), as a raw
        # callback would get it (CDR alignment padding aside: rclpy leaves it uninitialised)
        assert last is not None and len(last) == len(serialize_message(maps[-1]))
        header, got_cells = map_from_cdr(last)
        assert (header.info.width, header.info.height) == (64, 64)
        np.testing.assert_array_equal(got_cells.view(np.int8), newest)
        assert take.taken >= 1 and take.take() is None
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)
        assert called == []                 # the executor never ran the subscription
        take.close()
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
