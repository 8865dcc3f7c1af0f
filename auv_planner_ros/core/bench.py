"""The benchmark harness: planners x scenarios x seeds on one terrain, every metric per run.

This reproduces the protocol behind Tables 1 and 2 of the seed paper (13 AUV planners, five
start/goal scenarios on a 992 x 992 seabed grid) with the measurement rules written down, so
the numbers can be checked and repeated:

- **Terrain.** Built once per worker process (``seabed[:SEED[:SIZE]]`` =
  :func:`core.seabed.generate_seabed`, ``etopo`` = the shipped real bathymetry tile, or any
  map file :func:`core.maps.load_terrain` reads). Its derived fields (unsafe mask, gradient,
  clearance) are computed before any timing: they are per-map preprocessing that a node also
  does once per received map, and computing them inside whichever planner runs first would
  make timings depend on run order.
- **Scenarios.** The five of :mod:`core.scenarios`; on a grid other than 992 x 992 they are
  scaled to its size and an endpoint in unsafe terrain is moved to the nearest safe cell (the
  report lists every such move).
- **Warm-up.** In each worker process the first use of a planner (construction,
  :func:`core.warmup.warm_up`, and one plan of the task's first query, seed 0) is timed on its
  own and reported as warm-up (numba compilation or cache load, model loading), never in the
  table's times.
- **Repeats and seeds.** Every (planner, scenario) is planned once per seed ``0 .. N-1``.
  Stochastic planners draw a different run per seed; deterministic ones return the same path,
  so for them the N runs are timing repeats. A cell's time is the median over its N runs.
- **Metrics.** Every field of :func:`core.metrics.evaluate_path` per run. ``optimality``
  divides by the scenario's exact any-angle optimum (``optimal_any_angle``: the shortest path
  whose segments pass the shared line of sight), the lower bound of every table: no
  collision-free path may score below 1, and :func:`bound_violations` lists any that does
  (the CLI then fails). ``optimality_octile`` divides by A*'s optimum on the 8-connected grid
  (DESIGN.md grid semantics, no risk weight, no clearance margin). Theta*'s length is kept
  as what it is, a feasible upper bound of the exact optimum.
- **Variants.** A row is a planner or a variant of one (``hybrid_apf_st[w2=0]``, see
  :mod:`core.variants`): ``--planners all,ablations`` adds the ablations of the learned
  planners, run on the same episodes as every other row.
- **Isolation.** One task per (planner, terrain, scenario, seed) on :mod:`core.sweep`:
  ``workers=0`` runs in this process; ``workers=N`` on an embedded Dask ``LocalCluster`` of N
  single-threaded worker processes; ``scheduler=ADDRESS`` on an existing Dask cluster. Workers
  rebuild terrains from their spec; rows stream into a resumable ``results.parquet``.

A planner whose implementation is missing (or fails to construct) is reported as missing with
the reason; a planner that raises during a plan gets a failed row saying so. Neither stops the
benchmark.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
import datetime
import hashlib
import json
import math
import os
from pathlib import Path
import tempfile
import time
from typing import Any, Mapping, Sequence
import uuid

import numpy as np
from scipy import ndimage

from .bounds import (bound_check, bound_violations, EXACT_TOLERANCE, length_bounds,
                     LengthBounds)
from .errors import PlannerNotAvailable
from .jsonsafe import json_safe
from .machine import load_average, machine_info
from .metrics import evaluate_path
from .params import build_config
from .planners import make_planner, planner_class, PLANNERS
from .scenarios import scaled_scenario, Scenario, SCENARIO_GRID, SCENARIOS
from .sweep import clear_worker_cache, read_results, run_sweep, worker_cached
from .terrain import Terrain
from .variants import params_json, resolve_variants, variant_order
from .warmup import warm_up

__all__ = ['BenchRow', 'LengthBounds', 'BenchResults', 'run_benchmark', 'build_terrain',
           'place_scenarios', 'length_bounds', 'resolve_planners', 'resolve_scenarios',
           'machine_info', 'path_key', 'BenchTask', 'bench_task', 'DEFAULT_TERRAIN',
           'GOAL_TOLERANCE', 'bound_violations', 'bound_check', 'bench_tasks',
           'EXACT_TOLERANCE', 'REFERENCE_TASK', 'collect_rows', 'failed_task_row',
           'claim_results']

DEFAULT_TERRAIN = 'seabed'
GOAL_TOLERANCE = 2.0


@dataclass(frozen=True)
class BenchRow:
    """One plan: a planner on a scenario with a seed, every metric, the wall time."""
    planner: str
    scenario: str
    seed: int
    success: bool            # metrics.success: ends within goal_tolerance of the goal
    planner_success: bool    # what the planner itself reported
    length: float
    smoothness: float
    collision_rate: float
    turning: float
    max_turn: float
    min_clearance: float
    euclid: float
    optimality: float          # length / the exact any-angle optimum (the lower bound)
    optimality_octile: float   # length / A*'s octile optimum (the shortest grid path)
    final_distance: float
    n_points: int
    time_s: float
    reason: str = ''
    info: str = '{}'         # JSON of the scalar entries of PlanResult.info
    terrain: str = ''        # the terrain spec (several with --seabeds)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> 'BenchRow':
        """A row from its dict or CSV form (strings converted to each field's type)."""
        out: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            if f.type == 'bool':
                v = v if isinstance(v, bool) else str(v).strip().lower() in ('true', '1')
            elif f.type == 'int':
                v = int(float(v))
            elif f.type == 'float':
                v = float(v) if v not in ('', None) else math.nan
            else:
                v = '' if v is None else str(v)
            out[f.name] = v
        return cls(**out)

    def info_dict(self) -> dict[str, Any]:
        return json.loads(self.info or '{}')


@dataclass
class BenchResults:
    """Everything a benchmark run produced; ``report`` writes and reads it."""
    rows: list[BenchRow]
    scenarios: list[Scenario]
    bounds: dict[str, LengthBounds]
    warmup: dict[str, float]
    missing: dict[str, str]
    meta: dict[str, Any]
    paths: dict[str, np.ndarray] = field(default_factory=dict)
    cpp_reference: list[dict[str, Any]] = field(default_factory=list)
    # the grid the run used (not written to disk: results files name its spec instead)
    terrain: Terrain | None = field(default=None, repr=False, compare=False)

    @property
    def planners(self) -> list[str]:
        """Planners and variants with at least one row: the paper's table order, then the
        ablations, then other variants in the order requested."""
        have = {r.planner for r in self.rows}
        given = list(self.meta.get('planners_requested') or [])
        return sorted(have, key=lambda p: variant_order(p, given))

    def rows_for(self, planner: str, scenario: str | None = None) -> list[BenchRow]:
        return [r for r in self.rows
                if r.planner == planner and (scenario is None or r.scenario == scenario)]


def path_key(planner: str, scenario: str, seed: int) -> str:
    """The key of a run's path in ``BenchResults.paths`` and ``paths.npz``."""
    return f'{planner}/{scenario}/{seed}'


# --------------------------------------------------------------------------- selection
def _resolve(spec: str | Sequence[str] | None, known: Sequence[str], kind: str) -> list[str]:
    """``all`` / None, or a comma list / sequence of names from ``known``, in its order."""
    if spec is None or spec == 'all':
        return list(known)
    names = [s.strip() for s in spec.split(',')] if isinstance(spec, str) else list(spec)
    names = [n for n in names if n]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f'unknown {kind}(s) {", ".join(unknown)}; '
                         f'known: all, {", ".join(known)}')
    return [k for k in known if k in names]


