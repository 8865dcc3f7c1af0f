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
- **Metrics.** Every field of :func:`core.metrics.evaluate_path` per run. ``optimality`` divides
  by the scenario's *octile* reference: A*'s optimum on the 8-connected grid (DESIGN.md
  grid semantics, no risk weight, no clearance margin), the shortest safe path among grid
  paths. ``optimality_any_angle`` divides by the exact any-angle optimum
  (``optimal_any_angle``: the shortest path whose segments pass the shared line of sight), so
  no collision-free path scores below 1; Theta*'s length is kept as what it is, a feasible
  upper bound of that optimum.
- **Isolation.** ``workers=0`` runs in this process; ``workers=N`` uses N spawned processes
  (spawn, not fork: torch and numba thread pools do not survive a fork), each limited to
  ``cpu_count // N`` threads so concurrent runs do not steal each other's cores.

A planner whose implementation is missing (or fails to construct) is reported as missing with
the reason; a planner that raises during a plan gets a failed row saying so. Neither stops the
benchmark.
"""
from __future__ import annotations

from concurrent.futures import as_completed, ProcessPoolExecutor
import contextlib
from dataclasses import asdict, dataclass, field, fields, replace
import datetime
import importlib.metadata
import json
import math
import multiprocessing
import os
from pathlib import Path
import platform
import time
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from scipy import ndimage

from .errors import PlannerNotAvailable
from .geometry import path_length
from .jsonsafe import json_safe
from .metrics import evaluate_path
from .params import build_config
from .planners import make_planner, planner_class, PLANNERS
from .scenarios import scaled_scenario, Scenario, SCENARIO_GRID, SCENARIOS
from .terrain import Terrain
from .warmup import warm_up

__all__ = ['BenchRow', 'LengthBounds', 'BenchResults', 'run_benchmark', 'build_terrain',
           'place_scenarios', 'length_bounds', 'resolve_planners', 'resolve_scenarios',
           'machine_info', 'path_key', 'DEFAULT_TERRAIN', 'GOAL_TOLERANCE']

DEFAULT_TERRAIN = 'seabed'
GOAL_TOLERANCE = 2.0
# Options of the grid planners that would change their cost model; the bounds turn them
# off so that "octile optimum" means exactly the DESIGN.md graph.
_BOUNDS_OFF = {'risk_weight': 0.0, 'clearance': 0}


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
    optimality: float            # length / octile (A*) reference
    optimality_any_angle: float  # length / exact any-angle optimum (optimal_any_angle)
    final_distance: float
    n_points: int
    time_s: float
    reason: str = ''
    info: str = '{}'         # JSON of the scalar entries of PlanResult.info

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


@dataclass(frozen=True)
class LengthBounds:
    """The bounds a scenario's path lengths are judged against (cells)."""
    scenario: str
    euclid: float      # straight line: no successful path is shorter (minus the tolerance)
    octile: float      # A*'s optimum on the 8-connected grid: the shortest safe grid path
    any_angle: float   # Theta*'s any-angle length: a feasible upper bound of the optimum
    note: str = ''
    exact: float = math.nan  # optimal_any_angle: the exact shortest safe any-angle length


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
        """Planners with at least one row, in the paper's table order."""
        have = {r.planner for r in self.rows}
        return [p for p in PLANNERS if p in have]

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
    """``all`` / None, or a comma list / sequence of registry names, in table order."""
    return _resolve(spec, PLANNERS, 'planner')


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
_WORKER: dict[str, Any] = {'terrain': None, 'planners': {}}


def _init_worker(terrain: Terrain | str) -> None:
    t = build_terrain(terrain) if isinstance(terrain, str) else terrain
    _prepare(t)
    _WORKER['terrain'] = t
    _WORKER['planners'] = {}


def _scalar_info(info: dict[str, Any]) -> str:
    """The JSON-safe scalar entries of a PlanResult.info (arrays and objects are dropped)."""
    scalars = {k: v for k, v in info.items()
               if v is None or isinstance(v, (bool, int, float, str, np.generic))}
    return json.dumps(json_safe(scalars), sort_keys=True)


