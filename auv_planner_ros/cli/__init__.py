"""`auv-planner`: the command-line front of the package.

Each subcommand lives in its own module here exposing ``register(subparsers)`` (adds its
parser and sets ``func``) — thin commands over core functions. A failing command exits
non-zero with one readable line on stderr: argument errors (``_Parser.error``, exit 2) as
well as the expected failures of a command (exit 1) — bad input files, weights that do not
load, sizes beyond what the machine can hold.
"""
from __future__ import annotations

import argparse
import importlib
import pickle
import sys
from typing import NoReturn

__all__ = ['main', 'positive_float', 'positive_int', 'nonnegative_int', 'name_list']

# subcommand module names, in --help order
_COMMANDS = ('plan', 'terrain', 'bench', 'evaluate', 'train', 'replay_eval', 'bag', 'figure')


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (sub-parsers inherit the class)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (v > 0.0 and v < float('inf')):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text}')
    return v


def _int(text: str, low: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if v < low:
        raise argparse.ArgumentTypeError(f'must be at least {low}, got {v}')
    return v


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    return _int(text, 1)


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    return _int(text, 0)


def name_list(text: str) -> str:
    """An argparse type: a comma list naming at least one thing (returned as given)."""
    if not [n for n in text.split(',') if n.strip()]:
        raise argparse.ArgumentTypeError('names nothing: give "all" or a comma list of names')
    return text


# Failures a command expects from its input (files, weights, sizes): one line, exit 1.
# Loading weights goes through torch's unpickler, whose refusals are not ValueErrors.
_EXPECTED = (ValueError, OSError, MemoryError, EOFError, RuntimeError, pickle.UnpicklingError)


def _one_line(e: BaseException) -> str:
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    text = lines[0] if lines else type(e).__name__
    if not isinstance(e, (ValueError, OSError)):
        text = f'{type(e).__name__}: {text}'
    return text if len(text) <= 300 else text[:297] + '...'


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    args.argv = list(sys.argv[1:] if argv is None else argv)  # a card records its command
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print('auv-planner: interrupted', file=sys.stderr)
        return 130
    except _EXPECTED as e:
        print(f'auv-planner {args.command}: error: {_one_line(e)}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
