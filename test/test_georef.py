"""Georeferenced bathymetry: NetCDF/GeoTIFF readers, the metric grid, lat/lon in and out."""
from __future__ import annotations

import json

import numpy as np
from pyproj import Geod
import pytest

from auv_planner_ros.cli import main
from auv_planner_ros.core.bathymetry import read_bathymetry
from auv_planner_ros.core.errors import MapFormatError
from auv_planner_ros.core.georef import finest_spacing, read_geojson_lines
from auv_planner_ros.core.maps import ETOPO_NPZ, ETOPO_TILE, load_terrain

xr = pytest.importorskip('xarray')
rasterio = pytest.importorskip('rasterio')

GEOD = Geod(ellps='WGS84')


@pytest.fixture(scope='module')
def etopo():
    return load_terrain('etopo')


def _grid_metres(t, a_lonlat, b_lonlat) -> float:
    p = t.from_geographic(np.array([a_lonlat, b_lonlat], dtype=float))
    return float(np.hypot(*(p[1] - p[0])) * t.resolution)


def _geod(a, b) -> float:
    return float(GEOD.inv(a[0], a[1], b[0], b[1])[2])


# ----------------------------------------------------------------------------- real tiles
@pytest.mark.parametrize('name', ['depth_pixel', 'HI_topo_02', 'FR_IT'])
def test_shared_tiles_load_from_netcdf_as_their_npz_copies(shared_dir, name):
    base = shared_dir / 'data' / 'bathymetry' / name
    nc = read_bathymetry(base.with_suffix('.nc'))
    d = np.load(base.with_suffix('.npz'))
    metres = d['z'] * float(d['scale_factor']) * (1000.0 if name == 'HI_topo_02' else 1.0)
    np.testing.assert_array_equal(nc.values, metres)
    npz = read_bathymetry(base.with_suffix('.npz'))
    np.testing.assert_array_equal(npz.values, nc.values)
    assert npz.transform == pytest.approx(nc.transform, abs=1e-12)
    t = load_terrain(base.with_suffix('.nc'))
    assert t.georeferenced and 0.05 < t.unsafe.mean() < 0.95
    assert t.resolution == pytest.approx(finest_spacing(nc))
    # the NetCDF and the npz copy give the same metric terrain
    np.testing.assert_array_equal(load_terrain(base.with_suffix('.npz')).unsafe, t.unsafe)


def test_shipped_tile_is_the_netcdf_original(shared_dir):
    assert ETOPO_TILE.suffix == '.nc' and ETOPO_TILE.stat().st_size < 1_000_000
    assert (ETOPO_TILE.parent / 'LICENSE-etopo.txt').is_file()
    ours = read_bathymetry(ETOPO_TILE)
    original = read_bathymetry(shared_dir / 'data' / 'bathymetry' / 'depth_pixel.nc')
    np.testing.assert_array_equal(ours.values, original.values[:, 150:900])
    from scipy import ndimage
    d = np.load(ETOPO_NPZ)  # the older 992 x 992 copy is this cut, resampled, in 5 m units
    zoomed = ndimage.zoom(ours.values, 992 / 750, order=1)
    np.testing.assert_array_equal(np.rint(zoomed / 5.0).astype(np.int16), d['z'])


def test_etopo_builtin_is_metric_and_georeferenced(etopo):
    assert etopo.name == 'etopo' and etopo.crs.startswith('+proj=laea')
    assert etopo.operating_depth == 3750.0
    # the finest spacing of the 2' source: a minute of longitude at the southern row
    lat = -30.0 + 1.0 / 60
    dx = GEOD.inv(-12.5, lat, -12.5 + 2.0 / 60, lat)[2]
    assert etopo.resolution == pytest.approx(dx, rel=1e-9)
    assert 0.15 < etopo.unsafe.mean() < 0.35
    deeper = load_terrain('etopo', operating_depth=4500.0)
    assert deeper.unsafe.mean() > etopo.unsafe.mean()


