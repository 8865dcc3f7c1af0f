"""`auv-planner terrain` and `auv-planner plan`, run in-process as a user would call them."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from auv_planner_ros.cli import main
from auv_planner_ros.core.maps import load_terrain
from auv_planner_ros.core.render import render_terrain
from auv_planner_ros.core.terrain import Terrain

DATA = Path(__file__).resolve().parent / 'data'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def test_render_terrain_writes_png(tmp_path):
    t = Terrain(np.linspace(0, 1, 400).reshape(20, 20), tau=0.8, name='ramp')
    out = render_terrain(t, tmp_path / 'sub' / 'r.png',
                         [('a', np.array([[0.0, 0.0], [10.0, 5.0]])), ('empty', np.zeros((0, 2)))],
                         title='ramp')
    assert out.read_bytes().startswith(PNG_MAGIC)


def test_terrain_command_png_summary_and_export(tmp_path, capsys):
    out = tmp_path / 'tiny.png'
    assert main(['terrain', str(DATA / 'tiny.map'), '--out', str(out), '--json',
                 '--save-yaml', str(tmp_path / 'tiny.yaml')]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['width'] == 6 and doc['height'] == 4
    assert doc['unsafe_fraction'] == pytest.approx(6 / 24)
    assert out.read_bytes().startswith(PNG_MAGIC)
    back = load_terrain(tmp_path / 'tiny.yaml')
    np.testing.assert_array_equal(back.unsafe, load_terrain(DATA / 'tiny.map').unsafe)


def test_terrain_command_builtin_seabed(tmp_path, capsys):
    out = tmp_path / 's.png'
    assert main(['terrain', 'seabed:2', '--size', '64', '--scenarios', '--out', str(out)]) == 0
    assert 'seabed-2: 64 x 64 cells' in capsys.readouterr().out
    assert out.is_file()


def test_plan_command_table_json_and_figure(tmp_path, capsys):
    out = tmp_path / 'p.png'
    assert main(['plan', '--planner', 'astar', '--terrain', str(DATA / 'tiny.map'),
                 '--start', '0', '0', '--goal', '5', '2', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'success' in text and '7.00' in text and 'collision rate' in text
    assert out.read_bytes().startswith(PNG_MAGIC)
    csv = tmp_path / 'p.csv'
    assert main(['plan', '--planner', 'astar', '--terrain', 'seabed', '--size', '64',
                 '--scenario', 'long', '--json', '--save-path', str(csv)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['success'] and doc['scenario'] == 'long'
    # scaled to 64 cells: round(46 * 63 / 991) = 3, round(946 * 63 / 991) = 60
    assert doc['start'] == [3.0, 60.0] and doc['goal'] == [60.0, 3.0]
    assert doc['metrics']['collision_rate'] == 0.0
    path = np.loadtxt(csv, delimiter=',', skiprows=1)
    np.testing.assert_allclose(path[0], doc['start'])
    np.testing.assert_allclose(path[-1], doc['goal'])


def test_plan_command_failure_exit_code(capsys):
    # the goal is a blocked cell: the planner reports failure, exit status 3
    assert main(['plan', '--planner', 'astar', '--terrain', str(DATA / 'tiny.map'),
                 '--start', '0', '0', '--goal', '2', '0']) == 3
    assert 'unsafe' in capsys.readouterr().out


@pytest.mark.parametrize('argv, message', [
    (['terrain', 'no/such/file.map'], 'not found'),
    (['terrain', 'seabed:x'], 'seed'),
    (['plan', '--planner', 'astar', '--terrain', 'seabed', '--size', '64'], '--scenario'),
    (['plan', '--planner', 'astar', '--terrain', 'seabed', '--size', '64', '--scenario',
      'long', '--param', 'nonsense_option=1'], 'nonsense_option'),
    (['plan', '--planner', 'astar', '--terrain', 'seabed', '--size', '64', '--scenario',
      'long', '--param', 'novalue'], 'key=value'),
])
def test_bad_input_is_one_line_and_nonzero(argv, message, capsys):
    assert main(argv) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
