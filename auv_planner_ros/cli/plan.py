"""`auv-planner plan`: run one planner on one start/goal and print the metrics.

The same objects the benchmark uses, end to end: ``load_terrain`` -> ``make_planner`` ->
``plan`` -> ``evaluate_path`` (-> ``render_terrain`` with ``--out``). On a georeferenced
terrain (NetCDF, GeoTIFF, ETOPO) ``--geojson`` writes the path as a WGS84 LineString and
``--waypoints`` as ``lat,lon,depth`` rows; ``--lonlat`` takes the start and goal in degrees.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Sequence

import yaml

from . import positive_float
from .terrain import add_terrain_arguments, terrain_options, terrain_summary

__all__ = ['register', 'run', 'parse_params', 'resolve_endpoints', 'add_geo_output_arguments',
           'write_geo_outputs', 'write_bench_geojson']


def parse_params(items: Sequence[str]) -> dict[str, Any]:
    """``key=value`` strings to a dict; values are parsed as YAML scalars (1, 0.5, true, abc)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition('=')
        key = key.strip()
        if not sep or not key:
            raise ValueError(f'--param expects key=value, got {item!r}')
        try:
            out[key] = yaml.safe_load(value) if value.strip() else ''
        except yaml.YAMLError:
            out[key] = value
    return out


def resolve_endpoints(terrain, args: argparse.Namespace) -> tuple[str, tuple, tuple]:
    """(label, start, goal) in cells from --scenario or --start/--goal (--world: metres)."""
    from ..core.scenarios import SCENARIO_GRID, SCENARIOS, scaled_scenario

    if args.scenario is not None:
        if args.start is not None or args.goal is not None:
            raise ValueError('give either --scenario or --start/--goal, not both')
        sc = SCENARIOS[args.scenario]
        if terrain.shape != (SCENARIO_GRID, SCENARIO_GRID):
            sc = scaled_scenario(sc, terrain.shape)
        return sc.name, tuple(sc.start), tuple(sc.goal)
    if args.start is None or args.goal is None:
        raise ValueError('need --scenario NAME, or both --start X Y and --goal X Y')
    start, goal = tuple(args.start), tuple(args.goal)
    if getattr(args, 'lonlat', False):
        if args.world:
            raise ValueError('give either --world or --lonlat, not both')
        start = tuple(float(v) for v in terrain.from_geographic(start))
        goal = tuple(float(v) for v in terrain.from_geographic(goal))
    if args.world:
        start = tuple(float(v) for v in terrain.to_grid(start))
        goal = tuple(float(v) for v in terrain.to_grid(goal))
    return 'custom', start, goal


def add_geo_output_arguments(p: argparse.ArgumentParser) -> None:
    """--geojson / --waypoints / --speed / --depth (shared with replay-eval)."""
    g = p.add_argument_group('geographic output (georeferenced terrains)')
    g.add_argument('--geojson', type=Path, default=None, metavar='FILE',
                   help='write the path(s) as GeoJSON LineStrings in WGS84 (lon, lat) with '
                        'planner, success, length_m and duration_s in the properties')
    g.add_argument('--waypoints', type=Path, default=None, metavar='CSV',
                   help='write the path as lat,lon,depth rows (degrees, metres down)')
    g.add_argument('--speed', type=float, default=None, metavar='M/S',
                   help='cruise speed for duration_s (default 1.0, the vehicle model\'s '
                        'largest surge)')
    g.add_argument('--depth', type=float, default=None, metavar='M',
                   help="waypoint depth below the surface (default: the terrain's operating "
                        'depth)')


