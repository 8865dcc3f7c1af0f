"""`auv-planner bench`: the paper's Tables 1 and 2 re-measured, with figures.

Thin front of :func:`core.bench.run_benchmark`, :mod:`core.report` and :mod:`core.figures`;
``make bench`` runs ``auv-planner bench --planners all,ablations --scenarios all --seeds 3
--out bench_out --docs docs --reference``. Exit status 3 when a collision-free path beats its
scenario's exact any-angle optimum (after everything is written).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shlex
import shutil
import sys
import time
from typing import Any

from . import name_list, nonnegative_int, positive_float, positive_int

__all__ = ['register', 'run', 'parse_params', 'DEFAULT_WORKERS']

# One single-threaded Dask worker per core (see core.sweep): more workers than cores would
# only time the scheduler.
DEFAULT_WORKERS = max(1, os.cpu_count() or 1)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'bench', help='benchmark planners x scenarios x seeds; tables and figures vs the paper',
        description='Run planners x scenarios x seeds on one terrain and write results.csv, '
                    "results.json, paths.npz, report.md (the paper's Tables 1 and 2 with its "
                    'values beside ours) and figures/ into --out.')
    p.add_argument('--planners', default='all', type=name_list,
                   help='"all" (every registry planner, default), "ablations" (the learned '
                        'planners and their ablations) or a comma list of registry names and '
                        'variants NAME[KEY=VALUE,...], e.g. all,ablations or '
                        '"astar,hybrid_apf_st[w2=0]"')
    p.add_argument('--scenarios', default='all', type=name_list,
                   help='"all" (the five, default) or a comma list: diagonal,cross,medium,'
                        'reverse,long')
    p.add_argument('--seeds', type=positive_int, default=3,
                   help='runs per planner x scenario: seeds 0..N-1 (timing repeats for '
                        'deterministic planners); default 3')
    p.add_argument('--workers', type=nonnegative_int, default=DEFAULT_WORKERS,
                   help='worker processes of the embedded Dask LocalCluster (0 = serially in '
                        f'this process); default {DEFAULT_WORKERS}, one per core')
    p.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                   help='run on an existing Dask cluster (workers started with `dask worker '
                        'tcp://HOST:8786`) instead of an embedded one')
    p.add_argument('--terrain', default='seabed',
                   help='"seabed" (generate_seabed(992, 0), default), "seabed:SEED[:SIZE]", '
                        '"etopo" (the shipped real tile) or a map file (.npy/.npz/.nc/.tif/'
                        '.yaml/.map); a georeferenced one also gets paths.geojson')
    p.add_argument('--seabeds', type=nonnegative_int, default=0, metavar='N',
                   help='sweep N procedural seabeds (seabed:0 .. seabed:N-1, size of '
                        '--terrain seabed:SEED:SIZE if given) instead of one terrain; tables '
                        'pool them, figures show the first')
    p.add_argument('--out', type=Path, default=Path('bench_out'),
                   help='results directory (default bench_out)')
    p.add_argument('--docs', type=Path, default=None,
                   help='also write DIR/benchmarks.md and DIR/figures/*.png (the repo: docs)')
    p.add_argument('--readme', type=Path, default=None,
                   help="also regenerate the README's Table 1 and ablation blocks "
                        '(<!-- begin bench-table1 --> ... <!-- end bench-table1 -->, '
                        'bench-ablations) from this run')
    p.add_argument('--reference', action='store_true',
                   help='also compile and run the C++ A*/Dijkstra yardstick on the same grid '
                        'and queries; prints our time / reference time per query')
    p.add_argument('--reference-repeats', type=positive_int, default=3,
                   help='repeats of the C++ yardstick per query (its fastest is used)')
    p.add_argument('--goal-tolerance', type=positive_float, default=2.0,
                   help='success radius around the goal, cells (default 2)')
    p.add_argument('--param', action='append', default=[], metavar='PLANNER.KEY=VALUE',
                   help='a non-default planner option, e.g. rrt_star.max_iterations=5000 '
                        '(repeatable; VALUE is read as YAML: 3, 0.5, true, text)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--currents', default=None, metavar='SPEC',
                   help='fly every path in this current (e.g. double_gyre:0.5, see `plan '
                        '--currents`) beside the time-optimal A* plan: writes currents.md '
                        '(and DIR/currents_SPEC.md with --docs) instead of the paper tables')
    p.add_argument('--vehicle-speed', type=positive_float, default=1.0,
                   help='with --currents: speed through the water, m/s (default 1)')
    p.set_defaults(func=run)


def parse_params(items: list[str]) -> dict[str, dict[str, Any]]:
    """``['rrt_star.max_iterations=5000', ...]`` -> ``{'rrt_star': {'max_iterations': 5000}}``."""
    import yaml
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, eq, value = item.partition('=')
        planner, dot, name = key.strip().partition('.')
        if not (eq and dot and planner and name):
            raise ValueError(f'--param {item!r}: expected PLANNER.KEY=VALUE')
        out.setdefault(planner, {})[name] = yaml.safe_load(value) if value.strip() else ''
    return out


def _command(args: argparse.Namespace) -> str:
    """The canonical command line that reproduces this run."""
    parts = ['auv-planner', 'bench', '--planners', args.planners, '--scenarios', args.scenarios,
             '--seeds', str(args.seeds), '--workers', str(args.workers), '--terrain',
             args.terrain, '--out', str(args.out)]
    if args.scheduler:
        parts += ['--scheduler', args.scheduler]
    if args.seabeds:
        parts += ['--seabeds', str(args.seabeds)]
    if args.docs is not None:
        parts += ['--docs', str(args.docs)]
    if args.readme is not None:
        parts += ['--readme', str(args.readme)]
    if args.reference:
        parts += ['--reference', '--reference-repeats', str(args.reference_repeats)]
    if args.goal_tolerance != 2.0:
        parts += ['--goal-tolerance', f'{args.goal_tolerance:g}']
    for item in args.param:
        parts += ['--param', item]
    if args.currents:
        parts += ['--currents', args.currents, '--vehicle-speed', f'{args.vehicle_speed:g}']
    return ' '.join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from ..core.bench import build_terrain, run_benchmark
    from ..core.report import headline_sections, readme_blocks, report_context, write_report
    from ..core.report_format import update_marked
    from ..core.results_io import write_results

    if args.seeds < 1:
        raise ValueError(f'--seeds must be >= 1, got {args.seeds}')
    if args.workers < 0:
        raise ValueError(f'--workers must be >= 0, got {args.workers}')
    if args.seabeds < 0:
        raise ValueError(f'--seabeds must be >= 0, got {args.seabeds}')
    params = parse_params(args.param)
    t0 = time.perf_counter()
    terrain_spec: str | list[str] = args.terrain
    if not args.terrain.startswith(('seabed', 'etopo')):
        build_terrain(args.terrain)  # a bad map file fails here, before any worker starts
    if args.seabeds:
        size = args.terrain.split(':')[2] if args.terrain.count(':') == 2 else ''
        terrain_spec = [f'seabed:{k}' + (f':{size}' if size else '')
                        for k in range(args.seabeds)]
    if args.currents:  # the paths flown in a current: core.currents_bench
        from ..core.currents_bench import bench_command
        return bench_command(args, terrain_spec, params, _command(args))
    results = run_benchmark(terrain_spec, planners=args.planners, scenarios=args.scenarios,
                            seeds=args.seeds, workers=args.workers, scheduler=args.scheduler,
                            results_path=args.out / 'results.parquet',
                            goal_tolerance=args.goal_tolerance,
                            progress=not args.no_progress, cpp_reference=args.reference,
                            cpp_repeats=args.reference_repeats, command=_command(args),
                            planner_params=params)
    figures: list[Path] = []
    if not args.no_figures and results.terrain is not None:
        from ..core.figures import write_figures
        figures = write_figures(results, results.terrain, args.out / 'figures')
    results.meta['wall_s'] = time.perf_counter() - t0
    write_results(results, args.out)
    from .plan import write_bench_geojson  # paths.geojson when the terrain has a CRS
    write_bench_geojson(results, args.out / 'paths.geojson')
    report = write_report(results, args.out, figures=[f.name for f in figures])
    if args.docs is not None:
        args.docs.mkdir(parents=True, exist_ok=True)
        (args.docs / 'benchmarks.md').write_text(report.read_text())
        if figures:
            fig_dir = args.docs / 'figures'
            fig_dir.mkdir(parents=True, exist_ok=True)
            for f in figures:
                shutil.copyfile(f, fig_dir / f.name)
    ctx = report_context(results)
    if args.readme is not None:
        update_marked(args.readme, readme_blocks(ctx))
    sys.stdout.write('\n'.join(headline_sections(ctx)).rstrip() + '\n')
    bad = results.meta['bound_check']['violations']
    print(f'\nwrote {args.out}/ (results.parquet, results.csv, results.json, paths.npz, '
          'report.md'
          f'{", figures/" if figures else ""})'
          + (f' and {args.docs}/benchmarks.md' if args.docs is not None else '')
          + (f', {args.readme}' if args.readme is not None else '')
          + f' in {results.meta["wall_s"]:.0f} s')
    if bad:
        # everything is written first, so the offending paths can be inspected
        for v in bad:
            print(f'auv-planner bench: error: {v["planner"]} on {v["terrain"]}/{v["scenario"]}'
                  f'/{v["seed"]}: collision-free path of length {v["length"]:.6f} is shorter '
                  f'than the exact any-angle optimum {v["exact"]:.6f}', file=sys.stderr)
        return 3
    return 0
