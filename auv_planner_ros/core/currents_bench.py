"""Planners in an ocean current: travel time and energy beside length, and time-cost speed.

``auv-planner bench --currents SPEC`` (:func:`run_currents_bench`): the benchmark's planners
plan as they always do (:func:`core.bench.run_benchmark`, distance costs, same protocol); each
returned path is then flown in the current (:func:`core.currents.path_travel_time`, the
crab-angle model, at ``vehicle_speed``), and the time-optimal plan (``astar`` with
``cost='time'``) is added per scenario. The comparison row of every scenario is the
distance-optimal path (``astar``'s shortest 8-connected path, the table's *octile* reference)
flown in the same flow. Writes ``currents.md`` and ``figures/currents_<spec>.png`` (the paths
over a quiver plot of the field).

``python -m auv_planner_ros.core.currents_bench speed [--out PAGE.md]`` (:func:`speed_main`):
time-cost A* against distance-cost A* on the five scenarios over seabeds 0, 7 and 123 at 992^2
in a uniform current and the double gyre at 0.5 m/s (V = 1 m/s), the planners of a scenario
timed in turn in one process so machine load hits them alike. Distance A* as shipped (jump
point search) and on the binary heap (JPS off); time A* with the move bound heuristic on a
cold query (the edge costs of the map and current built) and with them kept, with landmarks,
and with the per-goal time-to-goal field on a first query (which builds it) and a repeat
query; each time-cost query split into edge costs, heuristic, search and smoothing.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
import datetime
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Sequence

import numpy as np

from .currents import CurrentField, parse_currents, path_travel_time
from .geometry import path_is_free, path_length
from .planners import DISPLAY_NAMES, make_planner, PLANNERS
from .scenarios import scaled_scenario, SCENARIOS
from .terrain import Terrain

__all__ = ['FlowRow', 'flown_rows', 'time_optimal_rows', 'currents_report',
           'currents_figure', 'run_currents_bench', 'bench_command', 'speed_rows',
           'speed_report', 'speed_main', 'main']

TIME_OPTIMAL = 'astar (time-optimal)'


@dataclass(frozen=True)
class FlowRow:
    """One path flown in the current."""
    planner: str
    scenario: str
    success: bool
    length: float
    travel_time_s: float
    energy: float
    collision_free: bool
    plan_time_s: float


def _flown(terrain: Terrain, field: CurrentField, planner: str, scenario: str, path, *,
           success: bool, plan_time_s: float, vehicle_speed: float) -> FlowRow:
    if path is None or len(path) < 2:
        return FlowRow(planner, scenario, False, math.nan, math.nan, math.nan, False,
                       plan_time_s)
    t, e = path_travel_time(field, path, vehicle_speed=vehicle_speed,
                            resolution=terrain.resolution)
    return FlowRow(planner, scenario, bool(success), path_length(path), t, e,
                   bool(path_is_free(terrain.unsafe_u8, path)), plan_time_s)


def flown_rows(results, field: CurrentField, *, vehicle_speed: float) -> list[FlowRow]:
    """Seed 0's path of every (planner, scenario) of a :class:`~.bench.BenchResults`, flown."""
    from .bench import path_key

    out = []
    for row in sorted(results.rows, key=lambda r: (r.scenario, r.planner)):
        if row.seed != 0:
            continue
        path = results.paths.get(path_key(row.planner, row.scenario, 0))
        out.append(_flown(results.terrain, field, row.planner, row.scenario, path,
                          success=row.success, plan_time_s=row.time_s,
                          vehicle_speed=vehicle_speed))
    return out


