"""Measure a planner node live: time to the first full plan, the fixed-rate loop, memory.

Runs a planner node (default ``hybrid_planner``) in this process on a terrain (default the
built-in 992 x 992 seabed; ``seabed:0:4096`` for the large map), waits ``--start-delay``
seconds after the node started (it warms its kernels meanwhile), sends a scenario's goal and
drives in real time (``time_scale`` 1) for ``--seconds`` at ``--rate-hz``, optionally with the
map republished every ``--map-period`` seconds (``--map-change``: every other copy has a
changed block of cells, so the node must decide whether its plan is affected). Then it sends
the same goal again (a new episode of about the same length, from where the vehicle is) and
prints, as JSON:

- ``goal_to_full_plan_s`` / ``second_goal_to_full_plan_s``: goal sent -> the first ``plan``
  message from where the vehicle was to within ``goal_tolerance`` of the goal (the whole way
  planned); for the second goal, only plans heard from the moment the node began to follow
  the episode made for it (``Episode.adopted_at``) count;
- ``node_start_to_first_plan_s``: node constructed -> that first full plan;
- the node's own loop figures while driving: ticks, ticks late / skipped, % on time, tick
  compute p50/p99/max (everything one control tick does), ``tick_cpu_p99_ms`` (thread CPU
  time: on a shared, loaded machine the wall figure also holds other processes' time),
  re-plans, maps adopted with the plan kept, and ``map_bytes`` (what the map in use holds);
- ``peak_rss_mb``: peak resident memory of this process, the node and the goal sender only,
  read once the second goal's episode is the one followed (its plan included).

The map source and the ``plan`` listener run in a separate process, as in a user's graph
(map_server and RViz are other processes): the maps are built there once, before the node
starts, so neither building and publishing 16 MB maps nor deserialising plans competes with
the measured node for its executor, its interpreter lock or its memory figure.

``--map-memory`` measures instead, in this process and without DDS, where a map's bytes go as
the node adopts it: resident memory and numpy's traced allocations after each step (first the
process of a ``hybrid_planner`` before any map: its imports, the shipped model, warm kernels;
then the serialised message, its header decoded, converted to a ``Terrain`` holding the cells
and the mask, the safe components, the float32 elevation (computed when first read: the
hybrid's law reads it, the grid planners do not), a second map beside the first as during an
adoption, then the clearance one-shot planners with a clearance read; the laws compute the
gradient they read from the elevation, so no row holds one). With a one-shot ``--planner``
the process is that node's, the elevation row gives way to its first plan (the long
scenario), and a plan on the second map follows; each row also has the peak resident set
during its step, where a search's own memory shows (numba's allocations are not traced).

It runs in ROS domain ``--domain-id`` (default 57, not the default domain 0 of a user's graph
or of ``demo``, so a benchmark never hears their maps and goals, nor they its).

    python -m auv_planner_ros.ros.loop_benchmark --rate-hz 20 --seconds 30
    python -m auv_planner_ros.ros.loop_benchmark --terrain seabed:0:4096 --map-period 1 \\
        --map-change --seconds 60
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import time
from typing import Any, Callable

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .baseline_planner import BaselinePlannerNode
from .conversions import occupancy_grid_from_terrain
from .demo import _hybrid_overrides
from .hybrid_planner import HybridPlannerNode
from .node_main import domain_id
from .planner_node import MAP_QOS, State
from ..core.maps import load_terrain
from ..core.scenarios import scaled_scenario, SCENARIOS

__all__ = ['main']

# A full plan starts near where the vehicle was when the goal was sent (metres): it drives on
# while a re-sent goal is planned (seconds on a loaded machine), and the plan it replaces
# starts at the scenario's start, tens of metres behind.
START_TOL = 30.0

# Its own ROS domain by default (module doc).
DOMAIN_ID = 57

_FIGURES = ('planner', 'state', 'rate_hz', 'ticks', 'ticks_late', 'ticks_skipped',
            'ticks_on_time_pct', 'tick_compute_p50_ms', 'tick_compute_p99_ms',
            'tick_compute_max_ms', 'tick_cpu_p99_ms', 'law_step_p99_ms', 'maps_received',
            'replans', 'maps_kept_plan', 'map_bytes')


# ---------------------------------------------------------------------- the other process
def _maps(terrain, change: bool) -> list[OccupancyGrid]:
    maps = [occupancy_grid_from_terrain(terrain)]
    if change:   # a block of unsafe cells near the map's centre
        alt = copy.deepcopy(maps[0])
        h, w = terrain.shape
        data = np.frombuffer(alt.data, dtype=np.int8).reshape(h, w).copy()
        data[h // 2 - h // 64:h // 2 + h // 64, w // 4:w // 4 + w // 32] = 100
        alt.data = data.ravel().tobytes()
        maps.append(alt)
    return maps


def _source(conn: Any, spec: str, change: bool, domain: int) -> None:
    """The map source and plan listener: commands in over ``conn``, answers back."""
    try:
        terrain = load_terrain(spec)
    except (ValueError, OSError) as e:
        conn.send({'error': f'{spec}: {e}'})
        return
    rclpy.init(domain_id=domain)
    maps = _maps(terrain, change)
    conn.send({'shape': terrain.shape, 'tau': terrain.tau, 'repr': repr(terrain),
               'origin': terrain.origin, 'resolution': terrain.resolution})
    del terrain
    node = Node('loop_benchmark_source')
    pub = node.create_publisher(OccupancyGrid, 'map', MAP_QOS)
    plans: list[tuple[float, float, float, float, float]] = []

    def on_plan(msg: Path) -> None:
        if msg.poses:
            a, b = msg.poses[0].pose.position, msg.poses[-1].pose.position
            plans.append((time.monotonic(), a.x, a.y, b.x, b.y))

    node.create_subscription(Path, 'plan', on_plan, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    sent, period, next_t = 0, 0.0, float('inf')

    def publish() -> None:
        nonlocal sent
        msg = maps[sent % len(maps)]
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        sent += 1

    try:
        while True:
            ex.spin_once(timeout_sec=0.005)
            if time.monotonic() >= next_t:
                publish()
                next_t += period
            if not conn.poll():
                continue
            cmd, arg = conn.recv()
            if cmd == 'map':
                publish()
            elif cmd == 'churn':
                period = float(arg)
                next_t = time.monotonic() + period if period > 0 else float('inf')
            elif cmd == 'full_plan':   # the first plan since t from (sx, sy) to the goal
                since, sx, sy, gx, gy, tol = arg
                conn.send(next((t for t, ax, ay, bx, by in plans
                                if t >= since and np.hypot(bx - gx, by - gy) <= tol
                                and np.hypot(ax - sx, ay - sy) <= START_TOL), None))
            elif cmd == 'sent':
                conn.send(sent)
            elif cmd == 'stop':
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class _Source:
    """The parent's handle on the map source process."""

    def __init__(self, spec: str, change: bool, domain: int) -> None:
        ctx = mp.get_context('spawn')
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_source, args=(child, spec, change, domain), daemon=True)
        self.proc.start()
        if not self.conn.poll(600):
            raise RuntimeError('the map source did not start')
        self.geometry = self.conn.recv()
        if 'error' in self.geometry:
            raise RuntimeError(self.geometry['error'])

    def ask(self, cmd: str, arg: Any = None) -> Any:
        self.conn.send((cmd, arg))
        return self.conn.recv()

    def tell(self, cmd: str, arg: Any = None) -> None:
        self.conn.send((cmd, arg))

    def close(self) -> None:
        try:
            self.tell('stop')
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(10)
        if self.proc.is_alive():
            self.proc.terminate()