@dataclass
class _TaskOutcome:
    planner: str
    scenario: str
    rows: list[BenchRow]
    paths: dict[str, np.ndarray]
    warmup_s: float | None = None
    missing: str = ''


def _failed_row(planner: str, sc: Scenario, seed: int, reason: str, time_s: float) -> BenchRow:
    nan = math.nan
    return BenchRow(planner, sc.name, seed, False, False, nan, nan, nan, nan, nan, nan, sc.euclid,
                    nan, nan, nan, 0, time_s, reason)


def _run_task(planner_name: str, sc: Scenario, seeds: Sequence[int], goal_tolerance: float,
              params: dict[str, Any] | None = None) -> _TaskOutcome:
    """Plan one scenario with one planner for every seed (in the current worker)."""
    terrain: Terrain = _WORKER['terrain']
    out = _TaskOutcome(planner_name, sc.name, [], {})
    cache: dict[str, Any] = _WORKER['planners']
    if planner_name not in cache:
        t0 = time.perf_counter()
        try:
            planner = make_planner(planner_name, **(params or {}))
            warm_up(planner)                                  # its kernels, once per process
            planner.plan(terrain, sc.start, sc.goal, seed=0)  # and this terrain's fields
        except PlannerNotAvailable as e:
            out.missing = str(e)
            return out
        except Exception as e:  # noqa: BLE001 - a broken planner must not stop the bench
            out.missing = f'{planner_name!r} failed to construct or warm up: ' \
                          f'{type(e).__name__}: {e}'
            return out
        cache[planner_name] = planner
        out.warmup_s = time.perf_counter() - t0
    planner = cache[planner_name]
    for seed in seeds:
        t0 = time.perf_counter()
        try:
            res = planner.plan(terrain, sc.start, sc.goal, seed=int(seed))
        except Exception as e:  # noqa: BLE001
            out.rows.append(_failed_row(planner_name, sc, int(seed),
                                        f'error: {type(e).__name__}: {e}',
                                        time.perf_counter() - t0))
            continue
        m = evaluate_path(terrain, res.path, sc.goal, goal_tolerance, start=sc.start)
        out.rows.append(BenchRow(
            planner=planner_name, scenario=sc.name, seed=int(seed), success=m.success,
            planner_success=bool(res.success), length=m.length, smoothness=m.smoothness,
            collision_rate=m.collision_rate, turning=m.turning, max_turn=m.max_turn,
            min_clearance=m.min_clearance, euclid=m.euclid, optimality=math.nan,
            optimality_any_angle=math.nan, final_distance=m.final_distance,
            n_points=m.n_points, time_s=float(res.time_s), reason=res.reason,
            info=_scalar_info(res.info)))
        out.paths[path_key(planner_name, sc.name, int(seed))] = res.path
    return out


# --------------------------------------------------------------------------- length bounds
def length_bounds(terrain: Terrain,
                  scenarios: Sequence[Scenario]) -> dict[str, LengthBounds]:
    """Per scenario: the straight line, A*'s octile optimum, Theta*'s any-angle length (an
    upper bound) and the exact any-angle optimum (``optimal_any_angle``: the lower bound)."""
    names = ('astar', 'theta_star', 'optimal_any_angle')
    planners: dict[str, Any] = {}
    notes: dict[str, str] = {}
    for name in names:
        try:
            cls = planner_class(name)
            specs = {s.name for s in cls.param_specs()}
            planners[name] = cls(**{k: v for k, v in _BOUNDS_OFF.items() if k in specs})
        except Exception as e:  # noqa: BLE001 - a missing planner leaves NaN, says why
            notes[name] = f'{name} unavailable: {e}'
    out: dict[str, LengthBounds] = {}
    for sc in scenarios:
        lengths = {}
        why = list(notes.values())
        for name in names:
            lengths[name] = math.nan
            if name in planners:
                res = planners[name].plan(terrain, sc.start, sc.goal, seed=0)
                if res.success:
                    lengths[name] = path_length(res.path)
                else:
                    why.append(f'{name}: {res.reason}')
        out[sc.name] = LengthBounds(sc.name, sc.euclid, lengths['astar'],
                                    lengths['theta_star'], '; '.join(why),
                                    lengths['optimal_any_angle'])
    return out