def time_optimal_rows(terrain: Terrain, field: CurrentField, scenarios, *,
                      vehicle_speed: float) -> tuple[list[FlowRow], dict[str, np.ndarray]]:
    """``astar`` with ``cost='time'`` on each placed scenario; rows and paths by scenario."""
    tc = terrain.with_currents(field)
    planner = make_planner('astar', cost='time', vehicle_speed=vehicle_speed)
    rows, paths = [], {}
    if scenarios:  # compile / load the kernels outside the timed plans, as the bench does
        planner.plan(tc, scenarios[0].start, scenarios[0].goal)
    for sc in scenarios:
        r = planner.plan(tc, sc.start, sc.goal)
        rows.append(_flown(terrain, field, TIME_OPTIMAL, sc.name, r.path if r.success else None,
                           success=r.success, plan_time_s=r.time_s,
                           vehicle_speed=vehicle_speed))
        if r.success:
            paths[sc.name] = r.path
    return rows, paths


def _fmt(v: float, nd: int = 1) -> str:
    return '—' if not math.isfinite(v) else f'{v:.{nd}f}'


def _saved(t: FlowRow, ref: FlowRow) -> str:
    if not (ref.travel_time_s > 0 and math.isfinite(ref.travel_time_s)):
        return '—'
    return f'{100 * (1.0 - t.travel_time_s / ref.travel_time_s):.1f} %'


def currents_report(rows: Sequence[FlowRow], meta: dict[str, Any],
                    figure: str | None = None) -> str:
    """The Markdown page: the comparison per scenario, then every planner's row."""
    scen = list(dict.fromkeys(r.scenario for r in rows))
    by = {(r.planner, r.scenario): r for r in rows}
    v = meta['vehicle_speed']
    # The title is the spec as given, as in the command line; the field's own name follows.
    lines = [f'# Planners in a current: {meta.get("spec", meta["currents"])}', '',
             f'Generated by `{meta["command"]}` on {meta["started_utc"]} '
             f'({meta["machine"]}; load average {meta["load_before"]:.1f} before, '
             f'{meta["load_after"]:.1f} after; {meta["wall_s"]:.0f} s).', '',
             f'Terrain `{meta["terrain"]}` ({meta["shape"][0]} x {meta["shape"][1]}, '
             f'{meta["resolution"]:g} m cells), current `{meta["currents"]}` (peak '
             f'{meta["max_current"]:.3g} m/s), vehicle speed through the water {v:g} m/s. '
             'Every path is flown in the current with the crab-angle model '
             '(`core.currents.path_travel_time`); energy is V³ × time. Planners other than the '
             'time-optimal row plan distance, as in the main benchmark (seed 0\'s path).', '',
             '## Distance-optimal against time-optimal, same flow', '',
             'Distance-optimal: A*\'s shortest 8-connected path (the benchmark\'s octile '
             'reference) and, where it ran, the exact shortest any-angle path '
             '(`optimal_any_angle`), each flown in the current; time-optimal: `astar` with '
             '`cost=time`. Saved: 1 − time-optimal time / that path\'s time.', '',
             '| scenario | A* shortest: length | time (s) | any-angle shortest: length | '
             'time (s) | time-optimal: length | time (s) | saved vs A* | saved vs any-angle '
             '| all collision-free |', '|---|---|---|---|---|---|---|---|---|---|']
    nan = FlowRow('', '', False, math.nan, math.nan, math.nan, True, math.nan)
    for s in scen:
        d, t = by.get(('astar', s)), by.get((TIME_OPTIMAL, s))
        if d is None or t is None:
            continue
        x = by.get(('optimal_any_angle', s), nan)
        free = d.collision_free and t.collision_free and x.collision_free
        lines.append(f'| {s} | {_fmt(d.length)} | {_fmt(d.travel_time_s)} | {_fmt(x.length)} '
                     f'| {_fmt(x.travel_time_s)} | {_fmt(t.length)} | '
                     f'{_fmt(t.travel_time_s)} | {_saved(t, d)} | {_saved(t, x)} | '
                     f'{"yes" if free else "NO"} |')
    if figure:
        lines += ['', f'![paths over the current field](figures/{figure})']
    lines += ['', '## Every planner', '',
              '`vs distance-opt`: travel time / the distance-optimal path\'s travel time in the '
              'same flow (below 1 = faster). `—`: no path, or a piece the vehicle cannot make '
              'good against the current.', '']
    for s in scen:
        lines += [f'### {s}', '', '| planner | success | length | travel time (s) | energy | '
                  'collision-free | vs distance-opt | plan time (s) |',
                  '|---|---|---|---|---|---|---|---|']
        ref = by.get(('astar', s))
        for r in [x for x in rows if x.scenario == s]:
            rel = (r.travel_time_s / ref.travel_time_s if ref is not None
                   and ref.travel_time_s > 0 else math.nan)
            lines.append(f'| {DISPLAY_NAMES.get(r.planner, r.planner)} | '
                         f'{"yes" if r.success else "no"} | {_fmt(r.length)} | '
                         f'{_fmt(r.travel_time_s)} | {_fmt(r.energy)} | '
                         f'{"yes" if r.collision_free else "no"} | {_fmt(rel, 3)} | '
                         f'{_fmt(r.plan_time_s, 3)} |')
        lines.append('')
    return '\n'.join(lines)