def resolve_planners(spec: str | Sequence[str] | None) -> list[str]:
    """``all`` / None, ``ablations``, or a comma list / sequence of registry names and
    variants (``hybrid_apf_st[w2=0]``): their labels, in table order."""
    return [v.label for v in resolve_variants(spec)]


def resolve_scenarios(spec: str | Sequence[str] | None) -> list[str]:
    """``all`` / None, or a comma list / sequence of scenario names, in the paper's order."""
    return _resolve(spec, list(SCENARIOS), 'scenario')


# --------------------------------------------------------------------------- terrain
def build_terrain(spec: str) -> Terrain:
    """The terrain a spec names: ``seabed[:SEED[:SIZE]]``, ``etopo``, or a map file path."""
    from .maps import load_terrain
    return load_terrain(spec)


def _prepare(terrain: Terrain) -> None:
    """Compute the terrain's cached derived fields now, outside any timed plan."""
    for attr in ('unsafe', 'unsafe_u8', 'gradient', 'clearance'):
        getattr(terrain, attr)


def place_scenarios(terrain: Terrain, names: Sequence[str]) -> tuple[list[Scenario], list[str]]:
    """The scenarios as run on this terrain, and a note for each endpoint that had to move."""
    out: list[Scenario] = []
    notes: list[str] = []
    nearest: tuple[np.ndarray, np.ndarray] | None = None
    for name in names:
        sc = SCENARIOS[name]
        if terrain.shape != (SCENARIO_GRID, SCENARIO_GRID):
            sc = scaled_scenario(sc, terrain.shape)
            notes.append(f'{name}: scaled from the {SCENARIO_GRID}-cell grid to '
                         f'{terrain.width} x {terrain.height}: {sc.start} -> {sc.goal}')
        ends = []
        for label, p in (('start', sc.start), ('goal', sc.goal)):
            if terrain.in_bounds(p) and not terrain.is_safe_point(p):
                if nearest is None:
                    _, idx = ndimage.distance_transform_edt(terrain.unsafe, return_indices=True)
                    nearest = (idx[0], idx[1])
                r, c = terrain.nearest_cell(p)
                q = (float(nearest[1][r, c]), float(nearest[0][r, c]))
                notes.append(f'{name}: {label} {p} is unsafe here; moved to the nearest safe '
                             f'cell {q}')
                p = q
            ends.append(p)
        out.append(Scenario(name, ends[0], ends[1]))
    return out, notes