def test_distances_match_the_geodesic_across_the_tile(etopo):
    """E-W, N-S and diagonal lines across the whole tile against pyproj's WGS84 geodesic."""
    errors = {}
    for lat in (-29.5, -26.5, -23.5, -17.5, -11.5, -8.5, -5.5):
        a, b = (-24.5, lat), (-0.5, lat)
        errors[f'EW {lat}'] = _grid_metres(etopo, a, b) / _geod(a, b) - 1
    for lon in (-24.5, -18.5, -12.5, -6.5, -0.5):
        a, b = (lon, -29.5), (lon, -5.5)
        errors[f'NS {lon}'] = _grid_metres(etopo, a, b) / _geod(a, b) - 1
    for a, b in (((-24.5, -29.5), (-0.5, -5.5)), ((-24.5, -5.5), (-0.5, -29.5))):
        errors[f'diagonal {a}'] = _grid_metres(etopo, a, b) / _geod(a, b) - 1
    assert max(abs(e) for e in errors.values()) < 0.005, errors
    # the azimuthal equidistant alternative is exact through the centre, 0.8 % at the edges
    aeqd = load_terrain('etopo', projection='aeqd', resolution=10000.0)
    a, b = (-24.5, -17.5), (-0.5, -17.5)
    assert abs(_grid_metres(aeqd, a, b) / _geod(a, b) - 1) < 1e-4
    a, b = (-24.5, -29.5), (-0.5, -29.5)
    assert 0.007 < _grid_metres(aeqd, a, b) / _geod(a, b) - 1 < 0.0085


def test_round_trip_lat_lon_grid(etopo):
    pts = np.array([[0.0, 0.0], [100.0, 200.0], [433.0, 512.0], [868.0, 875.0]])
    lonlat = etopo.to_geographic(pts)
    back = etopo.from_geographic(lonlat)
    np.testing.assert_allclose(back, pts, atol=1e-6)
    np.testing.assert_allclose(etopo.to_geographic(back), lonlat, atol=1e-6)
    # the map frame is the CRS: world metres of a grid point are its CRS coordinates
    np.testing.assert_allclose(etopo.to_world(pts), etopo.to_crs(pts))
    # the projection is centred on the tile: its centre is the CRS origin
    centre = etopo.from_geographic([[-12.5, -17.5]])
    np.testing.assert_allclose(etopo.to_crs(centre), [[0.0, 0.0]], atol=1e-6)


# ----------------------------------------------------------------------------- CF variants
def _dataset(z, lat, lon, *, name='z', dims=('lat', 'lon'), units='m', **var_attrs):
    coords = {'lat': ('lat', lat, {'units': 'degrees_north'}),
              'lon': ('lon', lon, {'units': 'degrees_east'})}
    data = z if dims == ('lat', 'lon') else z.T
    return xr.Dataset({name: (dims, data, dict(units=units, **var_attrs))}, coords=coords)


@pytest.fixture(scope='module')
def base_tile(tmp_path_factory):
    """A 2 x 2.5 degree synthetic tile (lat 40..42) with a ridge, and its terrain."""
    lat = 40.0 + (np.arange(48) + 0.5) / 24
    lon = 10.0 + (np.arange(60) + 0.5) / 24
    yy, xx = np.meshgrid(lat, lon, indexing='ij')
    z = -3000.0 + 2500.0 * np.exp(-((xx - 11.2) ** 2) / 0.1) + 200.0 * (yy - 41)
    z = np.round(z)
    path = tmp_path_factory.mktemp('cf') / 'base.nc'
    _dataset(z, lat, lon).to_netcdf(path)
    t = load_terrain(path, operating_depth=2000.0, margin=0.0)
    return z, lat, lon, t


