"""``map_publisher``: a terrain file or built-in terrain as ``map`` (nav_msgs/OccupancyGrid).

Publishes with Nav2 map_server's QoS (reliable, transient_local, depth 1), so a planner that
starts later still receives the map. ``terrain`` is any path ``core.maps.load_terrain`` reads
(``.npy``/``.npz``, NetCDF ``.nc``, GeoTIFF ``.tif``, map_server ``.yaml``, MovingAI ``.map``,
images) or a built-in name: ``seabed``, ``seabed:SEED``, ``etopo``. Bathymetry (NetCDF,
GeoTIFF, ETOPO) is reprojected onto square metric cells of ``resolution`` metres (0: the
finest spacing of the source) and made unsafe above ``-(operating_depth - clearance)``; its
map frame is the projected CRS, which ``diagnostics`` states with the latitude/longitude of
cell (0, 0). For other formats ``resolution`` overrides the file's cell size; ``origin``
moves the map frame (non-empty); ``tau`` re-thresholds the terrain (``-1`` keeps the file's).
A file declaring more than ``max_cells`` cells is refused before it is read; any failure to
load is logged and reported on ``diagnostics`` (level ERROR, or WARN while an older map is
still served) and the node keeps running. Cell values are
elevation x 100, nudged so the unsafe mask at the terrain's tau survives the rounding; give the
planner nodes the same ``tau``. ``publish_period`` 0 publishes once (latched); > 0 republishes
with a fresh stamp every that many seconds. ``currents`` adds the ``currents`` topic: a steady
field as one message; a time-varying one (the double gyre with a period, a NetCDF time series)
as one snapshot, or with ``currents_step`` > 0 as a series of
:data:`~core.current_drive.MAX_SNAPSHOTS` snapshots ``currents_step`` s apart, each stamped with
its field time (now, now + step, ...; the field's clock starts at the load), which the planner
nodes blend into a time-varying field. See ``msg_docs/map_publisher.md``.
"""
from __future__ import annotations

from dataclasses import dataclass
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import Image

from .conversions import currents_image, occupancy_grid_from_terrain
from .currents_input import CURRENTS_QOS
from .params import ParameterTable
from .planner_node import MAP_QOS, run_node
from ..core.current_drive import MAX_SNAPSHOTS
from ..core.currents import CurrentField, parse_currents
from ..core.georef import MAX_CELLS
from ..core.maps import load_terrain
from ..core.params import param, param_specs
from ..core.terrain import Terrain

__all__ = ['MapPublisherNode', 'MapPublisherConfig', 'main']