def currents_figure(terrain: Terrain, field: CurrentField, scenarios,
                    paths: dict[str, dict[str, np.ndarray]], out: Path) -> Path:
    """One panel per scenario: terrain, a quiver of the field, the distance- and time-optimal
    paths (``paths[scenario][label]``)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from .render import draw_endpoints, draw_path, draw_terrain

    n = len(scenarios)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.6), squeeze=False)
    h, w = terrain.shape
    step = max(1, max(h, w) // 20)
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    colours = {'distance-optimal': '#ffe119', 'time-optimal': '#e6194b'}
    for ax, sc in zip(axes[0], scenarios):
        draw_terrain(ax, terrain)
        # the longest arrow spans 0.9 of the arrow spacing
        ax.quiver(xs, ys, field.u[ys, xs], field.v[ys, xs], color='black', angles='xy',
                  scale_units='xy', scale=(field.max_speed / (0.9 * step)) or 1.0,
                  width=0.005, zorder=3)
        for label, p in paths.get(sc.name, {}).items():
            draw_path(ax, p, label, colour=colours.get(label))
        draw_endpoints(ax, sc.start, sc.goal)
        ax.set_title(sc.name, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0][0].legend(loc='lower right', fontsize=7)
    fig.suptitle(f'distance- and time-optimal paths in {field.name}', fontsize=11)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    from .figures import _save  # the benchmark figures' PNG palette: a quarter of the size

    _save(fig, out)
    plt.close(fig)
    return out


def _slug(spec: str) -> str:
    return ''.join(c if c.isalnum() or c in '._-' else '_' for c in Path(spec).name)


def run_currents_bench(spec: str, *, out: Path, docs: Path | None = None,
                       vehicle_speed: float = 1.0, figures: bool = True,
                       command: str = '', **bench_kw: Any) -> tuple[Path, list[FlowRow]]:
    """The benchmark (``bench_kw`` go to :func:`core.bench.run_benchmark`), every path flown
    in the current ``spec``, plus the time-optimal rows; writes ``out/currents.md`` (and
    ``docs/currents_<spec>.md`` with its figure when ``docs``)."""
    from .bench import run_benchmark
    from .machine import cpu_model

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    results = run_benchmark(command=command, **bench_kw)
    terrain = results.terrain
    field = parse_currents(spec, terrain)
    rows = flown_rows(results, field, vehicle_speed=vehicle_speed)
    timed, tpaths = time_optimal_rows(terrain, field, results.scenarios,
                                      vehicle_speed=vehicle_speed)
    rows += timed
    order = [s.name for s in results.scenarios]
    rank = {p: i for i, p in enumerate(PLANNERS)}
    rows.sort(key=lambda r: (order.index(r.scenario), rank.get(r.planner, len(rank))))
    fig_name = None
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        from .bench import path_key
        paths = {sc.name: {'distance-optimal': results.paths.get(path_key('astar', sc.name, 0)),
                           'time-optimal': tpaths.get(sc.name)} for sc in results.scenarios}
        paths = {k: {lb: p for lb, p in d.items() if p is not None} for k, d in paths.items()}
        fig_name = f'currents_{_slug(spec)}.png'
        currents_figure(terrain, field, results.scenarios, paths, out / 'figures' / fig_name)
    meta = {'currents': field.name or spec, 'spec': spec, 'command': command,
            'vehicle_speed': vehicle_speed,
            'started_utc': started.strftime('%Y-%m-%d %H:%M UTC'),
            'machine': f'{cpu_model()}, {os.cpu_count()} cores', 'load_before': load0,
            'load_after': os.getloadavg()[0], 'wall_s': time.perf_counter() - t0,
            'terrain': results.meta.get('terrain', ''), 'shape': list(terrain.shape),
            'resolution': terrain.resolution, 'max_current': field.max_speed}
    page = currents_report(rows, meta, fig_name)
    report = out / 'currents.md'
    report.write_text(page + '\n')
    (out / 'currents.json').write_text(_json(rows, meta))
    if docs is not None:
        docs.mkdir(parents=True, exist_ok=True)
        (docs / f'currents_{_slug(spec)}.md').write_text(page + '\n')
        if fig_name:
            (docs / 'figures').mkdir(exist_ok=True)
            (docs / 'figures' / fig_name).write_bytes((out / 'figures' / fig_name).read_bytes())
    return report, rows


def bench_command(args: argparse.Namespace, terrain_spec: Any, params: dict[str, Any],
                  command: str) -> int:
    """``auv-planner bench --currents SPEC``: :func:`run_currents_bench` with the bench
    options; prints the comparison table. A bad spec fails before any planning."""
    from .bench import build_terrain

    first = terrain_spec if isinstance(terrain_spec, str) else terrain_spec[0]
    parse_currents(args.currents, build_terrain(first))
    report, _ = run_currents_bench(
        args.currents, out=args.out, docs=args.docs, vehicle_speed=args.vehicle_speed,
        figures=not args.no_figures, command=command, terrain=terrain_spec,
        planners=args.planners, scenarios=args.scenarios, seeds=args.seeds,
        workers=args.workers, scheduler=args.scheduler,
        results_path=args.out / 'results.parquet', goal_tolerance=args.goal_tolerance,
        progress=not args.no_progress, planner_params=params)
    text = report.read_text()
    head = text.split('## Every planner')[0]
    print(head.rstrip())
    print(f'\nwrote {report}' + (f' and {args.docs}/' if args.docs is not None else ''))
    return 0


def _json(rows: Sequence[FlowRow], meta: dict[str, Any]) -> str:
    import json

    from .jsonsafe import json_safe

    return json.dumps(json_safe({'meta': meta, 'rows': [asdict(r) for r in rows]}), indent=1)


# --------------------------------------------------------------------------- speed
SPEED_SEABEDS = (0, 7, 123)
SPEED_CURRENTS = ('uniform:0.5:30', 'double_gyre:0.5')
# What one query is timed as, in the order of the table's columns.
SPEED_COLUMNS = ('jps', 'heap', 'cold', 'kept', 'landmarks', 'field_first', 'field_repeat')
# Landmarks of the ALT heuristic the speed comparison builds once per map and current.
SPEED_LANDMARKS = 4


def _heap_astar(terrain: Terrain):
    """Distance-cost A* on the binary heap, JPS off (the same graph and optimum)."""
    from .planners._grid import prepare_grid
    from .planners.grid_search import _heap_search, _trace

    def plan(start, goal):
        grid = prepare_grid(terrain, [('start', start), ('goal', goal)])
        s, g = grid.cell_index(np.asarray(start, float)), grid.cell_index(np.asarray(goal, float))
        _, came, _, found = _heap_search(grid.blocked, grid.elevation, 0.0, s, g, True)
        return _trace(came, grid.shape[1], s, g) if found else None
    return plan


def _timed(fn, repeats: int, before=None) -> tuple[float, Any]:
    """The best wall time of ``repeats`` calls and that call's result (its timing split)."""
    best, out = math.inf, None
    for _ in range(repeats):
        if before is not None:
            before()
        t0 = time.perf_counter()
        r = fn()
        t = time.perf_counter() - t0
        if t < best:
            best, out = t, r
    return best, out


