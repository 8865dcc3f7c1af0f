"""Report sections of the ablations and of the exact-bound check (see :mod:`core.report`).

The ablation table puts the learned planners beside their ablations (:data:`core.variants.
ABLATIONS`) on the same episodes, then each learned-against-ablation pair as paired ratios
with 95 % bootstrap intervals (:mod:`core.ablations`). The bound check lists every
collision-free path shorter than its scenario's exact any-angle optimum (there should be none).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, TYPE_CHECKING

from .ablations import comparisons, excludes_one, variant_summary, ZERO
from .bounds import bound_check, EXACT_TOLERANCE
from .report_format import f_len, f_num, f_rate, f_time, md_table, name
from .variants import ABLATION_NOTES, ABLATIONS

if TYPE_CHECKING:
    from .bench import BenchResults
    from .report import ReportContext

__all__ = ['ablation_section', 'bound_check_section', 'run_bound_check', 'ratio_cell',
           'verdict_lines', 'ablation_tables', 'heldout_markdown']


def ratio_cell(pair: Mapping[str, Any] | None, digits: int = 4) -> str:
    """``ratio (lo–hi)``, bold when the interval excludes 1."""
    if not pair:
        return '—'
    if not pair['b_mean'] > ZERO:  # nothing to divide by: say what both sides are
        return 'both 0' if not pair['a_mean'] > ZERO else f'{pair["a_mean"]:.3g} vs 0'
    lo, hi = pair['ci95']
    text = f'{f_num(pair["ratio"], digits)} ({f_num(lo, digits)}–{f_num(hi, digits)})'
    return f'**{text}**' if excludes_one(pair) else text


def verdict_lines(paired: Mapping[str, Any]) -> list[str]:
    """Plain sentences: does each learned configuration beat its ablation?"""
    out = []
    for key, c in paired.items():
        a, b = key.split(' / ')
        if not any(m in c for m in ('length', 'turning', 'collision_rate')):
            continue
        # the hybrid is collision-free by construction: its claim is shorter and smoother;
        # the standalone model's claim is fewer collisions
        judged = ('length', 'turning') if a.startswith('hybrid') else ('collision_rate',)
        usable = [m for m in judged if m in c and c[m]['b_mean'] > 1e-9]
        better = [m for m in usable if c[m]['ci95'][1] < 1.0]
        worse = [m for m in usable if c[m]['ci95'][0] > 1.0]
        if better and not worse:
            what = 'better (' + ', '.join(better) + ': interval below 1)'
        elif worse and not better:
            what = 'worse (' + ', '.join(worse) + ': interval above 1)'
        elif worse and better:
            what = ('mixed: better on ' + ', '.join(better) + ', worse on '
                    + ', '.join(worse))
        else:
            what = 'not distinguishable (every interval contains 1)'
        out.append(f'- `{a}` against `{b}`, judged on {" and ".join(judged)}: {what}.')
    return out


def ablation_tables(summaries: Mapping[str, Mapping[str, Any]],
                    paired: Mapping[str, Any]) -> list[str]:
    """The variants' table and the paired-ratio table, from :func:`core.ablations.
    variant_summary` per label and :func:`core.ablations.comparisons`."""
    # optimality needs the exact bound, which the held-out evaluation does not compute
    opt = any(math.isfinite(_nan(s.get('optimality_mean'))) for s in summaries.values())
    head = ['Variant', 'What it is', 'Success', 'Mean collision rate', 'Collision-free episodes',
            'Mean length'] + (['Optimality (÷ exact)'] if opt else []) + [
            'Turning (rad)', 'Max turn (rad)', 'Time (s, median)']
    body = []
    for a, s in summaries.items():
        body.append([f'`{a}`', ABLATION_NOTES.get(a, name(a)),
                     f'{100 * s["success_rate"]:.1f} %', f_rate(s['collision_rate_mean']),
                     f'{s["collision_free_episodes"]}/{s["episodes"]}', f_len(s['length_mean'])]
                    + ([f_num(_nan(s.get('optimality_mean')), 4)] if opt else [])
                    + [f_num(s['turning_mean'], 2), f_num(s['max_turn_max'], 2),
                       f_time(s['time_median_s'])])
    L = md_table(head, body, align='ll' + 'r' * (len(head) - 2))
    if not paired:
        return L
    L.append('Paired ratios, learned / ablation (mean over common episodes, 95 % '
             'bootstrap interval over episodes; **bold**: the interval excludes 1):')
    L.append('')
    head = ['Learned / ablation', 'Length', 'Turning', 'Collision rate',
            'Collision-free episodes', 'Episodes']
    body = [[f'`{k}`', ratio_cell(c.get('length')), ratio_cell(c.get('turning'), 3),
             ratio_cell(c.get('collision_rate'), 3),
             ' vs '.join(str(n) for n in c['collision_free_episodes']),
             str(c['common_episodes'])] for k, c in paired.items()]
    L += md_table(head, body, align='lrrrrr')
    return L + verdict_lines(paired) + ['']


def ablation_section(ctx: 'ReportContext') -> list[str]:
    """The learned planners beside their ablations, and the paired comparisons."""
    rows = ctx.results.rows
    have = [a for a in ABLATIONS if any(r.planner == a for r in rows)]
    if sum(1 for a in have if a not in ('hybrid_apf_st', 'st_transformer',
                                        'greedy_heading')) == 0:
        return []
    terrains = {r.terrain for r in rows}
    L = ['## Ablations of the learned planners, paired by episode', '']
    L.append(f'The same {len(ctx.scenarios)} scenario(s) on {len(terrains)} terrain(s) for '
             'every row: an episode is one (terrain, scenario), its value the mean over the '
             'seeds run (the learned planners are deterministic, so their seeds repeat one '
             'path). Optimality divides by the exact any-angle optimum; below 1 only for '
             'paths that cross unsafe ground. With this few episodes the intervals are wide: '
             'the held-out statistics (50 seabeds never used in training) are in the model '
             'card, `auv_planner_ros/data/st_transformer.card.json` (`auv-planner evaluate`).')
    L.append('')
    return L + ablation_tables({a: variant_summary(rows, a) for a in have}, comparisons(rows))


def heldout_markdown(block: Mapping[str, Any]) -> str:
    """The model card's ``heldout`` block as Markdown: the tables of the first weights file,
    then the spread over weights files when there are several."""
    env = block.get('environment', {})
    L = ['# Held-out evaluation of the learned planners and their ablations', '']
    L.append(f'{block["n_seeds"]} held-out seabeds (seeds {block["seeds"][0]}–'
             f'{block["seeds"][1]}, {block["size"]}², never used in training) × '
             f'{len(block["scenarios"])} scenarios = {block["episodes"]} episodes, every '
             'variant on the same episodes. Weights: '
             + ', '.join(f'`{Path(p["weights"]).name}` (sha256 {p["weights_sha256"][:12]}…)'
                         for p in block['per_weights']) + '.')
    L.append('')
    L += ablation_tables(block['results'], block['paired'])
    if 'spread' in block:
        L += _spread_table(block)
    v = env.get('versions', {})
    load = env.get('load_average') or {}
    L.append(f'Measured {block.get("started_utc", "?")} on {env.get("cpu", "?")} '
             f'({env.get("cpu_count", "?")} cores; {env.get("workers", "?")} worker(s) × '
             f'{env.get("threads_per_worker", 1)} thread; load average '
             f'{load.get("start", "?")} at the start, {load.get("end", "?")} at the end: '
             'times under load are inflated), Python ' f'{env.get("python", "?")}, '
             + ', '.join(f'{k} {x}' for k, x in v.items()) + f'; {block.get("wall_s", 0):.0f} s'
             + _resumed(block) + '.'
             + (f' Command: `{block["command"]}`.' if block.get('command') else ''))
    return '\n'.join(L) + '\n'


def _resumed(block: Mapping[str, Any]) -> str:
    t = block.get('tasks') or {}
    if not t.get('resumed'):
        return ''
    return (f' ({t["resumed"]} of {t["total"]} plans resumed from the results folder, so the '
            'machine, load and time above are those of the summarising run, not of the plans)')


def _spread_table(block: Mapping[str, Any]) -> list[str]:
    n = len(block['per_weights'])
    L = [f'Spread over the {n} weights files (mean, min – max):', '']
    body = []
    for pair, ms in block['spread']['paired'].items():
        for m, d in ms.items():
            r = d['ratio']
            body.append([f'`{pair}`', m, f'{r["mean"]:.4f}', f'{r["min"]:.4f} – {r["max"]:.4f}',
                         f'{d["ci95_high"]["max"]:.4f}'])
    L += md_table(['Learned / ablation', 'Metric', 'Ratio (mean)', 'Ratio (min – max)',
                   'Largest CI upper bound'], body, align='llrrr')
    return L


def run_bound_check(results: 'BenchResults') -> dict[str, Any]:
    """The run's exact-bound check: from its metadata, else recomputed from its rows (a
    results file of one terrain written before the check existed)."""
    if results.meta.get('bound_check'):
        return results.meta['bound_check']
    terrains = {r.terrain for r in results.rows}
    bounds = {(t, s): b for t in terrains for s, b in results.bounds.items()}
    return bound_check(results.rows, bounds if len(terrains) == 1 else {})


def bound_check_section(ctx: 'ReportContext') -> list[str]:
    """Every collision-free path checked against its exact optimum; any that beats it, loud."""
    check = run_bound_check(ctx.results)
    L = ['## Exact-bound check', '']
    bad = check.get('violations', [])
    tol = check.get('tolerance', EXACT_TOLERANCE)
    if not bad:
        L.append(f'{check.get("checked", 0)} successful collision-free paths checked against '
                 "their scenario's exact any-angle optimum (relative tolerance "
                 f'{tol:g}): none is shorter.')
        return L + ['']
    L.append(f'**FAILED: {len(bad)} of {check.get("checked", 0)} collision-free paths are '
             'shorter than the exact any-angle optimum** (relative tolerance '
             f'{tol:g}); a planner, the line of sight or `optimal_any_angle` is wrong:')
    L.append('')
    L += md_table(['Planner', 'Terrain', 'Scenario', 'Seed', 'Length', 'Gap to goal',
                   'Exact optimum'],
                  [[f'`{v["planner"]}`', v['terrain'], v['scenario'], str(v['seed']),
                    f'{v["length"]:.6f}', f_num(_nan(v.get('final_distance')), 6),
                    f'{v["exact"]:.6f}'] for v in bad], align='llllrrr')
    return L


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)
