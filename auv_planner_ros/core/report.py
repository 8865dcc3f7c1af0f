"""The Markdown report comparing benchmark results with the seed paper.

``report.md`` (and ``docs/benchmarks.md``) holds Tables 1 and 2 in the paper's layout, each cell
``ours / paper``. It is built from sections, one function each (:data:`SECTIONS`, in order),
that render from one :class:`ReportContext`; the CLI prints some of them directly
(:func:`headline_sections`). The files of a results directory are :mod:`core.results_io`.

Aggregation rules (stated in the report): per (planner, scenario) cell, length, smoothness,
turning and optimality average the *successful* runs (a path that stops short is not
comparable in shape or length; the success rate stands beside it), collision rate averages
all runs, time is the median of all runs, minimum clearance is the worst over all runs.
Table 1 averages the cells over the scenarios run (the paper: over its five scenarios). The
paper's values and the flags on those below their bound are :mod:`core.paper`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import statistics
from typing import Any, Callable, Iterable, Sequence

from .bench import BenchResults, BenchRow, LengthBounds
from .paper import (BOUND_TOLERANCE, BoundFlag, paper_bound_flags, paper_results, paper_table1,
                    paper_table2)
from .planners import PLANNERS
from .report_ablations import ablation_section, bound_check_section
from .report_format import (f_len as _f_len, f_num as _f_num, f_rate as _f_rate,
                            f_smooth as _f_smooth, f_time as _f_time, md_table as _md_table,
                            name as _name, pair as _pair)
from .scenarios import SCENARIOS

__all__ = ['CellStats', 'summarize', 'table1_rows',
           'ReportContext', 'report_context', 'render_report', 'write_report', 'SECTIONS',
           'headline_sections', 'intro_section', 'table1_section', 'table2_section',
           'per_scenario_section', 'bounds_section', 'missing_section', 'failed_section',
           'cpp_section', 'figures_section', 'method_section', 'TABLE2_PLANNERS',
           'ablation_section', 'bound_check_section', 'readme_blocks']

# the five rows of the paper's Table 2
TABLE2_PLANNERS = ('st_transformer', 'hybrid_apf_st', 'apf', 'theta_star_apf', 'theta_star')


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
    optimality: float          # / the exact any-angle optimum
    optimality_octile: float   # / A*'s octile optimum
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
        optimality_octile=_mean(r.optimality_octile for r in ok),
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
            optimality_octile=_mean(c.optimality_octile for c in cells),
            scenarios_with_success=sum(c.scenarios_with_success for c in cells),
        )
    return out


def table1_rows(results: BenchResults) -> list[tuple[str, CellStats]]:
    """(planner, average cell) in the paper's table order: registry planners only (their
    variants have the ablation table)."""
    s = summarize(results)
    return [(p, s[(p, '*')]) for p in results.planners if p in PLANNERS and (p, '*') in s]


# --------------------------------------------------------------------------- the report
@dataclass(frozen=True)
class ReportContext:
    """What every section reads: the results, the paper's values and the cell statistics."""
    results: BenchResults
    paper: dict[str, Any]
    summary: dict[tuple[str, str], CellStats]
    flags: list[BoundFlag]
    figures: tuple[str, ...] = ()

    @property
    def meta(self) -> dict[str, Any]:
        return self.results.meta

    @property
    def scenarios(self) -> list[str]:
        return [s.name for s in self.results.scenarios]

    @property
    def flagged(self) -> set[tuple[str, str]]:
        return {(f.planner, f.scenario) for f in self.flags}


def report_context(results: BenchResults, *, figures: Sequence[str] = (),
                   paper: dict[str, Any] | None = None) -> ReportContext:
    """The context the section functions render from."""
    paper = paper or paper_results()
    return ReportContext(results, paper, summarize(results), paper_bound_flags(paper),
                         tuple(figures))


def render_report(results: BenchResults, *, figures: Sequence[str] = (),
                  paper: dict[str, Any] | None = None) -> str:
    """The Markdown report (``report.md`` and ``docs/benchmarks.md``): the sections in order."""
    ctx = report_context(results, figures=figures, paper=paper)
    lines: list[str] = []
    for section in SECTIONS:
        lines += section(ctx)
    return '\n'.join(lines)