def speed_rows(terrain: Terrain, field: CurrentField, *, repeats: int = 3,
               vehicle_speed: float = 1.0) -> list[dict[str, Any]]:
    """Per scenario, seconds (best of ``repeats``, each planner's runs in turn, so load hits
    all alike) of: distance-cost A* as shipped (jump point search), distance-cost A* on the
    binary heap (JPS off), time-cost A* with the move bound on a cold query (nothing cached:
    the edge costs built, ``cold``) and with the edge costs of the map and current kept (a new
    goal, ``kept``), with the larger of the move bound and the ALT
    bound (:data:`SPEED_LANDMARKS` landmarks, built once for the map and current before the
    first scenario: ``landmarks_build_s``; every query is then a new goal), and with the
    time-to-goal field on a first query (the field built) and a repeat query (the field kept);
    with the time-cost queries' split into edge costs, heuristic, search and smoothing, their
    expansions, and the travel times of the paths in the current."""
    from .planners.flow_edges import _EDGES
    from .planners.flow_search import _GOAL_FIELDS

    tc = terrain.with_currents(field)
    dist = make_planner('astar')
    heap = _heap_astar(tc)
    cold = make_planner('astar', cost='time', vehicle_speed=vehicle_speed)
    fielded = make_planner('astar', cost='time', vehicle_speed=vehicle_speed, goal_field=True)
    marked = make_planner('astar', cost='time', vehicle_speed=vehicle_speed,
                          landmarks=SPEED_LANDMARKS)
    scenarios = [scaled_scenario(sc, terrain.shape) for sc in SCENARIOS.values()]
    first = scenarios[0]  # compile and load every kernel first
    for p in (dist, cold, fielded):
        p.plan(tc, first.start, first.goal)
    heap(first.start, first.goal)
    build = marked.plan(tc, first.start, first.goal).info.get('heuristic_s', math.nan)
    out = []
    for sc in scenarios:
        t_d, rd = _timed(lambda: dist.plan(tc, sc.start, sc.goal), repeats)
        t_h, _ = _timed(lambda: heap(sc.start, sc.goal), repeats)
        t_0, r0 = _timed(lambda: cold.plan(tc, sc.start, sc.goal), repeats,
                         before=_EDGES.clear)
        t_c, rc = _timed(lambda: cold.plan(tc, sc.start, sc.goal), repeats)
        t_l, rl = _timed(lambda: marked.plan(tc, sc.start, sc.goal), repeats)
        t_f1, rf1 = _timed(lambda: fielded.plan(tc, sc.start, sc.goal), repeats,
                           before=_GOAL_FIELDS.clear)
        t_f, rf = _timed(lambda: fielded.plan(tc, sc.start, sc.goal), repeats)
        ok = all(r.success and path_is_free(terrain.unsafe_u8, r.path)
                 for r in (rd, rc, rl, rf))
        times = [path_travel_time(field, r.path, vehicle_speed=vehicle_speed,
                                  resolution=terrain.resolution)[0] if r.success else math.nan
                 for r in (rd, rc, rf)]
        row = {'scenario': sc.name, 'jps_s': t_d, 'heap_s': t_h, 'cold_s': t_0, 'kept_s': t_c,
               'landmarks_s': t_l, 'field_first_s': t_f1, 'field_repeat_s': t_f,
               'landmarks_build_s': build, 'expansions_kept': rc.info.get('expansions', -1),
               'expansions_landmarks': rl.info.get('expansions', -1),
               'expansions_field': rf.info.get('expansions', -1),
               'travel_distance_opt_s': times[0], 'travel_time_opt_s': times[1],
               'travel_field_s': times[2], 'collision_free': ok}
        for tag, r in (('cold', r0), ('kept', rc), ('landmarks', rl), ('field_first', rf1),
                       ('field_repeat', rf)):
            for part in ('edges_s', 'heuristic_s', 'search_s', 'smoothing_s'):
                row[f'{tag}_{part}'] = r.info.get(part, math.nan)
        out.append(row)
    return out


