"""The procedural seabed: deterministic, the right amount of unsafe ground, scenarios usable."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from auv_planner_ros.core.geometry import segment_is_free
from auv_planner_ros.core.maps import load_terrain
from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
from auv_planner_ros.core.seabed import generate_seabed, scenario_endpoints


@pytest.fixture(scope='module')
def seabeds():
    return {seed: generate_seabed(seed=seed) for seed in (0, 1, 2)}


def endpoint_components(terrain, endpoints):
    """Component labels of the endpoints' cells over safe cells, 4-connected.

    8-connected moves without corner cutting connect exactly the 4-connected components: a
    diagonal step is allowed only when both orthogonal neighbours are safe.
    """
    labels, _ = ndimage.label(~terrain.unsafe)
    rc = np.rint(np.asarray(endpoints)[:, ::-1]).astype(int)
    return labels[rc[:, 0], rc[:, 1]]


def test_deterministic_per_seed(seabeds):
    again = generate_seabed(seed=0)
    assert np.array_equal(again.elevation, seabeds[0].elevation)
    assert not np.array_equal(seabeds[0].elevation, seabeds[1].elevation)
    assert seabeds[0].name == 'seabed-0' and seabeds[2].name == 'seabed-2'


def test_elevation_range_and_unsafe_fraction(seabeds):
    for t in seabeds.values():
        assert t.shape == (992, 992)
        assert t.tau == 0.6
        assert t.elevation.min() >= 0.0 and t.elevation.max() <= 1.0
        assert 0.20 <= t.unsafe.mean() <= 0.35


def test_scenario_endpoints_safe_and_connected(seabeds):
    pts = scenario_endpoints((992, 992))
    assert len(pts) == 10
    for sc in SCENARIOS.values():
        assert any(np.allclose(p, sc.start) for p in pts)
    for t in seabeds.values():
        for p in pts:
            assert t.is_safe_point(p)
        ids = endpoint_components(t, pts)
        assert (ids > 0).all() and len(set(ids.tolist())) == 1


def test_straight_lines_cross_unsafe_ground(seabeds):
    # The benchmark must make planners work: most straight lines are blocked.
    for t in seabeds.values():
        blocked = [not segment_is_free(t.unsafe_u8, *sc.start, *sc.goal)
                   for sc in SCENARIOS.values()]
        assert sum(blocked) >= 3


def test_relief_has_structure_not_white_noise(seabeds):
    # Neighbouring cells are strongly correlated (a seabed, not salt and pepper) and the
    # unsafe ground forms sizeable regions.
    z = seabeds[0].elevation
    corr = np.corrcoef(z[:, :-1].ravel(), z[:, 1:].ravel())[0, 1]
    assert corr > 0.95
    labels, n = ndimage.label(seabeds[0].unsafe)
    sizes = np.bincount(labels.ravel())[1:]
    assert sizes.max() > 0.05 * z.size


@pytest.mark.parametrize('size', [64, 128, 256])
def test_other_sizes_use_scaled_scenarios(size):
    for seed in range(3):
        t = generate_seabed(size, seed)
        assert t.shape == (size, size)
        pts = scenario_endpoints(t.shape)
        sc = scaled_scenario(SCENARIOS['long'], t.shape)
        assert any(np.allclose(p, sc.start) for p in pts)
        ids = endpoint_components(t, pts)
        assert (ids > 0).all() and len(set(ids.tolist())) == 1
        assert 0.15 <= t.unsafe.mean() <= 0.4


def test_tau_option_and_bad_input():
    t = generate_seabed(128, 0, tau=0.4)
    assert t.tau == 0.4 and 0.2 <= t.unsafe.mean() <= 0.35
    with pytest.raises(ValueError):
        generate_seabed(8)
    with pytest.raises(ValueError):
        generate_seabed(128, 0, tau=1.2)


def test_builtin_names_load_the_generator():
    a = load_terrain('seabed:3', size=128)
    assert a.name == 'seabed-3'
    assert np.array_equal(a.elevation, generate_seabed(128, 3).elevation)
    assert load_terrain('seabed', size=64).name == 'seabed-0'
    assert load_terrain('seabed:5:96').shape == (96, 96)
    with pytest.raises(ValueError):
        load_terrain('seabed:abc')


def test_one_seabed_spec_parser_for_maps_and_the_benchmark():
    from auv_planner_ros.core.bench import build_terrain
    from auv_planner_ros.core.seabed import parse_seabed_spec
    assert parse_seabed_spec('seabed') == (None, None)
    assert parse_seabed_spec('seabed:4') == (4, None)
    assert parse_seabed_spec('seabed::64') == (None, 64)
    assert parse_seabed_spec('seabed:2:96') == (2, 96)
    assert parse_seabed_spec('etopo') is None and parse_seabed_spec('map.yaml') is None
    with pytest.raises(ValueError, match=r'seabed\[:SEED\[:SIZE\]\]'):
        parse_seabed_spec('seabed:1:big')
    assert np.array_equal(build_terrain('seabed:2:96').elevation,
                          generate_seabed(96, 2).elevation)