def write_geo_outputs(args: argparse.Namespace, terrain, plans: Sequence[dict[str, Any]]) -> \
        list[Path]:
    """The --geojson / --waypoints files of ``plans`` (dicts: path, planner, success, ...).

    A plan may carry its own ``terrain`` (replay-eval: one per recorded map). Waypoints are
    written for the first plan only (one vehicle, one route).
    """
    from ..core.georef import DEFAULT_SPEED, plan_feature, write_geojson, write_waypoints

    out: list[Path] = []
    if args.geojson is None and args.waypoints is None:
        return out
    if not all(d.get('terrain', terrain).georeferenced for d in plans) or \
            not terrain.georeferenced:
        raise ValueError(f'terrain {terrain.name or "(unnamed)"} has no CRS: --geojson and '
                         '--waypoints need a georeferenced terrain (NetCDF, GeoTIFF, ETOPO)')
    speed = DEFAULT_SPEED if args.speed is None else args.speed
    if args.geojson is not None:
        feats = [plan_feature(d.get('terrain', terrain), d['path'], speed=speed,
                              **{k: v for k, v in d.items() if k not in ('path', 'terrain')})
                 for d in plans]
        out.append(write_geojson(args.geojson, feats, terrain=terrain.name, crs=terrain.crs))
    if args.waypoints is not None and plans:
        first = plans[0].get('terrain', terrain)
        depth = args.depth if args.depth is not None else first.operating_depth
        if depth is None:
            raise ValueError('--waypoints needs --depth: the terrain states no operating depth')
        out.append(write_waypoints(args.waypoints, first, plans[0]['path'], depth))
    return out


def write_bench_geojson(results, path: Path) -> Path | None:
    """``paths.geojson`` of a benchmark on a georeferenced terrain (every run's path)."""
    from ..core.bench import path_key
    from ..core.georef import plan_feature, write_geojson

    t = results.terrain
    if t is None or not t.georeferenced:
        return None
    feats = [plan_feature(t, results.paths[key], planner=r.planner, success=r.success,
                          scenario=r.scenario, seed=r.seed, plan_time_s=r.time_s)
             for r in results.rows
             if (key := path_key(r.planner, r.scenario, r.seed)) in results.paths]
    return write_geojson(path, feats, terrain=t.name, crs=t.crs)


def register(subparsers) -> None:
    from ..core.planners import PLANNERS
    from ..core.scenarios import SCENARIOS

    p = subparsers.add_parser(
        'plan', help='run one planner on a scenario or start/goal and print its metrics',
        description="Plan with one of the thirteen planners and report the paper's metrics "
                    '(length, smoothness, collision rate, success) plus turning, clearance '
                    'and time.')
    p.add_argument('--planner', required=True, choices=PLANNERS, metavar='NAME',
                   help='planner name: ' + ', '.join(PLANNERS))
    p.add_argument('--terrain', default='seabed',
                   help='map file or built-in name (seabed, seabed:SEED, etopo; default seabed)')
    p.add_argument('--scenario', choices=tuple(SCENARIOS), default=None,
                   help='benchmark scenario (scaled to the grid when it is not 992 x 992)')
    p.add_argument('--start', type=float, nargs=2, metavar=('X', 'Y'), default=None,
                   help='start point, cells (x = column, y = row)')
    p.add_argument('--goal', type=float, nargs=2, metavar=('X', 'Y'), default=None,
                   help='goal point, cells')
    p.add_argument('--world', action='store_true',
                   help='--start/--goal are map-frame metres instead of cells')
    p.add_argument('--lonlat', action='store_true',
                   help='--start/--goal are longitude latitude degrees (WGS84; georeferenced '
                        'terrains)')
    p.add_argument('--seed', type=int, default=0, help='random seed of the planner (default 0)')
    p.add_argument('--param', action='append', default=[], metavar='KEY=VALUE',
                   help='planner parameter (repeatable), e.g. --param max_steps=5000')
    p.add_argument('--goal-tolerance', type=positive_float, default=2.0,
                   help='success radius around the goal, cells (default 2)')
    p.add_argument('--reference', action='store_true',
                   help='also run A* for the shortest grid path and report optimality')
    p.add_argument('--currents', default=None, metavar='SPEC',
                   help='ocean currents: uniform:SPEED:DIRECTION_DEG, shear:SPEED, '
                        'vortex:SPEED[:RADIUS[:X:Y]], double_gyre:AMPLITUDE[:PERIOD_S[:START_S]] '
                        '(time-varying with a period) or a NetCDF file (uo/vo or u/v); adds '
                        'travel_time_s and energy, and astar/dijkstra plan in them with --param '
                        'cost=time')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--out', type=Path, default=None, help='write a PNG of the path here')
    p.add_argument('--save-path', type=Path, default=None, metavar='CSV',
                   help='write the path as x,y rows (cells)')
    add_terrain_arguments(p)
    add_geo_output_arguments(p)
    p.set_defaults(func=run)