@dataclass(frozen=True)
class MapPublisherConfig:
    terrain: str = param('seabed', 'terrain file (npy, npz, NetCDF nc, GeoTIFF tif, map_server '
                         'yaml, MovingAI map, pgm/png) or built-in name: seabed, seabed:SEED, '
                         'etopo')
    frame_id: str = param('map', 'frame of the published map')
    resolution: float = param(0.0, 'cell size (m): bathymetry is resampled to it (0: the '
                              "finest spacing of the source), other maps take it (0 keeps "
                              "the file's)", low=0.0, high=1e6)
    origin: list = param([], '[x, y] world position (m) of cell (0, 0); empty keeps the '
                         "terrain's own")
    tau: float = param(-1.0, 'unsafe threshold to apply to the terrain; -1 keeps its own',
                       low=-1.0, high=0.999)
    size: int = param(0, "grid size of the built-in seabed (cells); 0 = the paper's 992",
                      low=0, high=8192)
    operating_depth: float = param(0.0, 'bathymetry: vehicle depth below the surface (m); 0 '
                                   "takes the file's (else the depth leaving ~27 % unsafe)",
                                   low=0.0, high=12000.0)
    clearance: float = param(-1.0, 'bathymetry: clearance kept above the seabed (m); -1 takes '
                             "the file's (else 50)", low=-1.0, high=12000.0)
    projection: str = param('laea', 'bathymetry: local metric projection of a '
                            'longitude/latitude tile: laea (Lambert azimuthal equal-area at the '
                            'tile centre), aeqd, tmerc, utm, or a CRS string (EPSG:32725)')
    max_cells: int = param(MAX_CELLS, 'largest grid a file may declare (cells); larger files '
                           'are refused before they are read', low=4, high=2**31 - 1)
    publish_period: float = param(0.0, 'seconds between republications; 0 publishes once '
                                  '(latched)', low=0.0, high=86400.0)
    currents: str = param('', 'ocean currents to publish on `currents` (sensor_msgs/Image '
                          '32FC2 on the map grid): uniform:SPEED:DIRECTION_DEG, shear:SPEED, '
                          'vortex:SPEED[:RADIUS[:X:Y]], double_gyre:AMPLITUDE[:PERIOD_S'
                          '[:START_S]] or a NetCDF file; empty: none')
    currents_step: float = param(0.0, 'seconds between the published snapshots of a '
                                 'time-varying current: each publication sends 8, stamped '
                                 'now, now + step, ... with the field at those times (its '
                                 'clock starts at the load); 0: one snapshot, the field now',
                                 low=0.0, high=86400.0)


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
        self.currents_pub = self.create_publisher(Image, 'currents', CURRENTS_QOS)
        self.currents: CurrentField | None = None
        self._currents_t0 = 0  # ns on the node clock: time 0 of the field
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.terrain: Terrain | None = None
        self.msg: OccupancyGrid | None = None
        self.publications = 0
        self.loads = 0
        self.load_failures = 0
        self.last_error = ''
        self._timer = None
        self._given = terrain
        self._load()
        self._schedule()
        self.create_timer(1.0, self.publish_diagnostics)

    def _read(self, cfg: dict[str, Any]) -> Terrain:
        if self._given is not None:
            return self._given
        opts: dict[str, Any] = {'max_cells': cfg['max_cells'], 'projection': cfg['projection']}
        if cfg['size']:
            opts['size'] = cfg['size']
        if cfg['resolution'] > 0:
            opts['resolution'] = cfg['resolution']
        if cfg['operating_depth'] > 0:
            opts['operating_depth'] = cfg['operating_depth']
        if cfg['clearance'] >= 0:
            opts['margin'] = cfg['clearance']
        return load_terrain(cfg['terrain'], **opts)

    def _load(self) -> None:
        cfg = self.params.values()
        try:
            t = self._read(cfg)
            if cfg['tau'] > 0:
                t = t.with_tau(cfg['tau'])
            res = t.resolution if t.georeferenced else (cfg['resolution'] or t.resolution)
            if res != t.resolution or cfg['origin']:
                t = Terrain(t.elevation, tau=t.tau, resolution=res,
                            origin=cfg['origin'] or t.origin, name=t.name, crs=t.crs,
                            geotransform=t.geotransform, operating_depth=t.operating_depth)
            msg = occupancy_grid_from_terrain(t, frame_id=cfg['frame_id'])
            currents = parse_currents(cfg['currents'], t) if cfg['currents'] else None
        except Exception as e:  # noqa: BLE001 - a node keeps serving whatever the file did
            self.load_failures += 1
            self.last_error = f'cannot load terrain {cfg["terrain"]!r}: {type(e).__name__}: {e}'
            if self.terrain is not None:
                self.last_error += ' (still serving the previous map)'
            self.get_logger().error(self.last_error)
            self.publish_diagnostics()
            return
        self.terrain = t
        self.msg = msg
        self.currents = currents
        self._currents_t0 = self.get_clock().now().nanoseconds
        self.loads += 1
        self.last_error = ''
        self.get_logger().info(f'terrain {t!r} ready on {self.pub.topic_name}')
        self.publish()
        self.publish_diagnostics()

    def diagnostics_values(self) -> dict[str, str]:
        vals: dict[str, Any] = {'terrain': self.params.get('terrain'),
                                'currents': self.params.get('currents') or 'none',
                                'last_error': self.last_error, 'loads': self.loads,
                                'load_failures': self.load_failures,
                                'publications': self.publications}
        t = self.terrain
        if t is not None:
            vals['map'] = f'{t.width}x{t.height} @ {t.resolution:g} m, tau {t.tau:g}'
            vals['origin_m'] = f'{t.origin[0]:.3f} {t.origin[1]:.3f}'
            vals['crs'] = t.crs or 'none (not georeferenced)'
            if t.georeferenced:
                lon, lat = t.to_geographic([0.0, 0.0])
                vals['origin_lat_lon'] = f'{lat:.7f} {lon:.7f}'
                vals['frame_to_crs'] = ('identity' if t.to_crs([0.0, 0.0]).tolist()
                                        == list(t.origin) else 'shifted by origin')
            if t.operating_depth is not None:
                vals['operating_depth_m'] = f'{t.operating_depth:g}'
        return {k: str(v) for k, v in vals.items()}

    def publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: map'
        st.hardware_id = 'map_publisher'
        if self.terrain is None:
            st.level = DiagnosticStatus.ERROR
        elif self.last_error:
            st.level = DiagnosticStatus.WARN
        else:
            st.level = DiagnosticStatus.OK
        state = 'serving' if self.terrain is not None else 'no map'
        st.message = state + (f': {self.last_error}' if self.last_error else '')
        st.values = [KeyValue(key=k, value=v) for k, v in self.diagnostics_values().items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)

    def publish(self) -> None:
        if self.msg is None:
            return
        now = self.get_clock().now().to_msg()
        self.msg.header.stamp = now
        self.msg.info.map_load_time = now
        self.pub.publish(self.msg)
        if self.currents is not None:
            for msg in self.currents_series(self.get_clock().now().nanoseconds):
                self.currents_pub.publish(msg)
        self.publications += 1

    def currents_series(self, now_ns: int) -> list[Image]:
        """The ``currents`` messages of one publication at ``now_ns``: the field now, then with
        ``currents_step`` (time-varying fields) the field every step after, each stamped with
        its time."""
        field = self.currents
        step = self.params.get('currents_step')
        count = MAX_SNAPSHOTS if step > 0 and not field.steady else 1
        out = []
        for i in range(count):
            at_ns = now_ns + int(round(i * step * 1e9))
            msg = currents_image(field.at((at_ns - self._currents_t0) * 1e-9),
                                 frame_id=self.params.get('frame_id'))
            msg.header.stamp = Time(nanoseconds=at_ns).to_msg()
            out.append(msg)
        return out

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