# --------------------------------------------------------------------------- one task
@dataclass(frozen=True)
class BenchTask:
    """One plan of the sweep (or, ``planner == REFERENCE_TASK``, one scenario's references)."""
    planner: str          # the registry name
    terrain: str          # a spec for build_terrain, rebuilt on the worker
    scenario: str
    seed: int
    params: str = '{}'    # JSON of the planner's non-default options
    goal_tolerance: float = GOAL_TOLERANCE
    label: str = ''       # the row's name: a variant label, or '' for the planner itself

    @property
    def row_name(self) -> str:
        return self.label or self.planner

    @property
    def key(self) -> str:
        return (f'{self.row_name}|{self.terrain}|{self.scenario}|{self.seed}|{self.params}|'
                f'{self.goal_tolerance:g}')


REFERENCE_TASK = '_references'
_MEMORY: dict[str, Terrain] = {}   # in-process terrains of a workers=0 run, by spec


def _worker_terrain(spec: str) -> Terrain:
    def build() -> Terrain:
        t = _MEMORY[spec] if spec in _MEMORY else build_terrain(spec)
        _prepare(t)
        return t
    return worker_cached(('terrain', spec), build)[0]


def _placed(spec: str, scenario: str) -> Scenario:
    # one cache entry per terrain for all its scenarios: the worker cache is small, and an
    # entry per scenario would push the warmed-up planners out of it on every new terrain
    placed = worker_cached(('placed', spec), lambda: {})[0]
    if scenario not in placed:
        placed[scenario] = place_scenarios(_worker_terrain(spec), [scenario])[0][0]
    return placed[scenario]


def _scalar_info(info: dict[str, Any]) -> str:
    """The JSON-safe scalar entries of a PlanResult.info (arrays and objects are dropped)."""
    scalars = {k: v for k, v in info.items()
               if v is None or isinstance(v, (bool, int, float, str, np.generic))}
    return json.dumps(json_safe(scalars), sort_keys=True)


def _failed_row(planner: str, sc: Scenario, seed: int, reason: str, time_s: float) -> BenchRow:
    nan = math.nan
    return BenchRow(planner, sc.name, seed, False, False, nan, nan, nan, nan, nan, nan, sc.euclid,
                    nan, nan, nan, 0, time_s, reason)