def _variant(kind, z, lat, lon):
    if kind == 'descending_lat':
        return _dataset(z[::-1], lat[::-1], lon), {}
    if kind == 'fill_value':
        ds = _dataset(z, lat, lon)
        ds['z'].values[10, 10] = np.nan
        return ds, {'z': {'_FillValue': -32768.0, 'dtype': 'int16'}}
    if kind == 'km_units':
        return _dataset(z / 1000.0, lat, lon, units='km'), {}
    if kind == 'scale_offset':
        return _dataset(z, lat, lon), {'z': {'dtype': 'int16', 'scale_factor': 0.5,
                                             'add_offset': -2000.0}}
    if kind == 'elevation_name':
        return _dataset(z, lat, lon, name='elevation'), {}
    if kind == 'band1_lon_lat_order':
        return _dataset(z, lat, lon, name='Band1', dims=('lon', 'lat')), {}
    if kind == 'xy_degrees':
        ds = _dataset(z, lat, lon).rename({'lat': 'y', 'lon': 'x'})
        return ds, {}
    if kind == 'xy_degrees_x_first':
        ds = _dataset(z, lat, lon, dims=('lon', 'lat')).rename({'lat': 'y', 'lon': 'x'})
        return ds, {}
    if kind == 'positive_down':
        return _dataset(-z, lat, lon, name='depth', positive='down'), {}
    raise AssertionError(kind)


@pytest.mark.parametrize('kind', ['descending_lat', 'fill_value', 'km_units', 'scale_offset',
                                  'elevation_name', 'band1_lon_lat_order', 'xy_degrees',
                                  'xy_degrees_x_first', 'positive_down'])
def test_cf_variants_load_to_the_same_terrain(tmp_path, base_tile, kind):
    z, lat, lon, t = base_tile
    ds, enc = _variant(kind, z, lat, lon)
    path = tmp_path / f'{kind}.nc'
    ds.to_netcdf(path, encoding=enc)
    v = load_terrain(path, operating_depth=2000.0, margin=0.0)
    assert v.shape == t.shape and v.resolution == pytest.approx(t.resolution)
    assert v.crs == t.crs
    np.testing.assert_allclose(v.geotransform, t.geotransform, atol=1e-6)
    g = read_bathymetry(path)
    if kind == 'fill_value':
        assert np.isnan(g.values).sum() == 1   # the hole is read as no data ...
        assert (v.unsafe != t.unsafe).sum() <= 4   # ... and filled from its neighbours
    else:
        np.testing.assert_array_equal(v.unsafe, t.unsafe)


def test_projected_netcdf_and_geotiff_keep_their_crs(tmp_path):
    from rasterio.transform import from_origin
    z = np.full((30, 40), -2000.0)
    z[10:20, 15:25] = -100.0
    # UTM 33N, 100 m north-up pixels: kept as they are, rows flipped so row 0 is south
    tif = tmp_path / 'utm.tif'
    with rasterio.open(tif, 'w', driver='GTiff', height=30, width=40, count=1,
                       dtype='float32', crs='EPSG:32633',
                       transform=from_origin(500000.0, 4500000.0, 100.0, 100.0)) as dst:
        dst.write(z.astype(np.float32), 1)
    t = load_terrain(tif, operating_depth=1000.0, margin=0.0)
    assert t.crs == 'EPSG:32633' and t.shape == (30, 40) and t.resolution == 100.0
    assert t.origin == pytest.approx((500050.0, 4500000.0 - 2950.0))
    np.testing.assert_array_equal(t.unsafe, z[::-1] > -1000.0)
    lon, lat = t.to_geographic([0.0, 0.0])
    assert 15.0 < lon < 15.01 and 40.6 < lat < 40.7  # UTM 33N: central meridian 15 E
    # the same grid as NetCDF x/y with a CF grid_mapping
    from pyproj import CRS
    x = 500050.0 + 100.0 * np.arange(40)
    y = 4500000.0 - 50.0 - 100.0 * np.arange(30)
    ds = xr.Dataset({'z': (('y', 'x'), z, {'units': 'm', 'grid_mapping': 'crs'}),
                     'crs': ((), 0, CRS('EPSG:32633').to_cf())},
                    coords={'x': ('x', x, {'standard_name': 'projection_x_coordinate'}),
                            'y': ('y', y, {'standard_name': 'projection_y_coordinate'})})
    ds.to_netcdf(tmp_path / 'utm.nc')
    n = load_terrain(tmp_path / 'utm.nc', operating_depth=1000.0, margin=0.0)
    assert n.crs == 'EPSG:32633' and n.origin == pytest.approx(t.origin)
    np.testing.assert_array_equal(n.unsafe, t.unsafe)