def headline_sections(ctx: ReportContext) -> list[str]:
    """Table 1, the ablations, the exact-bound check, and the C++ comparison and missing
    planners when there are any (stdout)."""
    return (table1_section(ctx) + ablation_section(ctx) + bound_check_section(ctx)
            + cpp_section(ctx) + missing_section(ctx))


def intro_section(ctx: ReportContext) -> list[str]:
    meta = ctx.meta
    shape = meta.get('shape', ['?', '?'])
    L = ["# Benchmark: the paper's Tables 1 and 2, re-measured", '']
    L.append(f'Terrain `{meta.get("terrain", "?")}` ({shape[1]} x {shape[0]} cells, '
             f'tau {meta.get("tau", math.nan):.2f}, '
             f'{100 * meta.get("unsafe_fraction", math.nan):.1f} % unsafe); '
             f'{len(ctx.scenarios)} scenario(s), {meta.get("seeds", "?")} seed(s) each, '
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
    return L


def table1_section(ctx: ReportContext) -> list[str]:
    """Table 1 (ours / paper) and its continuation with what the paper did not report."""
    return _table1_main(ctx) + _table1_more(ctx)


def _table1_table(ctx: ReportContext) -> list[str]:
    """Table 1's rows: every registry planner run, ours / paper."""
    results, paper, scen, flagged = ctx.results, ctx.paper, ctx.scenarios, ctx.flagged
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
                  _f_len(paper_table1(paper, p, 'length')), (p, 'average') in flagged),
            _pair(_f_smooth(c.smoothness), _f_smooth(paper_table1(paper, p, 'smoothness'))),
            _pair(_f_rate(c.collision_rate),
                  _f_rate(paper_table1(paper, p, 'collision_rate'))),
            _pair(_f_time(c.time_s), _f_time(paper_table1(paper, p, 'time_s'))),
        ])
    return _md_table(head, body)


def readme_blocks(ctx: ReportContext) -> dict[str, list[str]]:
    """The README's generated blocks (``<!-- begin NAME -->``): Table 1, the scenarios' length
    bounds and the ablations, each with the run it comes from."""
    meta, m = ctx.meta, ctx.meta.get('machine', {})
    load = meta.get('load_average') or ['?', '?']
    source = (f'*Generated by `make bench` ({meta.get("started_utc", "?")}, '
              f'{m.get("cpu", "?")}, {m.get("cores", "?")} cores, load average {load[0]} at '
              f'the start and {load[1]} at the end, {meta.get("wall_s", math.nan):.0f} s '
              'wall).*')
    abl = ablation_section(ctx)
    return {'bench-table1': _table1_table(ctx) + [source],
            'bench-bounds': _bounds_table(ctx) + [source],
            'bench-ablations': (abl[2:] if abl else ['(no ablation rows in this run)', ''])
            + [source]}


def _table1_main(ctx: ReportContext) -> list[str]:
    results, paper, scen = ctx.results, ctx.paper, ctx.scenarios
    L = ['## Table 1: average over the scenarios', '']
    if scen != list(SCENARIOS):
        L.append(f'Ours averages the {len(scen)} scenario(s) run ({", ".join(scen)}); the '
                 'paper averages all five, so only Table 2 compares like with like here.')
        L.append('')
    L += _table1_table(ctx)
    beats = [(p, c.time_s < paper_table1(paper, p, 'time_s'))
             for p, c in table1_rows(results) if math.isfinite(paper_table1(paper, p, 'time_s'))]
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
    return L


def _table1_more(ctx: ReportContext) -> list[str]:
    results = ctx.results
    L = ['### Table 1, continued: what the paper did not report', '']
    L.append("Optimality = length / the scenario's exact any-angle optimum "
             '(`optimal_any_angle`, the lower bound of every table: no collision-free path '
             "scores below 1); the octile column divides by A*'s optimum on the 8-connected "
             'grid instead. Turning = total heading change (rad) after resampling at 1 '
             'cell, independent of how densely a path is sampled (the smoothness column is '
             'not). Warm-up = first construction + plan in a fresh process, excluded from '
             'the times.')
    L.append('')
    head = ['Planner', 'Success', 'Optimality (÷ exact)', 'Optimality (÷ octile)',
            'Turning (rad)', 'Max turn (rad)', 'Min clearance (cells)', 'Warm-up (s)', 'Runs',
            'Seed-dependent']
    body = []
    for p, c in table1_rows(results):
        body.append([_name(p), f'{100 * c.success_rate:.0f} %', _f_num(c.optimality),
                     _f_num(c.optimality_octile), _f_num(c.turning, 2),
                     _f_num(c.max_turn, 2), _f_num(c.min_clearance, 2),
                     _f_time(results.warmup.get(p, math.nan)), str(c.n),
                     _seed_dependent(results, p)])
    return L + _md_table(head, body)


