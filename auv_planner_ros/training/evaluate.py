"""Held-out evaluation of the learned planners against their ablations, paired by episode.

Held-out maps are ``generate_seabed(size, seed)`` for seeds ``first .. first + N - 1``
(default 1..50 at 992²; training draws its seabeds from seeds far above, see
:mod:`.dataset`), each with the five scenarios: ``N x 5`` episodes. Every row of
:data:`core.variants.ABLATIONS` runs every episode — the hybrid as shipped, without its
model (``w2=0``), with the untrained model; the standalone ST-Transformer trained and
untrained; the non-learned greedy rule — once per weights file for the two trained rows.

The plans run on the benchmark's own task (:func:`core.bench.bench_task`: the same
placement, warm-up and metrics) through the sweep engine (:func:`core.sweep.run_sweep`: one
task per (variant, seabed, scenario); an embedded Dask ``LocalCluster`` by default, an
existing cluster with ``scheduler``, in-process with ``workers=0``), stored in
``OUT/results.parquet`` so a rerun resumes and recomputes nothing. Per weights file: a
summary per variant and every learned-against-ablation pair as paired ratios with 95 %
bootstrap intervals (:mod:`core.ablations`); over several weights files (training seeds),
the spread (mean, min, max) of every figure. The result is the model card's ``heldout``
block, with the machine (CPU, threads, library versions) it was measured on.

``auv-planner evaluate`` (``python -m auv_planner_ros.training.evaluate``) is the command.
"""
from __future__ import annotations

from dataclasses import replace
import datetime
import json
import os
from pathlib import Path
import sys
import time
from typing import Any, Mapping, Sequence

from .hybrid_model import RESIDUAL_OPTIONS
from ..core.ablations import comparisons, spread, variant_summary
from ..core.bench import (bench_task, bench_tasks, BenchRow, claim_results, collect_rows,
                          failed_task_row, resolve_scenarios)
from ..core.jsonsafe import json_safe
from ..core.learning.weights import load_members, sha256_file
from ..core.machine import cpu_model, load_average, version
from ..core.sweep import default_workers, read_results, run_sweep
from ..core.variants import ABLATIONS, params_json, parse_variant, variant_label

__all__ = ['HELDOUT_FIRST_SEED', 'HELDOUT_SEABEDS', 'SHIPPED_WEIGHTS', 'evaluate_heldout',
           'heldout_rows', 'summarize_heldout', 'update_card', 'training_seeds', 'main',
           'LEARNED', 'learned_rows', 'SHIPPED_CARD']

HELDOUT_FIRST_SEED = 1
HELDOUT_SEABEDS = 50
SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / 'data' / 'st_transformer.pt'
SHIPPED_CARD = SHIPPED_WEIGHTS.with_suffix('.card.json')
# The ablation rows that read a weights file; the others are the same for every file.
LEARNED = ('hybrid_apf_st', 'st_transformer')


def learned_rows(path: Path) -> tuple[str, ...]:
    """The learned rows a weights file is evaluated in: a hybrid's own model (it reads the
    carrot, ``ModelConfig.context``) in the hybrid's; a standalone model in the standalone's,
    and in the hybrid's too where the hybrid's default role blends that model."""
    from ..core.planners.hybrid import HybridConfig
    cfg, _ = load_members(path)
    if cfg.context != 'start':
        return ('hybrid_apf_st',)
    return LEARNED if HybridConfig().learned_role == 'blend' else ('st_transformer',)


def _weights_rows(weights: Sequence[Path]) -> tuple[list[tuple[str, str, str]],
                                                    list[dict[str, str]]]:
    """The (label, planner, options JSON) rows to run, and per weights file the map from each
    ablation label to the label its runs carry."""
    rows: dict[str, tuple[str, str, str]] = {}
    maps: list[dict[str, str]] = []
    for w in weights:
        m = {}
        sha = sha256_file(w)[:16]
        mine = learned_rows(w)
        for a in ABLATIONS:
            v = parse_variant(a)
            label = v.label
            if a in mine:
                # a hybrid's own model runs in the options it was trained under
                opts = RESIDUAL_OPTIONS if a == 'hybrid_apf_st' and mine == (a,) else {}
                v = parse_variant(variant_label(a, {**opts, 'weights': str(w)}))
                # the file's content is part of the row's name (and so of its stored key):
                # new weights at the same path are never mistaken for stored results
                label = f'{v.label}@{sha}'
            rows.setdefault(label, (label, v.planner, params_json(v)))
            m[a] = label
        maps.append(m)
    return list(rows.values()), maps


