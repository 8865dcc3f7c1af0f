"""``demo``: the hybrid planner live on the built-in seabed, recorded, as a launch file runs it.

It starts ``map_publisher`` (the built-in 992 x 992 seabed), ``hybrid_planner`` (no odometry:
its kinematic vehicle model, run ``time_scale`` times faster than real time) and, unless
``--no-record``, the ``recorder`` as child processes — the same executables ``ros2 run
auv_planner_ros ...`` runs, with their parameters as ``-p`` overrides and their logs in
``OUT/log/`` — and runs a small driver node ``demo`` itself. The driver sends the ``long``
scenario's goal once the planner has the map and has finished its start-up warm-up and the
recorder has subscribed to every recorded topic. When the planner reports the episode ended
(reached, stuck, error) or the timeout passes, it prints a summary — track length,
collision rate against the terrain, wall and simulated time, ticks late since the goal,
tick compute p99 — and writes the bag and a PNG of the executed track under ``--out``
(default ``./demo_out/``). The executed track is the one the planner publishes on ``plan``
once the episode has ended; the loop figures are the planner's own ``diagnostics``.

Every child is stopped however the demo ends (done, timeout, Ctrl-C or SIGTERM, a child
dying): the recorder first, with SIGINT, so its bag is finalised; a bag its recorder could not
finalise is repaired (``auv-planner bag repair``). Interrupted after the goal was sent, the
demo still prints and writes the summary of the run so far (state ``interrupted``). Exit
status: 0 reached, 2 not reached (stuck, error, timeout), 1 a node failed or the demo was
interrupted. Each node has a process and an interpreter of its
own, so the 50 Hz timer of the planner shares its interpreter lock with nothing but its own
worker: in one process with the publisher, the recorder and the driver on one executor, the
loop was late more often and the demo's wall time varied 2 x between runs.

The same options are ROS parameters of the driver node ``demo`` (``config/demo.yaml``); the
command-line flags take precedence. ``make demo`` runs it with the defaults.

``--domain-id N`` runs the graph in ROS domain N (default: ``$ROS_DOMAIN_ID``, else 0, where
RViz and ``ros2 topic`` look by default). Two demos in one network on the same domain hear each
other's maps and goals: give each its own. ``loop_benchmark`` defaults to another domain.
"""
from __future__ import annotations

import argparse
from contextlib import contextmanager
from dataclasses import dataclass
import json
import math
from pathlib import Path
import shutil
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from .launch import Launch
from .node_main import default_domain_id, domain_id
from ..core.maps import load_terrain
from ..core.metrics import evaluate_path
from ..core.node_config import NodeConfig
from ..core.params import param
from ..core.planners import make_planner
from ..core.scenarios import scaled_scenario, SCENARIOS

__all__ = ['DemoConfig', 'DemoResult', 'run_demo', 'main']

RECORDED = ('map', 'goal_pose', 'plan', 'cmd_vel', 'diagnostics')
PLANNER = 'hybrid_apf_st'
ENDED = ('reached', 'stuck', 'error')
# Start-up before the goal: on a fresh clone numba compiles every kernel then (tens of
# seconds on a loaded machine) in the planner; bounded so a broken graph cannot hang the demo
STARTUP_TIMEOUT = 300.0


@dataclass(frozen=True)
class DemoConfig:
    out: str = param('demo_out', 'output directory: bag/, log/, track.png, summary.json')
    terrain: str = param('seabed', 'terrain (a load_terrain path or built-in name)')
    scenario: str = param('long', 'scenario whose start and goal are driven',
                          choices=tuple(SCENARIOS))
    rate_hz: float = param(50.0, 'control loop rate of hybrid_planner (Hz)', low=1.0,
                           high=1000.0)
    time_scale: float = param(20.0, 'simulated seconds per wall second', low=0.1, high=100.0)
    max_surge: float = param(1.0, 'vehicle surge limit (m/s, simulated)', low=0.01, high=20.0)
    timeout: float = param(240.0, 'give up after this many wall seconds', low=1.0,
                           high=86400.0)
    record: bool = param(True, 'record a bag with the recorder node')


@dataclass
class DemoResult:
    """What a run gives: the summary (``summary.json``), the executed track (cells) and the
    exit status of each node process."""

    summary: dict[str, Any]
    track: np.ndarray
    exit_codes: dict[str, int]