def _row_dict(row: BenchRow, task: BenchTask, path: np.ndarray | None = None,
              warmup_s: float = math.nan, missing: str = '') -> dict[str, Any]:
    d = asdict(replace(row, terrain=task.terrain))
    p = np.zeros((0, 2)) if path is None else np.asarray(path, dtype=np.float64)
    d.update(warmup_s=warmup_s, missing=missing, path_x=p[:, 0].tolist(),
             path_y=p[:, 1].tolist())
    return d


def failed_task_row(task: BenchTask, message: str) -> dict[str, Any]:
    """The row of a task that could not run (its worker died, say): typed like the others."""
    sc = Scenario(task.scenario, (0.0, 0.0), (0.0, 0.0))
    return _row_dict(_failed_row(task.row_name, sc, task.seed, f'error: {message}', math.nan),
                     task)


def _warm_planner(task: BenchTask, terrain: Terrain, sc: Scenario) -> Any:
    """Construction plus one plan of this task's query: the planner's warm-up (per worker)."""
    planner = make_planner(task.planner, **json.loads(task.params))
    warm_up(planner)                                  # its kernels, once per process
    planner.plan(terrain, sc.start, sc.goal, seed=0)  # and this terrain's fields
    return planner


def bench_task(task: BenchTask) -> dict[str, Any]:
    """Run one task on this worker: a :class:`BenchRow` as a dict, plus its path."""
    terrain = _worker_terrain(task.terrain)
    sc = _placed(task.terrain, task.scenario)
    if task.planner == REFERENCE_TASK:
        ref = length_bounds(terrain, [sc])[sc.name]
        return {'planner': REFERENCE_TASK, 'scenario': sc.name, 'terrain': task.terrain,
                'seed': 0, 'euclid': ref.euclid, 'octile': ref.octile,
                'any_angle': ref.any_angle, 'exact': ref.exact, 'note': ref.note,
                'start_x': sc.start[0],
                'start_y': sc.start[1], 'goal_x': sc.goal[0], 'goal_y': sc.goal[1]}
    try:
        planner, warm = worker_cached(('planner', task.planner, task.params),
                                      lambda: _warm_planner(task, terrain, sc))
    except PlannerNotAvailable as e:
        return _row_dict(_failed_row(task.row_name, sc, task.seed, str(e), 0.0), task,
                         missing=str(e))
    except Exception as e:  # noqa: BLE001 - a broken planner must not stop the bench
        why = f'{task.row_name!r} failed to construct or warm up: {type(e).__name__}: {e}'
        return _row_dict(_failed_row(task.row_name, sc, task.seed, why, 0.0), task,
                         missing=why)
    warmup = math.nan if warm is None else warm
    t0 = time.perf_counter()
    try:
        res = planner.plan(terrain, sc.start, sc.goal, seed=int(task.seed))
    except Exception as e:  # noqa: BLE001
        return _row_dict(_failed_row(task.row_name, sc, task.seed,
                                     f'error: {type(e).__name__}: {e}',
                                     time.perf_counter() - t0), task, warmup_s=warmup)
    m = evaluate_path(terrain, res.path, sc.goal, task.goal_tolerance, start=sc.start)
    row = BenchRow(
        planner=task.row_name, scenario=sc.name, seed=int(task.seed), success=m.success,
        planner_success=bool(res.success), length=m.length, smoothness=m.smoothness,
        collision_rate=m.collision_rate, turning=m.turning, max_turn=m.max_turn,
        min_clearance=m.min_clearance, euclid=m.euclid, optimality=math.nan,
        optimality_octile=math.nan, final_distance=m.final_distance,
        n_points=m.n_points, time_s=float(res.time_s), reason=res.reason,
        info=_scalar_info(res.info))
    return _row_dict(row, task, res.path, warmup)


def _with_optimality(row: BenchRow, ref: LengthBounds | None) -> BenchRow:
    if ref is None or not math.isfinite(row.length) or row.n_points == 0:
        return row

    def ratio(den: float) -> float:
        return row.length / den if math.isfinite(den) and den > 0 else math.nan

    # Only the exact optimum is a lower bound; without it optimality stays NaN (Theta*'s
    # length is an upper bound, and a ratio to it can fall below 1).
    return replace(row, optimality=ratio(ref.exact), optimality_octile=ratio(ref.octile))


