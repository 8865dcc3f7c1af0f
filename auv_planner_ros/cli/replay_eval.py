"""`auv-planner replay-eval BAG`: run planners offline against the maps recorded in a bag.

"Bag replay against recorded maps": every ``nav_msgs/OccupancyGrid`` in the bag (identical
republished maps counted once), with the goals recorded on ``goal_pose``
(``geometry_msgs/PoseStamped``; each goal belongs to the newest map before it) and a start from
``--start X Y`` (metres, map frame) or else the newest ``nav_msgs/Odometry`` before the goal
(the first one in the bag if none precedes it), is planned by each chosen planner through
``core.planners.make_planner`` — the same code the benchmark and the nodes run. The message ->
terrain conversion is the nodes' own (``ros.conversions.terrain_from_occupancy_grid``), so
offline and live see the same grid. The figure marks every goal of the map (and every
distinct start).

A damaged bag is refused (exit status 1, naming the file and chunk) unless
``--skip-damaged-chunks``; then the damaged chunks are left out and the number of messages
dropped is printed.

Writes ``metrics.csv``, ``metrics.md`` (a markdown table) and ``map_<i>.png`` (terrain with every
planner's path) to ``--out``. Metrics are ``core.metrics.evaluate_path``'s; optimality is
relative to the A* length when ``astar`` is among the planners.

``--crs`` (a CRS string, or a georeferenced terrain file/name to take it from) says which
projected CRS the recorded map frame is (map_publisher publishes a NetCDF/GeoTIFF terrain in
its CRS); then ``--geojson`` / ``--waypoints`` write the planned paths in latitude/longitude.
"""
from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
import hashlib
import math
from pathlib import Path
import sys
from typing import Any, Sequence

import numpy as np

from . import positive_float
from .plan import add_geo_output_arguments, write_geo_outputs

__all__ = ['register', 'run', 'MapCase', 'collect_cases', 'DEFAULT_PLANNERS']

DEFAULT_PLANNERS = ('astar', 'theta_star', 'hybrid_apf_st')
_COLUMNS = ('map', 'goal', 'planner', 'success', 'length_cells', 'length_m', 'smoothness',
            'collision_rate', 'turning_rad', 'optimality', 'min_clearance', 'time_s', 'reason')


@dataclass
class MapCase:
    """One distinct recorded map and the planning queries made against it."""

    index: int
    topic: str
    stamp_ns: int
    terrain: Any
    goals: list[tuple[int, np.ndarray]]  # (receive time, goal in cells)
    starts: list[np.ndarray | None]


def _map_key(msg: Any) -> str:
    info = msg.info
    h = hashlib.sha1()
    h.update(repr((info.width, info.height, info.resolution, info.origin.position.x,
                   info.origin.position.y)).encode())
    h.update(bytes(np.asarray(msg.data, dtype=np.int8).tobytes()))
    return h.hexdigest()


