"""Planner variants, the ablation rows of the benchmark, the exact-bound check and the held-out
evaluation (small terrains, few episodes: what a user checks, not the published figures)."""
from __future__ import annotations

from dataclasses import replace
import json
import math
from pathlib import Path

import numpy as np
import pytest

from auv_planner_ros.cli import main as cli_main
from auv_planner_ros.core import bench
from auv_planner_ros.core.ablations import compare, episode_values, paired_ratio
from auv_planner_ros.core.bench import bound_violations, run_benchmark
from auv_planner_ros.core.planners import PLANNERS
from auv_planner_ros.core.report import render_report
from auv_planner_ros.core.variants import (ABLATION_PAIRS, ABLATIONS, parse_variant,
                                           resolve_variants, split_names)


def test_variant_labels_are_canonical_and_checked():
    v = parse_variant(' hybrid_apf_st[ w2 = 0 ] ')
    assert (v.label, v.planner, v.options) == ('hybrid_apf_st[w2=0]', 'hybrid_apf_st',
                                               {'w2': 0})
    assert parse_variant('st_transformer[untrained=True]').label == \
        'st_transformer[untrained=true]'
    assert parse_variant('astar').is_plain
    assert split_names('astar,apf[max_steps=5,beta=0.5],greedy_heading') == [
        'astar', 'apf[max_steps=5,beta=0.5]', 'greedy_heading']
    for bad in ('no_such_planner', 'apf[max_steps]', 'apf[max_steps=1', 'apf[a=1,a=2]'):
        with pytest.raises(ValueError):
            parse_variant(bad)
    labels = [x.label for x in resolve_variants('all,ablations')]
    assert labels[-len(ABLATIONS) + 3:] == [a for a in ABLATIONS if '[' in a]
    assert len(labels) == len(set(labels))


def test_paired_ratio_interval_brackets_the_ratio():
    rng = np.random.default_rng(3)
    b = rng.uniform(10, 20, 40)
    a = b * rng.uniform(0.9, 1.0, 40)
    r = paired_ratio(a, b)
    assert r['ci95'][0] <= r['ratio'] <= r['ci95'][1] < 1.0
    assert r['ratio'] == pytest.approx(a.mean() / b.mean())
    same = paired_ratio(b, b)
    assert same['ratio'] == 1.0 and same['ci95'] == [1.0, 1.0]
    with pytest.raises(ValueError):
        paired_ratio([1.0], [1.0, 2.0])
    # a straight line's turning is rounding noise, not something to divide by
    noise = paired_ratio(b, np.full(40, 1e-12))
    assert math.isnan(noise['ratio']) and all(math.isnan(v) for v in noise['ci95'])


@pytest.fixture(scope='module')
def ablated():
    return run_benchmark('seabed:2:128', planners='astar,ablations',
                         scenarios='diagonal,cross,long', seeds=2, workers=0, progress=False)


def test_ablation_rows_run_the_same_episodes(ablated):
    res = ablated
    plain = {'astar', *(a for a in ABLATIONS if '[' not in a)}
    assert res.planners == [p for p in PLANNERS if p in plain] + [a for a in ABLATIONS if '[' in a]
    episodes = {p: {(r.terrain, r.scenario, r.seed) for r in res.rows_for(p)}
                for p in res.planners}
    assert all(e == episodes['astar'] for e in episodes.values()) and len(episodes['astar']) == 6
    # the variant's option reached the planner: without its model the hybrid runs no inference
    w2 = [json.loads(r.info) for r in res.rows_for('hybrid_apf_st[w2=0]')]
    shipped = [json.loads(r.info) for r in res.rows_for('hybrid_apf_st')]
    assert all(i.get('inferences', 0) == 0 for i in w2)
    assert all(i.get('inferences', 0) > 0 for i in shipped)
    for a, b in ABLATION_PAIRS:
        c = compare(res.rows, a, b)
        assert c['common_episodes'] == 3       # episodes = (terrain, scenario), seeds averaged
        va, vb = episode_values(res.rows, a, 'length'), episode_values(res.rows, b, 'length')
        ks = sorted(va)
        assert c['length']['ratio'] == pytest.approx(
            np.mean([va[k] for k in ks]) / np.mean([vb[k] for k in ks]))
        lo, hi = c['length']['ci95']
        assert lo <= c['length']['ratio'] <= hi


def test_report_keeps_table1_and_adds_the_ablation_table(ablated):
    md = render_report(ablated)
    table1 = md.split('## Table 1: average over the scenarios')[1].split('###')[0]
    assert '[w2=0]' not in table1 and '| Hybrid APF + ST-Transformer |' in table1
    abl = md.split('## Ablations of the learned planners')[1].split('\n## ')[0]
    for a in ABLATIONS:
        assert f'| `{a}` |' in abl
    for a, b in ABLATION_PAIRS:
        assert f'| `{a} / {b}` |' in abl
    assert '## Exact-bound check' in md and 'none is shorter' in md


def test_bound_check_fires_on_a_path_shorter_than_the_exact_optimum(ablated):
    res = ablated
    bounds = {(r.terrain, r.scenario): res.bounds[r.scenario] for r in res.rows}
    assert bound_violations(res.rows, bounds) == []
    row = next(r for r in res.rows_for('astar') if r.scenario == 'long')
    exact = res.bounds['long'].exact
    fake = replace(row, length=exact * (1 - 1e-5))
    assert bound_violations([fake], bounds) == [fake]
    assert bound_violations([replace(row, length=exact * (1 - 1e-7))], bounds) == []
    # a colliding path may be shorter: it is not a safe path
    assert bound_violations([replace(fake, collision_rate=0.1)], bounds) == []