# --------------------------------------------------------------------------- the run
def _terrain_specs(terrain: Terrain | str | Sequence[str], local: Terrain, workers: int,
                   scheduler: str | None, tmp: Path) -> list[str]:
    """Specs the workers rebuild terrains from; an in-memory terrain gets one it can use."""
    if isinstance(terrain, str):
        return [terrain]
    if not isinstance(terrain, Terrain):
        return list(terrain)
    if workers == 0 and scheduler is None:
        spec = f'memory:{uuid.uuid4().hex}'
        _MEMORY.clear()
        _MEMORY[spec] = terrain
        return [spec]
    path = tmp / 'terrain.npz'  # the worker processes of this machine read it
    np.savez_compressed(path, elevation=local.elevation, tau=local.tau,
                        resolution=local.resolution, origin=np.asarray(local.origin))
    return [str(path)]


def _nan_of(v: Any) -> float:
    return math.nan if v is None else float(v)


CODE_STAMP = 'code.stamp'
PACKAGE_ROOT = Path(__file__).resolve().parents[1]


def results_stamp(root: Path = PACKAGE_ROOT) -> str:
    """sha256 over the contents of what a result depends on below ``root``: every ``.py``
    source and every shipped data file (a model's weights change results as much as code
    does), but not the model cards, which the evaluation itself writes. Contents, not
    modification times: a checkout that rewrites a file unchanged keeps the stamp."""
    h = hashlib.sha256()
    data = {p for p in (root / 'data').rglob('*')
            if p.is_file() and not p.name.endswith('.card.json')}
    files = sorted(set(root.rglob('*.py')) | data)
    for p in files:
        if '__pycache__' in p.parts:
            continue
        h.update(p.relative_to(root).as_posix().encode() + b'\0')
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def claim_results(folder: str | os.PathLike, *, root: Path = PACKAGE_ROOT) -> None:
    """Make ``folder`` a results folder of this package: resuming is only sound while the
    package's sources and data are the ones that wrote the stored rows (a changed planner,
    metric or model would mix old rows with new), so a folder written by others is refused
    (:func:`results_stamp`)."""
    path = Path(folder)
    stamp = results_stamp(root)
    mark = path / CODE_STAMP
    if path.is_dir() and any(path.glob('part-*.parquet')):
        old = mark.read_text().strip() if mark.is_file() else '(none)'
        if old != stamp:
            raise ValueError(f'{path} holds results of other package sources or data (stamp '
                             f'{old[:12]}, now {stamp[:12]}): delete it or choose another '
                             'results folder to measure afresh')
    path.mkdir(parents=True, exist_ok=True)
    mark.write_text(stamp + '\n')


def _stored_bounds(stored: list[dict[str, Any]]) -> dict[tuple[str, str], LengthBounds]:
    """The length bounds of the stored reference tasks, by (terrain, scenario)."""
    return {(d['terrain'], d['scenario']): LengthBounds(
        d['scenario'], d['euclid'], d['octile'], d['any_angle'], d['note'] or '',
        _nan_of(d.get('exact')))
        for d in stored if d['planner'] == REFERENCE_TASK and not d.get('error')}


def collect_rows(stored: list[dict[str, Any]], first: str, scen_names: Sequence[str],
                 missing: dict[str, str], labels: Sequence[str]
                 ) -> tuple[list[BenchRow], dict[str, np.ndarray], dict[str, float]]:
    """Rows (optimality per terrain and scenario), the first terrain's paths, warm-ups."""
    refs = _stored_bounds(stored)
    names = {f.name for f in fields(BenchRow)}
    rows, paths, warmup = [], {}, {}
    for d in stored:
        if d['planner'] == REFERENCE_TASK:
            continue
        if d.get('missing'):
            missing.setdefault(d['planner'], d['missing'])
            continue
        row = BenchRow.from_dict({k: v for k, v in d.items() if k in names})
        if d.get('error') and not row.reason:
            row = replace(row, reason=f'error: {d["error"]}')
        rows.append(_with_optimality(row, refs.get((d['terrain'], d['scenario']))))
        w = d.get('warmup_s')
        if w is not None and math.isfinite(w):
            warmup[row.planner] = max(warmup.get(row.planner, 0.0), float(w))
        if d['terrain'] == first and d.get('path_x'):
            paths[path_key(row.planner, row.scenario, row.seed)] = np.column_stack(
                [d['path_x'], d['path_y']]).astype(np.float64)
    rows = [r for r in rows if r.planner not in missing]
    sorder = {s: i for i, s in enumerate(scen_names)}
    rows.sort(key=lambda r: (r.terrain != first, r.terrain, variant_order(r.planner, labels),
                             sorder[r.scenario], r.seed))
    paths = {k: v for k, v in paths.items() if k.rsplit('/', 2)[0] not in missing}
    return rows, paths, warmup