# ---------------------------------------------------------------------- this process
def _spin_until(ex, pred, timeout: float, poll: float = 0.0) -> bool:
    end = time.monotonic() + timeout
    next_poll = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_poll:
            if pred():
                return True
            next_poll = time.monotonic() + poll
        ex.spin_once(timeout_sec=0.02)
    return pred()


def _make_node(planner: str, params: dict[str, Any]):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    if planner == 'hybrid_apf_st':
        return HybridPlannerNode(parameter_overrides=overrides)
    return BaselinePlannerNode(planner, parameter_overrides=overrides)


def _send_goal(pub, world: np.ndarray) -> float:
    g = PoseStamped()
    g.header.frame_id = 'map'
    g.pose.position.x, g.pose.position.y = (float(v) for v in world)
    g.pose.orientation.w = 1.0
    pub.publish(g)
    return time.monotonic()


def _to_full_plan(ex, src: _Source, pub, here: np.ndarray, goal: np.ndarray, tol: float,
                  adopted: Callable[[], float | None] | None = None
                  ) -> tuple[float, float | None]:
    """Send a goal: (when, when the first plan from ``here`` to it arrived; None: not in
    120 s). ``adopted``: once the node follows the episode made for this goal, the
    ``time.monotonic()`` it began to (else None); only plans heard from then on count (the
    plan it replaces may also lead from ``here`` to the goal). The node publishes the new
    plan in the tick that adopts it, so that plan counts even when it arrives before this
    process notices the switch (``time.monotonic`` is one clock for every process here)."""
    t_goal = _send_goal(pub, goal)
    found: list[float] = []
    since = [t_goal if adopted is None else math.inf]

    def seen() -> bool:
        if since[0] == math.inf:
            t = adopted()
            if t is None:
                return False
            since[0] = t
        t = src.ask('full_plan', (since[0], float(here[0]), float(here[1]), float(goal[0]),
                                  float(goal[1]), tol))
        if t is not None:
            found.append(t)
        return t is not None

    if not _spin_until(ex, seen, 120.0, poll=0.02):
        return t_goal, None
    return t_goal, found[0]