def heldout_rows(weights: Sequence[Path], *, seabeds: int = HELDOUT_SEABEDS,
                 first_seed: int = HELDOUT_FIRST_SEED, size: int = 992,
                 scenarios: str | Sequence[str] = 'all', out: Path,
                 workers: int | None = None, scheduler: str | None = None,
                 progress: bool = True) -> tuple[list[BenchRow], list[dict[str, str]], Any]:
    """Run (or resume) every task; the rows, the label maps, the sweep summary."""
    if seabeds < 1:
        raise ValueError(f'seabeds must be >= 1, got {seabeds}')
    if first_seed < 0:
        raise ValueError(f'the first held-out seed must be >= 0, got {first_seed}')
    for w in weights:
        if not Path(w).is_file():
            raise ValueError(f'{w}: no such weights file')
    rows, maps = _weights_rows([Path(w).resolve() for w in weights])
    specs = [f'seabed:{k}:{size}' for k in range(first_seed, first_seed + seabeds)]
    scen = resolve_scenarios(scenarios)
    tasks = bench_tasks(specs, rows, scen, 1, bounds=False)
    store = Path(out) / 'results.parquet'
    claim_results(store)
    summary = run_sweep(tasks, bench_task, lambda t: t.key, store, scheduler=scheduler,
                        workers=default_workers() if workers is None else workers,
                        on_error=failed_task_row, progress=progress, desc='held-out')
    wanted = {t.key for t in tasks}
    stored = [d for d in read_results(store) if d['key'] in wanted]
    missing: dict[str, str] = {}
    got, _, _ = collect_rows(stored, specs[0], scen, missing, [r[0] for r in rows])
    if missing:
        raise ValueError('planners could not run: ' + '; '.join(
            f'{k}: {v}' for k, v in missing.items()))
    return got, maps, summary


def _with_fallbacks(summary: dict[str, Any], rows: Sequence[BenchRow]) -> dict[str, Any]:
    fb = [json.loads(r.info or '{}').get('fallbacks') for r in rows]
    fb = [f for f in fb if isinstance(f, (int, float))]
    summary['fallbacks_per_episode'] = sum(fb) / len(rows) if rows and fb else 0.0
    return summary


def _shown(path: Path) -> str:
    """A weights path as the card shows it: relative to here when below here."""
    rel = os.path.relpath(path)
    return path.as_posix() if rel.startswith('..') else Path(rel).as_posix()


def _one_weights(rows: Sequence[BenchRow], label_map: Mapping[str, str],
                 weights: Path) -> dict[str, Any]:
    """Summaries and paired comparisons of one weights file, under the ablation labels."""
    back = {v: k for k, v in label_map.items()}
    mine = [replace(r, planner=back[r.planner]) for r in rows if r.planner in back]
    results = {}
    for a in ABLATIONS:
        rs = [r for r in mine if r.planner == a]
        results[a] = _with_fallbacks(variant_summary(mine, a), rs)
        results[a]['params'] = parse_variant(label_map[a].split('@')[0]).options
    for a in learned_rows(weights):
        results[a]['params'] = {**results[a]['params'], 'weights': _shown(weights)}
    return {'weights': _shown(weights), 'weights_sha256': sha256_file(weights),
            'results': results, 'paired': comparisons(mine)}