def test_geotiff_written_by_rasterio_loads_to_the_same_mask(tmp_path):
    from rasterio.transform import from_origin
    g = read_bathymetry(ETOPO_TILE)
    dlon, _, lon0, _, dlat, lat0 = g.transform
    tif = tmp_path / 'etopo.tif'
    north_up = g.values[::-1]
    north_edge = lat0 + dlat * (g.values.shape[0] - 0.5)
    with rasterio.open(tif, 'w', driver='GTiff', height=north_up.shape[0],
                       width=north_up.shape[1], count=1, dtype='int16', crs='EPSG:4326',
                       nodata=-32768,
                       transform=from_origin(lon0 - dlon / 2, north_edge, dlon, dlat)) as dst:
        dst.write(north_up.astype(np.int16), 1)
        dst.update_tags(operating_depth=3750.0, margin=100.0)
    t = load_terrain(tif)
    ref = load_terrain('etopo')
    assert t.shape == ref.shape and t.crs == ref.crs
    np.testing.assert_array_equal(t.unsafe, ref.unsafe)


# ----------------------------------------------------------------------------- output
def test_plan_geojson_and_waypoints_reproject_onto_the_plan(tmp_path, capsys):
    gj, wp, cells = tmp_path / 'p.geojson', tmp_path / 'w.csv', tmp_path / 'p.csv'
    args = ['plan', '--planner', 'astar', '--terrain', 'etopo', '--resolution', '25000',
            '--lonlat', '--start', '-20', '-25', '--goal', '-22', '-8', '--geojson', str(gj),
            '--waypoints', str(wp), '--save-path', str(cells), '--speed', '2']
    assert main(args) == 0
    t = load_terrain('etopo', resolution=25000.0)
    path = np.loadtxt(cells, delimiter=',', skiprows=1)
    doc = json.loads(gj.read_text())
    props = doc['features'][0]['properties']
    assert props['planner'] == 'astar' and props['success'] is True
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) * t.resolution
    assert props['length_m'] == pytest.approx(length)
    assert props['duration_s'] == pytest.approx(length / 2.0)
    (line,) = read_geojson_lines(gj)
    back = t.from_geographic(line)
    np.testing.assert_allclose(back, path, atol=1e-5)
    assert [t.nearest_cell(p) for p in back] == [t.nearest_cell(p) for p in path]
    rows = np.loadtxt(wp, delimiter=',', skiprows=1)
    assert wp.read_text().splitlines()[0] == 'lat,lon,depth'
    np.testing.assert_allclose(rows[:, [1, 0]], line, atol=1e-8)
    assert np.all(rows[:, 2] == 3750.0)
    np.testing.assert_allclose(t.from_geographic(line[[0, -1]]),
                               t.from_geographic([[-20.0, -25.0], [-22.0, -8.0]]), atol=1e-6)


# ----------------------------------------------------------------------------- bad input
def _nc(tmp_path, name, ds):
    p = tmp_path / name
    ds.to_netcdf(p)
    return p


def _bad_inputs(tmp_path):
    z = np.full((4, 5), -1000.0)
    z[1, 1] = -10.0
    lat, lon = np.arange(4.0), np.arange(5.0)
    out = {'no recognisable coordinates': _nc(
        tmp_path, 'nocoords.nc', xr.Dataset({'z': (('a', 'b'), z)}))}
    tif = tmp_path / 'nocrs.tif'
    with rasterio.open(tif, 'w', driver='GTiff', height=4, width=5, count=1,
                       dtype='float32') as dst:
        dst.write(z.astype(np.float32), 1)
    out['no CRS'] = tif
    out['antimeridian'] = _nc(tmp_path, 'wrap.nc',
                              _dataset(z, lat, np.array([178.0, 179.0, 180.0, -179.0, -178.0])))
    out['pole'] = _nc(tmp_path, 'pole.nc', _dataset(z, np.array([88.5, 89.0, 89.5, 90.0]), lon))
    out['fill value'] = _nc(tmp_path, 'fill.nc', _dataset(np.full((4, 5), np.nan), lat, lon))
    return out