def _parse(argv: list[str] | None) -> tuple[argparse.Namespace, list[str]]:
    p = argparse.ArgumentParser(prog='demo', description=__doc__.split('\n\n')[0])
    d = DemoConfig()
    p.add_argument('--out', default=d.out, help='output directory (default ./demo_out)')
    p.add_argument('--terrain', default=d.terrain)
    p.add_argument('--scenario', default=d.scenario, choices=tuple(SCENARIOS))
    p.add_argument('--rate-hz', type=float, default=d.rate_hz)
    p.add_argument('--time-scale', type=float, default=d.time_scale)
    p.add_argument('--max-surge', type=float, default=d.max_surge)
    p.add_argument('--timeout', type=float, default=d.timeout)
    p.add_argument('--no-record', action='store_true', help='do not write a bag')
    p.add_argument('--domain-id', type=domain_id, default=default_domain_id(0),
                   help='ROS domain of the graph (default: $ROS_DOMAIN_ID, else 0)')
    return p.parse_known_args(argv)


def _hybrid_overrides() -> dict[str, Any]:
    """Planner parameters that let the hybrid build here: untrained if no weights ship yet."""
    try:
        make_planner(PLANNER)
        return {}
    except Exception as e:  # noqa: BLE001 — tell why, run the untrained model instead
        print(f'demo: the trained hybrid is not available ({e}); using planner.untrained',
              file=sys.stderr)
        return {'planner.untrained': True}


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class DemoDriver(Node):
    """Sends the goal; keeps the planner's newest status and ``plan`` (world metres)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('demo', **kwargs)
        self.goal_pub = self.create_publisher(PoseStamped, 'goal_pose', 10)
        self.status: dict[str, str] = {}
        self.status_ns = 0
        self.goal_sent = False
        self.at_goal: dict[str, str] | None = None   # the first status of the episode
        self.ended: tuple[dict[str, str], int] | None = None   # its first final status
        self.t_goal = self.t_end = 0.0
        self.plan: tuple[int, np.ndarray] | None = None   # (stamp ns, (N, 2) world)
        self.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics, 10)
        self.create_subscription(PathMsg, 'plan', self._on_plan, 10)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.hardware_id != PLANNER:
                continue
            vals = {kv.key: kv.value for kv in st.values}
            self.status, self.status_ns = vals, _stamp_ns(msg.header.stamp)
            if not self.goal_sent or 'goal_m' not in vals:
                continue
            if self.at_goal is None:
                self.at_goal = vals
            if self.ended is None and vals.get('state') in ENDED:
                self.ended, self.t_end = (vals, self.status_ns), time.monotonic()

    def _on_plan(self, msg: PathMsg) -> None:
        pts = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                       dtype=np.float64).reshape(-1, 2)
        self.plan = (_stamp_ns(msg.header.stamp), pts)

    def ready(self, recording: bool) -> bool:
        """The planner has the map and is warm; the recorder listens on every topic."""
        s = self.status
        if not s or s.get('warm_up') == 'running' or s.get('map_bytes', '0') == '0':
            return False
        if self.goal_pub.get_subscription_count() < (2 if recording else 1):
            return False
        if not recording:
            return True
        # the recorder subscribes to a topic once it has a publisher: these all have one
        wanted = {'map': 2, 'plan': 2, 'diagnostics': 2, 'cmd_vel': 1}
        return all(self.count_subscribers(t) >= n for t, n in wanted.items())

    def send_goal(self, goal_w: np.ndarray) -> None:
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.header.stamp = self.get_clock().now().to_msg()
        goal.pose.position.x, goal.pose.position.y = (float(v) for v in goal_w)
        goal.pose.orientation.w = 1.0
        self.goal_sent, self.t_goal = True, time.monotonic()
        self.goal_pub.publish(goal)

    def wall(self) -> float:
        """Wall seconds from the goal to the episode's end, or to now while it runs."""
        return (self.t_end if self.ended is not None else time.monotonic()) - self.t_goal

    def final_plan(self) -> bool:
        """A plan published after the episode ended: the executed track, complete."""
        return self.ended is not None and self.plan is not None and \
            self.plan[0] >= self.ended[1]


class _ChildExited(RuntimeError):
    """A node of the graph exited or failed: the demo cannot go on."""