def _runnable(labels: Sequence[str], params: Mapping[str, Any],
              missing: dict[str, str]) -> list[tuple[str, str, str]]:
    """(label, planner, options JSON) of the rows whose planner imports (the others go into
    ``missing``), options checked: a missing planner or a bad option is known before any
    task is sent. A variant's options go over the planner's ``params``."""
    runnable = []
    for v in resolve_variants(list(labels)):
        try:
            cls = planner_class(v.planner)
        except PlannerNotAvailable as e:
            missing[v.label] = str(e)
            continue
        opts = json.loads(params_json(v, params.get(v.planner)))
        if opts:
            build_config(cls.Config, opts, owner=v.label)
        runnable.append((v.label, v.planner, json.dumps(opts, sort_keys=True)))
    return runnable


def bench_tasks(specs: Sequence[str], rows: Sequence[tuple[str, str, str]],
                scen_names: Sequence[str], seeds: int, goal_tolerance: float = GOAL_TOLERANCE,
                *, bounds: bool = True) -> list[BenchTask]:
    """The tasks of (label, planner, options JSON) rows x terrains x scenarios x seeds, with
    one length-bound task per (terrain, scenario) when ``bounds``. Terrain-major order: a
    worker builds each terrain once while its tasks come in."""
    return [task for t in specs for task in (
        [BenchTask(REFERENCE_TASK, t, sc, 0) for sc in scen_names if bounds]
        + [BenchTask(p, t, sc, s, opts, goal_tolerance, '' if label == p else label)
           for label, p, opts in rows for sc in scen_names for s in range(seeds)])]


