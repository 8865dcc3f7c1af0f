"""The optional ``currents`` input of the planner nodes (``sensor_msgs/msg/Image``, ``32FC2``).

Each pixel is the water velocity (u, v) in m/s of the map cell with the same row and column
(row 0 first, as in the OccupancyGrid; see :func:`.conversions.currents_image`), with the same
width, height and frame as ``map``; QoS as ``map`` (reliable, transient_local, depth 1), so a
latched field from ``map_publisher`` or a replayed bag reaches a node that starts later.

The latest message is converted onto the map in use on the control tick (again when the map
changes) and handed to :class:`core.current_drive.CurrentsLink`: planners with ``cost`` time
or energy plan in it, the follower compensates drift, and the vehicle model (no odometry)
drifts with it. It applies from the next plan. A message that does not fit the map is refused
with one line on ``diagnostics`` (``last_error``) and the node runs as in still water.
"""
from __future__ import annotations

from typing import Callable

from rclpy.node import Node
from sensor_msgs.msg import Image

from .conversions import currents_from_image
from ..core.current_drive import CurrentsLink
from ..core.errors import CurrentsError
from ..core.terrain import Terrain

__all__ = ['CurrentsInput']


class CurrentsInput:
    """Subscribes ``currents`` on ``node``; :meth:`update` converts onto the map in use."""

    def __init__(self, node: Node, link: CurrentsLink, report: Callable[[str], None]) -> None:
        from .planner_node import MAP_QOS  # the map's QoS (imported late: no import cycle)

        self.link = link
        self._report = report
        self._msg: Image | None = None
        self._done_for: tuple[int, int] | None = None
        self.rejected = 0
        node.create_subscription(Image, 'currents', self._on_msg, MAP_QOS)

    def _on_msg(self, msg: Image) -> None:
        self._msg = msg
        self._done_for = None

    def update(self, terrain: Terrain | None) -> None:
        """Convert the latest message for this map unless already done."""
        if self._msg is None or terrain is None:
            return
        key = (id(self._msg), id(terrain))
        if key == self._done_for:
            return
        self._done_for = key
        try:
            self.link.set(currents_from_image(self._msg, terrain))
        except CurrentsError as e:
            self.rejected += 1
            self.link.set(None)
            self._report(f'currents rejected: {e}')