def collect_cases(bag_path: str | Path, *, start_m: Sequence[float] | None = None,
                  tau: float = 0.6, goal_topic: str = 'goal_pose',
                  skip_damaged: bool = False) -> list[MapCase]:
    """Distinct maps of the bag with their goals and starts (grid cells).

    The bag is checked whole first: :class:`..bag.errors.BagCorruptError` on damage unless
    ``skip_damaged`` (then the dropped messages are reported on stderr).
    """
    from ..bag.reader import BagReader
    from ..ros.conversions import odometry_to_grid, pose_to_grid, terrain_from_occupancy_grid

    reader = BagReader(bag_path, skip_damaged=skip_damaged)
    damaged = reader.verify()
    if damaged:
        print(f'{bag_path}: skipped {len(damaged)} damaged chunk(s), '
              f'{reader.dropped_messages} messages dropped', file=sys.stderr)
    map_topics = [n for n, t in reader.topics.items() if t.type == 'nav_msgs/msg/OccupancyGrid']
    goal_topics = [n for n, t in reader.topics.items()
                   if t.type == 'geometry_msgs/msg/PoseStamped' and
                   n.rstrip('/').split('/')[-1] == goal_topic]
    odom_topics = [n for n, t in reader.topics.items() if t.type == 'nav_msgs/msg/Odometry']
    if not map_topics:
        raise ValueError(f'{bag_path}: no nav_msgs/msg/OccupancyGrid topic in the bag')
    cases: list[MapCase] = []
    seen: dict[str, int] = {}
    odoms: list[tuple[int, Any]] = []
    pending_goals: list[tuple[int, Any]] = []
    for m in reader.messages(map_topics + goal_topics + odom_topics):
        if m.topic in map_topics:
            msg = reader.deserialize(m)
            key = _map_key(msg)
            if key in seen:
                continue
            terrain = terrain_from_occupancy_grid(msg, tau=tau)
            seen[key] = len(cases)
            cases.append(MapCase(len(cases), m.topic, m.timestamp_ns, terrain, [], []))
            if len(cases) == 1:
                for t, goal_msg in pending_goals:  # goals before the first map belong to it
                    cases[0].goals.append((t, pose_to_grid(terrain, goal_msg.pose)[0]))
                pending_goals.clear()
        elif m.topic in goal_topics:
            msg = reader.deserialize(m)
            if cases:
                case = cases[-1]
                case.goals.append((m.timestamp_ns, pose_to_grid(case.terrain, msg.pose)[0]))
            else:
                pending_goals.append((m.timestamp_ns, msg))
        else:
            odoms.append((m.timestamp_ns, reader.deserialize(m)))
    for case in cases:
        for t, _ in case.goals:
            if start_m is not None:
                case.starts.append(case.terrain.to_grid(np.asarray(start_m, dtype=float)))
                continue
            before = [o for ts, o in odoms if ts <= t]
            odom = before[-1] if before else (odoms[0][1] if odoms else None)
            case.starts.append(None if odom is None else odometry_to_grid(case.terrain, odom)[0])
    return cases


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return 'nan' if math.isnan(v) else (f'{v:.4g}' if abs(v) < 1e4 else f'{v:.0f}')
    return str(v)


