"""Every expected CLI failure is one readable line on stderr and a non-zero exit status."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch

from auv_planner_ros.cli import main

MARK = Path('/nonexistent')


class Evil:
    """A pickle that would run code when loaded without weights_only."""

    def __reduce__(self):
        return (MARK.touch, ())


def run(capsys, argv: list[str]) -> tuple[int, list[str]]:
    try:
        rc = main(argv)
    except SystemExit as e:         # argparse's errors
        rc = int(e.code or 0)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    return rc, err


@pytest.mark.parametrize('argv, words', [
    (['plan', '--planner', 'astar', '--goal-tolerance', '-1'], '--goal-tolerance'),
    (['plan', '--planner', 'astar', '--goal-tolerance', 'nan'], '--goal-tolerance'),
    (['bench', '--planners', ''], '--planners'),
    (['bench', '--scenarios', ',', '--planners', 'astar'], '--scenarios'),
    (['bench', '--planners', 'astar', '--seeds', '0'], '--seeds'),
    (['plan', '--planner', 'astar', '--terrain', 'seabed:0:60000', '--scenario', 'long'],
     'at most 8192'),
], ids=['negative_tolerance', 'nan_tolerance', 'no_planners', 'no_scenarios', 'zero_seeds',
        'huge_seabed'])
def test_bad_arguments_are_one_line(capsys, argv, words):
    rc, err = run(capsys, argv)
    assert rc != 0 and len(err) == 1 and words in err[0], err


def _pickle(path: Path) -> None:
    torch.save({'x': Evil()}, path)


def _empty(path: Path) -> None:
    path.write_bytes(b'')


def _wrong_format(path: Path) -> None:
    torch.save({'format': 'something else'}, path)


def _text(path: Path) -> None:
    path.write_text('not a weights file\n')


@pytest.mark.parametrize('make', [
    _pickle, _empty, _wrong_format, _text,
], ids=['pickle_with_reduce', 'empty', 'wrong_format', 'text'])
def test_bad_weights_files_are_one_line_and_never_run(tmp_path, capsys, make):
    path = tmp_path / 'model.pt'
    make(path)
    rc, err = run(capsys, ['plan', '--planner', 'hybrid_apf_st', '--terrain', 'seabed:0:64',
                           '--scenario', 'long', '--param', f'weights={path}'])
    assert rc == 1 and len(err) == 1 and 'error' in err[0], err
    assert not MARK.exists()
