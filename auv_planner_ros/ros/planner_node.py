"""The machinery every planner node shares: inputs, the fixed-rate loop, outputs, diagnostics.

One :class:`PlannerNode` runs any registered planner (``core.planners``):

- a *reactive* planner (a ``StepperPlanner``: the hybrid, APF and its guided variants, the
  ST-Transformer) is rolled out ahead of the vehicle a few steps per tick by
  :class:`~auv_planner_ros.core.follower.SteppedReference` — the same law, step size and
  stagnation logic the benchmark runs — and re-anchored at the measured pose when odometry
  shows the vehicle off that trail (closed loop);
- a *one-shot* planner (A*, Theta*, RRT*, the metaheuristics) plans once on a worker thread,
  so the executor keeps answering while it searches.

Either way a pure-pursuit follower turns the reference into ``cmd_vel`` at ``rate_hz`` on a
``create_timer`` timer. The vehicle pose comes from fresh ``odom`` or, without it, from a
kinematic unicycle model fed with the node's own commands (``core.vehicle``).

Input handling, so that bad input never kills the node:

- ``map`` (reliable + transient_local, depth 1, the map_server profile) is converted and
  checked at once; a refused map is reported (``diagnostics``: ``last_error``) and the previous
  map, if any, stays in use. A new valid map resets the loop and replans to the current goal.
- ``goal_pose`` callbacks only store the latest message; the timer takes it (latest goal wins),
  so a flood of goals costs one validation per tick and never stalls the loop. A goal in another
  frame than the map's, off the map, in unsafe terrain or not connected to the start is refused
  with the reason and the current episode (if any) goes on.
- reachability is checked against the 4-connected components of the safe cells, which are
  exactly the components of the 8-connected no-corner-cutting graph the grid planners search.
- odometry is taken to be in the map frame (identity map -> odom, as in simulation); it counts
  as fresh for ``odom_timeout`` seconds.

Lateness of a tick is measured on the schedule the first tick anchors (the rcl timer keeps its
period grid): a tick starting more than ``late_fraction`` of a period after its slot, or a slot
skipped altogether, counts as late.
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
import enum
import math
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy import ndimage

from .conversions import odometry_to_grid, path_cdr, pose_to_grid, terrain_from_occupancy_grid
from .params import ParameterTable
from ..core.errors import AuvPlannerError, PlannerNotAvailable
from ..core.follower import FollowerConfig, PurePursuit, SteppedReference
from ..core.geometry import first_blocked_segment, segment_is_free
from ..core.params import param, param_specs
from ..core.planners import make_planner, planner_class
from ..core.planners.base import BasePlanner, check_endpoints, StepStatus
from ..core.terrain import Terrain
from ..core.vehicle import UnicycleModel, VehicleConfig

__all__ = ['PlannerNode', 'NodeConfig', 'State', 'MAP_QOS', 'run_node']

# Executed-track sampling (cells): chords of 0.5 cell on a 1-cell turn radius sag 0.03 cell,
# and a 1300-cell track stays a few thousand poses in `plan`.
TRACK_SPACING = 0.5

# What Nav2's map_server offers: late joiners get the last map.
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class State(enum.Enum):
    WAITING_FOR_MAP = 'waiting for map'
    WAITING_FOR_GOAL = 'waiting for goal'
    PLANNING = 'planning'
    RUNNING = 'running'
    REACHED = 'reached'
    STUCK = 'stuck'
    ERROR = 'error'


@dataclass(frozen=True)
class NodeConfig:
    """Node options (ROS parameters of every planner node; metres, seconds, radians)."""

    start: list = param([], '[x, y] or [x, y, yaw] start (metres, radians; map frame) of the '
                        'kinematic model, used when no odometry is fresh (empty: odometry '
                        'required)')
    tau: float = param(0.6, 'unsafe threshold on elevation = map cell value / 100', low=1e-3,
                       high=0.999)
    goal_tolerance: float = param(2.0, 'the goal counts as reached within this distance (m)',
                                  low=1e-3, high=1e6)
    rate_hz: float = param(20.0, 'control loop rate: one planner tick and one cmd_vel per '
                           'period (Hz)', low=0.1, high=1000.0)
    plan_rate_hz: float = param(2.0, 'rate of plan refreshes (Hz); 0 publishes only when a new '
                                'plan is made', low=0.0, high=100.0)
    max_surge: float = param(1.0, 'largest surge speed linear.x (m/s)', low=1e-3, high=100.0)
    max_yaw_rate: float = param(1.0, 'largest yaw rate angular.z (rad/s)', low=1e-3, high=20.0)
    max_surge_accel: float = param(1.0, 'surge acceleration limit of the vehicle model (m/s^2)',
                                   low=1e-3, high=1000.0)
    max_yaw_accel: float = param(4.0, 'yaw acceleration limit of the vehicle model (rad/s^2)',
                                 low=1e-3, high=1000.0)
    look_ahead: float = param(2.0, 'pure-pursuit look-ahead distance (m; at least one cell)',
                              low=1e-3, high=1e6)
    odom_timeout: float = param(0.5, 'odometry older than this (s) is stale; the node then '
                                'drives its kinematic model', low=1e-3, high=60.0)
    reanchor_distance: float = param(1.5, 'with odometry: re-anchor the reactive law at the '
                                     'measured pose when it is this far off the trail (m)',
                                     low=1e-3, high=1e6)
    time_scale: float = param(1.0, 'simulated seconds per wall second for the kinematic model '
                              '(demo: run faster than real time)', low=1e-3, high=1000.0)
    steps_per_tick: int = param(40, 'most reactive-law steps per tick (bounds the tick cost)',
                                low=1, high=100000)
    step_budget_ms: float = param(1.0, 'wall-time budget of the reactive-law steps of one tick '
                                  '(ms)', low=0.01, high=1000.0)
    predict_horizon: float = param(0.0, 'how far ahead of the vehicle the reactive law runs (m); '
                                   '0 = all the way to the goal', low=0.0, high=1e9)
    late_fraction: float = param(0.5, 'a tick starting more than this fraction of a period '
                                 'after its slot counts as late', low=0.01, high=10.0)
    seed: int = param(0, 'seed of the planner randomness', low=0, high=2 ** 31 - 1)
    frame_id: str = param('map', 'map frame, used when the map message has none')


@dataclass
class _Job:
    generation: int
    future: Future


@dataclass
class _Episode:
    generation: int
    goal: np.ndarray                    # cells
    start: np.ndarray                   # cells
    reference: SteppedReference | None = None
    path: np.ndarray | None = None      # one-shot plan, cells
    follower: PurePursuit | None = None
    plan_time_s: float = 0.0
    info: dict = field(default_factory=dict)
    t_start: float = 0.0


class _Track:
    """The executed track (cells), appended when the vehicle moved at least ``spacing``."""

    def __init__(self, spacing: float) -> None:
        self.spacing = spacing
        self._buf = np.zeros((256, 2))
        self.n = 0

    def clear(self) -> None:
        self.n = 0

    def add(self, p: np.ndarray, force: bool = False) -> None:
        if self.n and not force and math.hypot(*(p - self._buf[self.n - 1])) < self.spacing:
            return
        if self.n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self.n] = p
        self.n += 1

    @property
    def points(self) -> np.ndarray:
        return self._buf[:self.n]


def _percentiles(values) -> tuple[float, float, float]:
    if not values:
        return 0.0, 0.0, 0.0
    a = np.fromiter(values, dtype=np.float64)
    p50, p99 = np.percentile(a, [50, 99])
    return float(p50), float(p99), float(a.max())


class PlannerNode(Node):
    """A planner's ROS interface: ``map``/``goal_pose``/``odom`` in; ``plan``/``cmd_vel``/
    ``diagnostics`` out. Subclasses only choose the planner and the node name."""

    def __init__(self, planner_name: str, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.planner_name = planner_name
        self._planner_cls: type[BasePlanner] | None = None
        self._unavailable = ''
        self._build_error = ''
        try:
            self._planner_cls = planner_class(planner_name)
        except PlannerNotAvailable as e:
            self._unavailable = str(e)
        self.params = ParameterTable(self)
        self.params.declare(param_specs(NodeConfig))
        self.params.add_check('start', self._check_start)
        if self._planner_cls is not None:
            self.params.declare(param_specs(self._planner_cls.Config), prefix='planner.')
        self.params.on_change(self._on_params_changed)
        self.cfg: dict[str, Any] = self.params.values()

        self._lock = threading.Lock()         # guards the inbox fields below
        self._pending_goal: PoseStamped | None = None
        self._goals_received = 0
        self._goals_coalesced = 0
        self._odom: tuple[float, Odometry] | None = None

        self.terrain: Terrain | None = None
        self._labels: np.ndarray | None = None
        self._map_frame = self.cfg['frame_id']
        self.state = State.WAITING_FOR_MAP
        self.last_error = ''
        self._error_count = 0
        self._maps_received = 0
        self._maps_rejected = 0
        self._goals_rejected = 0
        self._generation = 0
        self._episode: _Episode | None = None
        self._job: _Job | None = None
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f'{node_name}_plan')
        self._planner: BasePlanner | None = None
        self._zero_sent = False
        self._warm = False

        self.model = UnicycleModel(self._vehicle_config())
        self._model_placed = False
        self._pose_source = 'none'
        self._yaw = 0.0
        self.track = _Track(TRACK_SPACING)
        self._unsafe_track_points = 0
        self._shield_slowdowns = 0

        # timing
        # wall time of each tick, and the CPU time this thread spent in it: on a loaded
        # machine the two differ by the time the scheduler gave to other processes
        self._tick_ms: deque[float] = deque(maxlen=4096)
        self._tick_cpu_ms: deque[float] = deque(maxlen=4096)
        self._ticks = 0
        self._ticks_late = 0
        self._ticks_skipped = 0
        self._t0: float | None = None
        self._last_slot = -1
        self._last_tick_wall: float | None = None
        self._cmd_count = 0
        self._plans_published = 0

        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.plan_pub = self.create_publisher(Path, 'plan', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(OccupancyGrid, 'map', self._on_map, MAP_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self._timer = self.create_timer(1.0 / self.cfg['rate_hz'], self._tick)
        self._plan_timer = None
        self._make_plan_timer()
        self.create_timer(1.0, self.publish_diagnostics)

        if self._unavailable:
            self._set_error(self._unavailable, state=State.ERROR)
        else:
            self._rebuild_planner()
        self.get_logger().info(f'{node_name}: planner {planner_name}, {self.cfg["rate_hz"]:g} Hz'
                               + (f' — {self._unavailable}' if self._unavailable else ''))

    # ------------------------------------------------------------------ parameters
    def _vehicle_config(self) -> VehicleConfig:
        c = self.cfg
        return VehicleConfig(max_surge=c['max_surge'], max_yaw_rate=c['max_yaw_rate'],
                             max_surge_accel=c['max_surge_accel'],
                             max_yaw_accel=c['max_yaw_accel'])

    @staticmethod
    def _check_start(v: list) -> str:
        if len(v) not in (0, 2, 3):
            return f'must be [], [x, y] or [x, y, yaw], got {len(v)} values'
        return ''

    def _rebuild_planner(self) -> bool:
        try:
            self._planner = make_planner(self.planner_name, **self.params.values('planner.'))
            return True
        except Exception as e:  # noqa: BLE001 — e.g. missing weights: report, keep serving
            self._build_error = (f'planner {self.planner_name} cannot be built: '
                                 f'{type(e).__name__}: {e}')
            self._set_error(self._build_error, state=State.ERROR)
            self._planner = None
            return False

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        self.cfg = self.params.values()
        if any(n in changed for n in ('rate_hz',)):
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / self.cfg['rate_hz'], self._tick)
            self._t0 = None
        if 'plan_rate_hz' in changed:
            self._make_plan_timer()
        if any(n in changed for n in ('max_surge', 'max_yaw_rate', 'max_surge_accel',
                                      'max_yaw_accel')):
            old = self.model.state
            self.model = UnicycleModel(self._vehicle_config())
            self.model.state = old
        if 'start' in changed and self.cfg['start'] and self.state not in (State.RUNNING,
                                                                           State.PLANNING):
            self._model_placed = False   # re-place the kinematic model at the new start
        if any(n.startswith('planner.') for n in changed) or 'seed' in changed:
            if self._rebuild_planner() and self._episode is not None:
                self._restart_episode('planner parameters changed')
        elif any(n in changed for n in ('tau',)) and self.terrain is not None:
            self._apply_terrain(self.terrain.with_tau(self.cfg['tau']))

    def _make_plan_timer(self) -> None:
        if self._plan_timer is not None:
            self.destroy_timer(self._plan_timer)
            self._plan_timer = None
        if self.cfg['plan_rate_hz'] > 0:
            self._plan_timer = self.create_timer(1.0 / self.cfg['plan_rate_hz'], self.publish_plan)

    # ------------------------------------------------------------------ inputs
    def _set_error(self, msg: str, *, state: State | None = None) -> None:
        self.last_error = msg
        self._error_count += 1
        if state is not None:
            self.state = state
        self.get_logger().warning(msg)

    def _on_map(self, msg: OccupancyGrid) -> None:
        self._maps_received += 1
        try:
            terrain = terrain_from_occupancy_grid(msg, tau=self.cfg['tau'])
        except (AuvPlannerError, ValueError) as e:
            self._maps_rejected += 1
            self._set_error(f'map rejected: {e}')
            self.publish_diagnostics()
            return
        self._map_frame = msg.header.frame_id or self.cfg['frame_id']
        self._apply_terrain(terrain)

    def _apply_terrain(self, terrain: Terrain) -> None:
        self.terrain = terrain
        self._labels = None
        if self._unavailable or self._planner is None:
            return   # stays in state error: the planner cannot run
        if self._episode is not None:
            self._restart_episode('new map')
        elif self.state in (State.WAITING_FOR_MAP, State.ERROR):
            self.state = State.WAITING_FOR_GOAL
        self.publish_diagnostics()

    def _on_goal(self, msg: PoseStamped) -> None:
        with self._lock:
            if self._pending_goal is not None:
                self._goals_coalesced += 1
            self._pending_goal = msg
            self._goals_received += 1

    def _on_odom(self, msg: Odometry) -> None:
        with self._lock:
            self._odom = (time.monotonic(), msg)

    # ------------------------------------------------------------------ episodes
    def _current_pose(self) -> tuple[np.ndarray | None, str]:
        """The vehicle position in cells and where it came from ('odom', 'model', '')."""
        assert self.terrain is not None
        with self._lock:
            od = self._odom
        if od is not None and time.monotonic() - od[0] <= self.cfg['odom_timeout']:
            try:
                p, yaw, u, r = odometry_to_grid(self.terrain, od[1])
                self._yaw = yaw
                w = self.terrain.to_world(p)
                self.model.state.x, self.model.state.y = float(w[0]), float(w[1])
                self.model.state.yaw = yaw
                self.model.state.surge, self.model.state.yaw_rate = u, r
                self._model_placed = True
                return p, 'odom'
            except ValueError as e:
                self._set_error(f'odometry ignored: {e}')
        if not self._model_placed:
            start = self.cfg['start']
            if len(start) not in (2, 3):
                return None, ''
            self._yaw = start[2] if len(start) == 3 else self._yaw
            self.model.reset(start[0], start[1], self._yaw)
            self._model_placed = True
        s = self.model.state
        return self.terrain.to_grid(np.array([s.x, s.y])), 'model'

    def _validate_goal(self, msg: PoseStamped) -> tuple[np.ndarray | None, str]:
        assert self.terrain is not None
        frame = msg.header.frame_id
        if frame != self._map_frame:
            return None, (f"goal frame '{frame}' is not the map frame '{self._map_frame}' "
                          '(no transform is applied)')
        try:
            g, _ = pose_to_grid(self.terrain, msg.pose)
        except ValueError as e:
            return None, f'goal {e}'
        wx, wy = float(msg.pose.position.x), float(msg.pose.position.y)
        if not self.terrain.in_bounds(g):
            h, w = self.terrain.shape
            o, r = self.terrain.origin, self.terrain.resolution
            return None, (f'goal ({wx:.2f}, {wy:.2f}) m is outside the map '
                          f'[{o[0]:.2f}, {o[0] + (w - 1) * r:.2f}] x '
                          f'[{o[1]:.2f}, {o[1] + (h - 1) * r:.2f}] m')
        if not self.terrain.is_safe_point(g):
            row, col = self.terrain.nearest_cell(g)
            return None, (f'goal ({wx:.2f}, {wy:.2f}) m is in unsafe terrain (cell {row}, {col}: '
                          f'elevation {self.terrain.elevation[row, col]:.2f} > tau '
                          f'{self.terrain.tau:.2f})')
        return g, ''

    def _reachability(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> str:
        if self._labels is None or self._labels.shape != terrain.shape:
            lab, _ = ndimage.label(~terrain.unsafe)  # 4-connectivity, see module docstring
            self._labels = lab
        lab = self._labels
        rs, cs = terrain.nearest_cell(start)
        rg, cg = terrain.nearest_cell(goal)
        if lab[rg, cg] != lab[rs, cs]:
            return ('goal is unreachable: no safe route connects it to the start (they lie in '
                    'different safe regions of the map)')
        return ''

    def _begin_episode(self, goal: np.ndarray, start: np.ndarray, why: str) -> None:
        assert self.terrain is not None and self._planner is not None
        self._generation += 1
        self._episode = _Episode(self._generation, goal.copy(), start.copy(),
                                 t_start=time.monotonic())
        self.state = State.PLANNING
        self._zero_sent = False
        self.track.clear()
        self.track.spacing = TRACK_SPACING
        self.track.add(start, force=True)
        self.get_logger().info(f'{why}: planning from ({start[0]:.2f}, {start[1]:.2f}) to '
                               f'({goal[0]:.2f}, {goal[1]:.2f}) (cells)')
        self._submit()

    def _submit(self) -> None:
        """Start the current episode's preparation unless the worker is still busy with an
        older one (then the timer submits it when that finishes: at most one job in flight,
        so a flood of goals cannot queue up work)."""
        ep = self._episode
        if ep is None or self.terrain is None or self._planner is None:
            return
        if self._job is not None and not self._job.future.done():
            return
        fut = self._worker.submit(self._prepare, self.terrain, self._planner, ep.start, ep.goal,
                                  self.cfg['seed'])
        self._job = _Job(ep.generation, fut)

    def _prepare(self, terrain: Terrain, planner: BasePlanner, start: np.ndarray,
                 goal: np.ndarray, seed: int) -> dict[str, Any]:
        """Worker thread: the expensive part of starting an episode."""
        if not self._warm:
            self._warm = True
            try:  # compile the planner's kernels here, not in the first control ticks
                planner.plan(Terrain(np.zeros((16, 16))), (2.0, 2.0), (13.0, 13.0), seed=0)
            except Exception:  # noqa: BLE001 — warm-up is best effort
                pass
        t0 = time.perf_counter()
        reason = check_endpoints(terrain, start, goal) or self._reachability(terrain, start, goal)
        if reason:
            return {'error': reason}
        if planner.reactive:
            stepper = planner.make_stepper()  # type: ignore[attr-defined]
            ref = SteppedReference(stepper, max_steps=int(planner.config.max_steps))
            ref.reset(terrain, start, goal, seed=seed)
            return {'reference': ref, 'time_s': time.perf_counter() - t0}
        res = planner.plan(terrain, start, goal, seed=seed)
        if not res.success:
            return {'error': f'{self.planner_name} found no path: {res.reason}',
                    'time_s': res.time_s}
        return {'path': res.path, 'time_s': res.time_s, 'info': res.info}

    def _restart_episode(self, why: str) -> None:
        ep = self._episode
        if ep is None or self.terrain is None:
            return
        pose, _ = self._current_pose()
        if pose is None:
            self._set_error(f'{why}: no start (neither fresh odometry nor parameter start)',
                            state=State.WAITING_FOR_GOAL)
            self._episode = None
            return
        if not self.terrain.in_bounds(ep.goal) or not self.terrain.is_safe_point(ep.goal):
            self._set_error(f'{why}: the current goal is off the map or in unsafe terrain there',
                            state=State.WAITING_FOR_GOAL)
            self._episode = None
            self._stop_once()
            return
        self._begin_episode(ep.goal, pose, why)

    def _adopt(self, result: dict[str, Any]) -> None:
        ep = self._episode
        assert ep is not None and self.terrain is not None
        if 'error' in result:
            self._goals_rejected += 1
            self._set_error(f'goal rejected: {result["error"]}', state=State.WAITING_FOR_GOAL)
            self._episode = None
            self._stop_once()
            self.publish_diagnostics()
            return
        res = self.terrain.resolution
        fcfg = FollowerConfig(
            look_ahead=max(self.cfg['look_ahead'] / res, 1.0),
            max_surge=self.cfg['max_surge'] / res, max_yaw_rate=self.cfg['max_yaw_rate'],
            goal_tolerance=min(0.5 * self.cfg['goal_tolerance'] / res, 0.5),
            turn_in_place_angle=0.6,
            slow_distance=max(2.0, 2.0 * self.cfg['max_surge'] / res))
        ep.follower = PurePursuit(fcfg)
        ep.plan_time_s = float(result.get('time_s', 0.0))
        ep.info = dict(result.get('info', {}))
        pose, _ = self._current_pose()
        if 'reference' in result:
            ep.reference = result['reference']
            ep.follower.set_path(ep.reference.points)
        else:
            path = np.asarray(result['path'], dtype=np.float64)
            if pose is not None and np.hypot(*(path[0] - pose)) > 1e-6:
                path = np.vstack([pose, path])
            ep.path = path
            ep.follower.set_path(path)
        self.state = State.RUNNING
        self.publish_plan()

    def _stop_once(self) -> None:
        if not self._zero_sent:
            self.cmd_pub.publish(Twist())
            self._cmd_count += 1
            self._zero_sent = True

    # ------------------------------------------------------------------ the loop
    def _tick(self) -> None:
        wall = time.perf_counter()
        cpu = time.thread_time()
        self._account_lateness(time.monotonic())
        try:
            self._tick_body(wall)
        except Exception as e:  # noqa: BLE001 — the loop must survive anything one tick does
            self._set_error(f'tick failed: {type(e).__name__}: {e}', state=State.ERROR)
            self._episode = None
            self._stop_once()
        self._tick_ms.append((time.perf_counter() - wall) * 1e3)
        self._tick_cpu_ms.append((time.thread_time() - cpu) * 1e3)

    def _account_lateness(self, now: float) -> None:
        """Late/skipped ticks against the timer's period grid.

        The grid's phase is learnt, not assumed: the first tick may itself be late, so the
        anchor moves earlier whenever a tick arrives before the slot it predicts.
        """
        period = 1.0 / self.cfg['rate_hz']
        self._ticks += 1
        if self._t0 is None:
            self._t0 = now
            self._last_slot = 0
            return
        slot = self._last_slot + 1
        delay = now - (self._t0 + slot * period)
        if delay < 0.0:
            self._t0 += delay
            delay = 0.0
        skipped = int(delay // period)
        if skipped:
            slot += skipped
            delay -= skipped * period
            self._ticks_skipped += skipped
        if skipped or delay > self.cfg['late_fraction'] * period:
            self._ticks_late += 1
        self._last_slot = slot

    def _tick_body(self, wall: float) -> None:
        dt_wall = 0.0 if self._last_tick_wall is None else wall - self._last_tick_wall
        self._last_tick_wall = wall
        if self.terrain is None:
            return
        with self._lock:
            goal_msg, self._pending_goal = self._pending_goal, None
        if self._planner is None:
            if goal_msg is not None:
                self._goals_rejected += 1
                self.last_error = ('goal rejected: the planner is not available: '
                                   f'{self._unavailable or self._build_error}')
                self.publish_diagnostics()
            return
        period = 1.0 / self.cfg['rate_hz']
        # the model advances first, by the time the last command has been in force
        with self._lock:
            od = self._odom
        fresh_odom = od is not None and time.monotonic() - od[0] <= self.cfg['odom_timeout']
        if not fresh_odom and self._model_placed and self._episode is not None:
            # a late tick is integrated over at most two periods (the horizon the command
            # shield checks): the model's time stretches rather than overshooting
            dt = min(dt_wall, 2.0 * period) * self.cfg['time_scale']
            self.model.step(self._last_cmd[0], self._last_cmd[1], dt)
        pose, source = self._current_pose()
        self._pose_source = source or 'none'
        if goal_msg is not None:
            self._take_goal(goal_msg, pose)
        ep = self._episode
        if ep is None:
            return
        if self.state is State.PLANNING:
            job = self._job
            if job is None:
                self._submit()
            elif job.future.done():
                self._job = None
                if job.generation != ep.generation:
                    self._submit()   # a newer goal or map superseded it
                else:
                    try:
                        self._adopt(job.future.result())
                    except Exception as e:  # noqa: BLE001 — a planner bug is reported
                        self._goals_rejected += 1
                        self._set_error(f'planning failed: {type(e).__name__}: {e}',
                                        state=State.ERROR)
                        self._episode = None
                        self._stop_once()
                        return
            if self.state is State.PLANNING:
                self._publish_cmd(0.0, 0.0)
                return
        if self.state is not State.RUNNING or pose is None:
            return
        self._drive(ep, pose, fresh_odom)

    def _take_goal(self, msg: PoseStamped, pose: np.ndarray | None) -> None:
        goal, reason = self._validate_goal(msg)
        if not reason and pose is None:
            reason = 'no start: neither fresh odometry nor parameter start [x, y] is set'
        if reason:
            self._goals_rejected += 1
            self._set_error(f'goal rejected: {reason}')
            if self.state in (State.REACHED, State.STUCK, State.ERROR) or self._episode is None:
                self.state = State.WAITING_FOR_GOAL
            self.publish_diagnostics()   # tell now, not at the next 1 Hz report
            return
        assert goal is not None and pose is not None
        self._begin_episode(goal, pose, 'new goal')

    def _drive(self, ep: _Episode, pose: np.ndarray, fresh_odom: bool) -> None:
        terrain = self.terrain
        assert terrain is not None and ep.follower is not None
        res = terrain.resolution
        f = ep.follower
        ref = ep.reference
        if ref is not None:
            if fresh_odom and f.length > 0:
                off = np.hypot(*(f.point_at(f.progress) - pose)) * res
                if off > self.cfg['reanchor_distance']:
                    f.set_path(ref.reanchor(pose))
            horizon = self.cfg['predict_horizon']
            lead = horizon / res if horizon > 0 else math.inf
            new = ref.advance(progress=f.progress, trail_length=f.length, lead=lead,
                              max_steps=self.cfg['steps_per_tick'],
                              time_budget=self.cfg['step_budget_ms'] * 1e-3)
            if new:
                f.extend(new)
        self.track.add(pose)
        if not terrain.is_safe_point(pose):
            self._unsafe_track_points += 1
        dist_goal = float(np.hypot(*(ep.goal - pose))) * res
        if dist_goal <= self.cfg['goal_tolerance']:
            self.track.add(pose, force=True)
            self.state = State.REACHED
            self._last_cmd = (0.0, 0.0)
            self._stop_once()
            self.publish_plan()
            self.publish_diagnostics()
            self.get_logger().info(f'goal reached: {dist_goal:.2f} m from it, '
                                   f'{time.monotonic() - ep.t_start:.1f} s')
            return
        blocked = terrain.unsafe_u8

        def line_free(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(segment_is_free(blocked, a[0], a[1], b[0], b[1]))

        cmd = f.command(pose, self.model.state.yaw, line_free=line_free)
        ref_done = ref is None or ref.done
        if cmd.done and ref_done:
            # the reference ended short of the goal: the law got stuck or ran out of steps
            why = 'the reactive law is stuck' if ref is not None and \
                ref.status is StepStatus.STUCK else 'the reference ends short of the goal'
            self.state = State.STUCK
            self._set_error(f'stuck: {why} ({dist_goal:.2f} m from the goal)')
            self._last_cmd = (0.0, 0.0)
            self._stop_once()
            self.publish_plan()
            return
        # follower units are cells; cmd_vel is metres
        u, r = self._shield(cmd.surge * res, cmd.yaw_rate, pose)
        self._publish_cmd(u, r)

    def _shield(self, surge: float, yaw_rate: float, pose: np.ndarray) -> tuple[float, float]:
        """Slow the command down until the arc it sweeps in the next two periods is free.

        Pure pursuit keeps the chord to its pursuit point free, but the vehicle moves on an arc,
        and a late tick holds the command longer: the predicted arc over two periods (the most
        the kinematic model integrates per tick) must pass the line-of-sight test, else the
        surge is halved (three times, then zero: turn in place, which sweeps nothing).
        """
        terrain = self.terrain
        assert terrain is not None
        if surge <= 0.0 or not terrain.is_safe_point(pose):
            return surge, yaw_rate
        horizon = 2.0 / self.cfg['rate_hz'] * self.cfg['time_scale']
        blocked = terrain.unsafe_u8
        for _ in range(3):
            arc = terrain.to_grid(self.model.predict(surge, yaw_rate, horizon))
            if first_blocked_segment(blocked, np.ascontiguousarray(arc)) < 0:
                return surge, yaw_rate
            surge *= 0.5
        self._shield_slowdowns += 1
        return 0.0, yaw_rate

    _last_cmd: tuple[float, float] = (0.0, 0.0)

    def _publish_cmd(self, surge: float, yaw_rate: float) -> None:
        u, r = self.model.clamp_command(surge, yaw_rate)
        self._last_cmd = (u, r)
        t = Twist()
        t.linear.x = u
        t.angular.z = r
        self.cmd_pub.publish(t)
        self._cmd_count += 1
        self._zero_sent = u == 0.0 and r == 0.0

    # ------------------------------------------------------------------ outputs
    def planned_points(self) -> np.ndarray:
        """Executed track followed by the rest of the reference (cells)."""
        ep = self._episode
        track = self.track.points
        if ep is None or ep.follower is None:
            return track
        f = ep.follower
        if self.state in (State.REACHED, State.STUCK):
            return track
        ref = f.path
        if len(ref) == 0:
            return track
        cum_idx = int(np.searchsorted(_cum(ref), f.progress, side='right'))
        rest = ref[cum_idx:]
        return np.vstack([track, rest]) if len(rest) else track

    def publish_plan(self) -> None:
        if self.terrain is None or self._episode is None or self.state is State.PLANNING:
            return
        pts = self.planned_points()
        if len(pts) == 0:
            return
        stamp = self.get_clock().now().to_msg()
        self.plan_pub.publish(path_cdr(self.terrain, pts, frame_id=self._map_frame,
                                       stamp=stamp))
        self._plans_published += 1

    def diagnostics_values(self) -> dict[str, str]:
        p50, p99, mx = _percentiles(self._tick_ms)
        ep = self._episode
        step_p99 = 0.0
        if ep is not None and ep.reference is not None and ep.reference.step_times:
            step_p99 = float(np.percentile(np.fromiter(ep.reference.step_times, float),
                                           99)) * 1e3
        ticks = max(self._ticks, 1)
        vals: dict[str, Any] = {
            'state': self.state.value,
            'planner': self.planner_name,
            'last_error': self.last_error,
            'errors': self._error_count,
            'rate_hz': f'{self.cfg["rate_hz"]:g}',
            'ticks': self._ticks,
            'ticks_late': self._ticks_late,
            'ticks_skipped': self._ticks_skipped,
            'ticks_on_time_pct': f'{100.0 * (1 - self._ticks_late / ticks):.2f}',
            'tick_compute_p50_ms': f'{p50:.3f}',
            'tick_compute_p99_ms': f'{p99:.3f}',
            'tick_compute_max_ms': f'{mx:.3f}',
            'tick_cpu_p99_ms': f'{_percentiles(self._tick_cpu_ms)[1]:.3f}',
            'law_step_p99_ms': f'{step_p99:.4f}',
            'cmd_vel_published': self._cmd_count,
            'plans_published': self._plans_published,
            'maps_received': self._maps_received,
            'maps_rejected': self._maps_rejected,
            'goals_received': self._goals_received,
            'goals_coalesced': self._goals_coalesced,
            'goals_rejected': self._goals_rejected,
            'pose_source': self._pose_source,
            'track_unsafe_points': self._unsafe_track_points,
            'shield_stops': self._shield_slowdowns,
        }
        if self.terrain is not None and self._model_placed:
            ms = self.model.state
            vals['position_m'] = f'{ms.x:.3f} {ms.y:.3f}'
            vals['yaw_rad'] = f'{ms.yaw:.3f}'
        if self.terrain is not None:
            vals['map'] = (f'{self.terrain.width}x{self.terrain.height} @ '
                           f'{self.terrain.resolution:g} m, tau {self.terrain.tau:g}')
            vals['map_origin_m'] = '{:.3f} {:.3f}'.format(*self.terrain.origin)
        if ep is not None:
            res = self.terrain.resolution if self.terrain is not None else 1.0
            vals['goal_m'] = ' '.join(f'{v:.2f}' for v in self.terrain.to_world(ep.goal)) \
                if self.terrain is not None else ''
            vals['plan_time_s'] = f'{ep.plan_time_s:.4f}'
            vals['track_length_m'] = f'{_length(self.track.points) * res:.3f}'
            if ep.reference is not None:
                vals['law_steps'] = ep.reference.steps
                vals['reanchors'] = ep.reference.reanchors
            if self.track.n:
                d = float(np.hypot(*(self.track.points[-1] - ep.goal))) * res
                vals['distance_to_goal_m'] = f'{d:.3f}'
            vals['episode_time_s'] = f'{time.monotonic() - ep.t_start:.3f}'
        return {k: str(v) for k, v in vals.items()}

    def publish_diagnostics(self) -> None:
        vals = self.diagnostics_values()
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: {self.planner_name} planner'
        st.hardware_id = self.planner_name
        if self.state is State.ERROR:
            st.level = DiagnosticStatus.ERROR
        elif self.state is State.STUCK or (self.last_error and self.state in (
                State.WAITING_FOR_GOAL, State.WAITING_FOR_MAP)):
            st.level = DiagnosticStatus.WARN
        else:
            st.level = DiagnosticStatus.OK
        st.message = self.state.value + (f': {self.last_error}' if self.last_error else '')
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)

    def destroy_node(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()


def _cum(path: np.ndarray) -> np.ndarray:
    s = np.zeros(len(path))
    if len(path) > 1:
        np.cumsum(np.hypot(*np.diff(path, axis=0).T), out=s[1:])
    return s


def _length(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0


def run_node(node_factory, args: list[str] | None = None) -> int:
    """The Jazzy entry-point idiom: init, spin, clean shutdown on Ctrl-C or external shutdown."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