def _spread_of(per: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean, min, max over weights files of every numeric figure and every paired ratio."""
    out: dict[str, Any] = {'results': {}, 'paired': {}}
    for a in ABLATIONS:
        keys = [k for k, v in per[0]['results'][a].items() if isinstance(v, (int, float))]
        out['results'][a] = {k: spread(p['results'][a][k] for p in per) for k in keys}
    for pair, c in per[0]['paired'].items():
        out['paired'][pair] = {
            m: {'ratio': spread(p['paired'][pair][m]['ratio'] for p in per),
                'ci95_low': spread(p['paired'][pair][m]['ci95'][0] for p in per),
                'ci95_high': spread(p['paired'][pair][m]['ci95'][1] for p in per)}
            for m in c if isinstance(c[m], dict) and 'ratio' in c[m]}
    return out


def _environment(summary: Any, load_start: float) -> dict[str, Any]:
    return {'cpu': cpu_model(), 'cpu_count': os.cpu_count(),
            'load_average': {'start': load_start, 'end': load_average()},
            'workers': summary.workers or 1, 'threads_per_worker': 1,
            'scheduler': summary.scheduler or ('in-process' if not summary.workers else ''),
            'versions': {d: version(d) for d in ('auv_planner_ros', 'torch', 'numpy', 'numba',
                                                 'scipy', 'dask', 'distributed')},
            'python': sys.version.split()[0]}


def summarize_heldout(rows: Sequence[BenchRow], maps: Sequence[Mapping[str, str]],
                      weights: Sequence[Path]) -> dict[str, Any]:
    """The card's ``heldout`` figures: the first weights file's results and paired ratios,
    every file's, and their spread when there are several."""
    per = [_one_weights(rows, m, Path(w).resolve()) for m, w in zip(maps, weights)]
    out: dict[str, Any] = {'results': per[0]['results'], 'paired': per[0]['paired'],
                           'per_weights': per}
    if len(per) > 1:
        out['spread'] = _spread_of(per)
    return out


def evaluate_heldout(weights: Sequence[str | os.PathLike] | str | os.PathLike = (), *,
                     seabeds: int = HELDOUT_SEABEDS, first_seed: int = HELDOUT_FIRST_SEED,
                     size: int = 992, scenarios: str | Sequence[str] = 'all',
                     out: str | os.PathLike, workers: int | None = None,
                     scheduler: str | None = None, progress: bool = True,
                     command: str = '') -> dict[str, Any]:
    """Evaluate weights files (default: the shipped ones) on the held-out episodes; returns
    the card's ``heldout`` block (also written to ``OUT/heldout.json``)."""
    ws = [Path(weights)] if isinstance(weights, (str, os.PathLike)) else [Path(w) for w in
                                                                          weights]
    ws = ws or [SHIPPED_WEIGHTS]
    t0 = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    load_start = load_average()
    rows, maps, summary = heldout_rows(ws, seabeds=seabeds, first_seed=first_seed, size=size,
                                       scenarios=scenarios, out=Path(out), workers=workers,
                                       scheduler=scheduler, progress=progress)
    block: dict[str, Any] = {
        'protocol': 'auv_planner_ros.training.evaluate: every ablation on the same '
                    'episodes (held-out seabed x scenario), planner seed 0, paired bootstrap '
                    '95 % intervals over episodes (4000 resamples)',
        'seeds': [first_seed, first_seed + seabeds - 1], 'n_seeds': seabeds, 'size': size,
        'scenarios': resolve_scenarios(scenarios), 'episodes': seabeds * len(
            resolve_scenarios(scenarios)), 'variants': list(ABLATIONS),
    }
    block.update(summarize_heldout(rows, maps, ws))
    block.update({
        'environment': _environment(summary, load_start), 'command': command,
        'started_utc': started.strftime('%Y-%m-%d %H:%M UTC'),
        'tasks': {'total': summary.total, 'resumed': summary.skipped,
                  'computed': summary.computed, 'failed': summary.failed},
        'wall_s': round(time.perf_counter() - t0, 1),
    })
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'heldout.json').write_text(json.dumps(json_safe(block), indent=1) + '\n')
    return block