def _spin(executor: Any, launch: Launch, until: Callable[[], bool], timeout: float,
          report: Callable[[], None] | None = None) -> bool:
    """Spin the driver until ``until()`` or ``timeout``; a child exiting ends the demo."""
    end = time.monotonic() + timeout
    last = time.monotonic()
    while time.monotonic() < end:
        if until():
            return True
        dead = launch.exited()
        if dead is not None:
            raise _ChildExited(f'{dead.name} exited with status {dead.returncode}; its log '
                               f'({dead.log}) ends:\n{dead.tail()}')
        _SIGTERM.spinning = True
        try:
            executor.spin_once(timeout_sec=0.05)
        finally:
            _SIGTERM.spinning = False
        _SIGTERM.raise_pending()
        if report is not None and time.monotonic() - last > 10.0:
            last = time.monotonic()
            report()
    return until()


def _start_children(launch: Launch, opts: argparse.Namespace, terrain, start_w: np.ndarray,
                    goal_w: np.ndarray, out: Path) -> None:
    """map_publisher, hybrid_planner and (when recording) the recorder."""
    heading = math.atan2(goal_w[1] - start_w[1], goal_w[0] - start_w[0])
    launch.start('map_publisher', {'terrain': opts.terrain, 'tau': float(terrain.tau)})
    launch.start('hybrid_planner', {
        'start': [float(start_w[0]), float(start_w[1]), heading], 'tau': float(terrain.tau),
        'rate_hz': float(opts.rate_hz), 'time_scale': float(opts.time_scale),
        'max_surge': float(opts.max_surge), 'plan_rate_hz': 2.0, **_hybrid_overrides()})
    bag = out / 'bag'
    if bag.exists():
        shutil.rmtree(bag)
    if opts.record:
        launch.start('recorder', {'output': str(bag), 'topics': list(RECORDED)})


def _drive(executor: Any, launch: Launch, driver: DemoDriver, goal_w: np.ndarray,
           opts: argparse.Namespace) -> float:
    """Send the goal once the graph is ready and wait for the episode's end; wall seconds
    from the goal to its end (or to the timeout)."""
    t0 = time.monotonic()

    def ready() -> bool:
        if driver.status.get('state') == 'error':   # e.g. a planner that cannot be built
            raise _ChildExited(f'hybrid_planner: {driver.status.get("last_error")}')
        return driver.ready(opts.record)
    if not _spin(executor, launch, ready, STARTUP_TIMEOUT):
        raise _ChildExited(f'the graph was not ready after {STARTUP_TIMEOUT:g} s: planner '
                           f'status {driver.status or "never received"}')
    print(f'demo: planner warm after {time.monotonic() - t0:.1f} s')
    driver.send_goal(goal_w)
    print(f'demo: goal sent; hybrid_planner at {opts.rate_hz:g} Hz, time scale '
          f'{opts.time_scale:g}x')

    def report() -> None:
        d = driver.status
        f = _loop_figures(d, driver.at_goal, opts)
        print(f'demo: {d.get("state")}, {d.get("distance_to_goal_m", "?")} m to go, '
              f'ticks late {f["ticks_late"]}/{f["ticks"]}')
    _spin(executor, launch, lambda: driver.ended is not None, opts.timeout, report)
    wall = driver.wall()
    if driver.ended is not None:   # the plan published after it holds the whole track
        _spin(executor, launch, driver.final_plan, 10.0)
    return wall


def _executed_track(driver: DemoDriver, terrain) -> np.ndarray:
    """The executed track in cells: the final plan, else (timeout) the newest plan cut to the
    track length the planner reports (its plan is the track followed by the rest)."""
    if driver.plan is None:
        return np.zeros((0, 2))
    pts = terrain.to_grid(driver.plan[1])
    if driver.final_plan():
        return pts
    done = float(driver.status.get('track_length_m', 'nan')) / terrain.resolution
    if not math.isfinite(done) or len(pts) < 2:
        return pts[:1]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return pts[:int(np.searchsorted(arc, done + 1e-3, side='right'))]


