"""Benchmark results on disk and the Markdown report comparing them with the seed paper.

Files written into a results directory (and read back by :func:`load_results`):

- ``results.csv``: one row per planner x scenario x seed, every :class:`BenchRow` field;
- ``results.json``: the same rows plus the run's metadata, the placed scenarios, reference
  lengths, warm-up times, missing planners and the C++ yardstick timings (NaN stored as null);
- ``paths.npz``: every run's path (key ``planner__scenario__seed``), for re-rendering figures;
- ``terrain.npz``: the elevation grid, only when the run used an in-memory terrain that no
  spec string can rebuild;
- ``report.md``: Tables 1 and 2 in the paper's layout, each cell ``ours / paper``.

Aggregation rules (stated in the report): per (planner, scenario) cell, length, smoothness,
turning and optimality average the *successful* runs (a path that stops short is not
comparable in shape or length; the success rate stands beside it), collision rate averages
all runs, time is the median of all runs, minimum clearance is the worst over all runs.
Table 1 averages the cells over the scenarios run (the paper: over its five scenarios).

The paper's values come from the shipped copy of its tables (``data/paper_results.json``). A
published length below the Euclidean lower bound of its scenario(s) is flagged: the paper
reports every planner reaching its goal, and no path that reaches a goal is shorter than the
straight line to it.
"""
from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, fields
import json
import math
from pathlib import Path
import statistics
from typing import Any, Iterable, Sequence

import numpy as np

from .bench import BenchResults, BenchRow, ReferenceLengths
from .planners import DISPLAY_NAMES, PLANNERS
from .scenarios import Scenario, SCENARIOS
from .terrain import Terrain

__all__ = ['CellStats', 'summarize', 'table1_rows', 'paper_results', 'paper_bound_flags',
           'write_results', 'load_results', 'load_terrain_of', 'render_report', 'write_report',
           'TABLE2_PLANNERS', 'BOUND_TOLERANCE']

# the five rows of the paper's Table 2
TABLE2_PLANNERS = ('st_transformer', 'hybrid_apf_st', 'apf', 'theta_star_apf', 'theta_star')
# The paper prints lengths to 2 decimals; a value within this of the bound is rounding, not a
# violation (its straight-line rows equal the bound to the last digit).
BOUND_TOLERANCE = 0.01
_PAPER_FILE = Path(__file__).resolve().parents[1] / 'data' / 'paper_results.json'


# --------------------------------------------------------------------------- paper values
def paper_results(path: Path | None = None) -> dict[str, Any]:
    """The paper's Tables 1 and 2 (the copy shipped in ``auv_planner_ros/data``)."""
    return json.loads((path or _PAPER_FILE).read_text())


def _paper_table2(paper: dict[str, Any], planner: str, scenario: str, key: str) -> float:
    t2 = paper.get('table2_per_scenario', {})
    try:
        return float(t2[planner][key][t2['scenarios'].index(scenario)])
    except (KeyError, ValueError, IndexError):
        return math.nan


def _paper_table1(paper: dict[str, Any], planner: str, key: str) -> float:
    try:
        return float(paper['table1_average_over_5_scenarios'][planner][key])
    except KeyError:
        return math.nan


@dataclass(frozen=True)
class BoundFlag:
    """A published length shorter than the straight line its scenario(s) allow."""
    table: str        # 'Table 1' or 'Table 2'
    planner: str
    scenario: str     # a scenario name, or 'average' for Table 1
    length: float
    bound: float

    @property
    def deficit(self) -> float:
        return self.bound - self.length


def paper_bound_flags(paper: dict[str, Any] | None = None) -> list[BoundFlag]:
    """Every published length below its Euclidean lower bound (beyond rounding).

    Table 2 values are checked against their scenario's straight line; Table 1's averages
    against the average straight line of the five scenarios.
    """
    paper = paper or paper_results()
    flags: list[BoundFlag] = []
    avg_bound = statistics.fmean(s.euclid for s in SCENARIOS.values())
    for p in PLANNERS:
        v = _paper_table1(paper, p, 'length')
        if math.isfinite(v) and v < avg_bound - BOUND_TOLERANCE:
            flags.append(BoundFlag('Table 1', p, 'average', v, avg_bound))
    for p in PLANNERS:
        for s, sc in SCENARIOS.items():
            v = _paper_table2(paper, p, s, 'length')
            if math.isfinite(v) and v < sc.euclid - BOUND_TOLERANCE:
                flags.append(BoundFlag('Table 2', p, s, v, sc.euclid))
    return flags