def _measure(a: argparse.Namespace, src: _Source) -> dict[str, Any]:
    geo = src.geometry
    sc = SCENARIOS[a.scenario]
    if tuple(geo['shape']) != (992, 992):
        sc = scaled_scenario(sc, tuple(geo['shape']))
    origin, res = np.asarray(geo['origin']), float(geo['resolution'])
    start_w, goal_w = (origin + res * np.array(p) for p in (sc.start, sc.goal))
    params = {'start': [float(v) for v in start_w], 'tau': float(geo['tau']),
              'rate_hz': a.rate_hz, **(_hybrid_overrides() if a.planner == 'hybrid_apf_st'
                                       else {})}
    t_node = time.monotonic()
    node = _make_node(a.planner, params)
    tol = node.cfg['goal_tolerance']
    goals = Node('loop_benchmark')
    pub = goals.create_publisher(PoseStamped, 'goal_pose', 10)
    ex = SingleThreadedExecutor()
    for n in (node, goals):
        ex.add_node(n)
    src.tell('map')
    _spin_until(ex, lambda: node.terrain is not None and pub.get_subscription_count() > 0, 120)
    _spin_until(ex, lambda: False, max(0.0, a.start_delay - (time.monotonic() - t_node)))
    warm_at_goal = node.ctrl.warm_state
    t_goal, t_plan = _to_full_plan(ex, src, pub, start_w, goal_w, tol)
    if t_plan is None:
        raise RuntimeError(f'no full plan: {node.state.value} {node.last_error}')
    _spin_until(ex, lambda: node.state is State.RUNNING, 30)
    plan1 = {k: node.diagnostics_values().get(k, '') for k in ('plan_time_s', 'plan_cpu_s')}
    node.stats.reset()   # measure the running loop only
    t_run = time.monotonic()
    sent0 = src.ask('sent')
    src.tell('churn', a.map_period)
    _spin_until(ex, lambda: False, a.seconds)
    src.tell('churn', 0.0)
    d = node.diagnostics_values()
    out = {k: d.get(k, '') for k in _FIGURES}
    out['seconds'] = f'{time.monotonic() - t_run:.1f}'
    out['maps_published'] = src.ask('sent') - sent0
    # the same goal again: a new episode of about the same length from where the vehicle is
    here = np.array([float(v) for v in d['position_m'].split()])
    gen = node.ctrl.active.generation if node.ctrl.active is not None else -1

    def adopted() -> float | None:
        ep = node.ctrl.active
        if node.ctrl.pending is None and ep is not None and ep.generation > gen:
            return ep.adopted_at
        return None
    # the peak below covers the second plan: its episode is the one followed by then
    t_goal2, t_plan2 = _to_full_plan(ex, src, pub, here, goal_w, tol, adopted)
    d2 = node.diagnostics_values()
    out.update({
        'terrain': geo['repr'], 'goal_to_full_plan_s': round(t_plan - t_goal, 3),
        'node_start_to_first_plan_s': round(t_plan - t_node, 3),
        'second_goal_to_full_plan_s': None if t_plan2 is None else round(t_plan2 - t_goal2, 3),
        'warm_up_at_first_goal': warm_at_goal,
        'plan_time_s': [plan1['plan_time_s'], d2.get('plan_time_s', '')],
        'plan_cpu_s': [plan1['plan_cpu_s'], d2.get('plan_cpu_s', '')],
        'peak_rss_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        'load_average_1min': f'{os.getloadavg()[0]:.2f}',
    })
    for n in (node, goals):
        n.destroy_node()
    return out


def _status_mb(key: str) -> float:
    with open('/proc/self/status') as f:
        return round(next(int(ln.split()[1]) for ln in f if ln.startswith(key)) / 1024, 1)


