"""Time-cost A* against distance-cost A* on the default 992 x 992 seabed, in a double gyre.

Usage: ``.venv/bin/python docs/currents/speed.py [--amplitude 0.5] [--repeats 3]``

For each benchmark scenario: the planning time of ``astar`` with ``cost=distance`` (jump
point search) and with ``cost=time`` (graph search in the current plus the time-aware
smoothing), the best of ``--repeats`` warm runs each, measured alternately in the same process
so machine load hits both alike; their ratio; and the travel time in the same flow of the
distance-optimal path and of the time-optimal one (vehicle_speed 1 m/s, 1 m cells).
"""
from __future__ import annotations

import argparse
import os
import time

from auv_planner_ros.core.currents import double_gyre, path_travel_time
from auv_planner_ros.core.geometry import path_is_free
from auv_planner_ros.core.maps import load_terrain
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.scenarios import SCENARIOS


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--amplitude', type=float, default=0.5, help='gyre peak speed, m/s')
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args()
    terrain = load_terrain('seabed')
    field = double_gyre(terrain.shape, args.amplitude)
    tc = terrain.with_currents(field)
    planners = {'distance': make_planner('astar'),
                'time': make_planner('astar', cost='time', vehicle_speed=1.0)}
    print(f'# {terrain!r}, currents {field.name}; load: {os.getloadavg()[0]:.2f}')
    print('scenario   t_dist(s) t_time(s) ratio  travel_dist(s) travel_time(s) gain')
    ratios = []
    for name, sc in SCENARIOS.items():
        best = {k: float('inf') for k in planners}
        paths = {}
        for _ in range(args.repeats + 1):  # the first round compiles / warms caches
            for key, planner in planners.items():
                t0 = time.perf_counter()
                r = planner.plan(tc, sc.start, sc.goal)
                dt = time.perf_counter() - t0
                if key in paths:
                    best[key] = min(best[key], dt)
                paths[key] = r.path
                assert r.success and path_is_free(terrain.unsafe_u8, r.path), (name, key)
        td = path_travel_time(field, paths['distance'], vehicle_speed=1.0)[0]
        tt = path_travel_time(field, paths['time'], vehicle_speed=1.0)[0]
        ratio = best['time'] / best['distance']
        ratios.append(ratio)
        print(f'{name:<10} {best["distance"]:9.3f} {best["time"]:9.3f} {ratio:5.2f}  '
              f'{td:14.1f} {tt:14.1f} {1 - tt / td:5.1%}')
    print(f'# ratio time/distance: max {max(ratios):.2f}, min {min(ratios):.2f}; '
          f'load after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