# --------------------------------------------------------------------------- aggregation
@dataclass(frozen=True)
class CellStats:
    """One (planner, scenario) cell, or a planner's average over scenarios."""
    n: int
    success_rate: float
    length: float
    smoothness: float
    collision_rate: float
    time_s: float
    turning: float
    max_turn: float
    min_clearance: float
    optimality: float
    optimality_any_angle: float
    scenarios_with_success: int = 0


def _mean(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return statistics.fmean(v) if v else math.nan


def _cell(rows: Sequence[BenchRow]) -> CellStats:
    ok = [r for r in rows if r.success]
    with_path = [r for r in rows if r.n_points > 0]
    times = [r.time_s for r in rows if math.isfinite(r.time_s)]
    clear = [r.min_clearance for r in with_path if math.isfinite(r.min_clearance)]
    return CellStats(
        n=len(rows),
        success_rate=len(ok) / len(rows) if rows else math.nan,
        length=_mean(r.length for r in ok),
        smoothness=_mean(r.smoothness for r in ok),
        collision_rate=_mean(r.collision_rate for r in with_path),
        time_s=statistics.median(times) if times else math.nan,
        turning=_mean(r.turning for r in ok),
        max_turn=max((r.max_turn for r in ok), default=math.nan),
        min_clearance=min(clear) if clear else math.nan,
        optimality=_mean(r.optimality for r in ok),
        optimality_any_angle=_mean(r.optimality_any_angle for r in ok),
        scenarios_with_success=1 if ok else 0,
    )


def summarize(results: BenchResults) -> dict[tuple[str, str], CellStats]:
    """Per (planner, scenario) cell statistics; scenario ``'*'`` is the Table 1 average."""
    out: dict[tuple[str, str], CellStats] = {}
    scen = [s.name for s in results.scenarios]
    for p in results.planners:
        cells = []
        for s in scen:
            rows = results.rows_for(p, s)
            if rows:
                out[(p, s)] = c = _cell(rows)
                cells.append(c)
        if not cells:
            continue
        n = sum(c.n for c in cells)
        out[(p, '*')] = CellStats(
            n=n,
            success_rate=sum(c.success_rate * c.n for c in cells) / n,
            length=_mean(c.length for c in cells),
            smoothness=_mean(c.smoothness for c in cells),
            collision_rate=_mean(c.collision_rate for c in cells),
            time_s=_mean(c.time_s for c in cells),
            turning=_mean(c.turning for c in cells),
            max_turn=max((c.max_turn for c in cells if math.isfinite(c.max_turn)),
                         default=math.nan),
            min_clearance=min((c.min_clearance for c in cells
                               if math.isfinite(c.min_clearance)), default=math.nan),
            optimality=_mean(c.optimality for c in cells),
            optimality_any_angle=_mean(c.optimality_any_angle for c in cells),
            scenarios_with_success=sum(c.scenarios_with_success for c in cells),
        )
    return out


def table1_rows(results: BenchResults) -> list[tuple[str, CellStats]]:
    """(planner, average cell) in the paper's table order."""
    s = summarize(results)
    return [(p, s[(p, '*')]) for p in results.planners if (p, '*') in s]


# --------------------------------------------------------------------------- formatting
def _f_len(v: float) -> str:
    return f'{v:.2f}' if math.isfinite(v) else '—'


def _f_smooth(v: float) -> str:
    if not math.isfinite(v):
        return '—'
    return f'{v:.3g}' if (v == 0 or abs(v) < 1e-3 or abs(v) >= 1e3) else f'{v:.4f}'


def _f_rate(v: float) -> str:
    return f'{v:.3f}' if math.isfinite(v) else '—'


def _f_time(v: float) -> str:
    if not math.isfinite(v):
        return '—'
    if v >= 100:
        return f'{v:.0f}'
    if v >= 0.01:
        return f'{v:.3f}'
    return f'{v:.2g}'


def _f_num(v: float, digits: int = 3) -> str:
    return f'{v:.{digits}f}' if math.isfinite(v) else '—'


def _pair(ours: str, paper: str, flagged: bool = False) -> str:
    return f'{ours} / {paper}{" ⚠" if flagged else ""}'


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]],
              align: Sequence[str] | None = None) -> list[str]:
    align = align or (['l'] + ['r'] * (len(header) - 1))
    sep = ['---:' if a == 'r' else ':---' for a in align]
    out = ['| ' + ' | '.join(header) + ' |', '| ' + ' | '.join(sep) + ' |']
    out += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return out