def test_cli_fails_loudly_when_a_path_beats_the_bound(tmp_path: Path, capsys, monkeypatch):
    real = bench.bench_task

    def too_short(task):  # a planner "finds" a path shorter than the optimum
        d = real(task)
        if d['planner'] == 'astar':
            d['length'] = 0.5 * d['length']
        return d

    monkeypatch.setattr(bench, 'bench_task', too_short)
    code = cli_main(['bench', '--planners', 'astar', '--scenarios', 'diagonal', '--seeds', '1',
                     '--workers', '0', '--terrain', 'seabed:0:64', '--out', str(tmp_path),
                     '--no-figures', '--no-progress'])
    cap = capsys.readouterr()
    assert code == 3
    assert 'shorter than the exact any-angle optimum' in cap.err
    assert 'FAILED' in (tmp_path / 'report.md').read_text()


def test_heldout_evaluation_pairs_the_episodes_and_writes_the_card(tmp_path: Path, capsys):
    from auv_planner_ros.core.learning.weights import sha256_file
    from auv_planner_ros.training.evaluate import SHIPPED_CARD, SHIPPED_WEIGHTS
    card = tmp_path / 'card.json'
    card.write_text(SHIPPED_CARD.read_text())
    second = tmp_path / 'copy.pt'
    second.write_bytes(SHIPPED_WEIGHTS.read_bytes())
    out = tmp_path / 'heldout'
    args = ['evaluate', '--weights', str(SHIPPED_WEIGHTS), str(second), '--seabeds', '2',
            '--size', '128', '--scenarios', 'diagonal,long', '--out', str(out), '--card',
            str(card), '--docs', str(tmp_path / 'heldout.md'), '--workers', '0',
            '--no-progress']
    assert cli_main(args) == 0
    block = json.loads(card.read_text())['heldout']
    assert block['episodes'] == 4 and block['variants'] == list(ABLATIONS)
    assert set(block['results']) == set(ABLATIONS)
    assert all(r['episodes'] == 4 for r in block['results'].values())
    assert block['per_weights'][0]['weights_sha256'] == sha256_file(SHIPPED_WEIGHTS)
    pair = block['paired']['hybrid_apf_st / hybrid_apf_st[w2=0]']
    assert pair['common_episodes'] == 4
    assert pair['length']['ci95'][0] <= pair['length']['ratio'] <= pair['length']['ci95'][1]
    # the same weights twice: no spread
    s = block['spread']['paired']['hybrid_apf_st / hybrid_apf_st[w2=0]']['length']['ratio']
    assert s['min'] == s['max'] == pytest.approx(pair['length']['ratio']) and s['n'] == 2
    env = block['environment']
    assert env['cpu'] and env['threads_per_worker'] == 1
    assert {'torch', 'numpy', 'numba'} <= set(env['versions']) and env['python']
    assert '| `hybrid_apf_st[w2=0]` |' in (tmp_path / 'heldout.md').read_text()
    # resumed: nothing recomputed
    capsys.readouterr()
    assert cli_main(args) == 0
    assert json.loads((out / 'heldout.json').read_text())['tasks']['computed'] == 0
    # a card of other weights is refused, and keeps its contents
    other = tmp_path / 'other.json'
    other.write_text(json.dumps({'weights_sha256': 'f' * 64}))
    assert cli_main(args[:-7] + ['--card', str(other), '--workers', '0', '--no-progress']) == 1
    assert 'describes weights' in capsys.readouterr().err
    assert json.loads(other.read_text()) == {'weights_sha256': 'f' * 64}
    assert math.isfinite(block['results']['greedy_heading']['length_mean'])


def test_readme_blocks_are_replaced_between_their_markers(tmp_path: Path):
    from auv_planner_ros.core.report_format import replace_marked, update_marked
    text = 'intro\n<!-- begin t -->\nold\n<!-- end t -->\noutro\n'
    assert replace_marked(text, 't', ['new', 'rows']) == (
        'intro\n<!-- begin t -->\nnew\nrows\n<!-- end t -->\noutro\n')
    f = tmp_path / 'README.md'
    f.write_text(text)
    with pytest.raises(ValueError, match='begin missing'):
        update_marked(f, {'missing': ['x']})
    assert f.read_text() == text   # nothing written when a block is missing


def test_results_of_other_sources_are_not_resumed(tmp_path: Path):
    import os
    import shutil

    from auv_planner_ros.core.bench import claim_results, PACKAGE_ROOT
    root = tmp_path / 'pkg'  # a copy of the package's sources and data to change
    shutil.copytree(PACKAGE_ROOT, root, ignore=shutil.ignore_patterns('__pycache__', '*.so'))
    store = tmp_path / 'results.parquet'
    claim_results(store, root=root)           # a new folder is claimed
    (store / 'part-x.parquet').write_bytes(b'')
    claim_results(store, root=root)           # same sources: resumable
    src = root / 'core' / 'metrics.py'
    os.utime(src, ns=(1, 1))                  # rewritten unchanged (a checkout): resumable
    claim_results(store, root=root)
    card = root / 'data' / 'hybrid_residual.card.json'
    card.write_text(card.read_text() + ' ')   # a card the evaluation rewrote: resumable
    claim_results(store, root=root)
    weights = root / 'data' / 'hybrid_residual.pt'
    weights.write_bytes(weights.read_bytes() + b'\0')  # another model: refused
    with pytest.raises(ValueError, match='other package sources or data'):
        claim_results(store, root=root)
    (store / 'code.stamp').write_text('other sources\n')
    with pytest.raises(ValueError, match='other package sources'):
        claim_results(store, root=root)
