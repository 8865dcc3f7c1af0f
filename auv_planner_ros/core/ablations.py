"""Ablation statistics: per-variant summaries and paired comparisons by episode.

An *episode* is one (terrain, scenario): every variant is run on the same episodes, so a
learned variant and its ablation are compared pair by pair. When an episode was run with
several seeds its value is the mean over them (for a deterministic planner the seeds are
timing repeats of one path). A comparison is the ratio of the two means over the episodes
both have a value for, with a paired 95 % percentile bootstrap interval
(:func:`paired_ratio`: the same resampled episodes for both, so the interval reflects the
episode-to-episode variation of the *difference*). The benchmark's ablation table and the
held-out evaluation (``auv_planner_ros.training.evaluate``) are both computed here.
"""
from __future__ import annotations

import math
import statistics
from typing import Any, Iterable, Mapping, Sequence, TYPE_CHECKING

import numpy as np

from .variants import ABLATION_PAIRS

if TYPE_CHECKING:  # the benchmark's row (for typing only)
    from .bench import BenchRow

__all__ = ['paired_ratio', 'episode_values', 'compare', 'comparisons', 'variant_summary',
           'spread', 'PAIRED_METRICS', 'excludes_one', 'ZERO']

# The metrics every learned-against-ablation pair is compared on.
PAIRED_METRICS = ('length', 'turning', 'collision_rate')


ZERO = 1e-9  # a mean at most this is nothing to divide by


def paired_ratio(a: Sequence[float], b: Sequence[float], *, n_boot: int = 4000,
                 seed: int = 0) -> dict[str, Any]:
    """mean(a) / mean(b) over paired episodes with a 95 % percentile bootstrap interval (the
    same resampled episodes for both). An interval excluding 1 is a difference. A mean of b
    at most :data:`ZERO` (a straight line's turning in rounding noise) has no ratio (nan)."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if len(x) != len(y) or len(x) == 0:
        raise ValueError('paired_ratio needs two equally long, non-empty samples')
    idx = np.random.default_rng(seed).integers(0, len(x), size=(n_boot, len(x)))
    den = y[idx].mean(axis=1)
    ratios = np.divide(x[idx].mean(axis=1), den, out=np.full(n_boot, np.nan), where=den > ZERO)
    ok = np.isfinite(ratios)
    lo, hi = np.percentile(ratios[ok], [2.5, 97.5]) if ok.any() else (math.nan, math.nan)
    ym = float(y.mean())
    return {'ratio': float(x.mean()) / ym if ym > ZERO else math.nan,
            'ci95': [float(lo), float(hi)], 'a_mean': float(x.mean()), 'b_mean': ym,
            'episodes': int(len(x))}


def excludes_one(pair: Mapping[str, Any]) -> bool:
    """Whether a :func:`paired_ratio` interval excludes "no difference"."""
    lo, hi = pair['ci95']
    return math.isfinite(lo) and math.isfinite(hi) and (hi < 1.0 or lo > 1.0)


def _metric(r: BenchRow, metric: str) -> float:
    # length and turning describe a path that reached the goal; a failed run has none
    if metric in ('length', 'turning', 'max_turn') and not r.success:
        return math.nan
    v = float(getattr(r, metric))
    return v if math.isfinite(v) else math.nan


def episode_values(rows: Iterable[BenchRow], label: str,
                   metric: str) -> dict[tuple[str, str], float]:
    """(terrain, scenario) -> the label's mean of ``metric`` over that episode's seeds."""
    by: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        if r.planner == label:
            by.setdefault((r.terrain, r.scenario), []).append(_metric(r, metric))
    return {k: (statistics.fmean(v) if all(math.isfinite(x) for x in v) else math.nan)
            for k, v in by.items()}


def compare(rows: Sequence[BenchRow], a: str, b: str,
            metrics: Sequence[str] = PAIRED_METRICS) -> dict[str, Any]:
    """``a`` against ``b`` on every metric, paired by episode (see the module docstring),
    plus both sides' collision-free episode counts over their common episodes."""
    out: dict[str, Any] = {}
    for m in metrics:
        va, vb = episode_values(rows, a, m), episode_values(rows, b, m)
        common = sorted(k for k in va.keys() & vb.keys()
                        if math.isfinite(va[k]) and math.isfinite(vb[k]))
        if common:
            out[m] = paired_ratio([va[k] for k in common], [vb[k] for k in common])
    ca, cb = (episode_values(rows, x, 'collision_rate') for x in (a, b))
    both = ca.keys() & cb.keys()
    out['collision_free_episodes'] = [sum(ca[k] == 0.0 for k in both),
                                      sum(cb[k] == 0.0 for k in both)]
    out['common_episodes'] = len(both)
    return out


def comparisons(rows: Sequence[BenchRow],
                pairs: Sequence[tuple[str, str]] = ABLATION_PAIRS) -> dict[str, Any]:
    """``'A / B' -> compare(rows, A, B)`` for every pair whose both sides have rows."""
    have = {r.planner for r in rows}
    return {f'{a} / {b}': compare(rows, a, b) for a, b in pairs if a in have and b in have}


def _mean(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return statistics.fmean(v) if v else math.nan


def variant_summary(rows: Sequence[BenchRow], label: str) -> dict[str, Any]:
    """One variant over its runs: success, collisions, length, turning, largest turn, time."""
    rs = [r for r in rows if r.planner == label]
    cr = episode_values(rs, label, 'collision_rate')
    ok = [r for r in rs if r.success]
    times = [r.time_s for r in rs if math.isfinite(r.time_s)]
    return {
        'runs': len(rs), 'episodes': len(cr),
        'success_rate': len(ok) / len(rs) if rs else math.nan,
        'collision_rate_mean': _mean(r.collision_rate for r in rs),
        'collision_rate_max': max((r.collision_rate for r in rs
                                   if math.isfinite(r.collision_rate)), default=math.nan),
        'collision_free_episodes': sum(v == 0.0 for v in cr.values()),
        'length_mean': _mean(r.length for r in ok),
        'optimality_mean': _mean(r.optimality for r in ok),
        'turning_mean': _mean(r.turning for r in ok),
        'max_turn_max': max((r.max_turn for r in ok if math.isfinite(r.max_turn)),
                            default=math.nan),
        'time_median_s': statistics.median(times) if times else math.nan,
        'failures': [f'{r.terrain}/{r.scenario}/{r.seed}' for r in rs if not r.success],
    }


def spread(values: Iterable[float]) -> dict[str, float]:
    """Mean, min and max of a figure over training seeds (weights files)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return {'mean': math.nan, 'min': math.nan, 'max': math.nan, 'n': 0}
    return {'mean': statistics.fmean(v), 'min': min(v), 'max': max(v), 'n': len(v)}
