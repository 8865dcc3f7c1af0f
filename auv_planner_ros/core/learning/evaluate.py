"""Held-out evaluation of the learned planners: seabed seeds x the five scenarios.

Held-out maps are ``generate_seabed(size, seed)`` for seeds 1..20 (never used in training,
see :mod:`.dataset`), with the scenarios scaled to ``size``. For each planner configuration:
success rate, mean and max ``collision_rate``, the share of episodes with zero collisions,
mean length, median episode time and, for the learned planners, fallbacks per episode and per
step. This is what the model card's ``heldout`` block and the README's comparison hold.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..metrics import evaluate_path
from ..planners import make_planner
from ..scenarios import scaled_scenario, SCENARIOS
from ..seabed import generate_seabed

__all__ = ['HELDOUT_SEEDS', 'evaluate_planners', 'default_configs']

HELDOUT_SEEDS = tuple(range(1, 21))


def default_configs(weights: str = '') -> dict[str, tuple[str, dict]]:
    """Trained vs untrained ST-Transformer (no shield) and the shielded hybrid."""
    return {
        'st_transformer_trained': ('st_transformer', {'weights': weights}),
        'st_transformer_untrained': ('st_transformer', {'untrained': True}),
        'hybrid_apf_st': ('hybrid_apf_st', {'weights': weights}),
    }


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
                    'time_s': res.time_s, 'steps': steps,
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
            'time_median_s': float(np.median([r['time_s'] for r in rs])) if n else 0.0,
            'fallbacks_per_episode': fb / n if n else 0.0,
            'fallback_rate': fb / steps if steps else 0.0,
            'failures': [f"{r['seed']}/{r['scenario']}" for r in rs if not r['success']],
        }
    return out
