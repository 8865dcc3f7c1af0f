"""Held-out evaluation of the learned planners and their ablations, paired by episode.

Held-out maps are ``generate_seabed(size, seed)`` for seeds 1..N (never used in training,
which draws seeds from 10 000, see :mod:`.dataset`), with the scenarios scaled to ``size``.
Every configuration runs the same episodes (seed x scenario). Per configuration: success rate,
mean and max ``collision_rate``, the episodes with zero collisions, mean length and turning,
the largest single turn, median episode time and fallbacks. Per learned-vs-ablation pair
(:data:`COMPARISONS`): the ratio of the means of length, turning and collision rate with a
paired 95 % bootstrap confidence interval (episodes resampled together, :func:`paired_ratio`).
This is what the model card's ``heldout`` block and the README's comparison hold.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..metrics import evaluate_path
from ..planners import make_planner
from ..scenarios import scaled_scenario, SCENARIOS
from ..seabed import generate_seabed

__all__ = ['HELDOUT_SEEDS', 'evaluate_planners', 'default_configs', 'paired_ratio',
           'COMPARISONS']

HELDOUT_SEEDS = tuple(range(1, 51))

# (learned, ablation): each claim "the learned configuration is better" is read off these.
COMPARISONS = (('hybrid_apf_st', 'hybrid_w2_0'), ('hybrid_apf_st', 'hybrid_untrained'),
               ('st_transformer_trained', 'greedy_heading'),
               ('st_transformer_trained', 'st_transformer_untrained'))


def default_configs(weights: str = '') -> dict[str, tuple[str, dict]]:
    """The hybrid as shipped, without its model (w2 = 0) and with the untrained one; the
    standalone ST-Transformer trained / untrained; the non-learned greedy baseline."""
    return {
        'hybrid_apf_st': ('hybrid_apf_st', {'weights': weights}),
        'hybrid_w2_0': ('hybrid_apf_st', {'w2': 0.0}),
        'hybrid_untrained': ('hybrid_apf_st', {'untrained': True}),
        'st_transformer_trained': ('st_transformer', {'weights': weights}),
        'st_transformer_untrained': ('st_transformer', {'untrained': True}),
        'greedy_heading': ('greedy_heading', {}),
    }


def paired_ratio(a: Sequence[float], b: Sequence[float], *, n_boot: int = 4000,
                 seed: int = 0) -> dict[str, Any]:
    """mean(a) / mean(b) over paired episodes with a 95 % percentile bootstrap interval (the
    same resampled episodes for both). An interval excluding 1 is a difference."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if len(x) != len(y) or len(x) == 0:
        raise ValueError('paired_ratio needs two equally long, non-empty samples')
    idx = np.random.default_rng(seed).integers(0, len(x), size=(n_boot, len(x)))
    den = y[idx].mean(axis=1)
    ratios = np.divide(x[idx].mean(axis=1), den, out=np.full(n_boot, np.nan), where=den > 0)
    ok = np.isfinite(ratios)
    lo, hi = np.percentile(ratios[ok], [2.5, 97.5]) if ok.any() else (math.nan, math.nan)
    ym = float(y.mean())
    return {'ratio': float(x.mean()) / ym if ym > 0 else math.nan,
            'ci95': [float(lo), float(hi)], 'a_mean': float(x.mean()), 'b_mean': ym,
            'episodes': int(len(x))}


def _comparisons(rows: Mapping[str, list[dict]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for a, b in COMPARISONS:
        if a not in rows or b not in rows:
            continue
        ra, rb = rows[a], rows[b]
        pair: dict[str, Any] = {k: paired_ratio([r[k] for r in ra], [r[k] for r in rb])
                                for k in ('length', 'turning', 'collision_rate')}
        pair['collision_free_episodes'] = [sum(r['collision_rate'] == 0.0 for r in ra),
                                           sum(r['collision_rate'] == 0.0 for r in rb)]
        out[f'{a} / {b}'] = pair
    return out


def evaluate_planners(configs: Mapping[str, tuple[str, dict]], *,
                      seeds: Sequence[int] = HELDOUT_SEEDS, size: int = 992,
                      scenarios: Sequence[str] = tuple(SCENARIOS),
                      progress: Callable[[int], Any] | None = None) -> dict[str, Any]:
    """Run every configuration on every (seed, scenario); aggregate per configuration."""
    planners = {label: make_planner(name, **params) for label, (name, params) in configs.items()}
    rows: dict[str, list[dict]] = {label: [] for label in configs}
    for seed in seeds:
        terrain = generate_seabed(size, seed)
        for sc_name in scenarios:
            sc = scaled_scenario(SCENARIOS[sc_name], terrain.shape)
            for label, planner in planners.items():
                res = planner.plan(terrain, sc.start, sc.goal, seed=seed)
                m = evaluate_path(terrain, res.path, sc.goal, start=sc.start)
                steps = int(res.info.get('steps', 0))
                rows[label].append({
                    'seed': seed, 'scenario': sc_name, 'success': bool(res.success and m.success),
                    'collision_rate': m.collision_rate, 'length': m.length,
                    'turning': m.turning, 'max_turn': m.max_turn, 'time_s': res.time_s,
                    'steps': steps,
                    'fallbacks': int(res.info.get('fallbacks', 0))})
        if progress is not None:
            progress(1)
    out: dict[str, Any] = {'seeds': [int(seeds[0]), int(seeds[-1])] if seeds else [],
                           'n_seeds': len(seeds), 'size': size, 'scenarios': list(scenarios),
                           'results': {}}
    for label, rs in rows.items():
        n = len(rs)
        cr = np.array([r['collision_rate'] for r in rs])
        steps = sum(r['steps'] for r in rs)
        fb = sum(r['fallbacks'] for r in rs)
        out['results'][label] = {
            'planner': configs[label][0], 'params': configs[label][1], 'episodes': n,
            'success_rate': sum(r['success'] for r in rs) / n if n else 0.0,
            'collision_rate_mean': float(cr.mean()) if n else 0.0,
            'collision_rate_max': float(cr.max()) if n else 0.0,
            'collision_free_episodes': int(np.count_nonzero(cr == 0.0)),
            'length_mean': float(np.mean([r['length'] for r in rs])) if n else 0.0,
            'turning_mean': float(np.mean([r['turning'] for r in rs])) if n else 0.0,
            'max_turn_max': float(np.max([r['max_turn'] for r in rs])) if n else 0.0,
            'time_median_s': float(np.median([r['time_s'] for r in rs])) if n else 0.0,
            'fallbacks_per_episode': fb / n if n else 0.0,
            'fallback_rate': fb / steps if steps else 0.0,
            'failures': [f"{r['seed']}/{r['scenario']}" for r in rs if not r['success']],
        }
    out['paired'] = _comparisons(rows)
    return out
