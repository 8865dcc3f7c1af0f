"""map_publisher as a process over DDS: bathymetry files on the metric grid, CRS on diagnostics,
and files that declare more than ``max_cells`` (at start-up and through set_parameters) refused
while the node keeps running. The ROS domain comes from the ``ros_domain`` fixture."""
from __future__ import annotations

from nav_msgs.msg import OccupancyGrid
from node_harness import NodeProcess, Probe
import numpy as np
from test_maps import huge_npy

from auv_planner_ros.core.maps import ETOPO_TILE, load_terrain
from auv_planner_ros.ros.conversions import terrain_from_occupancy_grid
from auv_planner_ros.ros.planner_node import MAP_QOS

EXE = 'map_publisher'
ERROR, WARN, OK = '2', '1', '0'


def test_map_publisher_serves_bathymetry_and_survives_huge_headers(tmp_path, ros_domain):
    bad = huge_npy(tmp_path / 'huge.npy')
    assert bad.stat().st_size == 145
    proc = NodeProcess(EXE, ros_domain, tmp_path, {'terrain': str(bad)})
    probe = Probe(ros_domain, EXE)
    maps: list[OccupancyGrid] = []
    probe.node.create_subscription(OccupancyGrid, 'map', maps.append, MAP_QOS)
    try:
        # start-up: refused before loading, reported, alive
        assert probe.wait_status(lambda s: s['_level'] == ERROR, 30.0), proc.output()
        st = probe.status()
        assert 'exceeds the limit' in st['last_error'] and 'huge.npy' in st['last_error']
        assert st['_message'].startswith('no map') and proc.alive()
        # a good bathymetry file through set_parameters: the metric grid arrives
        res = probe.set_parameters({'terrain': str(ETOPO_TILE), 'resolution': 20000.0,
                                    'operating_depth': 3700.0, 'clearance': 50.0})
        assert all(r.successful for r in res)
        assert probe.spin_until(lambda: bool(maps), 30.0), proc.output()
        want = load_terrain(ETOPO_TILE, resolution=20000.0, operating_depth=3700.0,
                            margin=50.0)
        got = terrain_from_occupancy_grid(maps[-1], tau=want.tau)
        assert got.shape == want.shape and maps[-1].info.resolution == want.resolution
        np.testing.assert_array_equal(got.unsafe, want.unsafe)
        assert (maps[-1].info.origin.position.x, maps[-1].info.origin.position.y) == \
            want.origin
        assert probe.wait_status(lambda s: s['_level'] == OK and 'crs' in s, 10.0)
        st = probe.status()
        assert st['crs'] == want.crs and st['frame_to_crs'] == 'identity'
        lat, lon = (float(v) for v in st['origin_lat_lon'].split())
        np.testing.assert_allclose([lon, lat], want.to_geographic([0.0, 0.0]), atol=1e-6)
        assert st['operating_depth_m'] == '3700'
        # the huge header again, now through set_parameters: the old map stays served
        probe.set_parameters({'terrain': str(bad)})
        assert probe.wait_status(lambda s: s['_level'] == WARN, 10.0), probe.status()
        assert 'still serving the previous map' in probe.status()['last_error']
        probe.spin_for(1.5)
        assert proc.alive() and probe.status()['crs'] == want.crs
    finally:
        probe.close()
        proc.stop()
    assert 'Traceback' not in proc.output()
