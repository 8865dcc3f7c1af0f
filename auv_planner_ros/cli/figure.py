"""`auv-planner figure`: re-render the benchmark figures from a saved results directory.

Reads ``results.json`` and ``paths.npz`` written by ``auv-planner bench`` (and the terrain:
``terrain.npz`` when saved, else rebuilt from the spec recorded in the results).
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ['register', 'run']


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'figure', help='re-render benchmark figures from a results directory',
        description='Re-render fig1_apf_st_hybrid.png, bars_vs_paper.png and '
                    'paths_<scenario>.png from the results written by `auv-planner bench`.')
    p.add_argument('results', type=Path, metavar='RESULTS_DIR',
                   help='directory holding results.json and paths.npz')
    p.add_argument('--out', type=Path, default=None,
                   help='where to write the PNGs (default RESULTS_DIR/figures)')
    p.add_argument('--report', action='store_true',
                   help='also rewrite RESULTS_DIR/report.md with links to the figures')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.figures import write_figures
    from ..core.report import write_report
    from ..core.results_io import load_results, load_terrain_of

    results = load_results(args.results)
    terrain = load_terrain_of(args.results, results)
    out = args.out if args.out is not None else args.results / 'figures'
    files = write_figures(results, terrain, out)
    if args.report:
        write_report(results, args.results, figures=[f.name for f in files])
    for f in files:
        print(f)
    return 0