def _median(rows: Sequence[dict[str, Any]], num: str, den: str) -> float:
    return float(np.median([r[num] / r[den] for r in rows]))


def _speed_line(r: dict[str, Any]) -> str:
    ms = {k: 1e3 * r[f'{k}_s'] for k in SPEED_COLUMNS}
    return (f'| {r["scenario"]} | {ms["jps"]:.1f} | {ms["heap"]:.1f} | {ms["cold"]:.0f} '
            f'({1e3 * r["cold_edges_s"]:.0f}) | {ms["kept"]:.0f} | '
            f'{1e3 * r["kept_search_s"]:.0f} / {1e3 * r["kept_smoothing_s"]:.0f} | '
            f'{ms["landmarks"]:.0f} | {ms["field_first"]:.0f} '
            f'({1e3 * r["field_first_heuristic_s"]:.0f}) | {ms["field_repeat"]:.0f} | '
            f'{r["expansions_kept"]} / {r["expansions_landmarks"]} / {r["expansions_field"]} '
            f'| {r["travel_time_opt_s"]:.1f} vs {r["travel_distance_opt_s"]:.1f}'
            + ('' if r['collision_free'] else ' COLLISION') + ' |')


# (label, numerator, denominator) of the median-ratio table.
_RATIOS = (('cold / JPS', 'cold_s', 'jps_s'), ('cold / heap', 'cold_s', 'heap_s'),
           ('edges kept / JPS', 'kept_s', 'jps_s'),
           ('edges kept / heap', 'kept_s', 'heap_s'),
           ('ALT / JPS', 'landmarks_s', 'jps_s'), ('ALT / heap', 'landmarks_s', 'heap_s'),
           ('field 1st / JPS', 'field_first_s', 'jps_s'),
           ('field repeat / JPS', 'field_repeat_s', 'jps_s'),
           ('field repeat / heap', 'field_repeat_s', 'heap_s'),
           ('repeat search only / JPS', '_repeat_search_s', 'jps_s'))