def _write_tables(out: Path, rows: list[dict[str, Any]], bag: Path) -> str:
    """``metrics.csv`` and ``metrics.md`` in ``out``; the markdown table."""
    with open(out / 'metrics.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, '') for k in _COLUMNS})
    lines = ['| ' + ' | '.join(_COLUMNS) + ' |', '|' + '---|' * len(_COLUMNS)]
    lines += ['| ' + ' | '.join(_fmt(r.get(k, '')) for k in _COLUMNS) + ' |' for r in rows]
    table = '\n'.join(lines) + '\n'
    (out / 'metrics.md').write_text(f'# replay-eval of {bag}\n\n' + table)
    return table


def run(args: argparse.Namespace) -> int:
    from ..core.errors import AuvPlannerError
    from ..core.metrics import evaluate_path
    from ..core.planners import make_planner, PLANNERS
    from ..core.render import render_terrain

    planners = [p.strip() for p in ','.join(args.planners).split(',') if p.strip()]
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise ValueError(f'unknown planner(s) {", ".join(unknown)}; known: {", ".join(PLANNERS)}')
    cases = collect_cases(args.bag, start_m=args.start, tau=args.tau,
                          skip_damaged=args.skip_damaged_chunks)
    if args.crs is not None:
        _georeference(cases, args.crs)
    geo_plans: list[dict[str, Any]] = []
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    instances: dict[str, Any] = {}
    for case in cases:
        if not case.goals:
            print(f'map {case.index} ({case.topic}): no goal recorded after it, skipped',
                  file=sys.stderr)
            continue
        drawn: list[tuple[str, np.ndarray]] = []
        for gi, ((_, goal), start) in enumerate(zip(case.goals, case.starts)):
            if start is None:
                raise ValueError('the bag has no nav_msgs/Odometry to take a start from; '
                                 'pass --start X Y (metres, map frame)')
            ref_len: float | None = None
            results = []
            for name in planners:
                try:
                    planner = instances.get(name) or make_planner(name)
                    instances[name] = planner
                    res = planner.plan(case.terrain, start, goal, seed=args.seed)
                except (AuvPlannerError, OSError) as e:  # e.g. missing trained weights
                    results.append((name, None, str(e)))
                    continue
                if name == 'astar' and res.success:
                    ref_len = float(sum(np.linalg.norm(np.diff(res.path, axis=0), axis=1)))
                results.append((name, res, res.info.get('reason', '')))
            for name, res, reason in results:
                row: dict[str, Any] = {'map': case.index, 'goal': gi, 'planner': name}
                if res is None:
                    row.update({'success': False, 'reason': reason})
                    rows.append(row)
                    continue
                m = evaluate_path(case.terrain, res.path, goal, args.goal_tolerance,
                                  start=start, reference_length=ref_len)
                row.update({'success': bool(res.success and m.success),
                            'length_cells': m.length,
                            'length_m': m.length * case.terrain.resolution,
                            'smoothness': m.smoothness, 'collision_rate': m.collision_rate,
                            'turning_rad': m.turning, 'optimality': m.optimality,
                            'min_clearance': m.min_clearance, 'time_s': res.time_s,
                            'reason': '' if res.success else reason})
                rows.append(row)
                label = name if len(case.goals) == 1 else f'{name} #{gi}'
                drawn.append((label, res.path))
                geo_plans.append({'path': res.path, 'terrain': case.terrain, 'planner': name,
                                  'success': row['success'], 'map': case.index, 'goal': gi})
        png = out / f'map_{case.index}.png'
        render_terrain(case.terrain, png, drawn, title=f'{Path(args.bag).name}: map '
                       f'{case.index} ({case.terrain.width} x {case.terrain.height}), '
                       f'{len(case.goals)} goal(s)',
                       start=np.unique(np.array(case.starts, dtype=float), axis=0),
                       goal=np.array([g for _, g in case.goals], dtype=float))
    if not rows:
        raise ValueError(f'{args.bag}: no map with a goal to evaluate')
    print(_write_tables(out, rows, args.bag), end='')
    print(f'wrote {out / "metrics.csv"}, {out / "metrics.md"} and {len(cases)} figure(s)')
    if geo_plans:
        for f in write_geo_outputs(args, geo_plans[0]['terrain'], geo_plans):
            print(f'wrote {f}')
    return 0


def _georeference(cases: list[MapCase], crs: str) -> None:
    """Give each recorded map the CRS its frame is in (cell (0, 0) at the map origin)."""
    from ..core.georef import local_crs
    from ..core.terrain import Terrain

    if any(c in crs for c in ':+') or crs.upper().startswith(('PROJCS', 'PROJCRS')):
        text = local_crs(0.0, 0.0, crs)
    else:
        from ..core.maps import load_terrain
        src = load_terrain(crs)
        if not src.georeferenced:
            raise ValueError(f'--crs {crs}: that terrain has no CRS')
        text = src.crs
    for case in cases:
        t = case.terrain
        gt = (t.resolution, 0.0, t.origin[0], 0.0, t.resolution, t.origin[1])
        case.terrain = Terrain(t.elevation, tau=t.tau, resolution=t.resolution,
                               origin=t.origin, name=t.name, crs=text, geotransform=gt)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        'replay-eval', help='plan offline on every map recorded in a bag and compare planners',
        description='Every OccupancyGrid map in the bag, with the goals recorded on goal_pose '
                    'and a start from --start or the first odometry, planned by each planner; '
                    'writes metrics.csv, metrics.md and a figure per map.')
    p.add_argument('bag', type=Path, help='bag directory or .mcap file')
    p.add_argument('--planners', nargs='+', default=list(DEFAULT_PLANNERS),
                   help=f'planner names, space or comma separated (default: '
                        f'{" ".join(DEFAULT_PLANNERS)})')
    p.add_argument('--start', nargs=2, type=float, metavar=('X', 'Y'), default=None,
                   help='start in metres in the map frame (default: the recorded odometry)')
    p.add_argument('--out', type=Path, required=True, help='output directory')
    p.add_argument('--tau', type=float, default=0.6,
                   help='unsafe threshold on cell value / 100 (default 0.6, as the nodes)')
    p.add_argument('--goal-tolerance', type=positive_float, default=2.0,
                   help='success radius in cells (default 2)')
    p.add_argument('--seed', type=int, default=0, help='planner seed (default 0)')
    p.add_argument('--skip-damaged-chunks', action='store_true',
                   help='evaluate a damaged bag without its damaged chunks (default: refuse '
                        'it) and say how many messages were dropped')
    p.add_argument('--crs', default=None, metavar='CRS_OR_TERRAIN',
                   help='the projected CRS of the recorded map frame (EPSG:..., a PROJ string, '
                        'or a georeferenced terrain file/name such as etopo to take it from); '
                        'needed by --geojson/--waypoints')
    add_geo_output_arguments(p)
    p.set_defaults(func=run)
