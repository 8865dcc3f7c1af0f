"""auv_planner_ros: AUV path planning over seabed elevation grids, as a ROS 2 Jazzy package.

`core/` is ROS-free (terrain, maps, planners, metrics, learning, benchmark); `ros/` holds thin
rclpy nodes over it; `bag/` reads and writes rosbag2-layout MCAP bags.
"""
__version__ = '0.1.0'

from . import _numba_cache  # noqa: E402

_numba_cache.refresh()