def run_benchmark(terrain: Terrain | str | Sequence[str] = DEFAULT_TERRAIN, *,
                  planners: str | Sequence[str] | None = None,
                  scenarios: str | Sequence[str] | None = None, seeds: int = 3,
                  workers: int = 0, scheduler: str | None = None,
                  results_path: str | os.PathLike | None = None,
                  goal_tolerance: float = GOAL_TOLERANCE,
                  progress: bool = True, cpp_reference: bool = False,
                  cpp_repeats: int = 3, command: str = '',
                  planner_params: Mapping[str, Mapping[str, Any]] | None = None) -> BenchResults:
    """Run planners x terrains x scenarios x seeds; see the module docstring for the protocol.

    ``terrain``: a :class:`Terrain`, a spec for :func:`build_terrain`, or a list of specs
    (each worker builds them itself). ``workers``/``scheduler``: where the tasks run
    (:func:`core.sweep.run_sweep`); ``results_path``: the Parquet folder rows stream into
    (a run on an existing one resumes it; default a temporary folder). ``cpp_reference``:
    also run the C++ A*/Dijkstra yardstick (``core.cpp_yardstick``) on the first terrain.
    ``planner_params``: non-default options per planner name, validated up front.
    """
    if seeds < 1:
        raise ValueError(f'seeds must be >= 1, got {seeds}')
    if workers < 0:
        raise ValueError(f'workers must be >= 0, got {workers}')
    names = resolve_planners(planners)
    scen_names = resolve_scenarios(scenarios)
    params = {k: dict(v) for k, v in (planner_params or {}).items()}
    stray = sorted(set(params) - set(PLANNERS))
    if stray:
        raise ValueError(f'parameters for unknown planner(s) {", ".join(stray)}')
    started = datetime.datetime.now(datetime.timezone.utc)
    load_start = load_average()
    wall0 = time.perf_counter()
    t0 = time.perf_counter()
    first = terrain if isinstance(terrain, (str, Terrain)) else list(terrain)[0]
    local = build_terrain(first) if isinstance(first, str) else first
    _prepare(local)
    terrain_s = time.perf_counter() - t0
    placed, notes = place_scenarios(local, scen_names)

    missing: dict[str, str] = {}
    runnable = _runnable(names, params, missing)
    if workers == 0 and scheduler is None:
        clear_worker_cache()  # warm-ups and terrains are measured afresh in each serial run
    with tempfile.TemporaryDirectory(prefix='auv_bench_') as tmp:
        specs = _terrain_specs(terrain, local, workers, scheduler, Path(tmp))
        tasks = bench_tasks(specs, runnable, scen_names, seeds, goal_tolerance)
        store = Path(results_path) if results_path is not None else Path(tmp) / 'results.parquet'
        claim_results(store)
        summary = run_sweep(tasks, bench_task, lambda t: t.key, store, scheduler=scheduler,
                            workers=workers, on_error=failed_task_row, progress=progress,
                            desc='bench')
        wanted = {t.key for t in tasks}
        stored = [d for d in read_results(store) if d['key'] in wanted]
    rows, paths, warmup = collect_rows(stored, specs[0], scen_names, missing, names)
    all_refs = _stored_bounds(stored)
    refs = {s: b for (t, s), b in all_refs.items() if t == specs[0]}
    cpp: list[dict[str, Any]] = []
    if cpp_reference:
        cpp = _cpp_reference(local, placed, [r for r in rows if r.terrain == specs[0]],
                             cpp_repeats)
    meta = {
        'terrain': first if isinstance(first, str) else (local.name or 'in-memory terrain'),
        'terrains': specs if len(specs) > 1 else None,
        'terrain_name': local.name, 'shape': list(local.shape), 'tau': local.tau,
        'unsafe_fraction': float(local.unsafe.mean()), 'terrain_build_s': terrain_s,
        'planners_requested': names, 'planner_params': params, 'scenarios': scen_names,
        'scenario_notes': notes, 'seeds': seeds, 'workers': summary.workers,
        'scheduler': scheduler or '', 'dashboard': summary.dashboard,
        'tasks': {'total': summary.total, 'resumed': summary.skipped,
                  'computed': summary.computed, 'failed': summary.failed},
        'goal_tolerance': goal_tolerance,
        'started_utc': started.strftime('%Y-%m-%d %H:%M UTC'),
        'wall_s': time.perf_counter() - wall0, 'command': command, 'machine': machine_info(),
        'bound_check': bound_check(rows, all_refs),
        'load_average': [load_start, load_average()],
    }
    return BenchResults(rows=rows, scenarios=placed, bounds=refs, warmup=warmup,
                        missing={n: missing[n] for n in names if n in missing}, meta=meta,
                        paths=paths, cpp_reference=cpp, terrain=local)


def _cpp_reference(terrain: Terrain, placed: Sequence[Scenario], rows: Sequence[BenchRow],
                   repeats: int) -> list[dict[str, Any]]:
    """Our median time / the C++ yardstick's time, per query, for the grid planners."""
    from .cpp_yardstick import run_yardstick
    queries = [(sc.start, sc.goal) for sc in placed]
    try:
        refs = run_yardstick(terrain, queries, repeats)
    except Exception as e:  # noqa: BLE001 - no compiler or no source: say so, keep results
        return [{'scenario': '*', 'error': f'{type(e).__name__}: {e}'}]
    out = []
    for sc, ref in zip(placed, refs):
        d = {'scenario': sc.name}
        d.update({k: v for k, v in asdict(ref).items() if not isinstance(v, (list, tuple))})
        for ours, theirs in (('astar', 'astar'), ('dijkstra', 'dijkstra'),
                             ('theta_star', 'astar')):
            t = [r.time_s for r in rows if r.planner == ours and r.scenario == sc.name]
            # 'ours_' keys: the reference's own fields are astar_length, astar_ms, ...
            d[f'ours_{ours}_s'] = float(np.median(t)) if t else math.nan
            lens = [r.length for r in rows
                    if r.planner == ours and r.scenario == sc.name and r.success]
            d[f'ours_{ours}_length'] = float(np.median(lens)) if lens else None
            d[f'ours_{ours}_ref'] = theirs
        out.append(d)
    return out
