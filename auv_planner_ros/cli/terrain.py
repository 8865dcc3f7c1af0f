"""`auv-planner terrain`: render a terrain (file or built-in name) to a hillshaded PNG.

Thin over :func:`core.maps.load_terrain` and :func:`core.render.render_terrain`; it can also
export the terrain as map_server YAML + PGM for Nav2's ``map_server`` or this package's
``map_publisher``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ['register', 'run', 'terrain_options', 'add_terrain_arguments', 'terrain_summary']


def add_terrain_arguments(p: argparse.ArgumentParser) -> None:
    """The options that shape how a terrain file is read (shared with `plan`)."""
    g = p.add_argument_group('terrain reading')
    g.add_argument('--tau', type=float, default=None,
                   help='unsafe threshold on normalised elevation (default: per format; '
                        '0.6 for seabed/npy, 0.5 for occupancy maps)')
    g.add_argument('--operating-depth', type=float, default=None, metavar='M',
                   help='bathymetry: vehicle depth below the surface, metres')
    g.add_argument('--margin', '--clearance', dest='margin', type=float, default=None,
                   metavar='M', help='bathymetry: clearance kept above the seabed, metres')
    g.add_argument('--resolution', type=float, default=None, metavar='M',
                   help='bathymetry: cell size of the metric grid, metres (default: the '
                        "finest metric spacing of the source); .npy/.npz: the file's cell size")
    g.add_argument('--projection', default=None, metavar='NAME',
                   help='bathymetry: local metric projection of a longitude/latitude tile: '
                        'laea (default, Lambert azimuthal equal-area at the tile centre), '
                        'aeqd, tmerc, utm, or a CRS string such as EPSG:32725')
    g.add_argument('--variable', default=None, metavar='NAME',
                   help='NetCDF: the height variable (default: z, elevation, Band1, ...)')
    g.add_argument('--max-cells', type=int, default=None, metavar='N',
                   help='refuse files that declare more cells than this (default '
                        '16777216 = 4096 x 4096)')
    g.add_argument('--size', type=int, default=None,
                   help='seabed: grid size in cells (default 992)')
    g.add_argument('--unknown', choices=('unsafe', 'free'), default=None,
                   help='occupancy maps: how unknown (-1) cells are read (default unsafe)')


def terrain_options(args: argparse.Namespace) -> dict[str, Any]:
    keys = {'tau': 'tau', 'operating_depth': 'operating_depth', 'margin': 'margin',
            'size': 'size', 'unknown': 'unknown', 'resolution': 'resolution',
            'projection': 'projection', 'variable': 'variable', 'max_cells': 'max_cells'}
    return {k: getattr(args, a) for a, k in keys.items() if getattr(args, a, None) is not None}


def terrain_summary(terrain) -> dict[str, Any]:
    out = {
        'name': terrain.name,
        'height': terrain.height,
        'width': terrain.width,
        'tau': terrain.tau,
        'resolution_m': terrain.resolution,
        'origin_m': list(terrain.origin),
        'unsafe_fraction': float(terrain.unsafe.mean()),
    }
    if terrain.georeferenced:
        lon, lat = (float(v) for v in terrain.to_geographic([0.0, 0.0]))
        out.update(crs=terrain.crs, origin_lat_lon=[lat, lon],
                   operating_depth_m=terrain.operating_depth)
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'terrain', help='render a terrain or map file to a hillshaded PNG',
        description='Load a terrain (.npy, .npz incl. ETOPO bathymetry, NetCDF .nc, GeoTIFF '
                    '.tif, map_server .yaml, MovingAI .map, .pgm/.png, or a built-in name: '
                    'seabed, seabed:SEED, etopo) and render it with unsafe cells tinted red.')
    p.add_argument('terrain', metavar='FILE_OR_NAME', help='map file or built-in terrain name')
    p.add_argument('--out', type=Path, default=None,
                   help='PNG to write (default: <name>.png in the current directory)')
    p.add_argument('--title', default='', help='figure title (default: name and unsafe share)')
    p.add_argument('--scenarios', action='store_true',
                   help='mark the five benchmark scenarios (scaled to the grid)')
    p.add_argument('--dpi', type=int, default=120, help='PNG resolution (default 120)')
    p.add_argument('--save-yaml', type=Path, default=None, metavar='YAML',
                   help='also write the terrain as map_server YAML + PGM (raw mode)')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    add_terrain_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.maps import load_terrain, save_map_server
    from ..core.render import render_terrain
    from ..core.scenarios import SCENARIO_GRID, SCENARIOS, scaled_scenario

    terrain = load_terrain(args.terrain, **terrain_options(args))
    paths = []
    if args.scenarios:
        for sc in SCENARIOS.values():
            if terrain.shape != (SCENARIO_GRID, SCENARIO_GRID):
                sc = scaled_scenario(sc, terrain.shape)
            paths.append((sc.name, [sc.start, sc.goal]))
    stem = terrain.name or Path(args.terrain).stem or 'terrain'
    out = args.out if args.out is not None else Path(f'{stem.replace(":", "-")}.png')
    render_terrain(terrain, out, paths, title=args.title, dpi=args.dpi, mark_endpoints=False)
    summary = terrain_summary(terrain)
    summary['png'] = str(out)
    if args.save_yaml is not None:
        summary['pgm'] = str(save_map_server(terrain, args.save_yaml))
        summary['yaml'] = str(args.save_yaml)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        label = summary['name'] or args.terrain
        print(f'{label}: {terrain.width} x {terrain.height} cells, '
              f'{terrain.resolution:g} m/cell, tau {terrain.tau:.3f}, '
              f'unsafe {terrain.unsafe.mean():.1%} -> {out}')
        if terrain.georeferenced:
            lat, lon = summary['origin_lat_lon']
            print(f'CRS {terrain.crs}; cell (0, 0) at {lat:.6f}, {lon:.6f} (lat, lon)')
        if args.save_yaml is not None:
            print(f"map_server files: {summary['yaml']} + {summary['pgm']}")
    return 0
