"""The C++ yardstick: a plain compiled A*/Dijkstra run on the same grid and queries as ours.

``ref_grid_search.cpp`` (shipped beside the project in ``shared/bench/``) is a deliberately
simple C++17 implementation of the same graph (8-connected, sqrt(2) diagonals, no corner
cutting) with ``std::priority_queue``. The benchmark's ``--reference`` option calls
:func:`run_reference` to say how our compiled-Python searches compare with native code on this
machine: the binary is built once with ``g++ -O2 -std=c++17`` into a cache directory (keyed by
a hash of the source, so an edited source is rebuilt), the grid is written as one byte a cell,
and the binary prints one line a query::

    astar LEN EXPANDED MS  dijkstra LEN EXPANDED MS

(``LEN = -1`` when unreachable, ``MS`` the fastest of ``repeats`` runs).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import hashlib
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

__all__ = ['RefResult', 'ReferenceUnavailable', 'run_reference', 'build_reference',
           'default_source', 'cache_dir', 'Comparison', 'compare_with_reference', 'main']

_SOURCE_NAME = 'ref_grid_search.cpp'
_ENV_SOURCE = 'AUV_PLANNER_REF_SOURCE'


class ReferenceUnavailable(RuntimeError):
    """The reference source or a C++ compiler is missing, or the build or run failed."""


@dataclass(frozen=True)
class RefResult:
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


def build_reference(source: str | os.PathLike | None = None) -> Path:
    """Compile the reference (once per source content) and return the binary's path."""
    src = Path(source) if source is not None else default_source()
    if not src.is_file():
        raise ReferenceUnavailable(
            f'reference source {src} not found (set {_ENV_SOURCE} or pass source=)')
    cxx = os.environ.get('CXX') or shutil.which('g++')
    if not cxx:
        raise ReferenceUnavailable('no C++ compiler: g++ is not on PATH (or set CXX)')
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
        raise ReferenceUnavailable(f'compiling {src} failed:\n{proc.stderr.strip()}')
    os.replace(tmp, binary)
    return binary


def _cell(p: Sequence[float]) -> tuple[int, int]:
    r, c = Terrain.nearest_cell(p)
    return c, r  # (x, y)


def _length(text: str) -> float | None:
    v = float(text)
    return None if v < 0 else v


def run_reference(terrain: Terrain, queries: Sequence[tuple[Sequence[float], Sequence[float]]],
                  repeats: int = 3, source: str | os.PathLike | None = None,
                  blocked: np.ndarray | None = None) -> list[RefResult]:
    """Run the C++ A* and Dijkstra on ``terrain`` for each ``(start, goal)`` query.

    Points are snapped to their nearest cells (x = column, y = row). ``blocked`` overrides the
    grid (default: ``terrain.unsafe``). Times are the fastest of ``repeats`` runs, in ms.
    """
    if repeats < 1:
        raise ValueError(f'repeats must be >= 1, got {repeats}')
    binary = build_reference(source)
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
        raise ReferenceUnavailable(f'reference run failed ({proc.returncode}): '
                                   f'{proc.stderr.strip()}')
    out = [ln.split() for ln in proc.stdout.splitlines() if ln.strip()]
    if len(out) != len(cells):
        raise ReferenceUnavailable(f'reference printed {len(out)} lines for {len(cells)} queries')
    results = []
    for (s, g), f in zip(cells, out):
        if len(f) != 8 or f[0] != 'astar' or f[4] != 'dijkstra':
            raise ReferenceUnavailable(f'unexpected reference output line: {" ".join(f)!r}')
        results.append(RefResult(s, g, _length(f[1]), int(f[2]), float(f[3]), _length(f[5]),
                                 int(f[6]), float(f[7])))
    return results


@dataclass(frozen=True)
class Comparison:
    """One planner on one query against the reference, times in ms (medians of repeats)."""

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


def compare_with_reference(terrain: Terrain, queries: dict[str, tuple], planners: Sequence[str],
                           *, repeats: int = 5, seed: int = 0,
                           source: str | os.PathLike | None = None) -> list[Comparison]:
    """Time our planners and the C++ searches on the same grid and queries, interleaved.

    Each planner is warmed up once per query (compilation, caches), then every repeat runs the
    reference once per query and each planner once; medians over repeats are reported.
    ``dijkstra`` is compared with the reference Dijkstra, every other planner with the
    reference A* (the yardstick of the issue's targets).
    """
    from .geometry import path_length
    from .planners import make_planner

    names = list(queries)
    pairs = [queries[n] for n in names]
    made = {p: make_planner(p) for p in planners}
    for planner in made.values():
        for start, goal in pairs:
            planner.plan(terrain, start, goal, seed=seed)
    ref_a = {n: [] for n in names}
    ref_d = {n: [] for n in names}
    ours = {(n, p): [] for n in names for p in planners}
    last = {}
    ref_len = {}
    for _ in range(repeats):
        for n, r in zip(names, run_reference(terrain, pairs, repeats=1, source=source)):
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
            out.append(Comparison(n, p, float(np.median(ours[(n, p)])), float(np.median(ref)),
                                  path_length(res.path), ref_len[n], res.success))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Print our time / the C++ reference's time per scenario on the default seabed."""
    ap = argparse.ArgumentParser(prog='python -m auv_planner_ros.core.reference',
                                 description=main.__doc__)
    ap.add_argument('--size', type=int, default=992, help='seabed size (cells)')
    ap.add_argument('--seed', type=int, default=0, help='seabed seed')
    ap.add_argument('--repeats', type=int, default=5, help='timed repeats per query')
    ap.add_argument('--planners', default='astar,dijkstra,theta_star,rrt_star',
                    help='comma-separated planner names')
    ap.add_argument('--source', default=None, help='reference C++ source')
    args = ap.parse_args(argv)
    from .scenarios import SCENARIOS, scaled_scenario
    from .seabed import generate_seabed

    terrain = generate_seabed(size=args.size, seed=args.seed)
    queries = {}
    for sc in SCENARIOS.values():
        s = scaled_scenario(sc, terrain.shape) if args.size != 992 else sc
        queries[sc.name] = (s.start, s.goal)
    planners = [p.strip() for p in args.planners.split(',') if p.strip()]
    try:
        rows = compare_with_reference(terrain, queries, planners, repeats=args.repeats,
                                      source=args.source)
    except ReferenceUnavailable as e:
        print(f'reference unavailable: {e}', file=sys.stderr)
        return 1
    print(f'# {terrain!r}; {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} CPUs; median of {args.repeats} after warm-up')
    print(f'{"query":9s} {"planner":11s} {"ours ms":>9s} {"ref ms":>8s} {"ratio":>6s} '
          f'{"length":>9s} {"ref A* len":>10s}')
    for r in rows:
        ref_len = f'{r.ref_length:10.2f}' if r.ref_length is not None else '         -'
        print(f'{r.query:9s} {r.planner:11s} {r.ours_ms:9.1f} {r.ref_ms:8.1f} {r.ratio:6.2f} '
              f'{r.ours_length:9.2f} {ref_len}{"" if r.success else "  FAILED"}')
    for p in planners:
        sel = [r for r in rows if r.planner == p]
        print(f'median {p:11s} ours {np.median([r.ours_ms for r in sel]):7.1f} ms, '
              f'ratio {np.median([r.ratio for r in sel]):.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