_ROWS = (('success', 'success', '{}'), ('length', 'length (cells)', '{:.2f}'),
         ('euclid', 'straight line (cells)', '{:.2f}'), ('optimality', 'optimality', '{:.4f}'),
         ('smoothness', 'smoothness', '{:.4g}'), ('turning', 'turning (rad)', '{:.3f}'),
         ('max_turn', 'max turn (rad)', '{:.3f}'), ('collision_rate', 'collision rate', '{:.4f}'),
         ('min_clearance', 'min clearance (cells)', '{:.2f}'),
         ('final_distance', 'final distance (cells)', '{:.3f}'), ('n_points', 'points', '{}'),
         ('travel_time_s', 'travel time (s)', '{:.2f}'), ('energy', 'energy (V^3 s)', '{:.4g}'))


def _vehicle_speed(args: argparse.Namespace, params: dict[str, Any]) -> float:
    """m/s through the water for travel time: the planner's vehicle_speed, else --speed."""
    from ..core.georef import DEFAULT_SPEED

    if 'vehicle_speed' in params:
        return float(params['vehicle_speed'])
    return DEFAULT_SPEED if args.speed is None else float(args.speed)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..core.geometry import path_length
    from ..core.jsonsafe import json_safe
    from ..core.maps import load_terrain
    from ..core.metrics import evaluate_path
    from ..core.planners import DISPLAY_NAMES, make_planner

    params = parse_params(args.param)
    terrain = load_terrain(args.terrain, **terrain_options(args))
    currents = None
    if args.currents is not None:
        from ..core.currents import parse_currents
        currents = parse_currents(args.currents, terrain)
        terrain = terrain.with_currents(currents)
    label, start, goal = resolve_endpoints(terrain, args)
    planner = make_planner(args.planner, **params)
    result = planner.plan(terrain, start, goal, seed=args.seed)
    reference = None
    if args.reference:
        ref = make_planner('astar').plan(terrain, start, goal, seed=args.seed)
        reference = path_length(ref.path) if ref.success else None
    metrics = evaluate_path(terrain, result.path, goal, args.goal_tolerance, start=start,
                            reference_length=reference, currents=currents,
                            vehicle_speed=_vehicle_speed(args, params))
    if args.save_path is not None:
        np.savetxt(args.save_path, result.path, delimiter=',', header='x,y', comments='',
                   fmt='%.6f')
    geo_files = write_geo_outputs(args, terrain, [{
        'path': result.path, 'planner': args.planner, 'success': result.success,
        'plan_time_s': result.time_s, 'scenario': label}])
    if args.out is not None:
        from ..core.render import render_terrain
        title = (f'{DISPLAY_NAMES.get(args.planner, args.planner)} on {terrain.name or "terrain"}'
                 f' ({label}): {"success" if result.success else "failed"}, '
                 f'{metrics.length:.1f} cells')
        render_terrain(terrain, args.out, [(args.planner, result.path)], title=title,
                       start=start, goal=goal)
    if args.json:
        doc = {
            'planner': args.planner, 'terrain': terrain_summary(terrain), 'scenario': label,
            'start': list(start), 'goal': list(goal), 'seed': args.seed, 'params': params,
            'success': result.success, 'reason': result.reason, 'time_s': result.time_s,
            'reference_length': reference, 'metrics': metrics.to_dict(), 'info': result.info,
        }
        if args.out is not None:
            doc['png'] = str(args.out)
        if geo_files:
            doc['geo_files'] = [str(f) for f in geo_files]
        print(json.dumps(json_safe(doc), indent=2))
    else:
        name = DISPLAY_NAMES.get(args.planner, args.planner)
        print(f'{name} on {terrain.name or args.terrain} {terrain.width}x{terrain.height}, '
              f'{label}: ({start[0]:g}, {start[1]:g}) -> ({goal[0]:g}, {goal[1]:g}), '
              f'seed {args.seed}')
        values = metrics.to_dict()
        for key, text, fmt in _ROWS:
            v = values.get(key)  # travel time and energy only with --currents
            if v is None or isinstance(v, float) and math.isnan(v):
                continue
            print(f'  {text:<24}{fmt.format(v)}')
        print(f'  {"time (s)":<24}{result.time_s:.3f}')
        if not result.success and result.reason:
            print(f'  {"reason":<24}{result.reason}')
        if args.out is not None:
            print(f'  {"figure":<24}{args.out}')
        for f in geo_files:
            print(f'  {"wrote":<24}{f}')
    return 0 if result.success else 3