def test_bad_georeferenced_input_is_one_line_naming_file_and_problem(tmp_path, capsys):
    for problem, path in _bad_inputs(tmp_path).items():
        assert main(['terrain', str(path), '--out', str(tmp_path / 'x.png')]) == 1, problem
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and 'Traceback' not in err, err
        assert str(path) in err and problem in err, err
    with pytest.raises(MapFormatError, match='no CRS'):
        load_terrain(tmp_path / 'nocrs.tif')


def test_replay_eval_writes_geojson_of_recorded_bathymetry(tmp_path, capsys):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from auv_planner_ros.bag.writer import BagWriter
    from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain

    t = load_terrain('etopo', resolution=25000.0)
    start_m, goal_m = t.to_world(t.from_geographic([[-20.0, -25.0], [-22.0, -8.0]]))
    bag, t0 = tmp_path / 'mission', 1_700_000_000_000_000_000
    with BagWriter(bag) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid')
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        odom, goal = Odometry(), PoseStamped()
        odom.pose.pose.position.x, odom.pose.pose.position.y = (float(v) for v in start_m)
        goal.pose.position.x, goal.pose.position.y = (float(v) for v in goal_m)
        odom.pose.pose.orientation.w = goal.pose.orientation.w = 1.0
        w.write('/map', serialize_message(occupancy_grid_from_terrain(t)), t0)
        w.write('/odom', serialize_message(odom), t0 + 1)
        w.write('/goal_pose', serialize_message(goal), t0 + 2)
    gj = tmp_path / 'replay.geojson'
    assert main(['replay-eval', str(bag), '--planners', 'astar', '--out', str(tmp_path / 'e'),
                 '--tau', f'{t.tau}', '--crs', 'etopo', '--geojson', str(gj)]) == 0
    (feat,) = json.loads(gj.read_text())['features']
    assert feat['properties']['planner'] == 'astar' and feat['properties']['success']
    line = np.asarray(feat['geometry']['coordinates'])
    np.testing.assert_allclose(line[[0, -1]], [[-20.0, -25.0], [-22.0, -8.0]], atol=1e-4)
    # without a CRS the recorded map frame cannot be placed on the Earth: one line, rc 1
    assert main(['replay-eval', str(bag), '--planners', 'astar', '--out', str(tmp_path / 'f'),
                 '--geojson', str(gj)]) == 1
    assert 'no CRS' in capsys.readouterr().err


def test_bench_on_a_netcdf_terrain_writes_paths_geojson(tmp_path, base_tile, capsys):
    _, lat, lon, _ = base_tile
    yy, xx = np.meshgrid(lat, lon, indexing='ij')
    z = -3000.0 + 2000.0 * np.exp(-((xx - 10.6) ** 2 + (yy - 41.5) ** 2) / 0.05)
    nc = tmp_path / 'tile.nc'
    _dataset(z, lat, lon).to_netcdf(nc)
    out = tmp_path / 'bench'
    assert main(['bench', '--planners', 'astar', '--scenarios', 'medium', '--seeds', '1',
                 '--workers', '0', '--terrain', str(nc), '--out', str(out), '--no-figures',
                 '--no-progress']) == 0
    t = load_terrain(nc)
    (feat,) = json.loads((out / 'paths.geojson').read_text())['features']
    assert feat['properties']['planner'] == 'astar'
    assert feat['properties']['scenario'] == 'medium'
    paths = np.load(out / 'paths.npz')
    assert len(paths['astar__medium__0']) > 10
    np.testing.assert_allclose(t.from_geographic(np.asarray(feat['geometry']['coordinates'])),
                               paths['astar__medium__0'], atol=1e-5)