def _with_optimality(row: BenchRow, ref: LengthBounds | None) -> BenchRow:
    if ref is None or not math.isfinite(row.length) or row.n_points == 0:
        return row

    def ratio(den: float) -> float:
        return row.length / den if math.isfinite(den) and den > 0 else math.nan

    # "any-angle" optimality divides by the exact optimum (Theta*'s length only when that is
    # unavailable: Theta* is an upper bound, so a ratio to it can fall below 1).
    exact = ref.exact if math.isfinite(ref.exact) else ref.any_angle
    return replace(row, optimality=ratio(ref.octile), optimality_any_angle=ratio(exact))


# --------------------------------------------------------------------------- machine
def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ''


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return 'not installed'


def machine_info() -> dict[str, Any]:
    """CPU model, cores, RAM, OS and the versions that shape the timings."""
    cpu = platform.processor() or platform.machine()
    for line in _read('/proc/cpuinfo').splitlines():
        if line.startswith('model name'):
            cpu = line.split(':', 1)[1].strip()
            break
    ram_gb = math.nan
    for line in _read('/proc/meminfo').splitlines():
        if line.startswith('MemTotal:'):
            ram_gb = int(line.split()[1]) / 1024 ** 2
            break
    return {
        'cpu': cpu,
        'cores': os.cpu_count() or 1,
        'ram_gb': round(ram_gb, 1),
        'os': f'{platform.system()} {platform.release()}',
        'python': platform.python_version(),
        'versions': {d: _version(d) for d in (
            'auv_planner_ros', 'numpy', 'scipy', 'numba', 'torch', 'matplotlib')},
    }