def speed_report(runs: Sequence[tuple[str, str, list[dict[str, Any]]]],
                 meta: dict[str, Any]) -> str:
    """The Markdown page of :func:`speed_main`: one table per (seabed, current), then the
    median ratios to distance A* per current and overall."""
    lines = ['# Time-cost A* against distance-cost A*', '',
             f'Generated by `{meta["command"]}` on {meta["started_utc"]} ({meta["machine"]}; '
             f'load average {meta["load_before"]:.1f} before, {meta["load_after"]:.1f} after; '
             f'{meta["wall_s"]:.0f} s). Seabeds {meta["shape"][0]} x {meta["shape"][1]}, '
             f'V = {meta["vehicle_speed"]:g} m/s, best of {meta["repeats"]} runs per query, '
             'the planners of one scenario timed in turn.', '',
             'Columns (ms): distance-cost A\\* as shipped (jump point search) and on the binary '
             'heap (JPS off); time-cost A\\* with the move bound heuristic on a cold query '
             '(nothing cached: the first query on the map and current, which evaluates the '
             'moves as it searches after one pass over the field for the bound, that pass\'s '
             'share in brackets) and with the edge costs kept (a new goal on a known map and '
             'current), that query split into search / smoothing; with the larger of the move '
             'bound and '
             f'the ALT bound of {SPEED_LANDMARKS} landmarks built once per map and current '
             '(a new goal); with the exact time-to-goal field on a first query (the field '
             'built; its share in brackets) and on a repeat query to the same goal.', '']
    allrows = []
    for seabed, spec, rows in runs:
        allrows += rows
        lines += [f'## seabed {seabed}, `{spec}`', '',
                  f'Landmarks built once: {rows[0]["landmarks_build_s"]:.1f} s.', '',
                  '| scenario | A\\* JPS | A\\* heap | time A\\* cold (edges) | edges kept '
                  '| search / smoothing '
                  '| ALT, new goal | goal field 1st (field) | repeat | '
                  'expansions move bound / ALT / field | time-optimal vs shortest (s) |',
                  '|---|---:|---:|---:|---:|---|---:|---:|---:|---|---|']
        lines += [_speed_line(r) for r in rows] + ['']
    lines += ['## Median ratios', '',
              '| currents | queries | ' + ' | '.join(label for label, _, _ in _RATIOS) + ' |',
              '|---|---:|' + '---:|' * len(_RATIOS)]
    groups = [(spec, [r for _, sp, rows in runs if sp == spec for r in rows])
              for spec in dict.fromkeys(sp for _, sp, _ in runs)] + [('all', allrows)]
    for spec, rows in groups:
        for r in rows:
            r['_repeat_search_s'] = r['field_repeat_heuristic_s'] + r['field_repeat_search_s']
        lines.append(f'| {spec} | {len(rows)} | '
                     + ' | '.join(f'{_median(rows, n, d):.3g}' for _, n, d in _RATIOS) + ' |')
    return '\n'.join(lines) + '\n'