def table2_section(ctx: ReportContext) -> list[str]:
    """Table 2: the paper's five APF / Transformer rows, per scenario."""
    results, paper, flagged = ctx.results, ctx.paper, ctx.flagged
    L = ['## Table 2: per scenario, the APF / Transformer rows', '']
    for sc in results.scenarios:
        ref = results.bounds.get(sc.name)
        L.append(f'### {sc.name}: {_pt(sc.start)} → {_pt(sc.goal)}')
        L.append('')
        if ref is not None:
            L.append(f'Euclidean bound {_f_len(ref.euclid)}, octile optimum '
                     f'{_f_len(ref.octile)}, exact any-angle optimum {_f_len(ref.exact)} '
                     f"(Theta*'s {_f_len(ref.any_angle)} is an upper bound).")
            L.append('')
        head = ['Planner', 'Length', 'Time (s)', 'Collision rate', 'Success']
        body = []
        for p in TABLE2_PLANNERS:
            c = ctx.summary.get((p, sc.name))
            pl = paper_table2(paper, p, sc.name, 'length')
            pt = paper_table2(paper, p, sc.name, 'time_s')
            pc = paper_table2(paper, p, sc.name, 'collision_rate')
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
    return L


def per_scenario_section(ctx: ReportContext) -> list[str]:
    """Every planner's length, time and collision rate per scenario, and the seed spread."""
    results, scen = ctx.results, ctx.scenarios
    L = ['## Every planner per scenario', '']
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
                c = ctx.summary.get((p, s))
                if c is None:
                    cells.append('—')
                elif fmt is None:
                    cells.append(_f_len(c.length) if c.success_rate > 0 else '0 % success')
                else:
                    cells.append(fmt(c.time_s if fmt is _f_time else c.collision_rate))
            body.append(cells)
        L += _md_table(['Planner'] + scen, body)
    return L + _spread(ctx)


def _spread(ctx: ReportContext) -> list[str]:
    results = ctx.results
    spread = [p for p in results.planners if _seed_dependent(results, p) == 'yes']
    if not spread:
        return []
    L = ['**Spread over seeds** (seed-dependent planners: shortest – longest successful '
         'length, and successes / runs)', '']
    body = []
    for p in spread:
        cells = [_name(p)]
        for s in ctx.scenarios:
            rows = results.rows_for(p, s)
            ok = [r.length for r in rows if r.success]
            rng = f'{min(ok):.1f} – {max(ok):.1f}' if ok else '—'
            cells.append(f'{rng} ({len(ok)}/{len(rows)})')
        body.append(cells)
    return L + _md_table(['Planner'] + ctx.scenarios, body)


def bounds_section(ctx: ReportContext) -> list[str]:
    """The scenarios' lower bounds, and published or measured lengths below them."""
    results, meta = ctx.results, ctx.meta
    L = ['## Lower bounds', '']
    L.append('Per scenario as run here: the straight line (no path that reaches the goal is '
             "shorter, up to the goal tolerance), A*'s octile optimum (the shortest safe "
             "8-connected path), the exact any-angle optimum (`optimal_any_angle`: the shortest "
             'path of segments that pass the shared line of sight; no collision-free path of '
             "any planner is shorter) and Theta*'s any-angle length, a feasible upper bound of "
             'that optimum.')
    L.append('')
    L += _bounds_table(ctx)
    notes = [f'{s}: {r.note}' for s, r in results.bounds.items() if r.note]
    for n in meta.get('scenario_notes', []) + notes:
        L.append(f'- {n}')
    if notes or meta.get('scenario_notes'):
        L.append('')
    return L + _below_bounds(ctx)


