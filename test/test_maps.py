"""Map I/O: MovingAI, Nav2 map_server semantics, bathymetry, the built-in tile, round trips."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from auv_planner_ros.core.errors import MapFormatError
from auv_planner_ros.core.geometry import segment_is_free
from auv_planner_ros.core.maps import (decode_map_server, ETOPO_TILE, load_terrain,
                                       occupancy_terrain, read_map_server, read_movingai_map,
                                       read_pgm, read_scen, save_map_server, terrain_occupancy)
from auv_planner_ros.core.scenarios import SCENARIOS
from auv_planner_ros.core.terrain import Terrain

DATA = Path(__file__).resolve().parent / 'data'
SHARED = Path(__file__).resolve().parents[2] / 'shared'


@pytest.fixture(scope='module')
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.skip('../shared (third-party test data) is not present')
    return SHARED / 'data'


def write_map_yaml(path: Path, image: str, **keys) -> Path:
    doc = {'image': image, 'resolution': 0.5, 'origin': '[1.0, -2.0, 0.0]', 'negate': 0,
           'occupied_thresh': 0.65, 'free_thresh': 0.196, **keys}
    path.write_text(''.join(f'{k}: {v}\n' for k, v in doc.items()))
    return path


# ----------------------------------------------------------------------------- MovingAI
def test_tiny_movingai_map_and_scen():
    t = load_terrain(DATA / 'tiny.map')
    assert t.shape == (4, 6)
    expected = ['..@...',
                '.T..G.',
                '......',
                '@@.S.W']
    # first map line is row 0 (y = 0); only '.' and 'G' are passable
    assert t.unsafe.tolist() == [[ch not in '.G' for ch in row] for row in expected]
    assert int(t.unsafe.sum()) == 6
    q = read_scen(DATA / 'tiny.map.scen')
    assert len(q) == 3
    assert q[0].map.endswith('tiny.map') and (q[0].width, q[0].height) == (6, 4)
    assert q[0].start == (0.0, 0.0) and q[0].goal == (5.0, 2.0) and q[0].optimal_length == 7.0
    assert q[2].bucket == 1 and q[2].start == (5.0, 0.0) and q[2].goal == (2.0, 3.0)
    v10 = read_scen(DATA / 'tiny_v10.scen')
    assert [r.optimal_length for r in v10] == [7.0, 4.83]
    assert v10[1].start == q[2].start and v10[1].goal == q[2].goal
    for r in q:  # x = column, y = row: every scenario endpoint is passable
        for x, y in (r.start, r.goal):
            assert not t.unsafe[int(y), int(x)]


def test_every_shared_movingai_map(shared):
    maps = sorted((shared / 'movingai').glob('*.map'))
    assert len(maps) >= 10
    for path in maps:
        lines = path.read_text().splitlines()
        h = int(lines[1].split()[1])
        w = int(lines[2].split()[1])
        body = lines[4:4 + h]
        blocked = sum(1 for row in body for ch in row[:w] if ch not in '.G')
        t = load_terrain(path)
        assert t.shape == (h, w), path.name
        assert int(t.unsafe.sum()) == blocked, path.name
        assert t.name == path.stem
        queries = read_scen(path.with_name(path.name + '.scen'))
        assert queries, path.name
        assert all((q.width, q.height) == (w, h) for q in queries), path.name
        xy = np.array([q.start + q.goal for q in queries], dtype=int)
        # a swapped x/y would land endpoints on walls (and off the non-square maps)
        assert not t.unsafe[xy[:, 1], xy[:, 0]].any(), path.name
        assert not t.unsafe[xy[:, 3], xy[:, 2]].any(), path.name


def test_shared_scen_variants(shared):
    ar = read_scen(shared / 'movingai' / 'AR0011SR.map.scen')  # version 1.0, spaces
    assert ar[0].bucket == 61 and ar[0].start == (210.0, 395.0) and ar[0].goal == (87.0, 201.0)
    assert ar[0].optimal_length == 244.95
    den = read_scen(shared / 'movingai' / 'den520d.map.scen')  # version 1, tabs, CRLF
    assert den[1].start == (100.0, 163.0) and den[1].optimal_length == 2.82843
    assert (den[0].width, den[0].height) == (256, 257)


# ----------------------------------------------------------------------------- map_server
# Nav2's testmap.png decoded by hand, image row 0 (top) first: B = black (occupied), . = white.
TESTMAP_IMAGE = ['B.........',
                 'B.....BB..',
                 'B.....BB..',
                 'B.....BB..',
                 'B.....BB..',
                 'B.........',
                 'B.........',
                 'BBBB..BBB.',
                 'BBBB..BBB.',
                 '..........']


def test_nav2_testmap_orientation_and_values(shared):
    expected = np.array([[100 if ch == 'B' else 0 for ch in row] for row in TESTMAP_IMAGE])
    expected = expected[::-1]  # OccupancyGrid row 0 is the bottom image row
    m = read_map_server(shared / 'ros_maps' / 'nav2' / 'testmap.yaml')
    assert m.mode == 'trinary' and not m.negate
    assert m.resolution == 0.1 and m.origin == (2.0, 3.0, 1.0)
    np.testing.assert_array_equal(m.data, expected)
    t = load_terrain(shared / 'ros_maps' / 'nav2' / 'testmap.yaml')
    assert t.origin == (2.0, 3.0) and t.resolution == 0.1
    np.testing.assert_array_equal(t.unsafe, expected == 100)
    # row 0 is the bottom image row (all white); the black left column starts one row up
    assert not t.unsafe[0, 0] and t.unsafe[1, 0] and t.unsafe[9, 0]
    # the PGM twin (white stored as 254) decodes to the same grid
    pgm = load_terrain(shared / 'ros_maps' / 'nav2' / 'testmap.pgm')
    np.testing.assert_array_equal(pgm.unsafe, expected == 100)


def test_nav2_100by100_negate(shared):
    path = shared / 'ros_maps' / 'nav2' / '100by100_20.yaml'
    raw = (shared / 'ros_maps' / 'nav2' / '100by100_20.pgm').read_bytes()
    header = b'P5 2000 2000 255\n'
    assert raw.startswith(header)
    pix = np.frombuffer(raw, dtype=np.uint8, offset=len(header)).reshape(2000, 2000)
    m = read_map_server(path)
    assert m.negate
    # negate: 1 -> occ = shade = v / 255: white is occupied, black free
    occupied = pix / 255.0 > 0.65
    free = pix / 255.0 < 0.196
    np.testing.assert_array_equal(m.data == 100, occupied[::-1])
    np.testing.assert_array_equal(m.data == 0, free[::-1])
    assert pix[-1, 0] == 0 and m.data[0, 0] == 0
    assert 0.1 < occupied.mean() < 0.5
    t = load_terrain(path)
    assert t.unsafe.sum() == occupied.sum()


def test_thresholds_are_strict_as_in_map_io(tmp_path):
    # one image row of hand-picked grey levels around the thresholds 0.65 / 0.196
    values = [0, 89, 90, 205, 206, 255, 128, 37, 101, 166, 49]
    (tmp_path / 'row.pgm').write_bytes(b'P5\n# hand made\n11 1\n255\n' + bytes(values))
    tri = read_map_server(write_map_yaml(tmp_path / 'tri.yaml', 'row.pgm')).data[0].tolist()
    # occ = 1 - v/255: 89 -> 0.6510 > 0.65 occupied, 90 -> 0.6471 unknown,
    # 205 -> 0.19608 not < 0.196 unknown, 206 -> 0.1922 free
    assert tri == [100, 100, -1, -1, 0, 0, -1, 100, -1, -1, 100]
    neg = read_map_server(write_map_yaml(tmp_path / 'neg.yaml', 'row.pgm', negate=1))
    # occ = v/255: 0 free, 89 -> 0.349 unknown, 205 -> 0.804 occupied, 37 -> 0.145 free,
    # 166 -> 0.651 occupied, 49 -> 0.192 free
    assert neg.data[0].tolist() == [0, -1, -1, 100, 100, 100, -1, 0, -1, 100, 0]
    scale = read_map_server(write_map_yaml(tmp_path / 's.yaml', 'row.pgm', mode='scale'))
    # between the thresholds: rint((occ - 0.196) / 0.454 * 100); 90 -> 0.64706 -> 99.35,
    # 205 -> 0.19608 -> 0.02, 128 -> 0.49804 -> 66.53, 101 -> 0.60392 -> 89.85,
    # 166 -> 0.34902 -> 33.70
    assert scale.data[0].tolist() == [100, 100, 99, 0, 0, 0, 67, 100, 90, 34, 100]
    raw = read_map_server(write_map_yaml(tmp_path / 'r.yaml', 'row.pgm', mode='raw'))
    assert raw.data[0].tolist() == [0, 89, 90, -1, -1, -1, -1, 37, -1, -1, 49]


def test_png_alpha_trinary_and_scale(tmp_path):
    from PIL import Image
    la = np.array([[[255, 255], [255, 0], [0, 255], [0, 0]]], dtype=np.uint8)
    Image.fromarray(la, mode='LA').save(tmp_path / 'a.png')
    tri = read_map_server(write_map_yaml(tmp_path / 'a.yaml', 'a.png')).data[0].tolist()
    # trinary averages alpha in: (3 * 255 + 0) / 4 -> shade 0.75, occ 0.25: unknown;
    # (0 + 255) / 4 -> occ 0.75 occupied; (0 + 0) -> occ 1 occupied
    assert tri == [0, -1, 100, 100]
    scale = read_map_server(write_map_yaml(tmp_path / 'b.yaml', 'a.png', mode='scale'))
    assert scale.data[0].tolist() == [0, -1, 100, -1]  # non-opaque pixels are unknown


def test_pgm_variants(tmp_path):
    (tmp_path / 'w.pgm').write_bytes(b'P5 2 1 65535\n' + np.array([0, 65535], '>u2').tobytes())
    img, maxval = read_pgm(tmp_path / 'w.pgm')
    assert maxval == 65535 and img.tolist() == [[0, 65535]]
    (tmp_path / 'a.pgm').write_bytes(b'P2\n# ascii\n3 2\n15\n0 15 7\n15 0 0\n')
    img, maxval = read_pgm(tmp_path / 'a.pgm')
    assert maxval == 15 and img.tolist() == [[0, 15, 7], [15, 0, 0]]
    t = load_terrain(tmp_path / 'a.pgm')  # bare image: map_server defaults, trinary
    # occ = 1 - v/15: 0 occupied, 15 free, 7 -> 0.53 unknown (read as unsafe); the bottom
    # image row [15, 0, 0] becomes row 0
    assert t.unsafe.tolist() == [[False, True, True], [True, False, True]]


def test_unknown_cells_unsafe_by_default(shared):
    path = shared / 'ros_maps' / 'nav2' / 'map_circular.yaml'
    m = read_map_server(path)
    unknown = m.data == -1
    assert unknown.any()
    t = load_terrain(path)
    assert t.unsafe[unknown].all()
    f = load_terrain(path, unknown='free')
    assert not f.unsafe[unknown].any()
    np.testing.assert_array_equal(f.unsafe, m.data == 100)


def test_every_shared_map_server_map_loads(shared):
    for path in sorted((shared / 'ros_maps').rglob('*.yaml')):
        m = read_map_server(path)
        t = load_terrain(path)
        assert t.shape == m.data.shape and t.resolution == m.resolution, path.name
        assert set(np.unique(m.data).tolist()) <= {-1, 0, 100}, path.name


# ----------------------------------------------------------------------------- round trips
def test_save_map_server_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    z = rng.random((30, 40))
    z[0, :5] = [0.6049, 0.6051, 0.5951, 0.6, 0.61]  # values that rounding would move
    t = Terrain(z, tau=0.6, resolution=0.25, origin=(-3.0, 7.5), name='rt')
    pgm = save_map_server(t, tmp_path / 'rt.yaml')
    assert pgm.exists() and pgm.read_bytes().startswith(b'P5')
    back = load_terrain(tmp_path / 'rt.yaml')
    assert back.shape == t.shape and back.tau == 0.6
    assert back.resolution == 0.25 and back.origin == (-3.0, 7.5)
    np.testing.assert_array_equal(back.unsafe, t.unsafe)  # the mask survives quantisation
    np.testing.assert_array_equal(terrain_occupancy(back), terrain_occupancy(t))
    assert np.abs(back.elevation - t.elevation).max() <= 0.0051 + 0.01
    # a second cycle is exact
    save_map_server(back, tmp_path / 'rt2.yaml')
    again = load_terrain(tmp_path / 'rt2.yaml')
    np.testing.assert_array_equal(again.elevation, back.elevation)
    # what map_server itself would publish: the raw values, rows flipped back
    m = read_map_server(tmp_path / 'rt.yaml')
    assert m.mode == 'raw'
    np.testing.assert_array_equal(m.data, terrain_occupancy(t))


def test_occupancy_helpers_are_inverse():
    t = Terrain(np.array([[0.0, 0.25, 0.5], [0.537, 0.5371, 1.0]]), tau=0.537)
    occ = terrain_occupancy(t)
    assert occ.dtype == np.int8
    assert occ.tolist() == [[0, 25, 50], [53, 54, 100]]
    back = occupancy_terrain(occ, tau=t.tau)
    np.testing.assert_array_equal(back.unsafe, t.unsafe)
    with pytest.raises(MapFormatError):
        occupancy_terrain(np.array([[0, 101]]))


def test_npy_and_npz(tmp_path):
    z = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    np.save(tmp_path / 'z.npy', z)
    t = load_terrain(tmp_path / 'z.npy', tau=0.7)
    np.testing.assert_array_equal(t.elevation, z)
    assert t.tau == 0.7 and t.name == 'z'
    np.savez(tmp_path / 'e.npz', elevation=z, tau=0.3, resolution=2.0, origin=[1.0, 2.0])
    e = load_terrain(tmp_path / 'e.npz')
    assert e.tau == 0.3 and e.resolution == 2.0 and e.origin == (1.0, 2.0)
    assert load_terrain(tmp_path / 'e.npz', tau=0.9).tau == 0.9
    with pytest.raises(ValueError, match='operating_depth'):
        load_terrain('etopo', tau=0.5)


def test_bathymetry_npz_fill_values_and_units(tmp_path):
    z = np.array([[-4000, -3000, -32768], [-1000, -2000, -500]], dtype=np.int16)
    lat = np.array([10.0, 10.5])
    np.savez(tmp_path / 'b.npz', z=z, lat=lat, lon=np.arange(3.0), fill_value=np.int16(-32768),
             scale_factor=1.0)
    t = load_terrain(tmp_path / 'b.npz', operating_depth=2500.0, margin=0.0)
    assert t.resolution == pytest.approx(0.5 * 60 * 1852)
    # the fill cell takes its nearest valid neighbour (-3000 m or -500 m), both known depths
    assert t.unsafe.tolist() == [[False, False, t.unsafe[0, 2]], [True, True, True]]
    # the same integers with scale_factor 0.001 are kilometres (as in HI_topo_02)
    np.savez(tmp_path / 'k.npz', z=z, lat=lat, fill_value=np.int16(-32768), scale_factor=0.001)
    k = load_terrain(tmp_path / 'k.npz', operating_depth=2500.0, margin=0.0)
    np.testing.assert_array_equal(k.unsafe, t.unsafe)  # km detected and converted


def test_shared_bathymetry_tiles(shared):
    hi = np.load(shared / 'bathymetry' / 'HI_topo_02.npz')
    t = load_terrain(shared / 'bathymetry' / 'HI_topo_02.npz', operating_depth=1000.0,
                     margin=0.0)
    # stored in km (scale 0.001): the level -1000 m is z * 0.001 km > -1 km
    np.testing.assert_array_equal(t.unsafe, hi['z'] * float(hi['scale_factor']) > -1.0)
    dp = np.load(shared / 'bathymetry' / 'depth_pixel.npz')
    t = load_terrain(shared / 'bathymetry' / 'depth_pixel.npz', operating_depth=3100.0,
                     margin=100.0)
    np.testing.assert_array_equal(t.unsafe, dp['z'] > -3000)
    for name in ('FR_IT', 'HI_topo_02', 'depth_pixel'):  # defaults work on every tile
        d = load_terrain(shared / 'bathymetry' / f'{name}.npz')
        assert 0.05 < d.unsafe.mean() < 0.95


def test_builtin_etopo_tile():
    assert ETOPO_TILE.is_file() and ETOPO_TILE.stat().st_size < 2_000_000
    assert (ETOPO_TILE.parent / 'LICENSE-etopo.txt').is_file()
    t = load_terrain('etopo')
    assert t.name == 'etopo' and t.shape == (992, 992)
    assert 0.15 < t.unsafe.mean() < 0.35
    labels, _ = ndimage.label(~t.unsafe)
    ids = set()
    crossing = 0
    for sc in SCENARIOS.values():
        for x, y in (sc.start, sc.goal):
            ids.add(int(labels[int(y), int(x)]))
        crossing += not segment_is_free(t.unsafe_u8, *sc.start, *sc.goal)
    assert 0 not in ids and len(ids) == 1  # all ten endpoints safe, one component
    assert crossing >= 3
    deeper = load_terrain('etopo', operating_depth=4500.0)
    assert deeper.unsafe.mean() > t.unsafe.mean()


# ----------------------------------------------------------------------------- errors
def test_error_cases(tmp_path):
    with pytest.raises(MapFormatError, match='not found'):
        load_terrain(tmp_path / 'missing.yaml')
    with pytest.raises(MapFormatError, match='not found'):
        load_terrain(tmp_path / 'missing.map')
    with pytest.raises(MapFormatError, match='unknown extension'):
        load_terrain(tmp_path / 'x.tif')
    (tmp_path / 'bad.pgm').write_bytes(b'P5\n10 ten\n255\n' + bytes(100))
    with pytest.raises(MapFormatError, match='header'):
        read_pgm(tmp_path / 'bad.pgm')
    (tmp_path / 'short.pgm').write_bytes(b'P5\n10 10\n255\n' + bytes(60))
    with pytest.raises(MapFormatError, match='truncated'):
        read_pgm(tmp_path / 'short.pgm')
    (tmp_path / 'magic.pgm').write_bytes(b'P6\n1 1\n255\n\x00\x00\x00')
    with pytest.raises(MapFormatError, match='not a PGM'):
        read_pgm(tmp_path / 'magic.pgm')
    (tmp_path / 'short.map').write_text('type octile\nheight 5\nwidth 3\nmap\n...\n...\n')
    with pytest.raises(MapFormatError, match='truncated'):
        read_movingai_map(tmp_path / 'short.map')
    (tmp_path / 'nomap.map').write_text('type octile\nheight 5\nwidth 3\n')
    with pytest.raises(MapFormatError, match='header'):
        read_movingai_map(tmp_path / 'nomap.map')
    (tmp_path / 'bad.scen').write_text('version 1\n0\tm.map\t3\t3\t0\t0\n')
    with pytest.raises(MapFormatError, match='9 fields'):
        read_scen(tmp_path / 'bad.scen')
    (tmp_path / 'noimg.yaml').write_text('resolution: 0.1\norigin: [0, 0, 0]\n')
    with pytest.raises(MapFormatError, match='image'):
        read_map_server(tmp_path / 'noimg.yaml')
    (tmp_path / 'row.pgm').write_bytes(b'P5 1 1 255\n\x00')
    write_map_yaml(tmp_path / 'origin.yaml', 'row.pgm', origin='[0, 0]')
    with pytest.raises(MapFormatError, match='origin'):
        read_map_server(tmp_path / 'origin.yaml')
    write_map_yaml(tmp_path / 'thr.yaml', 'row.pgm', free_thresh=0.9)
    with pytest.raises(MapFormatError, match='free_thresh'):
        read_map_server(tmp_path / 'thr.yaml')
    write_map_yaml(tmp_path / 'gone.yaml', 'gone.pgm')
    with pytest.raises(MapFormatError, match='not found'):
        read_map_server(tmp_path / 'gone.yaml')
    (tmp_path / 'broken.yaml').write_text('image: [unclosed\n')
    with pytest.raises(MapFormatError, match='YAML'):
        read_map_server(tmp_path / 'broken.yaml')
    np.savez(tmp_path / 'keys.npz', other=np.zeros(3))
    with pytest.raises(MapFormatError, match='elevation'):
        load_terrain(tmp_path / 'keys.npz')
    (tmp_path / 'junk.npz').write_bytes(b'not a zip')
    with pytest.raises(MapFormatError):
        load_terrain(tmp_path / 'junk.npz')
    (tmp_path / 'junk.png').write_bytes(b'\x89PNG\r\n\x1a\n garbage')
    with pytest.raises(MapFormatError):
        load_terrain(tmp_path / 'junk.png')
    with pytest.raises(MapFormatError):
        decode_map_server(np.zeros((2, 2)), None, 255, mode='weird', negate=False,
                          occupied_thresh=0.65, free_thresh=0.2)