def speed_main(argv: Sequence[str] | None = None) -> int:
    """``python -m auv_planner_ros.core.currents_bench speed``."""
    ap = argparse.ArgumentParser(prog='python -m auv_planner_ros.core.currents_bench',
                                 description='time-cost A* speed against distance-cost A*')
    ap.add_argument('what', choices=['speed'])
    ap.add_argument('--currents', nargs='+', default=list(SPEED_CURRENTS))
    ap.add_argument('--seabeds', nargs='+', type=int, default=list(SPEED_SEABEDS))
    ap.add_argument('--size', type=int, default=992)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--vehicle-speed', type=float, default=1.0)
    ap.add_argument('--out', type=Path, default=None, help='write the Markdown page here')
    args = ap.parse_args(argv)
    from .machine import cpu_model
    from .seabed import generate_seabed

    meta = {'command': 'python -m auv_planner_ros.core.currents_bench '
                       + ' '.join(argv if argv is not None else sys.argv[1:]),
            'started_utc': f'{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}',
            'machine': f'{cpu_model()}, {os.cpu_count()} cores',
            'load_before': os.getloadavg()[0], 'vehicle_speed': args.vehicle_speed,
            'repeats': args.repeats, 'shape': (args.size, args.size)}
    t0 = time.perf_counter()
    runs = []
    for seabed in args.seabeds:
        terrain = generate_seabed(size=args.size, seed=seabed)
        for spec in args.currents:
            field = parse_currents(spec, terrain)
            runs.append((seabed, spec, speed_rows(terrain, field, repeats=args.repeats,
                                                  vehicle_speed=args.vehicle_speed)))
            print(f'seabed {seabed} {spec}: done ({time.perf_counter() - t0:.0f} s)',
                  flush=True)
    meta.update(load_after=os.getloadavg()[0], wall_s=time.perf_counter() - t0)
    page = speed_report(runs, meta)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(page)
    print(page)
    return 0


main = speed_main

if __name__ == '__main__':
    raise SystemExit(main())
