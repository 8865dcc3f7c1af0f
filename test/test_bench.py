"""The benchmark harness, its report and its files, on tiny runs (no timing asserted)."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from auv_planner_ros.cli import main as cli_main
from auv_planner_ros.core import bench
from auv_planner_ros.core.bench import BenchRow, run_benchmark
from auv_planner_ros.core.errors import PlannerNotAvailable
from auv_planner_ros.core.jsonsafe import json_safe
from auv_planner_ros.core.paper import paper_bound_flags, paper_results
from auv_planner_ros.core.planners import DISPLAY_NAMES
from auv_planner_ros.core.report import (headline_sections, render_report, report_context,
                                         SECTIONS, TABLE2_PLANNERS)
from auv_planner_ros.core.results_io import load_results, write_results
from auv_planner_ros.core.scenarios import SCENARIOS
from auv_planner_ros.core.terrain import Terrain


def small_terrain() -> Terrain:
    """64 x 64, free but for a wall across the middle with a gap: one detour, known bounds."""
    blocked = np.zeros((64, 64), dtype=bool)
    blocked[30:34, 0:44] = True
    return Terrain.from_occupancy(blocked, name='wall64')


@pytest.fixture(scope='module')
def tiny():
    names = ['apf', 'astar']        # one Table 2 row and one grid planner
    res = run_benchmark(small_terrain(), planners=names, scenarios='diagonal', seeds=2,
                        workers=0, progress=False, command='test tiny run')
    return names, res


def test_tiny_run_rows_and_metrics(tiny):
    names, res = tiny
    assert res.planners == [p for p in res.planners if p in names]
    assert len(res.rows) == len(names) * 2
    sc = res.scenarios[0]
    assert sc.name == 'diagonal'
    for r in res.rows:
        assert r.euclid == pytest.approx(math.dist(sc.start, sc.goal))
        assert math.isfinite(r.time_s) and r.time_s >= 0
        if r.success:
            assert r.length >= r.euclid - 2.0
    assert set(res.warmup) == set(names)
    ref = res.bounds['diagonal']
    assert ref.euclid <= ref.octile
    for r in res.rows_for('astar'):
        assert r.success and r.collision_rate == 0.0
        assert r.optimality_octile == pytest.approx(1.0)
        assert r.optimality >= 1.0 - 1e-9  # the exact any-angle optimum is a lower bound


def test_report_has_both_tables_with_paper_values(tiny):
    names, res = tiny
    paper = paper_results()
    md = render_report(res)
    t1 = paper['table1_average_over_5_scenarios']
    assert '## Table 1' in md and '## Table 2' in md
    table1 = md.split('## Table 1: average over the scenarios')[1].split('###')[0]
    for p in names:
        line = next(ln for ln in table1.splitlines() if ln.startswith(f'| {DISPLAY_NAMES[p]} |'))
        cells = [c.strip() for c in line.strip('|').split('|')]
        assert cells[1].split(' / ')[1].startswith(f'{t1[p]["length"]:.2f}')
        assert cells[3].split(' / ')[1] == f'{t1[p]["collision_rate"]:.3f}'
        assert cells[4].split(' / ')[1] == f'{t1[p]["time_s"]:.3f}'
    table2 = md.split('## Table 2')[1].split('## Lower bounds')[0]
    t2 = paper['table2_per_scenario']
    i = t2['scenarios'].index('diagonal')
    for p in TABLE2_PLANNERS:
        line = next(ln for ln in table2.splitlines() if ln.startswith(f'| {DISPLAY_NAMES[p]} |'))
        assert f'{t2[p]["length"][i]:.2f}' in line
        assert f'{t2[p]["time_s"][i]:.3f}' in line
    # the machine, the date and the command are part of the report
    assert 'CPU:' in md and 'Date:' in md and '`test tiny run`' in md


def test_lower_bound_flags_mark_the_papers_hybrid_rows():
    flags = paper_bound_flags()
    hybrid = {(f.table, f.scenario) for f in flags if f.planner == 'hybrid_apf_st'}
    assert ('Table 1', 'average') in hybrid
    assert {s for t, s in hybrid if t == 'Table 2'} == set(SCENARIOS)
    for f in flags:
        assert f.length < f.bound and f.deficit > 0
    # straight-line rows equal the bound up to the paper's rounding: not flagged
    assert not [f for f in flags if f.planner in ('st_transformer', 'theta_star')]
    long = next(f for f in flags if f.planner == 'hybrid_apf_st' and f.scenario == 'long')
    assert long.length == pytest.approx(1193.68)
    assert long.bound == pytest.approx(SCENARIOS['long'].euclid)


def test_report_shows_the_flag_on_hybrid_cells(tiny):
    _, res = tiny
    md = render_report(res)
    table2 = md.split('## Table 2')[1].split('## Lower bounds')[0]
    hyb = [ln for ln in table2.splitlines() if ln.startswith('| Hybrid APF + ST-Transformer |')]
    assert hyb and all('⚠' in ln for ln in hyb)
    st = [ln for ln in table2.splitlines() if ln.startswith('| ST-Transformer |')]
    assert st and not any('⚠' in ln for ln in st)


def _same(a: BenchRow, b: BenchRow) -> bool:
    for k, v in a.__dict__.items():
        w = getattr(b, k)
        if isinstance(v, float) and math.isnan(v):
            if not math.isnan(w):
                return False
        elif v != w:
            return False
    return True


def test_results_files_round_trip(tiny, tmp_path):
    _, res = tiny
    write_results(res, tmp_path, terrain=res.terrain)
    back = load_results(tmp_path)
    assert len(back.rows) == len(res.rows)
    assert all(_same(a, b) for a, b in zip(res.rows, back.rows))
    assert back.scenarios == res.scenarios
    assert back.warmup == pytest.approx(res.warmup)
    assert back.missing == res.missing
    for k, ref in res.bounds.items():
        b = back.bounds[k]
        assert b.euclid == ref.euclid
        assert (math.isnan(ref.octile) and math.isnan(b.octile)) or b.octile == ref.octile
    assert set(back.paths) == set(res.paths)
    for k, p in res.paths.items():
        np.testing.assert_array_equal(back.paths[k], p)
    with open(tmp_path / 'results.csv', newline='') as fh:
        csv_rows = [BenchRow.from_dict(d) for d in csv.DictReader(fh)]
    assert all(_same(a, b) for a, b in zip(res.rows, csv_rows))
    assert render_report(back) == render_report(res)


def test_json_safe_writes_standard_json_for_every_results_file():
    doc = {'nan': math.nan, 'inf': -math.inf, 'np': np.float32(1.5), 'pose': np.arange(3.0),
           'path': np.zeros((40, 2)), 'tuple': (1, np.int64(2)), 7: object}
    safe = json_safe(doc)
    text = json.dumps(safe, allow_nan=False)       # raises on any NaN / inf left
    assert json.loads(text) == {'nan': None, 'inf': None, 'np': 1.5, 'pose': [0.0, 1.0, 2.0],
                                'path': 'array[40, 2]', 'tuple': [1, 2], '7': str(object)}


def test_report_sections_render_the_report_in_order(tiny):
    _, res = tiny
    ctx = report_context(res)
    assert render_report(res) == '\n'.join(line for s in SECTIONS for line in s(ctx))
    head = headline_sections(ctx)
    assert head[0] == '## Table 1: average over the scenarios'
    assert not any(line.startswith('## Table 2') for line in head)


def test_missing_planner_is_reported_not_fatal(monkeypatch):
    real_class, real_make = bench.planner_class, bench.make_planner
    names = ['apf', 'astar']

    def no_import(name):  # the module of names[0] "does not exist"
        if name == names[0]:
            raise PlannerNotAvailable(f'planner {name!r} is not available: no module')
        return real_class(name)

    def broken_make(name, **kw):  # names[1] imports but cannot be built (e.g. no weights)
        if name == names[1]:
            raise PlannerNotAvailable(f'planner {name!r}: weights missing')
        return real_make(name, **kw)

    monkeypatch.setattr(bench, 'planner_class', no_import)
    monkeypatch.setattr(bench, 'make_planner', broken_make)
    res = run_benchmark(small_terrain(), planners=names, scenarios='diagonal', seeds=1,
                        workers=0, progress=False)
    assert set(res.missing) == set(names)
    assert 'no module' in res.missing[names[0]] and 'weights' in res.missing[names[1]]
    assert res.rows == []
    md = render_report(res)
    assert '## Missing planners' in md and 'weights missing' in md


def test_worker_processes_give_the_same_paths(tiny):
    names, res = tiny
    p = names[0]
    par = run_benchmark(small_terrain(), planners=[p], scenarios='diagonal', seeds=1,
                        workers=1, progress=False)
    assert not par.missing
    key = bench.path_key(p, 'diagonal', 0)
    np.testing.assert_allclose(par.paths[key], res.paths[key])


def test_cli_help_exits_zero(capsys):
    for cmd in ('bench', 'figure'):
        with pytest.raises(SystemExit) as e:
            cli_main([cmd, '--help'])
        assert e.value.code == 0
        assert '--out' in capsys.readouterr().out


def test_cli_tiny_run_and_figure_rerender(tmp_path: Path, capsys):
    names = ['apf', 'astar']
    grid = tmp_path / 'wall64.npy'
    np.save(grid, small_terrain().elevation)
    out = tmp_path / 'out'
    docs = tmp_path / 'docs'
    readme = tmp_path / 'README.md'
    blocks = ('bench-table1', 'bench-bounds', 'bench-ablations')
    readme.write_text(''.join(f'<!-- begin {b} -->\nold\n<!-- end {b} -->\n' for b in blocks))
    code = cli_main(['bench', '--planners', ','.join(names), '--scenarios', 'diagonal',
                     '--seeds', '1', '--workers', '0', '--terrain', str(grid), '--out', str(out),
                     '--docs', str(docs), '--readme', str(readme), '--no-progress'])
    assert code == 0
    assert '## Table 1' in capsys.readouterr().out
    text = readme.read_text()
    assert 'old' not in text and text.count('*Generated by `make bench`') == 3
    # the README's bounds are the report's, row for row
    bounds = text.split('<!-- begin bench-bounds -->\n')[1].split('\n\n*Generated')[0]
    assert bounds.count('\n| diagonal |') == 1 and bounds in (out / 'report.md').read_text()
    for f in ('results.csv', 'results.json', 'paths.npz', 'report.md'):
        assert (out / f).is_file()
    pngs = sorted(p.name for p in (out / 'figures').glob('*.png'))
    assert 'fig1_apf_st_hybrid.png' in pngs and 'paths_diagonal.png' in pngs
    assert (docs / 'benchmarks.md').read_text() == (out / 'report.md').read_text()
    assert sorted(p.name for p in (docs / 'figures').glob('*.png')) == pngs
    assert cli_main(['figure', str(out), '--out', str(tmp_path / 'again')]) == 0
    assert sorted(p.name for p in (tmp_path / 'again').glob('*.png')) == pngs


def test_planner_params_reach_the_planner_and_bad_ones_fail_early(tmp_path: Path, capsys):
    from auv_planner_ros.cli.bench import parse_params
    assert parse_params(['apf.max_steps=50', 'apf.beta=0.5', 'ga.name=x']) == {
        'apf': {'max_steps': 50, 'beta': 0.5}, 'ga': {'name': 'x'}}
    with pytest.raises(ValueError):
        parse_params(['max_steps=50'])
    res = run_benchmark(small_terrain(), planners='apf', scenarios='diagonal', seeds=1,
                        workers=0, progress=False, planner_params={'apf': {'max_steps': 5}})
    (row,) = res.rows
    assert not row.success and row.n_points <= 7  # start + 5 steps (+ goal on arrival)
    assert 'max_steps=5' in render_report(res)
    code = cli_main(['bench', '--planners', 'apf', '--scenarios', 'diagonal', '--seeds', '1',
                     '--workers', '0', '--terrain', 'seabed:0:64', '--out', str(tmp_path),
                     '--no-figures', '--no-progress', '--param', 'apf.no_such_option=1'])
    assert code == 1
    assert 'no_such_option' in capsys.readouterr().err


def test_cpp_reference_compares_the_same_queries(shared_dir):
    import shutil
    if shutil.which('g++') is None:
        pytest.skip('needs g++ to compile the C++ yardstick')
    res = run_benchmark(small_terrain(), planners='astar', scenarios='diagonal,long', seeds=1,
                        workers=0, progress=False, cpp_reference=True)
    assert [d['scenario'] for d in res.cpp_reference] == ['diagonal', 'long']
    for d in res.cpp_reference:
        assert d['ours_astar_length'] == pytest.approx(d['astar_length'])  # same optimum
        assert d['astar_ms'] > 0 and d['ours_astar_s'] > 0
    md = render_report(res)
    assert '## Against the C++ yardstick' in md and '| diagonal | astar |' in md