def _bounds_table(ctx: ReportContext) -> list[str]:
    """Per scenario: the straight line, the exact any-angle optimum, Theta* and octile."""
    head = ['Scenario', 'Start', 'Goal', 'Euclidean', 'Exact any-angle (lower bound)',
            'Theta* (upper bound)', 'Octile (A*)', 'Octile / Euclidean']
    body = []
    for sc in ctx.results.scenarios:
        ref = ctx.results.bounds.get(sc.name) or LengthBounds(
            sc.name, sc.euclid, math.nan, math.nan)
        body.append([sc.name, _pt(sc.start), _pt(sc.goal), _f_len(ref.euclid),
                     _f_len(ref.exact), _f_len(ref.any_angle), _f_len(ref.octile),
                     _f_num(ref.octile / ref.euclid if ref.euclid else math.nan)])
    return _md_table(head, body)


def _below_bounds(ctx: ReportContext) -> list[str]:
    L = ['Published lengths below the straight line of their scenario(s), although the '
         'paper reports every planner reaching its goal (⚠ above):', '']
    head = ['Table', 'Planner', 'Scenario', 'Published length', 'Euclidean bound', 'Short by']
    L += _md_table(head, [[f.table, _name(f.planner), f.scenario, _f_len(f.length),
                           _f_len(f.bound), _f_len(f.deficit)] for f in ctx.flags],
                   align='lllrrr')
    tol = float(ctx.meta.get('goal_tolerance', 2.0))
    ours_bad = [r for r in ctx.results.rows
                if r.success and r.length < r.euclid - tol - BOUND_TOLERANCE]
    L.append('Our runs below their bound: ' + (
        ', '.join(f'{r.planner}/{r.scenario}/{r.seed} ({r.length:.2f} < {r.euclid:.2f})'
                  for r in ours_bad) if ours_bad else 'none') + '.')
    L.append('')
    return L


def missing_section(ctx: ReportContext) -> list[str]:
    """Planners that could not be imported, and why."""
    if not ctx.results.missing:
        return []
    return (['## Missing planners', '']
            + [f'- `{p}`: {why}' for p, why in ctx.results.missing.items()] + [''])


def failed_section(ctx: ReportContext) -> list[str]:
    """Runs that did not reach the goal, grouped by planner and reason."""
    failed = [r for r in ctx.results.rows if not r.success]
    if not failed:
        return []
    L = ['## Runs that did not reach the goal', '']
    by: dict[tuple[str, str], list[BenchRow]] = {}
    for r in failed:
        by.setdefault((r.planner, r.reason or 'ended away from the goal'), []).append(r)
    for (p, why), rs in by.items():
        where = ', '.join(f'{r.scenario}/{r.seed}' for r in rs)
        L.append(f'- `{p}` ({len(rs)}): {why} — {where}')
    L.append('')
    return L


def cpp_section(ctx: ReportContext) -> list[str]:
    """Our grid searches against the C++ yardstick, when it was run."""
    if not ctx.results.cpp_reference:
        return []
    L = ['## Against the C++ yardstick', '']
    L.append('`../shared/bench/ref_grid_search.cpp` (plain A* and Dijkstra, binary heap, '
             '-O2) on the same grid and queries in the same run; ours = median plan time, '
             'reference = fastest of its repeats.')
    L.append('')
    return L + _cpp_table(ctx.results.cpp_reference)


def figures_section(ctx: ReportContext) -> list[str]:
    if not ctx.figures:
        return []
    L = ['## Figures', '']
    for f in ctx.figures:
        L.append(f'![{Path(f).stem}](figures/{Path(f).name})')
        L.append('')
    return L


def method_section(ctx: ReportContext) -> list[str]:
    """How the numbers were measured, and the machine and versions they were measured on."""
    meta = ctx.meta
    m = meta.get('machine', {})
    L = ['## How this was measured', '']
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
    load = meta.get('load_average') or ['?', '?']
    L.append(f'- Date: {meta.get("started_utc", "?")}; wall time of the run '
             f'{meta.get("wall_s", math.nan):.0f} s; 1-minute load average {load[0]} at the '
             f'start, {load[1]} at the end (other work on the machine inflates the times)')
    if meta.get('command'):
        L.append(f'- Command: `{meta["command"]}`')
    L.append('')
    return L


# The report's sections, in order; each returns its lines (none when it has nothing to say).
SECTIONS: tuple[Callable[[ReportContext], list[str]], ...] = (
    intro_section, table1_section, ablation_section, table2_section, per_scenario_section,
    bounds_section, bound_check_section, missing_section, failed_section, cpp_section,
    figures_section, method_section)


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
        return [f'The yardstick could not run: {e}' for e in errors] + ['']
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