def _loop_figures(end: dict[str, str], at_goal: dict[str, str] | None,
                  opts: argparse.Namespace) -> dict[str, Any]:
    """Ticks since the goal (the end status minus the episode's first), tick p99."""
    def count(key: str, d: dict[str, str] | None) -> int:
        return int(float(d.get(key, 0))) if d else 0
    ticks = count('ticks', end) - count('ticks', at_goal)
    late = count('ticks_late', end) - count('ticks_late', at_goal)
    return {
        # the model advances one period x time_scale per tick, whatever the wall clock did
        'simulated_time_s': ticks / opts.rate_hz * opts.time_scale,
        'rate_hz': opts.rate_hz, 'ticks': ticks, 'ticks_late': late,
        'ticks_on_time_pct': 100.0 * (1.0 - late / max(ticks, 1)),
        # over the planner's diagnostics window (its last 4096 ticks)
        'tick_compute_p99_ms': float(end.get('tick_compute_p99_ms', 'nan')),
        'law_step_p99_ms': float(end.get('law_step_p99_ms', 'nan')),
        'law_steps': count('law_steps', end),
    }


def _summary(driver: DemoDriver, terrain, sc, wall: float, opts: argparse.Namespace, *,
             interrupted: bool = False) -> tuple[dict[str, Any], np.ndarray, Any]:
    track = _executed_track(driver, terrain)
    end = driver.ended[0] if driver.ended is not None else driver.status
    state = end.get('state', 'no status') if driver.ended is not None else \
        'interrupted' if interrupted else 'timeout'
    # the planner runs with the default goal tolerance (metres)
    m = evaluate_path(terrain, track, np.array(sc.goal),
                      goal_tolerance=NodeConfig().goal_tolerance / terrain.resolution + 1e-9,
                      start=np.array(sc.start))
    summary = {
        'scenario': sc.name, 'terrain': repr(terrain), 'state': state,
        'last_error': end.get('last_error', ''), 'success': bool(m.success and state ==
                                                                 'reached'),
        'length_m': m.length * terrain.resolution,
        'reported_length_m': float(end.get('track_length_m', 'nan')),
        'euclid_m': m.euclid * terrain.resolution,
        'collision_rate': m.collision_rate, 'min_clearance_cells': m.min_clearance,
        'final_distance_m': m.final_distance * terrain.resolution,
        'wall_time_s': wall, **_loop_figures(end, driver.at_goal, opts),
    }
    return summary, track, m


def _render(terrain, sc, track: np.ndarray, summary: dict[str, Any], m: Any,
            out: Path) -> None:
    if len(track) < 2:
        return
    try:
        from ..core.render import render_terrain
        png = render_terrain(terrain, out / 'track.png',
                             paths=[('executed track (hybrid_planner)', track)],
                             title=f'demo: {sc.name} scenario, {summary["state"]}, '
                                   f'{summary["length_m"]:.0f} m, collisions '
                                   f'{m.collision_rate:.3f}',
                             start=sc.start, goal=sc.goal)
        summary['png'] = str(png)
    except ImportError as e:
        print(f'demo: no renderer ({e}); no PNG written', file=sys.stderr)


def _finish_bag(bag: Path, code: int | None, summary: dict[str, Any]) -> None:
    """A bag the recorder could not finalise (it died, or was killed) is repaired."""
    from ..bag.errors import BagError
    from ..bag.reader import BagReader
    from ..bag.repair import repair_bag
    if not (bag / 'metadata.yaml').is_file():
        print(f'demo: the recorder ended with status {code} before finalising {bag}; '
              'repairing it', file=sys.stderr)
        try:
            repair_bag(bag, backup=False)
        except BagError as e:
            print(f'demo: {bag} cannot be repaired: {e}', file=sys.stderr)
            return
    if summary:
        summary['bag'] = str(bag)
        summary['bag_messages'] = int(BagReader(bag).message_count)


def _scenario(opts: argparse.Namespace):
    t_load = time.perf_counter()
    terrain = load_terrain(opts.terrain)
    sc = SCENARIOS[opts.scenario]
    if terrain.shape != (992, 992):
        sc = scaled_scenario(sc, terrain.shape)
    print(f'demo: {terrain!r} loaded in {time.perf_counter() - t_load:.1f} s; scenario '
          f'{sc.name}: {sc.start} -> {sc.goal} (cells)')
    return terrain, sc