def _map_memory(spec: str, planner: str) -> list[dict[str, Any]]:
    """The ``--map-memory`` table (module doc): one row per step of a map's adoption."""
    import ctypes
    import gc
    import tracemalloc

    from rclpy.serialization import serialize_message

    from .conversions import convert_map, map_from_cdr
    from ..core.episode_maps import prepare_terrain

    from ..core.planners import make_planner
    from ..core.warmup import warm_drive, warm_up

    libc = ctypes.CDLL('libc.so.6')
    rows: list[dict[str, Any]] = []

    def row(step: str) -> None:
        peak_rss = _status_mb('VmHWM:')   # since the last row: the step's own peak
        gc.collect()
        libc.malloc_trim(0)   # freed heap back to the kernel: RSS shows what is held
        now, peak = tracemalloc.get_traced_memory() if tracemalloc.is_tracing() else (0, 0)
        rows.append({'step': step, 'rss_mb': _status_mb('VmRSS:'), 'rss_peak_mb': peak_rss,
                     'traced_mb': round(now / 1e6, 1), 'traced_peak_mb': round(peak / 1e6, 1)})
        if tracemalloc.is_tracing():
            tracemalloc.reset_peak()
        with open('/proc/self/clear_refs', 'w') as f:
            f.write('5')   # VmHWM back to the current RSS

    # what the node's process holds before its first map: modules (this module imports both
    # node classes: a baseline node's imports weigh the same), model, warm kernels
    p = make_planner(planner)
    warm_up(p)
    warm_drive()
    gc.collect()
    row(f'{planner} node process before any map (torch imported: '
        f"{'torch' in sys.modules})")
    terrain = load_terrain(spec)
    raw = serialize_message(occupancy_grid_from_terrain(terrain))
    sc = scaled_scenario(SCENARIOS['long'], terrain.shape)
    del terrain
    gc.collect()
    libc.malloc_trim(0)
    with open('/proc/self/clear_refs', 'w') as f:
        f.write('5')   # the seabed's generation is not a step
    tracemalloc.start()

    row('serialised message (the bytes the map thread takes)')
    msg, cells = map_from_cdr(raw)
    row('decoded header (the cells read in place)')
    t, _, _ = convert_map(msg, tau=0.6, frame='map', cells=cells)
    assert t is not None
    row('Terrain: the cells (uint8 codes) + mask')
    prepare_terrain(t)
    row('+ safe components')
    if planner == 'hybrid_apf_st':
        t.elevation  # noqa: B018 — computed on its first read
        row("+ elevation (float32; computed when read: the hybrid's law)")
    else:
        p.plan(t, sc.start, sc.goal, seed=0)
        row('the first plan (the long scenario; the search peak in the peak column) and '
            'what it leaves on the map (padded mask, bit lines)')
    t2, _, _ = convert_map(msg, tau=0.6, frame='map', cells=cells)
    assert t2 is not None
    prepare_terrain(t2)
    row('+ a second map, prepared (as during an adoption)')
    if planner != 'hybrid_apf_st':
        del t
        gc.collect()
        p.plan(t2, sc.start, sc.goal, seed=0)
        row('the first map released; a plan on the second (a re-plan, a second goal)')
        t = t2
    del t2
    t.clearance  # noqa: B018 — a cached property, computed here
    row('the second map released; + clearance of the map in use (float32; grid planners '
        'with clearance > 0, metrics)')
    tracemalloc.stop()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='loop_benchmark', description=__doc__.split('\n\n')[0])
    ap.add_argument('--planner', default='hybrid_apf_st')
    ap.add_argument('--terrain', default='seabed')
    ap.add_argument('--scenario', default='long', choices=tuple(SCENARIOS))
    ap.add_argument('--rate-hz', type=float, default=20.0)
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--start-delay', type=float, default=5.0,
                    help='seconds between node start and the first goal (default 5)')
    ap.add_argument('--map-period', type=float, default=0.0,
                    help='republish the map every this many seconds while driving (0: never)')
    ap.add_argument('--map-change', action='store_true',
                    help='alternate the republished map with a changed copy')
    ap.add_argument('--json', help='also write the figures to this JSON file')
    ap.add_argument('--domain-id', type=domain_id, default=DOMAIN_ID,
                    help=f'ROS domain of the measured graph (default {DOMAIN_ID})')
    ap.add_argument('--map-memory', action='store_true',
                    help="where a map's bytes go during its adoption (no DDS; module doc)")
    a = ap.parse_args(argv)
    if a.map_memory:
        rows = _map_memory(a.terrain, a.planner)
        print(json.dumps(rows, indent=2))
        return 0
    try:
        src = _Source(a.terrain, a.map_change, a.domain_id)   # maps built before the node
    except RuntimeError as e:
        print(f'loop_benchmark: {e}', file=sys.stderr)
        return 1
    rclpy.init(domain_id=a.domain_id)
    try:
        out = _measure(a, src)
    except RuntimeError as e:
        print(f'loop_benchmark: {e}', file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown()
        src.close()
    print(json.dumps(out, indent=2))
    if a.json:
        with open(a.json, 'w', encoding='utf-8') as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