def _training_card(weights: Path, sha: str) -> dict[str, Any]:
    """The card its training wrote beside a weights file (``NAME.card.json``), if it
    describes that file; else {}."""
    try:
        card = json.loads(weights.with_suffix('.card.json').read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return card if card.get('weights_sha256') == sha else {}


def _r4(v: float) -> float:
    return round(float(v), 4)


def _headline(entry: Mapping[str, Any], rows: Sequence[str]) -> dict[str, Any]:
    """The paired figures that judge a weights file: a hybrid's own model against ``w2=0``,
    a standalone one against ``greedy_heading``."""
    out: dict[str, Any] = {}
    if 'hybrid_apf_st' in rows:
        p = entry['paired']['hybrid_apf_st / hybrid_apf_st[w2=0]']
        out['heldout_vs_w2_0'] = {
            'turning': _r4(p['turning']['ratio']),
            'turning_ci95': [_r4(v) for v in p['turning']['ci95']],
            'length': _r4(p['length']['ratio']),
            'length_ci95': [_r4(v) for v in p['length']['ci95']],
            'turning_mean': round(p['turning']['a_mean'], 3),
            'length_mean': round(p['length']['a_mean'], 2),
            'max_turn_max': round(entry['results']['hybrid_apf_st']['max_turn_max'], 3)}
    if 'st_transformer' in rows:
        p = entry['paired']['st_transformer / greedy_heading']
        c = p['collision_rate']
        out['heldout_vs_greedy_heading'] = {
            'collision_rate': _r4(c['ratio']), 'collision_rate_ci95': [_r4(v) for v in c['ci95']],
            'collision_rate_mean': _r4(c['a_mean']),
            'greedy_collision_rate_mean': _r4(c['b_mean']),
            'collision_free_episodes': list(p['collision_free_episodes']),
            'length': _r4(p['length']['ratio']), 'turning': _r4(p['turning']['ratio'])}
    return out


def training_seeds(block: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One entry per evaluated weights file (one per training seed): its training as the card
    beside it records it (seed, samples, seconds, command) and its headline held-out figures."""
    out = []
    for entry in block['per_weights']:
        w = Path(entry['weights'])
        card = _training_card(w, entry['weights_sha256']) if w.is_file() else {}
        ens = card.get('ensemble')
        row: dict[str, Any] = {'weights': entry['weights'],
                               'weights_sha256': entry['weights_sha256']}
        if card:
            row.update({'seed': ens['seed'] if ens else card['training']['seed'],
                        **({'member_seeds': ens['member_seeds'],
                            'members_train_seconds': ens['members_train_seconds']} if ens else
                           {'train_seconds': card['train_seconds']}),
                        'samples': card['data']['samples'], 'created': card.get('created'),
                        **({'command': card['command']} if 'command' in card else {})})
        # the rows this file ran in are those whose options name it (see _one_weights)
        row.update(_headline(entry, [a for a in LEARNED
                                     if 'weights' in entry['results'][a].get('params', {})]))
        out.append(row)
    return out


def update_card(card_path: str | os.PathLike, block: Mapping[str, Any]) -> None:
    """Store ``block`` as the card's ``heldout`` section and its ``training_seeds`` (see
    :func:`training_seeds`); the card must describe the first weights file evaluated (its
    sha256), so figures never land on another model's card."""
    path = Path(card_path)
    try:
        card = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f'{path}: not a readable model card ({e})') from None
    first = block['per_weights'][0]
    if card.get('weights_sha256') != first['weights_sha256']:
        raise ValueError(f'{path} describes weights {str(card.get("weights_sha256"))[:12]}..., '
                         f'not {first["weights"]} ({first["weights_sha256"][:12]}...)')
    card['heldout'] = dict(block)
    card['training_seeds'] = training_seeds(block)
    path.write_text(json.dumps(json_safe(card), indent=2) + '\n')


def main(argv: list[str] | None = None) -> int:
    """``python -m auv_planner_ros.training.evaluate ARGS`` = ``auv-planner evaluate ARGS``."""
    from ..cli import main as cli_main
    return cli_main(['evaluate', *(sys.argv[1:] if argv is None else argv)])


if __name__ == '__main__':
    sys.exit(main())