class _Sigterm:
    """Where a SIGTERM is raised: at once, except while the executor takes a message, where
    an exception raised from the handler surfaces inside rclpy's native code as a RuntimeError
    ("Unable to convert call argument"); there it is held until ``spin_once`` returns."""

    def __init__(self) -> None:
        self.spinning = False
        self.pending: str | None = None

    def handler(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if self.spinning:
            self.pending = name
            return
        raise KeyboardInterrupt(f'signal {name}')

    def raise_pending(self) -> None:
        if self.pending is not None:
            name, self.pending = self.pending, None
            raise KeyboardInterrupt(f'signal {name}')


_SIGTERM = _Sigterm()


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill``, a service manager, a CI job's timeout) raises KeyboardInterrupt, so it
    ends the demo as Ctrl-C does (:class:`_Sigterm`); left as it was outside the main thread,
    where Python cannot set a handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _SIGTERM.handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_demo(opts: argparse.Namespace, ros_args: list[str] | None = None) -> DemoResult:
    """One run (module doc); an empty summary when a node failed or the demo was interrupted
    before the goal was sent."""
    with _sigterm_as_interrupt():
        return _run(opts, ros_args)


def _run(opts: argparse.Namespace, ros_args: list[str] | None) -> DemoResult:
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    terrain, sc = _scenario(opts)
    start_w = terrain.to_world(np.array(sc.start))
    goal_w = terrain.to_world(np.array(sc.goal))
    summary: dict[str, Any] = {}
    track, m = np.zeros((0, 2)), None
    context = rclpy.Context()
    launch = Launch(domain_id=opts.domain_id, log_dir=out / 'log')
    driver = None
    try:
        _start_children(launch, opts, terrain, start_w, goal_w, out)
        print(f'demo: started {", ".join(c.name for c in launch.children)} '
              f'(logs in {out / "log"}, ROS domain {opts.domain_id})')
        rclpy.init(args=ros_args, context=context, domain_id=opts.domain_id)
        driver = DemoDriver(context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(driver)
        wall = _drive(executor, launch, driver, goal_w, opts)
        summary, track, m = _summary(driver, terrain, sc, wall, opts)
    except _ChildExited as e:
        print(f'demo: error: {e}', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        print('demo: interrupted; stopping the nodes', file=sys.stderr)
        if driver is not None and driver.goal_sent:   # the run so far
            summary, track, m = _summary(driver, terrain, sc, driver.wall(), opts,
                                         interrupted=True)
    finally:
        # the recorder first (SIGINT: it finalises the bag), then the others, newest first
        codes = launch.stop(first=[c for c in launch.children if c.name == 'recorder'])
        if driver is not None:
            driver.destroy_node()
        rclpy.try_shutdown(context=context)
    if opts.record and (out / 'bag').is_dir():
        _finish_bag(out / 'bag', codes.get('recorder'), summary)
    if summary:
        _render(terrain, sc, track, summary, m, out)
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    return DemoResult(summary, track, codes)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else list(args)
    opts, rest = _parse(argv)
    opts.record = not opts.no_record
    try:
        s = run_demo(opts, ['demo'] + rest).summary
    except KeyboardInterrupt:   # before the nodes started, or again while they stopped
        print('demo: interrupted', file=sys.stderr)
        return 1
    if not s:
        return 1
    print('\n'.join([
        f'demo summary ({s["scenario"]} scenario): {s["state"]}'
        + (f' — {s["last_error"]}' if s['last_error'] and s['state'] != 'reached' else ''),
        f'  track length      {s["length_m"]:.1f} m  (straight line {s["euclid_m"]:.1f} m)',
        f'  collision rate    {s["collision_rate"]:.4f}  (min clearance '
        f'{s["min_clearance_cells"]:.2f} cells)',
        f'  final distance    {s["final_distance_m"]:.2f} m',
        f'  time              {s["wall_time_s"]:.1f} s wall, {s["simulated_time_s"]:.0f} s '
        f'simulated',
        f'  ticks             {s["ticks"]} at {s["rate_hz"]:g} Hz, late {s["ticks_late"]} '
        f'({s["ticks_on_time_pct"]:.2f} % on time), tick compute p99 '
        f'{s["tick_compute_p99_ms"]:.2f} ms',
        f'  outputs           {Path(s.get("png", "-"))}, {s.get("bag", "no bag")}'
        f' ({s.get("bag_messages", 0)} messages), summary.json',
    ]))
    return {'reached': 0, 'interrupted': 1}.get(s['state'], 2)


if __name__ == '__main__':
    sys.exit(main())