def _name(p: str) -> str:
    return DISPLAY_NAMES.get(p, p)


# --------------------------------------------------------------------------- the report
def render_report(results: BenchResults, *, figures: Sequence[str] = (),
                  paper: dict[str, Any] | None = None) -> str:
    """The Markdown report (``report.md`` and ``docs/benchmarks.md``)."""
    paper = paper or paper_results()
    meta = results.meta
    summ = summarize(results)
    flags = paper_bound_flags(paper)
    flagged = {(f.planner, f.scenario) for f in flags}
    scen = [s.name for s in results.scenarios]
    all_five = scen == list(SCENARIOS)
    m = meta.get('machine', {})
    L: list[str] = []
    L.append("# Benchmark: the paper's Tables 1 and 2, re-measured")
    L.append('')
    shape = meta.get('shape', ['?', '?'])
    L.append(f'Terrain `{meta.get("terrain", "?")}` ({shape[1]} x {shape[0]} cells, '
             f'tau {meta.get("tau", math.nan):.2f}, '
             f'{100 * meta.get("unsafe_fraction", math.nan):.1f} % unsafe); '
             f'{len(scen)} scenario(s), {meta.get("seeds", "?")} seed(s) each, '
             f'{_workers(meta.get("workers", 0))}, goal tolerance '
             f'{meta.get("goal_tolerance", math.nan):g} cells. '
             f'Every cell reads **ours / paper**; ⚠ marks a published value below the '
             f'Euclidean lower bound (see [Lower bounds](#lower-bounds)).')
    L.append('')
    if meta.get('planner_params'):
        L.append('Non-default planner parameters: ' + '; '.join(
            f'`{p}` ' + ', '.join(f'{k}={v!r}' for k, v in kv.items())
            for p, kv in meta['planner_params'].items() if kv) + '.')
        L.append('')
    L.append("The paper's terrain is not published, nor its machine or implementation: the "
             "scenarios' start and goal points (and so their straight-line bounds) are the "
             'same, but lengths, collisions and times are measured on a different map and '
             "computer, so the paper's column is context, not a like-for-like baseline.")
    L.append('')

    # ---- Table 1
    L.append('## Table 1: average over the scenarios')
    L.append('')
    if not all_five:
        L.append(f'Ours averages the {len(scen)} scenario(s) run ({", ".join(scen)}); the '
                 'paper averages all five, so only Table 2 compares like with like here.')
        L.append('')
    head = ['Planner', 'Length', 'Smoothness', 'Collision rate', 'Time (s)']
    body = []
    avg = dict(table1_rows(results))
    for p in [q for q in PLANNERS if q in avg or q in results.missing]:
        if p not in avg:
            body.append([_name(p), 'missing', 'missing', 'missing', 'missing'])
            continue
        c = avg[p]
        body.append([
            _name(p),
            _pair(_f_len(c.length) + _partial(c, len(scen)),
                  _f_len(_paper_table1(paper, p, 'length')), (p, 'average') in flagged),
            _pair(_f_smooth(c.smoothness), _f_smooth(_paper_table1(paper, p, 'smoothness'))),
            _pair(_f_rate(c.collision_rate),
                  _f_rate(_paper_table1(paper, p, 'collision_rate'))),
            _pair(_f_time(c.time_s), _f_time(_paper_table1(paper, p, 'time_s'))),
        ])
    L += _md_table(head, body)
    L.append('')
    beats = [(p, c.time_s < _paper_table1(paper, p, 'time_s'))
             for p, c in table1_rows(results) if math.isfinite(_paper_table1(paper, p, 'time_s'))]
    if beats:
        slower = [_name(p) for p, b in beats if not b]
        L.append(f"Time: ours is below the paper's for {sum(b for _, b in beats)} of "
                 f'{len(beats)} planners' + (f' (not for {", ".join(slower)})' if slower else '')
                 + '. Collision-free (rate 0 on every run): '
                 + (', '.join(_name(p) for p, c in table1_rows(results)
                              if c.collision_rate == 0) or 'none') + '.')
        L.append('')

    L.append('Length, smoothness and turning average the successful runs; "(k/n sc.)" marks '
             'an average over only the k scenarios where the planner reached the goal.')
    L.append('')
    L.append('### Table 1, continued: what the paper did not report')
    L.append('')
    L.append("Optimality = length / the scenario's shortest safe length: *octile* is A*'s "
             "optimum on the 8-connected grid, *any-angle* is Theta*'s length (the tighter "
             'practical bound). Turning = total heading change (rad) after resampling at 1 '
             'cell, independent of how densely a path is sampled (the smoothness column is '
             'not). Warm-up = first construction + plan in a fresh process, excluded from '
             'the times.')
    L.append('')
    head = ['Planner', 'Success', 'Optimality (octile)', 'Optimality (any-angle)',
            'Turning (rad)', 'Max turn (rad)', 'Min clearance (cells)', 'Warm-up (s)', 'Runs',
            'Seed-dependent']
    body = []
    for p, c in table1_rows(results):
        body.append([_name(p), f'{100 * c.success_rate:.0f} %', _f_num(c.optimality),
                     _f_num(c.optimality_any_angle), _f_num(c.turning, 2),
                     _f_num(c.max_turn, 2), _f_num(c.min_clearance, 2),
                     _f_time(results.warmup.get(p, math.nan)), str(c.n),
                     _seed_dependent(results, p)])
    L += _md_table(head, body)
    L.append('')

    # ---- Table 2
    L.append('## Table 2: per scenario, the APF / Transformer rows')
    L.append('')
    for sc in results.scenarios:
        ref = results.references.get(sc.name)
        L.append(f'### {sc.name}: {_pt(sc.start)} → {_pt(sc.goal)}')
        L.append('')
        if ref is not None:
            L.append(f'Euclidean bound {_f_len(ref.euclid)}, octile optimum '
                     f'{_f_len(ref.octile)}, any-angle {_f_len(ref.any_angle)}.')
            L.append('')
        head = ['Planner', 'Length', 'Time (s)', 'Collision rate', 'Success']
        body = []
        for p in TABLE2_PLANNERS:
            c = summ.get((p, sc.name))
            pl = _paper_table2(paper, p, sc.name, 'length')
            pt = _paper_table2(paper, p, sc.name, 'time_s')
            pc = _paper_table2(paper, p, sc.name, 'collision_rate')
            fl = (p, sc.name) in flagged
            if c is None:
                state = 'missing' if p in results.missing else 'not run'
                body.append([_name(p), _pair(state, _f_len(pl), fl), _pair(state, _f_time(pt)),
                             _pair(state, _f_rate(pc)), '—'])
                continue
            body.append([_name(p), _pair(_f_len(c.length), _f_len(pl), fl),
                         _pair(_f_time(c.time_s), _f_time(pt)),
                         _pair(_f_rate(c.collision_rate), _f_rate(pc)),
                         f'{100 * c.success_rate:.0f} %'])
        L += _md_table(head, body)
        L.append('')

    # ---- every planner per scenario
    L.append('## Every planner per scenario')
    L.append('')
    L.append('Ours only (the paper gives per-scenario figures for the five rows above). '
             'Length over successful runs; a cell with no successful run shows the success '
             'rate instead.')
    L.append('')
    for title, fmt in (('Length (cells)', None), ('Time (s, median)', _f_time),
                       ('Collision rate', _f_rate)):
        L.append(f'**{title}**')
        L.append('')
        body = []
        for p in results.planners:
            cells = [_name(p)]
            for s in scen:
                c = summ.get((p, s))
                if c is None:
                    cells.append('—')
                elif fmt is None:
                    cells.append(_f_len(c.length) if c.success_rate > 0 else '0 % success')
                else:
                    cells.append(fmt(c.time_s if fmt is _f_time else c.collision_rate))
            body.append(cells)
        L += _md_table(['Planner'] + scen, body)
        L.append('')

    spread = [p for p in results.planners if _seed_dependent(results, p) == 'yes']
    if spread:
        L.append('**Spread over seeds** (seed-dependent planners: shortest – longest successful '
                 'length, and successes / runs)')
        L.append('')
        body = []
        for p in spread:
            cells = [_name(p)]
            for s in scen:
                rows = results.rows_for(p, s)
                ok = [r.length for r in rows if r.success]
                rng = f'{min(ok):.1f} – {max(ok):.1f}' if ok else '—'
                cells.append(f'{rng} ({len(ok)}/{len(rows)})')
            body.append(cells)
        L += _md_table(['Planner'] + scen, body)
        L.append('')

    # ---- bounds
    L.append('## Lower bounds')
    L.append('')
    L.append('Per scenario as run here: the straight line (no path that reaches the goal is '
             "shorter, up to the goal tolerance), A*'s octile optimum (the shortest safe "
             "8-connected path) and Theta*'s any-angle length (shortest safe path found with "
             'any-angle moves; the true any-angle optimum lies between it and the straight '
             'line).')
    L.append('')
    head = ['Scenario', 'Start', 'Goal', 'Euclidean', 'Octile (A*)', 'Any-angle (Theta*)',
            'Octile / Euclidean']
    body = []
    for sc in results.scenarios:
        ref = results.references.get(sc.name) or ReferenceLengths(
            sc.name, sc.euclid, math.nan, math.nan)
        body.append([sc.name, _pt(sc.start), _pt(sc.goal), _f_len(ref.euclid),
                     _f_len(ref.octile), _f_len(ref.any_angle),
                     _f_num(ref.octile / ref.euclid if ref.euclid else math.nan)])
    L += _md_table(head, body)
    L.append('')
    notes = [f'{s}: {r.note}' for s, r in results.references.items() if r.note]
    for n in meta.get('scenario_notes', []) + notes:
        L.append(f'- {n}')
    if notes or meta.get('scenario_notes'):
        L.append('')
    L.append('Published lengths below the straight line of their scenario(s), although the '
             'paper reports every planner reaching its goal (⚠ above):')
    L.append('')
    head = ['Table', 'Planner', 'Scenario', 'Published length', 'Euclidean bound', 'Short by']
    L += _md_table(head, [[f.table, _name(f.planner), f.scenario, _f_len(f.length),
                           _f_len(f.bound), _f_len(f.deficit)] for f in flags],
                   align='lllrrr')
    L.append('')
    tol = float(meta.get('goal_tolerance', 2.0))
    ours_bad = [r for r in results.rows
                if r.success and r.length < r.euclid - tol - BOUND_TOLERANCE]
    L.append('Our runs below their bound: ' + (
        ', '.join(f'{r.planner}/{r.scenario}/{r.seed} ({r.length:.2f} < {r.euclid:.2f})'
                  for r in ours_bad) if ours_bad else 'none') + '.')
    L.append('')

    # ---- problems
    if results.missing:
        L.append('## Missing planners')
        L.append('')
        for p, why in results.missing.items():
            L.append(f'- `{p}`: {why}')
        L.append('')
    failed = [r for r in results.rows if not r.success]
    if failed:
        L.append('## Runs that did not reach the goal')
        L.append('')
        by: dict[tuple[str, str], list[BenchRow]] = {}
        for r in failed:
            by.setdefault((r.planner, r.reason or 'ended away from the goal'), []).append(r)
        for (p, why), rs in by.items():
            where = ', '.join(f'{r.scenario}/{r.seed}' for r in rs)
            L.append(f'- `{p}` ({len(rs)}): {why} — {where}')
        L.append('')

    if results.cpp_reference:
        L.append('## Against the C++ yardstick')
        L.append('')
        L.append('`../shared/bench/ref_grid_search.cpp` (plain A* and Dijkstra, binary heap, '
                 '-O2) on the same grid and queries in the same run; ours = median plan time, '
                 'reference = fastest of its repeats.')
        L.append('')
        L += _cpp_table(results.cpp_reference)
        L.append('')

    # ---- figures
    if figures:
        L.append('## Figures')
        L.append('')
        for f in figures:
            L.append(f'![{Path(f).stem}](figures/{Path(f).name})')
            L.append('')

    # ---- method and machine
    L.append('## How this was measured')
    L.append('')
    L.append('- Each planner x scenario is planned once per seed 0..N-1: stochastic planners '
             'draw a new run per seed, deterministic ones repeat the same plan (timing '
             "repeats). A cell's time is the median of its runs; Table 1 averages the cells.")
    L.append('- Length, smoothness, turning and optimality average the successful runs; '
             'collision rate averages all runs; minimum clearance is the worst run.')
    L.append('- Metrics are `core.metrics.evaluate_path` (definitions in the README); '
             'collision rate samples every 0.5 cell.')
    L.append('- Warm-up (first use of a planner in a process: numba compile or cache load, '
             'model load) is measured separately; terrain preprocessing (unsafe mask, '
             f'gradient, clearance: {meta.get("terrain_build_s", math.nan):.2f} s including '
             'generation or loading) is done before any timing.')
    L.append('')
    L.append('## Machine and versions')
    L.append('')
    vers = m.get('versions', {})
    L.append(f'- CPU: {m.get("cpu", "?")}, {m.get("cores", "?")} cores, '
             f'{m.get("ram_gb", "?")} GB RAM, {m.get("os", "?")}')
    L.append(f'- Python {m.get("python", "?")}; '
             + ', '.join(f'{k} {v}' for k, v in vers.items()))
    L.append(f'- Date: {meta.get("started_utc", "?")}; wall time of the run '
             f'{meta.get("wall_s", math.nan):.0f} s')
    if meta.get('command'):
        L.append(f'- Command: `{meta["command"]}`')
    L.append('')
    return '\n'.join(L)


