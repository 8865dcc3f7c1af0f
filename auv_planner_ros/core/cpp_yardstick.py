"""The C++ yardstick: a plain compiled A*/Dijkstra run on the same grid and queries as ours.

``ref_grid_search.cpp`` (shipped beside the project in ``shared/bench/``) is a deliberately
simple C++17 implementation of the same graph (8-connected, sqrt(2) diagonals, no corner
cutting) with ``std::priority_queue``. The benchmark's ``--reference`` option calls
:func:`run_yardstick` to say how our compiled-Python searches compare with native code on this
machine (the module's name says what it is: "reference" in this package also means the octile
and any-angle reference lengths of the benchmark). The binary is built once with
``g++ -O2 -std=c++17`` into a cache directory (keyed by a hash of the source, so an edited
source is rebuilt), the grid is written as one byte a cell, and the binary prints one line a
query::

    astar LEN EXPANDED MS  dijkstra LEN EXPANDED MS

(``LEN = -1`` when unreachable, ``MS`` the fastest of ``repeats`` runs).

The command line times our planners against it on the five scenarios of seabeds 0, 7 and 123
and the longest ``.scen`` queries of each MovingAI map in ``shared/data/movingai``, in one run::

    python -m auv_planner_ros.core.cpp_yardstick --planners astar,dijkstra,theta_star
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import datetime
import hashlib
import math
import os
from pathlib import Path
import platform
import shutil
import subprocess
import sys
import tempfile
from typing import Sequence

import numpy as np

from .terrain import Terrain

__all__ = ['YardstickResult', 'YardstickUnavailable', 'run_yardstick', 'build_yardstick',
           'default_source', 'cache_dir', 'Comparison', 'compare_with_yardstick',
           'seabed_queries', 'movingai_queries', 'summarise', 'main']

_SOURCE_NAME = 'ref_grid_search.cpp'
_ENV_SOURCE = 'AUV_PLANNER_REF_SOURCE'


class YardstickUnavailable(RuntimeError):
    """The reference source or a C++ compiler is missing, or the build or run failed."""


@dataclass(frozen=True)
class YardstickResult:
    """The reference's answer to one query; lengths are ``None`` when it found no path."""

    start: tuple[int, int]
    goal: tuple[int, int]
    astar_length: float | None
    astar_expanded: int
    astar_ms: float
    dijkstra_length: float | None
    dijkstra_expanded: int
    dijkstra_ms: float


def default_source() -> Path:
    """``$AUV_PLANNER_REF_SOURCE``, else ``shared/bench/ref_grid_search.cpp`` by the project."""
    env = os.environ.get(_ENV_SOURCE)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / 'shared' / 'bench' / _SOURCE_NAME


def cache_dir() -> Path:
    """Where the compiled reference lives: ``$XDG_CACHE_HOME/auv_planner_ros`` (or ~/.cache)."""
    base = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(base) / 'auv_planner_ros'


