"""`auv-planner`: the command-line front of the package.

Each subcommand lives in its own module here exposing ``register(subparsers)`` (adds its
parser and sets ``func``) — thin commands over core functions. A failing command exits
non-zero with one readable line on stderr.
"""
from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ['main']

# subcommand module names, in --help order
_COMMANDS = ('plan', 'terrain', 'bench', 'train', 'replay_eval', 'bag', 'figure')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='auv-planner',
        description='AUV path planning over seabed elevation grids (auv_planner_ros).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in _COMMANDS:
        try:
            mod = importlib.import_module(f'{__name__}.{name}')
        except ImportError as e:  # a command whose module is not built yet
            if e.name != f'{__name__}.{name}':
                raise
            continue
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print('auv-planner: interrupted', file=sys.stderr)
        return 130
    except (ValueError, OSError) as e:
        print(f'auv-planner {args.command}: error: {e}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