def _partial(c: CellStats, n_scenarios: int) -> str:
    """A mark on an average that covers only the scenarios with a successful run."""
    k = c.scenarios_with_success
    return f' ({k}/{n_scenarios} sc.)' if 0 < k < n_scenarios else ''


def _seed_dependent(results: BenchResults, planner: str) -> str:
    """'yes' when some scenario's runs differ across seeds (a stochastic planner)."""
    seeds = {r.seed for r in results.rows_for(planner)}
    if len(seeds) < 2:
        return '—'
    for sc in results.scenarios:
        lengths = {round(r.length, 6) for r in results.rows_for(planner, sc.name)
                   if math.isfinite(r.length)}
        if len(lengths) > 1:
            return 'yes'
    return 'no'


def _workers(n: int) -> str:
    return 'in-process' if not n else f'{n} worker process{"es" if n > 1 else ""}'


def _pt(p: Sequence[float]) -> str:
    return f'({p[0]:g}, {p[1]:g})'


def _cpp_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    errors = [d['error'] for d in rows if d.get('error')]
    if errors:
        return [f'The yardstick could not run: {e}' for e in errors]
    head = ['Scenario', 'Planner', 'Ours (ms)', 'Reference', 'Reference (ms)',
            'Ours / reference', 'Length ours / reference']
    body = []
    for d in rows:
        for ours in ('astar', 'dijkstra', 'theta_star'):
            t = d.get(f'ours_{ours}_s')
            if t is None or not math.isfinite(t):
                continue
            ref_name = d.get(f'ours_{ours}_ref', 'astar')
            ref_ms = d.get(f'{ref_name}_ms')
            ref_ms = math.nan if ref_ms is None else float(ref_ms)
            ratio = 1000 * t / ref_ms if ref_ms > 0 else math.nan
            ref_len = d.get(f'{ref_name}_length')
            our_len = d.get(f'ours_{ours}_length')
            lens = (f'{our_len:.2f} / {ref_len:.2f}'
                    if our_len is not None and ref_len is not None else '—')
            body.append([d.get('scenario', '?'), ours, f'{1000 * t:.1f}', f'C++ {ref_name}',
                         _f_num(ref_ms, 1), _f_num(ratio, 2), lens])
    return _md_table(head, body)


