"""Peak memory of one plan above the interpreter's baseline, per planner (Linux).

Each measurement runs in a fresh process: build the terrain and its derived fields, warm the
planner up on a small grid (so compiled code is loaded), record the resident set, reset the
kernel's peak counter (``/proc/self/clear_refs``) after returning freed heap to the kernel
(``malloc_trim``), plan the long scenario (scaled to the grid), and read the peak
(``VmHWM``). The first plan on a map also builds what the planner derives from the map once
(bit lines, a padded mask); a second plan of the same query, timed as ``warm s``, is the
search alone::

    python -m auv_planner_ros.core.memprobe --size 992 --planners astar,dijkstra,theta_star
    python -m auv_planner_ros.core.memprobe --size 4096 --planners astar
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import time

__all__ = ['measure', 'main']


def _status_kb(key: str) -> int:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(key + ':'):
                return int(line.split()[1])
    raise RuntimeError(f'{key} not in /proc/self/status')


def measure(planner: str, size: int, seed: int = 0) -> dict:
    """Run in this process: the measurement described in the module docstring."""
    import numpy as np

    from .planners import make_planner
    from .scenarios import scaled_scenario, SCENARIOS
    from .seabed import generate_seabed

    terrain = generate_seabed(size=size, seed=seed)
    terrain.unsafe_u8, terrain.clearance  # noqa: B018 (derived fields, once)
    p = make_planner(planner)
    small = generate_seabed(size=128, seed=seed)
    sc_small = scaled_scenario(SCENARIOS['long'], small.shape)
    p.plan(small, sc_small.start, sc_small.goal, seed=seed)
    sc = scaled_scenario(SCENARIOS['long'], terrain.shape)
    del small
    import gc
    gc.collect()
    # Hand the heap that set-up freed back to the kernel, so the plan's allocations show up as
    # resident growth instead of reusing pages that generating the seabed left behind.
    ctypes.CDLL('libc.so.6').malloc_trim(0)
    base = _status_kb('VmRSS')
    with open('/proc/self/clear_refs', 'w') as f:
        f.write('5')  # resets VmHWM to the current RSS
    t0 = time.perf_counter()
    res = p.plan(terrain, sc.start, sc.goal, seed=seed)
    dt = time.perf_counter() - t0
    peak = _status_kb('VmHWM')
    t0 = time.perf_counter()
    p.plan(terrain, sc.start, sc.goal, seed=seed)
    warm = time.perf_counter() - t0
    return {'planner': planner, 'size': size, 'success': bool(res.success),
            'time_s': round(dt, 3), 'warm_s': round(warm, 3), 'baseline_mb': round(base / 1024, 1),
            'peak_above_baseline_mb': round((peak - base) / 1024, 1),
            'path_points': int(len(np.asarray(res.path)))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='memprobe', description=__doc__.split('\n\n')[0])
    ap.add_argument('--size', type=int, default=992, help='seabed side, cells (default 992)')
    ap.add_argument('--planners', default='astar,dijkstra,theta_star,rrt_star',
                    help='comma list of planner names')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    names = [n for n in a.planners.split(',') if n]
    if a.child:
        print(json.dumps(measure(names[0], a.size, a.seed)))
        return 0
    load = os.getloadavg()
    print(f'# {time.strftime("%Y-%m-%d %H:%M", time.gmtime())} UTC, load {load[0]:.2f} '
          f'{load[1]:.2f} {load[2]:.2f}')
    print(f'{"planner":<16}{"size":>6}{"ok":>4}{"time s":>9}{"warm s":>9}{"baseline MB":>13}'
          f'{"peak above MB":>15}')
    for name in names:
        out = subprocess.run([sys.executable, '-m', 'auv_planner_ros.core.memprobe', '--child',
                              '--size', str(a.size), '--seed', str(a.seed), '--planners', name],
                             capture_output=True, text=True)
        if out.returncode != 0:
            print(f'{name:<16} failed: {out.stderr.strip().splitlines()[-1:]}')
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f'{r["planner"]:<16}{r["size"]:>6}{"yes" if r["success"] else "no":>4}'
              f'{r["time_s"]:>9.3f}{r["warm_s"]:>9.3f}{r["baseline_mb"]:>13.1f}'
              f'{r["peak_above_baseline_mb"]:>15.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