def build_yardstick(source: str | os.PathLike | None = None) -> Path:
    """Compile the reference (once per source content) and return the binary's path."""
    src = Path(source) if source is not None else default_source()
    if not src.is_file():
        raise YardstickUnavailable(
            f'reference source {src} not found (set {_ENV_SOURCE} or pass source=)')
    cxx = os.environ.get('CXX') or shutil.which('g++')
    if not cxx:
        raise YardstickUnavailable('no C++ compiler: g++ is not on PATH (or set CXX)')
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:16]
    out_dir = cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    binary = out_dir / f'ref_grid_search-{digest}'
    if binary.is_file() and os.access(binary, os.X_OK):
        return binary
    # Build to a temporary name and rename, so concurrent callers never run a half-written file.
    tmp = out_dir / f'.{binary.name}.{os.getpid()}.tmp'
    proc = subprocess.run([cxx, '-O2', '-std=c++17', '-o', str(tmp), str(src)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise YardstickUnavailable(f'compiling {src} failed:\n{proc.stderr.strip()}')
    os.replace(tmp, binary)
    return binary


def _cell(p: Sequence[float]) -> tuple[int, int]:
    r, c = Terrain.nearest_cell(p)
    return c, r  # (x, y)


def _length(text: str) -> float | None:
    v = float(text)
    return None if v < 0 else v


def run_yardstick(terrain: Terrain, queries: Sequence[tuple[Sequence[float], Sequence[float]]],
                  repeats: int = 3, source: str | os.PathLike | None = None,
                  blocked: np.ndarray | None = None) -> list[YardstickResult]:
    """Run the C++ A* and Dijkstra on ``terrain`` for each ``(start, goal)`` query.

    Points are snapped to their nearest cells (x = column, y = row). ``blocked`` overrides the
    grid (default: ``terrain.unsafe``). Times are the fastest of ``repeats`` runs, in ms.
    """
    if repeats < 1:
        raise ValueError(f'repeats must be >= 1, got {repeats}')
    binary = build_yardstick(source)
    mask = terrain.unsafe if blocked is None else np.asarray(blocked)
    if mask.shape != terrain.shape:
        raise ValueError(f'blocked mask shape {mask.shape} differs from the grid {terrain.shape}')
    h, w = terrain.shape
    cells = []
    lines = []
    for start, goal in queries:
        s, g = _cell(start), _cell(goal)
        for label, (x, y) in (('start', s), ('goal', g)):
            if not (0 <= x < w and 0 <= y < h):
                raise ValueError(f'{label} cell ({x}, {y}) lies outside the {w} x {h} grid')
        cells.append((s, g))
        lines.append(f'{s[0]} {s[1]} {g[0]} {g[1]}')
    if not cells:
        return []
    with tempfile.TemporaryDirectory(prefix='auv_ref_') as tmpdir:
        grid_file = Path(tmpdir) / 'grid.u8'
        np.ascontiguousarray(mask, dtype=np.uint8).tofile(grid_file)
        proc = subprocess.run([str(binary), str(grid_file), str(h), str(w), str(int(repeats))],
                              input='\n'.join(lines) + '\n', capture_output=True, text=True)
    if proc.returncode != 0:
        raise YardstickUnavailable(f'reference run failed ({proc.returncode}): '
                                   f'{proc.stderr.strip()}')
    out = [ln.split() for ln in proc.stdout.splitlines() if ln.strip()]
    if len(out) != len(cells):
        raise YardstickUnavailable(f'reference printed {len(out)} lines for {len(cells)} queries')
    results = []
    for (s, g), f in zip(cells, out):
        if len(f) != 8 or f[0] != 'astar' or f[4] != 'dijkstra':
            raise YardstickUnavailable(f'unexpected reference output line: {" ".join(f)!r}')
        results.append(YardstickResult(s, g, _length(f[1]), int(f[2]), float(f[3]), _length(f[5]),
                                       int(f[6]), float(f[7])))
    return results


@dataclass(frozen=True)
class Comparison:
    """One planner on one query against the yardstick, times in ms (medians of repeats)."""

    terrain: str
    query: str
    planner: str
    ours_ms: float
    ref_ms: float
    ours_length: float
    ref_length: float | None
    success: bool

    @property
    def ratio(self) -> float:
        return self.ours_ms / self.ref_ms if self.ref_ms > 0 else float('inf')


def compare_with_yardstick(terrain: Terrain, queries: dict[str, tuple], planners: Sequence[str],
                           *, repeats: int = 5, seed: int = 0,
                           source: str | os.PathLike | None = None) -> list[Comparison]:
    """Time our planners and the C++ searches on the same grid and queries, interleaved.

    Each planner is warmed up once per query (compilation, caches), then every repeat runs the
    yardstick once per query and each planner once; medians over repeats are reported.
    ``dijkstra`` is compared with the C++ Dijkstra, every other planner with the C++ A* (the
    yardstick of the speed targets).
    """
    from .geometry import path_length
    from .planners import make_planner

    names = list(queries)
    pairs = [queries[n] for n in names]
    made = {p: make_planner(p) for p in planners}
    for planner in made.values():
        for start, goal in pairs:
            planner.plan(terrain, start, goal, seed=seed)
    ref_a: dict[str, list[float]] = {n: [] for n in names}
    ref_d: dict[str, list[float]] = {n: [] for n in names}
    ours: dict[tuple[str, str], list[float]] = {(n, p): [] for n in names for p in planners}
    last = {}
    ref_len = {}
    for _ in range(repeats):
        for n, r in zip(names, run_yardstick(terrain, pairs, repeats=1, source=source)):
            ref_a[n].append(r.astar_ms)
            ref_d[n].append(r.dijkstra_ms)
            ref_len[n] = r.astar_length
        for n, (start, goal) in zip(names, pairs):
            for p, planner in made.items():
                res = planner.plan(terrain, start, goal, seed=seed)
                ours[(n, p)].append(1e3 * res.time_s)
                last[(n, p)] = res
    out = []
    for n in names:
        for p in planners:
            res = last[(n, p)]
            ref = ref_d[n] if p == 'dijkstra' else ref_a[n]
            out.append(Comparison(terrain.name, n, p, float(np.median(ours[(n, p)])),
                                  float(np.median(ref)), path_length(res.path), ref_len[n],
                                  res.success))
    return out


def seabed_queries(seed: int, size: int = 992) -> tuple[Terrain, dict[str, tuple]]:
    """A procedural seabed and its five scenarios (scaled when ``size`` is not 992)."""
    from .scenarios import SCENARIOS, scaled_scenario
    from .seabed import generate_seabed

    terrain = generate_seabed(size=size, seed=seed)
    queries = {}
    for sc in SCENARIOS.values():
        s = scaled_scenario(sc, terrain.shape) if size != 992 else sc
        queries[sc.name] = (s.start, s.goal)
    return terrain, queries


def movingai_queries(map_path: Path, count: int) -> tuple[Terrain, dict[str, tuple]]:
    """A MovingAI map and the ``count`` longest queries of its ``.scen`` file."""
    from .maps import load_terrain, read_scen

    terrain = load_terrain(map_path)
    rows = read_scen(Path(str(map_path) + '.scen'))
    rows = sorted(rows, key=lambda q: q.optimal_length)[-count:]
    return terrain, {f'scen{i}': (q.start, q.goal) for i, q in enumerate(rows)}


def _print_rows(rows: Sequence[Comparison]) -> None:
    print(f'{"terrain":16s} {"query":9s} {"planner":11s} {"ours ms":>9s} {"C++ ms":>8s} '
          f'{"ratio":>6s} {"length":>9s} {"C++ A* len":>10s}')
    for r in rows:
        ref_len = f'{r.ref_length:10.2f}' if r.ref_length is not None else '         -'
        print(f'{r.terrain[:16]:16s} {r.query:9s} {r.planner:11s} {r.ours_ms:9.2f} '
              f'{r.ref_ms:8.2f} {r.ratio:6.2f} {r.ours_length:9.2f} {ref_len}'
              f'{"" if r.success else "  FAILED"}')


def summarise(rows: Sequence[Comparison], planners: Sequence[str]) -> list[str]:
    """One line per planner: median of our times / median of the yardstick's, length check."""
    out = []
    for p in planners:
        sel = [r for r in rows if r.planner == p]
        ours = float(np.median([r.ours_ms for r in sel]))
        ref = float(np.median([r.ref_ms for r in sel]))
        versus = 'C++ Dijkstra' if p == 'dijkstra' else 'C++ A*'
        line = (f'{p:11s} median {ours:8.2f} ms vs {versus} {ref:8.2f} ms: '
                f'{ours / ref:.2f} x (median of per-query ratios '
                f'{np.median([r.ratio for r in sel]):.2f}); {sum(r.success for r in sel)}/'
                f'{len(sel)} solved')
        if p in ('astar', 'dijkstra'):
            same = sum(r.success and r.ref_length is not None
                       and abs(r.ours_length - r.ref_length) <= 1e-6 for r in sel)
            line += f', {same}/{len(sel)} lengths equal to the C++ A*'
        elif p in ('theta_star', 'rrt_star'):
            lens = {(r.terrain, r.query): r.ours_length for r in rows
                    if r.planner == 'theta_star' and r.success}
            worst = max((r.ours_length / lens[(r.terrain, r.query)] - 1.0 for r in sel
                         if r.success and (r.terrain, r.query) in lens), default=math.nan)
            line += f', worst length vs Theta* {100 * worst:+.2f} %'
        out.append(line)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Time our grid planners against the C++ A* and Dijkstra on seabeds and MovingAI maps."""
    ap = argparse.ArgumentParser(prog='python -m auv_planner_ros.core.cpp_yardstick',
                                 description=main.__doc__)
    ap.add_argument('--seabeds', default='0,7,123',
                    help='comma-separated seabed seeds (five scenarios each); "" for none')
    ap.add_argument('--size', type=int, default=992, help='seabed size (cells)')
    ap.add_argument('--movingai', default=None,
                    help='folder of MovingAI .map/.scen files (default ../shared/data/movingai '
                    'when present; "" for none)')
    ap.add_argument('--scen-queries', type=int, default=3,
                    help='longest .scen queries per MovingAI map')
    ap.add_argument('--repeats', type=int, default=5, help='timed repeats per query')
    ap.add_argument('--planners', default='astar,dijkstra,theta_star,rrt_star',
                    help='comma-separated planner names')
    ap.add_argument('--source', default=None, help='the C++ source (default: shared/bench)')
    ap.add_argument('--quiet', action='store_true', help='summary lines only')
    args = ap.parse_args(argv)
    planners = [p.strip() for p in args.planners.split(',') if p.strip()]
    sets = []
    try:
        for s in (int(v) for v in args.seabeds.split(',') if v.strip()):
            sets.append(seabed_queries(s, args.size))
        folder = (Path(args.movingai) if args.movingai
                  else default_source().parents[1] / 'data' / 'movingai')
        if args.movingai != '' and folder.is_dir():
            for m in sorted(folder.glob('*.map')):
                sets.append(movingai_queries(m, args.scen_queries))
        rows: list[Comparison] = []
        for terrain, queries in sets:
            rows += compare_with_yardstick(terrain, queries, planners, repeats=args.repeats,
                                           source=args.source)
    except (YardstickUnavailable, ValueError, OSError) as e:
        print(f'cpp_yardstick: {e}', file=sys.stderr)
        return 1
    load = os.getloadavg()
    print(f'# {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; '
          f'{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load '
          f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {len(sets)} terrains, '
          f'{len(rows) // max(1, len(planners))} queries; median of {args.repeats} after warm-up')
    if not args.quiet:
        _print_rows(rows)
    for line in summarise(rows, planners):
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
