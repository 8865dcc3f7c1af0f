"""`auv-planner evaluate`: the learned planners against their ablations on held-out seabeds.

Thin front of :func:`auv_planner_ros.training.evaluate.evaluate_heldout`; ``make evaluate``
runs it on the shipped weights and stores the figures in the model card.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shlex
import sys

from . import nonnegative_int, positive_int
from .bench import DEFAULT_WORKERS

__all__ = ['register', 'run', 'add_arguments', 'run_from_args']

# The defaults of training.evaluate, here so building the parser imports nothing heavy
_SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / 'data' / 'st_transformer.pt'
_SEABEDS = 50
_FIRST_SEED = 1


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'evaluate', help='held-out evaluation: learned planners vs ablations, paired CIs',
        description='Run the hybrid as shipped, without its model (w2=0), with the untrained '
                    'model, the standalone ST-Transformer trained and untrained and the greedy '
                    'rule on the same held-out episodes (seabeds x scenarios) through the Dask '
                    'sweep engine; paired bootstrap 95 %% intervals per weights file and the '
                    "spread over several; optionally stored in a model card's heldout section.")
    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return run_from_args(args)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``auv-planner evaluate`` (and ``python -m ...training.evaluate``)."""
    p.add_argument('--weights', nargs='+', type=Path, default=[_SHIPPED_WEIGHTS],
                   help='weights files (one per training seed; the first is the one the card '
                        "describes), each run in the rows of its model (the hybrid's own, in "
                        'its residual options, or the standalone one); default the shipped '
                        'auv_planner_ros/data/st_transformer.pt')
    p.add_argument('--seabeds', type=positive_int, default=_SEABEDS,
                   help=f'held-out seabeds (default {_SEABEDS})')
    p.add_argument('--first-seed', type=nonnegative_int, default=_FIRST_SEED,
                   help=f'first held-out seabed seed (default {_FIRST_SEED}; training '
                        'seeds must lie elsewhere)')
    p.add_argument('--size', type=positive_int, default=992, help='seabed size (default 992)')
    p.add_argument('--scenarios', default='all', help='"all" or a comma list')
    p.add_argument('--out', type=Path, required=True,
                   help='results folder (results.parquet, heldout.json); rerun to resume')
    p.add_argument('--card', type=Path, default=None,
                   help="model card to store the figures in (its 'heldout' section)")
    p.add_argument('--docs', type=Path, default=None,
                   help='also write the held-out tables as Markdown to this file')
    p.add_argument('--readme', type=Path, default=None,
                   help="also regenerate the README's held-out block "
                        '(<!-- begin heldout --> ... <!-- end heldout -->)')
    p.add_argument('--workers', type=nonnegative_int, default=DEFAULT_WORKERS,
                   help='Dask LocalCluster worker processes (0 = in this process); default '
                        'one per core')
    p.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                   help='run on an existing Dask cluster instead')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def _shown(path: Path) -> str:
    rel = os.path.relpath(path)
    return str(path) if rel.startswith('..') else rel


def run_from_args(args: argparse.Namespace) -> int:
    """Run the evaluation an argument namespace describes; print the headline tables."""
    from ..core.report_ablations import heldout_markdown
    from ..core.report_format import update_marked
    from ..training.evaluate import evaluate_heldout, update_card
    command = ' '.join(shlex.quote(str(a)) for a in [
        'auv-planner', 'evaluate', '--weights', *(_shown(w) for w in args.weights),
        '--seabeds', args.seabeds,
        '--first-seed', args.first_seed, '--size', args.size, '--scenarios', args.scenarios,
        '--out', args.out, *(['--card', args.card] if args.card else []),
        *(['--docs', args.docs] if args.docs else []),
        *(['--readme', args.readme] if args.readme else []), '--workers', args.workers,
        *(['--scheduler', args.scheduler] if args.scheduler else [])])
    block = evaluate_heldout(args.weights, seabeds=args.seabeds, first_seed=args.first_seed,
                             size=args.size, scenarios=args.scenarios, out=args.out,
                             workers=args.workers, scheduler=args.scheduler,
                             progress=not args.no_progress, command=command)
    if args.card is not None:
        update_card(args.card, block)
    text = heldout_markdown(block)
    if args.docs is not None:
        args.docs.parent.mkdir(parents=True, exist_ok=True)
        args.docs.write_text(text)
    if args.readme is not None:
        update_marked(args.readme, {'heldout': text.split('\n', 2)[2].splitlines()})
    sys.stdout.write(text)
    print(f'wrote {args.out}/heldout.json' + (f', {args.card}' if args.card else '')
          + (f', {args.docs}' if args.docs else '') + (f', {args.readme}' if args.readme else '')
          + f' in {block["wall_s"]:.0f} s')
    return 0
