"""The optional ``currents`` input of the planner nodes (``sensor_msgs/msg/Image``, ``32FC2``).

Each pixel is the water velocity (u, v) in m/s of the map cell with the same row and column
(row 0 first, as in the OccupancyGrid; see :func:`.conversions.currents_image`), with the same
width, height and frame as ``map``; QoS reliable and transient_local as ``map``, keeping the
last :data:`~core.current_drive.MAX_SNAPSHOTS` (:data:`CURRENTS_QOS`), so the latched field, or
the latched series of a time-varying one, from ``map_publisher`` or a replayed bag reaches a
node that starts later.

Each message is the field at its ``header.stamp``: the node keeps the last
:data:`~core.current_drive.MAX_SNAPSHOTS` (a same stamp replaces), and several make a
time-varying field, linear between stamps and held beyond them, read at the node's clock
(:class:`core.current_drive.CurrentsLink`). A message with a zero stamp is the field for all
time and replaces the kept ones (a publisher that sends one snapshot needs no stamp). The
messages are converted onto the map in use on the control tick (again when the map changes):
planners with ``cost`` time or energy plan in the field from now on (time-dependent), the
follower compensates drift, and the vehicle model (no odometry) drifts with it. It applies
from the next plan. A message that does not fit the map is refused with one line on
``diagnostics`` (``last_error``) and the node runs as in still water.
"""
from __future__ import annotations

from typing import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from .conversions import currents_from_image
from ..core.current_drive import CurrentsLink, MAX_SNAPSHOTS
from ..core.errors import CurrentsError
from ..core.terrain import Terrain

__all__ = ['CurrentsInput', 'CURRENTS_QOS']

# The map's QoS with room for a series of snapshots: a late subscriber gets them all.
CURRENTS_QOS = QoSProfile(depth=MAX_SNAPSHOTS, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class CurrentsInput:
    """Subscribes ``currents`` on ``node``; :meth:`update` converts onto the map in use."""

    def __init__(self, node: Node, link: CurrentsLink, report: Callable[[str], None]) -> None:
        self.link = link
        self._report = report
        self._msgs: list[tuple[float, Image]] = []  # (stamp s, message), stamp order
        self._done_for: tuple[int, int] | None = None
        self.rejected = 0
        link.clock = lambda: node.get_clock().now().nanoseconds * 1e-9
        node.create_subscription(Image, 'currents', self._on_msg, CURRENTS_QOS)

    def _on_msg(self, msg: Image) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp == 0.0:  # unstamped: the field for all time
            self._msgs = [(0.0, msg)]
        else:
            msgs = [(s, m) for s, m in self._msgs if s != stamp and s != 0.0]
            self._msgs = sorted(msgs + [(stamp, msg)], key=lambda sm: sm[0])[-MAX_SNAPSHOTS:]
        self._done_for = None

    def update(self, terrain: Terrain | None) -> None:
        """Convert the kept messages for this map unless already done."""
        if not self._msgs or terrain is None:
            return
        key = (id(self._msgs[-1][1]), id(terrain))
        if key == self._done_for:
            return
        self._done_for = key
        self.link.set(None)
        for stamp, msg in self._msgs:
            try:
                field = currents_from_image(msg, terrain)
            except CurrentsError as e:
                self.rejected += 1
                self._report(f'currents rejected: {e}')
                continue
            if stamp == 0.0:
                self.link.set(field)
            else:
                self.link.add(field, stamp)
