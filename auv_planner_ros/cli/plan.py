"""`auv-planner plan`: run one planner on one start/goal and print the metrics.

The same objects the benchmark uses, end to end: ``load_terrain`` -> ``make_planner`` ->
``plan`` -> ``evaluate_path`` (-> ``render_terrain`` with ``--out``).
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

__all__ = ['register', 'run', 'parse_params', 'resolve_endpoints']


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
    if args.world:
        start = tuple(float(v) for v in terrain.to_grid(start))
        goal = tuple(float(v) for v in terrain.to_grid(goal))
    return 'custom', start, goal


def _json_safe(value: Any) -> Any:
    """Info dicts may hold numpy scalars/arrays; keep what JSON can say, summarise the rest."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist() if value.size <= 16 else f'array{list(value.shape)}'
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ('inf' if value > 0 else '-inf')
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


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
    p.add_argument('--seed', type=int, default=0, help='random seed of the planner (default 0)')
    p.add_argument('--param', action='append', default=[], metavar='KEY=VALUE',
                   help='planner parameter (repeatable), e.g. --param max_steps=5000')
    p.add_argument('--goal-tolerance', type=positive_float, default=2.0,
                   help='success radius around the goal, cells (default 2)')
    p.add_argument('--reference', action='store_true',
                   help='also run A* for the shortest grid path and report optimality')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--out', type=Path, default=None, help='write a PNG of the path here')
    p.add_argument('--save-path', type=Path, default=None, metavar='CSV',
                   help='write the path as x,y rows (cells)')
    add_terrain_arguments(p)
    p.set_defaults(func=run)


_ROWS = (('success', 'success', '{}'), ('length', 'length (cells)', '{:.2f}'),
         ('euclid', 'straight line (cells)', '{:.2f}'), ('optimality', 'optimality', '{:.4f}'),
         ('smoothness', 'smoothness', '{:.4g}'), ('turning', 'turning (rad)', '{:.3f}'),
         ('max_turn', 'max turn (rad)', '{:.3f}'), ('collision_rate', 'collision rate', '{:.4f}'),
         ('min_clearance', 'min clearance (cells)', '{:.2f}'),
         ('final_distance', 'final distance (cells)', '{:.3f}'), ('n_points', 'points', '{}'))


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..core.maps import load_terrain
    from ..core.metrics import evaluate_path
    from ..core.planners import DISPLAY_NAMES, make_planner

    params = parse_params(args.param)
    terrain = load_terrain(args.terrain, **terrain_options(args))
    label, start, goal = resolve_endpoints(terrain, args)
    planner = make_planner(args.planner, **params)
    result = planner.plan(terrain, start, goal, seed=args.seed)
    reference = None
    if args.reference:
        ref = make_planner('astar').plan(terrain, start, goal, seed=args.seed)
        reference = float(np.sum(np.hypot(*np.diff(ref.path, axis=0).T))) if ref.success \
            else None
    metrics = evaluate_path(terrain, result.path, goal, args.goal_tolerance, start=start,
                            reference_length=reference)
    if args.save_path is not None:
        np.savetxt(args.save_path, result.path, delimiter=',', header='x,y', comments='',
                   fmt='%.6f')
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
        print(json.dumps(_json_safe(doc), indent=2))
    else:
        name = DISPLAY_NAMES.get(args.planner, args.planner)
        print(f'{name} on {terrain.name or args.terrain} {terrain.width}x{terrain.height}, '
              f'{label}: ({start[0]:g}, {start[1]:g}) -> ({goal[0]:g}, {goal[1]:g}), '
              f'seed {args.seed}')
        values = metrics.to_dict()
        for key, text, fmt in _ROWS:
            v = values[key]
            if isinstance(v, float) and math.isnan(v):
                continue
            print(f'  {text:<24}{fmt.format(v)}')
        print(f'  {"time (s)":<24}{result.time_s:.3f}')
        if not result.success and result.reason:
            print(f'  {"reason":<24}{result.reason}')
        if args.out is not None:
            print(f'  {"figure":<24}{args.out}')
    return 0 if result.success else 3
