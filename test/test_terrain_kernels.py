"""The compiled map kernels against the library code they replace: the safe components'
labelling against ``scipy.ndimage.label``, the laws' gradient lookup against ``np.gradient``
(bit for bit), the OccupancyGrid conversion against the numpy lookup."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from auv_planner_ros.core.episode_maps import safe_components
from auv_planner_ros.core.errors import MapFormatError
from auv_planner_ros.core.geometry import bilinear_cell
from auv_planner_ros.core.map_kernels import label_free, lookup_codes
from auv_planner_ros.core.maps import load_terrain, occupancy_terrain
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.apf import gradient_cell, gradient_source, repulsion_xy
from auv_planner_ros.core.seabed import generate_seabed
from auv_planner_ros.core.terrain import as_elevation, Terrain

DATA = Path(__file__).resolve().parent / 'data'


@pytest.mark.parametrize('shape', [(1, 1), (1, 9), (7, 1), (2, 2), (3, 11), (41, 37),
                                   (128, 96)])
@pytest.mark.parametrize('p_blocked', [0.0, 0.3, 0.45, 0.6, 1.0])
def test_labels_equal_scipy_on_random_grids(shape, p_blocked):
    rng = np.random.default_rng(hash((shape, p_blocked)) % 2**32)
    blocked = rng.random(shape) < p_blocked
    got = label_free(blocked)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, ndimage.label(~blocked)[0])
    # the uint8 form the kernels take gives the same
    np.testing.assert_array_equal(label_free(blocked.view(np.uint8)), got)


def test_labels_beyond_uint16_switch_to_uint32():
    # a checkerboard of 300 x 600: 90 000 one-cell components
    blocked = (np.add.outer(np.arange(300), np.arange(600)) % 2).astype(bool)
    got = label_free(blocked)
    assert got.dtype == np.uint32 and got.max() == 90000
    np.testing.assert_array_equal(got, ndimage.label(~blocked)[0])


def test_labels_spirals_and_joins():
    # components that only join late (a U opening downwards, a spiral): the union-find merges
    blocked = np.ones((9, 9), dtype=bool)
    blocked[1:8, 1] = blocked[1:8, 7] = blocked[1, 1:8] = False   # an upside-down U
    blocked[3:8, 3] = blocked[3:8, 5] = blocked[7, 3:6] = False   # a U inside it
    np.testing.assert_array_equal(label_free(blocked), ndimage.label(~blocked)[0])


def _same_labels_as_scipy(path: Path) -> None:
    t = load_terrain(path)
    np.testing.assert_array_equal(safe_components(t), ndimage.label(~t.unsafe)[0])


@pytest.mark.parametrize('name', ['tiny.map', 'movingai_small.map'])
def test_labels_equal_scipy_on_test_maps(name):
    _same_labels_as_scipy(DATA / name)


def test_labels_equal_scipy_on_shared_movingai_and_map_server_maps(shared_dir):
    data = shared_dir / 'data'
    maps = sorted((data / 'movingai').glob('*.map')) + sorted((data / 'ros_maps').rglob('*.yaml'))
    assert maps
    for path in maps:
        _same_labels_as_scipy(path)


def test_labels_equal_scipy_on_a_seabed():
    t = generate_seabed(size=256, seed=7)
    np.testing.assert_array_equal(safe_components(t), ndimage.label(~t.unsafe)[0])


def test_label_free_refuses_other_shapes():
    with pytest.raises(ValueError, match='2-D'):
        label_free(np.zeros(5, dtype=bool))


@pytest.mark.parametrize('shape', [(2, 2), (2, 5), (6, 3), (33, 40)])
def test_gradient_cell_is_np_gradient_bit_for_bit(shape):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    grids = [rng.random(shape).astype(np.float32),
             (rng.integers(0, 101, shape) / 100).astype(np.float32),
             (rng.random(shape) * 1e-38).astype(np.float32)]    # subnormal differences
    for z in grids:
        gy, gx = np.gradient(z)
        for r in range(shape[0]):
            for c in range(shape[1]):
                ax, ay = gradient_cell(z, r, c)
                assert np.float32(ax).tobytes() == gx[r, c].tobytes()
                assert np.float32(ay).tobytes() == gy[r, c].tobytes()


def _repulsion_from_grids(gx, gy, unsafe, gain, px, py):
    """F_rep from precomputed np.gradient grids, in the compiled law's arithmetic."""
    h, w = gx.shape
    x, y, r0, c0, fx, fy = bilinear_cell(h, w, px, py)
    wts = ((1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy)
    cells = ((r0, c0), (r0, c0 + 1), (r0 + 1, c0), (r0 + 1, c0 + 1))
    rx = ry = 0.0
    for (r, c), wt in zip(cells, wts):
        rx += float(gx[r, c]) * wt
        ry += float(gy[r, c]) * wt
    if unsafe[int(np.floor(y + 0.5)), int(np.floor(x + 0.5))]:
        return gain * rx, gain * ry
    return rx, ry


def _points(n, size):
    rng = np.random.default_rng(0)
    # inside, on the edges and beyond them (clamped), on safe and unsafe cells
    m = size - 1
    return np.vstack([rng.uniform(-2.0, size + 1.0, (n, 2)), [[0, 0], [m, m], [0, m], [m, 0]]])


def test_repulsion_from_elevation_equals_repulsion_from_gradient_grids():
    t = generate_seabed(size=64, seed=3)
    gx, gy = t.gradient
    z, none = gradient_source(t)
    assert none is None and z is t.elevation
    for px, py in _points(400, 64):
        assert repulsion_xy(z, None, t.unsafe_u8, 4.0, px, py) == \
            _repulsion_from_grids(gx, gy, t.unsafe_u8, 4.0, px, py)


def test_repulsion_from_codes_equals_repulsion_from_elevation_and_builds_no_grid():
    rng = np.random.default_rng(11)
    codes = rng.integers(0, 101, (48, 61)).astype(np.uint8)
    table = np.full(256, np.nan, dtype=np.float32)
    table[:101] = as_elevation(np.linspace(0.0, 1.0, 101), 0.6)
    t = Terrain.from_codes(codes, table, tau=0.6)
    src, tab = gradient_source(t)
    assert src.dtype == np.uint8 and tab is not None
    assert t._elevation is None                       # the laws' source built no grid
    z = t.elevation
    for r in range(codes.shape[0]):
        for c in range(codes.shape[1]):
            assert gradient_cell(src, r, c, tab) == gradient_cell(z, r, c)
    for px, py in _points(400, 48):
        assert repulsion_xy(src, tab, t.unsafe_u8, 4.0, px, py) == \
            repulsion_xy(z, None, t.unsafe_u8, 4.0, px, py)


def test_terrain_keeps_no_gradient_for_the_laws():
    t = generate_seabed(size=64, seed=3)
    make_planner('hybrid_apf_st').plan(t, (5.0, 5.0), (58.0, 58.0), seed=0)
    assert 'gradient' not in vars(t)    # the cached property was never computed


def test_lookup_codes_equals_numpy_gather_and_finds_bad_codes():
    rng = np.random.default_rng(5)
    codes = rng.integers(0, 256, (37, 53)).astype(np.uint8)
    table = rng.random(256).astype(np.float32)
    table[[7, 200]] = np.nan
    got, first, bad = lookup_codes(codes, table)
    np.testing.assert_array_equal(got, table[codes])
    invalid = np.isin(codes, [7, 200]).ravel()
    assert bad == int(invalid.sum()) and first == int(np.argmax(invalid))
    ok = np.where(np.isin(codes, [7, 200]), 0, codes).astype(np.uint8)
    assert lookup_codes(ok, table)[1:] == (-1, 0)


def test_occupancy_terrain_matches_value_over_100_and_names_the_first_bad_value():
    values = np.array([[-1, 0, 59, 60], [61, 100, 100, 0]], dtype=np.int8)
    t = occupancy_terrain(values, tau=0.6)
    expect = np.where(values < 0, 1.0, values / 100.0)
    np.testing.assert_array_equal(t.unsafe, expect > 0.6)
    # the numpy reference: value / 100 in float64, narrowed keeping the mask (as_elevation)
    np.testing.assert_array_equal(t.elevation, as_elevation(expect, 0.6))
    bad = values.copy()
    bad[1, 2] = 101
    bad[1, 3] = -2
    with pytest.raises(MapFormatError, match='found 101 at index 6 \\(2 such cells\\)'):
        occupancy_terrain(bad, tau=0.6)


def test_a_terrain_from_codes_computes_its_elevation_only_when_read():
    values = np.array([[-1, 0, 59, 60], [61, 100, 100, 0]], dtype=np.int8)
    t = occupancy_terrain(values, tau=0.6)
    assert t._elevation is None and t.shape == (2, 4)     # one byte a cell so far
    np.testing.assert_array_equal(t.unsafe, [[True, False, False, False],
                                             [True, True, True, False]])
    assert t.cell_elevation(1, 0) == np.float32(0.61) and t._elevation is None
    eager = Terrain(as_elevation(np.where(values < 0, 1.0, values / 100.0), 0.6), tau=0.6)
    np.testing.assert_array_equal(t.elevation, eager.elevation)
    assert t.elevation.dtype == np.float32 and not t.elevation.flags.writeable
    buf = values.copy()
    t2 = occupancy_terrain(buf, tau=0.6)
    buf[:] = 0                        # the terrain keeps its own copy of the codes
    np.testing.assert_array_equal(t2.elevation, eager.elevation)