def write_report(results: BenchResults, out_dir: Path | str, *, figures: Sequence[str] = (),
                 name: str = 'report.md') -> Path:
    """Write the Markdown report into ``out_dir``; returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    path.write_text(render_report(results, figures=figures))
    return path


# --------------------------------------------------------------------------- files
def _clean(v: Any) -> Any:
    """NaN and inf as null (JSON has no NaN); tuples as lists; numpy scalars as Python."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def write_results(results: BenchResults, out_dir: Path | str, *,
                  terrain: Terrain | None = None) -> list[Path]:
    """``results.csv``, ``results.json``, ``paths.npz`` (and ``terrain.npz`` when given)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in fields(BenchRow)]
    with open(out / 'results.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in results.rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v)
                        for k, v in asdict(r).items()})
    doc = {
        'format': 'auv_planner_ros.bench/1',
        'meta': results.meta,
        'scenarios': [{'name': s.name, 'start': list(s.start), 'goal': list(s.goal)}
                      for s in results.scenarios],
        'references': {k: asdict(v) for k, v in results.references.items()},
        'warmup_s': results.warmup,
        'missing': results.missing,
        'cpp_reference': results.cpp_reference,
        'rows': [asdict(r) for r in results.rows],
    }
    (out / 'results.json').write_text(json.dumps(_clean(doc), indent=1) + '\n')
    np.savez_compressed(out / 'paths.npz', **{k.replace('/', '__'): v
                                              for k, v in results.paths.items()})
    written = [out / 'results.csv', out / 'results.json', out / 'paths.npz']
    if terrain is not None:
        np.savez_compressed(out / 'terrain.npz', elevation=terrain.elevation,
                            tau=terrain.tau, resolution=terrain.resolution,
                            origin=np.asarray(terrain.origin))
        written.append(out / 'terrain.npz')
    return written


def load_results(out_dir: Path | str) -> BenchResults:
    """A results directory written by :func:`write_results`, back as :class:`BenchResults`."""
    out = Path(out_dir)
    js = out / 'results.json'
    if not js.is_file():
        raise FileNotFoundError(f'{out}: no results.json (run `auv-planner bench --out {out}`)')
    doc = json.loads(js.read_text())
    rows = [BenchRow.from_dict(d) for d in doc['rows']]
    scen = [Scenario(s['name'], tuple(s['start']), tuple(s['goal'])) for s in doc['scenarios']]
    refs = {k: ReferenceLengths(v['scenario'], _nan(v['euclid']), _nan(v['octile']),
                                _nan(v['any_angle']), v.get('note', ''))
            for k, v in doc.get('references', {}).items()}
    paths: dict[str, np.ndarray] = {}
    pz = out / 'paths.npz'
    if pz.is_file():
        with np.load(pz) as z:
            paths = {k.replace('__', '/'): z[k] for k in z.files}
    return BenchResults(rows=rows, scenarios=scen, references=refs,
                        warmup={k: float(v) for k, v in doc.get('warmup_s', {}).items()},
                        missing=dict(doc.get('missing', {})), meta=doc.get('meta', {}),
                        paths=paths, cpp_reference=list(doc.get('cpp_reference', [])))


def load_terrain_of(out_dir: Path | str, results: BenchResults) -> Terrain:
    """The terrain a results directory was measured on (saved grid, else rebuilt from spec)."""
    tz = Path(out_dir) / 'terrain.npz'
    if tz.is_file():
        with np.load(tz) as z:
            return Terrain(z['elevation'], tau=float(z['tau']),
                           resolution=float(z['resolution']), origin=tuple(z['origin']))
    from .bench import build_terrain
    return build_terrain(str(results.meta.get('terrain', 'seabed')))
