"""Throughput of benchmark sweeps: one Dask worker against several, and against a serial run.

Runs the same sweep (planners x procedural seabeds x scenarios, one seed) serially in this
process, then on an embedded ``LocalCluster`` of each requested worker count, each into a fresh
results folder, and prints tasks per second, the speed-up over one worker, and for every
planner whether its distributed results equal the serial ones (same path, point for point)::

    python -m auv_planner_ros.core.sweep_bench --seabeds 20 --workers 1,2

(``--serial-planners`` limits the serial run, e.g. to the planners that do not stop on the
clock: GA, PSO, BCO and ACO stop on a wall-time budget, so they differ between any two runs.)

Plans run single-threaded everywhere (thread pools limited to one thread before anything
imports them), so serial and distributed runs execute the same arithmetic.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time
from typing import Any, Sequence

__all__ = ['main', 'compare_rows']


def _plans(path: Path) -> dict[tuple, dict[str, Any]]:
    from .sweep import read_results
    return {(r['planner'], r['terrain'], r['scenario'], r['seed']): r
            for r in read_results(path) if r['planner'] != '_references'}


def compare_rows(a: dict[tuple, dict[str, Any]],
                 b: dict[tuple, dict[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per planner: (tasks whose path and success agree, tasks in both runs)."""
    out: dict[str, tuple[int, int]] = {}
    for k, ra in a.items():
        rb = b.get(k)
        if rb is None:
            continue
        same = (ra['success'] == rb['success'] and ra['error'] == rb['error']
                and ra['path_x'] == rb['path_x'] and ra['path_y'] == rb['path_y'])
        n_same, n = out.get(k[0], (0, 0))
        out[k[0]] = (n_same + int(same), n + 1)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m auv_planner_ros.core.sweep_bench',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--seabeds', type=int, default=20, help='procedural seabeds 0..N-1')
    ap.add_argument('--size', type=int, default=992, help='seabed side, cells')
    ap.add_argument('--planners', default='all')
    ap.add_argument('--serial-planners', default=None,
                    help='planners of the serial run (default: --planners); the ones stopped '
                    'by a wall-time budget differ between any two runs, so a comparison may '
                    'leave them out')
    ap.add_argument('--scenarios', default='all')
    ap.add_argument('--workers', default='1,2', help='comma list of LocalCluster sizes')
    ap.add_argument('--no-serial', action='store_true', help='skip the serial run')
    ap.add_argument('--serial', type=Path, default=None,
                    help='compare with the results folder of an earlier serial run instead')
    ap.add_argument('--out', type=Path, default=None, help='keep the results folders here')
    a = ap.parse_args(argv)
    from .sweep import THREAD_VARS
    for k in THREAD_VARS:
        os.environ[k] = '1'
    from .bench import run_benchmark
    from .machine import machine_info

    specs = [f'seabed:{k}:{a.size}' for k in range(a.seabeds)]
    sizes = [int(w) for w in a.workers.split(',') if w.strip()]
    root = a.out or Path(tempfile.mkdtemp(prefix='auv_sweep_bench_'))
    runs: list[tuple[str, int, float, Path]] = []
    for n in ([] if a.no_serial or a.serial else [0]) + sizes:
        store = root / f'workers{n}.parquet'
        shutil.rmtree(store, ignore_errors=True)
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        planners = a.serial_planners if n == 0 and a.serial_planners else a.planners
        res = run_benchmark(specs, planners=planners, scenarios=a.scenarios, seeds=1,
                            workers=n, results_path=store, progress=False)
        wall = time.perf_counter() - t0
        tasks = res.meta['tasks']['total']
        label = 'serial (this process)' if n == 0 else f'LocalCluster, {n} worker(s)'
        print(f'{label:28s} {tasks} tasks in {wall:7.1f} s = {tasks / wall:6.2f} tasks/s '
              f'(load {load0:.2f} -> {os.getloadavg()[0]:.2f}), '
              f'{res.meta["tasks"]["failed"]} failed', flush=True)
        runs.append((label, n, wall, store))
    one = next((r for r in runs if r[1] == 1), None)
    for label, n, wall, _ in runs:
        if one is not None and n > 1:
            print(f'{n} workers: {one[2] / wall:.2f} x the throughput of one worker')
    serial = a.serial or next((r[3] for r in runs if r[1] == 0), None)
    if serial is not None:
        base = _plans(serial)
        for label, n, _, store in runs:
            if n == 0:
                continue
            agree = compare_rows(base, _plans(store))
            same = [p for p, (s, t) in agree.items() if s == t]
            differ = {p: f'{s}/{t}' for p, (s, t) in agree.items() if s != t}
            print(f'{label}: identical to serial for {len(same)} planners'
                  + (f'; differing (same/all): {differ}' if differ else ''))
    m = machine_info()
    print(f'# {time.strftime("%Y-%m-%d %H:%M", time.gmtime())} UTC; {m["cpu"]}, {m["cores"]} '
          f'cores; {len(specs)} seabeds of {a.size}^2; results in {root}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
