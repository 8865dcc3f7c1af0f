"""``map_publisher``: a terrain file or built-in terrain as ``map`` (nav_msgs/OccupancyGrid).

Publishes with Nav2 map_server's QoS (reliable, transient_local, depth 1), so a planner that
starts later still receives the map. ``terrain`` is any path ``core.maps.load_terrain`` reads
(``.npy``/``.npz``, map_server ``.yaml``, MovingAI ``.map``, images) or a built-in name:
``seabed``, ``seabed:SEED``, ``etopo``. ``resolution`` / ``origin`` override the file's when set
(> 0 / non-empty); ``tau`` re-thresholds the terrain (``-1`` keeps the file's). Cell values are
elevation x 100, nudged so the unsafe mask at the terrain's tau survives the rounding; give the
planner nodes the same ``tau``. ``publish_period`` 0 publishes once (latched); > 0 republishes
with a fresh stamp every that many seconds. See ``msg_docs/map_publisher.md``.
"""
from __future__ import annotations

from dataclasses import dataclass
import sys
from typing import Any

from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from .conversions import occupancy_grid_from_terrain
from .params import ParameterTable
from .planner_node import MAP_QOS, run_node
from ..core.errors import AuvPlannerError
from ..core.maps import load_terrain
from ..core.params import param, param_specs
from ..core.terrain import Terrain

__all__ = ['MapPublisherNode', 'MapPublisherConfig', 'main']


@dataclass(frozen=True)
class MapPublisherConfig:
    terrain: str = param('seabed', 'terrain file (npy, npz, map_server yaml, MovingAI map, '
                         'pgm/png) or built-in name: seabed, seabed:SEED, etopo')
    frame_id: str = param('map', 'frame of the published map')
    resolution: float = param(0.0, "cell size (m); 0 keeps the terrain's own", low=0.0,
                              high=1e6)
    origin: list = param([], '[x, y] world position (m) of cell (0, 0); empty keeps the '
                         "terrain's own")
    tau: float = param(-1.0, 'unsafe threshold to apply to the terrain; -1 keeps its own',
                       low=-1.0, high=0.999)
    size: int = param(0, "grid size of the built-in seabed (cells); 0 = the paper's 992",
                      low=0, high=8192)
    publish_period: float = param(0.0, 'seconds between republications; 0 publishes once '
                                  '(latched)', low=0.0, high=86400.0)


class MapPublisherNode(Node):
    """Loads the terrain once, publishes it on ``map``; reloads when ``terrain`` changes."""

    def __init__(self, node_name: str = 'map_publisher', *, terrain: Terrain | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = ParameterTable(self)
        self.params.declare(param_specs(MapPublisherConfig))
        self.params.add_check('origin', lambda v: '' if len(v) in (0, 2) else
                              f'must be [] or [x, y], got {len(v)} values')
        self.params.add_check('tau', lambda v: '' if v == -1.0 or 0.0 < v < 1.0 else
                              'must be -1 (keep) or in (0, 1)')
        self.params.on_change(self._on_change)
        self.pub = self.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.terrain: Terrain | None = None
        self.msg: OccupancyGrid | None = None
        self.publications = 0
        self._timer = None
        self._given = terrain
        self._load()
        self._schedule()

    def _load(self) -> None:
        cfg = self.params.values()
        try:
            if self._given is not None:
                t = self._given
            else:
                opts = {'size': cfg['size']} if cfg['size'] else {}
                t = load_terrain(cfg['terrain'], **opts)
            if cfg['tau'] > 0:
                t = t.with_tau(cfg['tau'])
            if cfg['resolution'] > 0 or cfg['origin']:
                t = Terrain(t.elevation, tau=t.tau,
                            resolution=cfg['resolution'] or t.resolution,
                            origin=cfg['origin'] or t.origin, name=t.name)
        except (AuvPlannerError, ValueError, OSError) as e:
            self.get_logger().error(f'cannot load terrain {cfg["terrain"]!r}: {e}')
            return
        self.terrain = t
        self.msg = occupancy_grid_from_terrain(t, frame_id=cfg['frame_id'])
        self.get_logger().info(f'terrain {t!r} ready on {self.pub.topic_name}')
        self.publish()

    def publish(self) -> None:
        if self.msg is None:
            return
        now = self.get_clock().now().to_msg()
        self.msg.header.stamp = now
        self.msg.info.map_load_time = now
        self.pub.publish(self.msg)
        self.publications += 1

    def _schedule(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        period = self.params.get('publish_period')
        if period > 0:
            self._timer = self.create_timer(period, self.publish)

    def _on_change(self, changed: dict[str, Any]) -> None:
        if set(changed) - {'publish_period'}:
            self._given = None if 'terrain' in changed else self._given
            self._load()
        if 'publish_period' in changed:
            self._schedule()


def main(args: list[str] | None = None) -> int:
    return run_node(MapPublisherNode, args)


if __name__ == '__main__':
    sys.exit(main())