@contextlib.contextmanager
def _thread_limit(threads: int) -> Iterator[None]:
    """Thread-pool sizes inherited by spawned workers (unless the user set them)."""
    keys = ('OMP_NUM_THREADS', 'MKL_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'NUMBA_NUM_THREADS')
    saved = {k: os.environ.get(k) for k in keys}
    for k in keys:
        os.environ.setdefault(k, str(threads))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# --------------------------------------------------------------------------- the run
def run_benchmark(terrain: Terrain | str = DEFAULT_TERRAIN, *,
                  planners: str | Sequence[str] | None = None,
                  scenarios: str | Sequence[str] | None = None, seeds: int = 3,
                  workers: int = 0, goal_tolerance: float = GOAL_TOLERANCE,
                  progress: bool = True, cpp_reference: bool = False,
                  cpp_repeats: int = 3, command: str = '',
                  planner_params: Mapping[str, Mapping[str, Any]] | None = None) -> BenchResults:
    """Run planners x scenarios x seeds; see the module docstring for the protocol.

    ``terrain``: a :class:`Terrain`, or a spec for :func:`build_terrain` (each worker then
    builds it itself). ``cpp_reference``: also compile and run the C++ A*/Dijkstra yardstick
    (``core.cpp_yardstick``) on the same grid and queries. ``planner_params``: non-default
    options per planner name (``{'rrt_star': {'max_iterations': 5000}}``), validated up front.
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
    wall0 = time.perf_counter()

    t0 = time.perf_counter()
    local = build_terrain(terrain) if isinstance(terrain, str) else terrain
    _prepare(local)
    terrain_s = time.perf_counter() - t0
    placed, notes = place_scenarios(local, scen_names)

    # a planner whose module does not import is missing before any process starts
    missing: dict[str, str] = {}
    runnable = []
    for n in names:
        try:
            cls = planner_class(n)
        except PlannerNotAvailable as e:
            missing[n] = str(e)
            continue
        if params.get(n):
            build_config(cls.Config, params[n], owner=n)  # a bad option fails before the run
        runnable.append(n)

    seed_list = list(range(seeds))
    tasks = [(p, sc) for p in runnable for sc in placed]
    outcomes: list[_TaskOutcome] = []
    bar = _progress(len(tasks) * seeds, progress)
    try:
        if workers == 0:
            _init_worker(local)
            for p, sc in tasks:
                outcomes.append(_run_task(p, sc, seed_list, goal_tolerance, params.get(p)))
                bar.update(seeds)
        else:
            ctx = multiprocessing.get_context('spawn')
            threads = max(1, (os.cpu_count() or 1) // workers)
            # a spec travels as a string and is rebuilt in each worker; a Terrain is pickled
            init_arg: Terrain | str = terrain if isinstance(terrain, str) else local
            with _thread_limit(threads), ProcessPoolExecutor(
                    max_workers=workers, mp_context=ctx, initializer=_init_worker,
                    initargs=(init_arg,)) as pool:
                futs = {pool.submit(_run_task, p, sc, seed_list, goal_tolerance,
                                    params.get(p)): (p, sc) for p, sc in tasks}
                for fut in as_completed(futs):
                    try:
                        outcomes.append(fut.result())
                    except Exception as e:  # noqa: BLE001 - a worker died (crash, OOM)
                        p, sc = futs[fut]
                        why = f'error: worker process failed: {type(e).__name__}: {e}'
                        outcomes.append(_TaskOutcome(p, sc.name, [
                            _failed_row(p, sc, s, why, math.nan) for s in seed_list], {}))
                    bar.update(seeds)
    finally:
        bar.close()

    rows: list[BenchRow] = []
    paths: dict[str, np.ndarray] = {}
    warmup: dict[str, float] = {}
    for o in outcomes:
        if o.missing:
            missing.setdefault(o.planner, o.missing)
            continue
        if o.warmup_s is not None:
            warmup[o.planner] = max(warmup.get(o.planner, 0.0), o.warmup_s)
        rows.extend(o.rows)
        paths.update(o.paths)
    # a planner that went missing in one worker is missing everywhere (same code, same data)
    rows = [r for r in rows if r.planner not in missing]
    paths = {k: v for k, v in paths.items() if k.split('/')[0] not in missing}

    refs = length_bounds(local, placed)
    order = {p: i for i, p in enumerate(PLANNERS)}
    sorder = {s: i for i, s in enumerate(scen_names)}
    rows = sorted((_with_optimality(r, refs.get(r.scenario)) for r in rows),
                  key=lambda r: (order[r.planner], sorder[r.scenario], r.seed))

    cpp: list[dict[str, Any]] = []
    if cpp_reference:
        cpp = _cpp_reference(local, placed, rows, cpp_repeats)

    meta = {
        'terrain': terrain if isinstance(terrain, str) else (local.name or 'in-memory terrain'),
        'terrain_name': local.name,
        'shape': list(local.shape),
        'tau': local.tau,
        'unsafe_fraction': float(local.unsafe.mean()),
        'terrain_build_s': terrain_s,
        'planners_requested': names,
        'planner_params': params,
        'scenarios': scen_names,
        'scenario_notes': notes,
        'seeds': seeds,
        'workers': workers,
        'goal_tolerance': goal_tolerance,
        'started_utc': started.strftime('%Y-%m-%d %H:%M UTC'),
        'wall_s': time.perf_counter() - wall0,
        'command': command,
        'machine': machine_info(),
    }
    return BenchResults(rows=rows, scenarios=placed, bounds=refs, warmup=warmup,
                        missing={n: missing[n] for n in names if n in missing}, meta=meta,
                        paths=paths, cpp_reference=cpp, terrain=local)


def _progress(total: int, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a listed dependency
        enabled = False
    if not enabled:
        class _Null:
            def update(self, n: int) -> None: ...

            def close(self) -> None: ...
        return _Null()
    return tqdm(total=total, desc='bench', unit='run', dynamic_ncols=True)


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
