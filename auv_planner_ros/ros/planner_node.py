"""The ROS side every planner node shares: parameters, input callbacks, publishing.

One :class:`PlannerNode` runs any registered planner (``core.planners``). The episode itself
— goals, preparation off the control thread, driving, the surge limiter — is the ROS-free
:class:`~auv_planner_ros.core.episode.EpisodeController`; this module converts messages to
core values at the edge, calls the controller from a ``create_timer`` timer at ``rate_hz`` and
publishes what it returns (``cmd_vel``, ``plan``, ``diagnostics``).

Input handling, so that bad input never kills the node:

- ``map`` (reliable + transient_local, depth 1, the map_server profile) is converted and
  checked at once; a refused map is reported and the previous map, if any, stays in use. A
  map identical to the one in use (same grid, geometry, values) changes nothing.
- ``goal_pose`` callbacks only store the latest message; the timer takes it (latest goal wins),
  so a flood of goals costs one validation per tick and never stalls the loop.
- ``odom`` is validated field by field on arrival (``core.pose_source``); a rejected message
  never reaches the vehicle model, is counted and reported at most once per second. Odometry
  is taken to be in the map frame (identity map -> odom, as in simulation).
- a parameter set is validated as a whole before it is accepted: each value on its own, then
  the planner built from the new planner constants (the planner config's own cross-field
  rules, a weights file that loads).
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
import ctypes
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .conversions import (convert_map, goal_request, map_from_cdr, map_key,
                          odometry_fields, path_cdr)
from .currents_input import CurrentsInput
from .map_take import NeverExecuted, SerializedTake
from .params import ParameterTable
from ..core.episode import EpisodeController
from ..core.episode_maps import prepare_terrain
from ..core.episode_types import State, TickOutput
from ..core.errors import AuvPlannerError, MapFormatError, OdometryError, PlannerNotAvailable
from ..core.node_config import DriveOptions, node_param_specs, NodeConfig, VEHICLE_OPTIONS
from ..core.node_diagnostics import diagnostic_level, diagnostic_message, diagnostic_values
from ..core.params import param_specs
from ..core.planners import make_planner, planner_class
from ..core.planners.base import BasePlanner
from ..core.pose_source import validate_odometry
from ..core.tick_stats import TickStats
from ..core.vehicle import VehicleConfig

__all__ = ['PlannerNode', 'NodeConfig', 'State', 'MAP_QOS', 'run_node', 'node_param_specs']

# What Nav2's map_server offers: late joiners get the last map.
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# How often the map thread looks for a new map when it takes maps itself (map_take), and how
# long a goal that arrives before any map waits for one taken meanwhile (s).
MAP_POLL_S = 0.01
FIRST_MAP_GRACE_S = 0.1

_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
           'error': DiagnosticStatus.ERROR}


# glibc's M_MMAP_THRESHOLD: blocks at least this large are mapped on their own.
_M_MMAP_THRESHOLD = -3
_MMAP_FROM = 1 << 20


def _map_large_blocks() -> None:
    """Have glibc serve blocks of 1 MiB and more (grids, messages) by their own mappings, so
    a freed map goes back to the system at once. By default the threshold rises to the size
    of the first such block freed (up to 32 MiB), after which 16 MB grids come from the
    threads' arenas, which keep freed memory: a node under map churn then held a replaced map
    beside the one in use. Elsewhere than glibc this does nothing."""
    try:
        ctypes.CDLL(None).mallopt(_M_MMAP_THRESHOLD, _MMAP_FROM)
    except (OSError, AttributeError):
        pass


class PlannerNode(Node):
    """A planner's ROS interface: ``map``/``goal_pose``/``odom`` in; ``plan``/``cmd_vel``/
    ``diagnostics`` out. Subclasses only choose the planner and the node name."""

    # Terrain fields (cached properties) the planner reads on every plan: computed on the map
    # thread while no episode runs, so the goal that follows does not wait for them
    MAP_FIELDS: tuple[str, ...] = ()

    def __init__(self, planner_name: str, node_name: str, **kwargs: Any) -> None:
        _map_large_blocks()
        super().__init__(node_name, **kwargs)
        self.planner_name = planner_name
        self._planner_cls: type[BasePlanner] | None = None
        unavailable = ''
        try:
            self._planner_cls = planner_class(planner_name)
        except PlannerNotAvailable as e:
            unavailable = str(e)
        self.params = ParameterTable(self)
        self.params.declare(node_param_specs())
        self.params.add_check('start', self._check_start)
        if self._planner_cls is not None:
            self.params.declare(param_specs(self._planner_cls.Config), prefix='planner.')
        self.params.add_set_check(self._check_planner_set)
        self.params.on_change(self._on_params_changed)
        self.cfg: dict[str, Any] = self.params.values()
        self._candidate: tuple[dict, BasePlanner] | None = None

        log = self.get_logger()
        self.ctrl = EpisodeController(DriveOptions.from_values(self.cfg), self._vehicle_config(),
                                      warn=log.warning, info=log.info,
                                      worker_name=f'{node_name}_plan')
        self.ctrl.warm_up = bool(self.cfg['warm_up'])
        self.ctrl.map_frame = self.cfg['frame_id']
        self.stats = TickStats()
        self._pending_goal: PoseStamped | None = None
        self._pending_goal_t = 0.0
        self._counters = {'maps_received': 0, 'maps_rejected': 0, 'goals_received': 0,
                          'goals_coalesced': 0, 'cmd_vel_published': 0, 'plans_published': 0}
        self._last_map: bytes | None = None     # digest of the newest map converted
        self._map_in_use: bytes | None = None
        self._map_jobs: deque[Future] = deque()
        self._map_worker = ThreadPoolExecutor(max_workers=1,
                                              thread_name_prefix=f'{node_name}_map')
        self._map_take: SerializedTake | None = None
        self._map_stop = threading.Event()
        self._map_thread: threading.Thread | None = None
        self._odom_warned = (0.0, 0)

        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.plan_pub = self.create_publisher(Path, 'plan', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # serialised: the map thread decodes it (conversions.occupancy_grid_from_cdr); where
        # rcl can be bound the map thread also takes it, without the interpreter lock
        # (map_take), else the executor does and hands it over (_on_map)
        take_here = SerializedTake.available()
        map_sub = self.create_subscription(
            OccupancyGrid, 'map', self._on_map, MAP_QOS, raw=True,
            callback_group=NeverExecuted() if take_here else None)
        if take_here:
            self._map_take = SerializedTake(map_sub)
            self._map_thread = threading.Thread(target=self._take_maps, daemon=True,
                                                name=f'{node_name}_map_take')
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.currents = CurrentsInput(self, self.ctrl.currents, self.ctrl.errors.report)
        self._timer = self.create_timer(1.0 / self.cfg['rate_hz'], self._tick)
        self._plan_timer = None
        self._make_plan_timer()
        self.create_timer(1.0, self.publish_diagnostics)
        if unavailable:
            self._emit(self.ctrl.set_planner(None, unavailable))
        else:
            self._emit(self._rebuild_planner())
        log.info(f'{node_name}: planner {planner_name}, {self.cfg["rate_hz"]:g} Hz'
                 + (f' — {unavailable}' if unavailable else ''))
        if self._map_thread is not None:
            self._map_thread.start()

    # ------------------------------------------------------------------ read-only views
    @property
    def state(self) -> State:
        return self.ctrl.state

    @property
    def last_error(self) -> str:
        return self.ctrl.errors.last

    @property
    def terrain(self):
        return self.ctrl.terrain

    @property
    def track(self):
        return self.ctrl.track

    # ------------------------------------------------------------------ parameters
    def _vehicle_config(self) -> VehicleConfig:
        return VehicleConfig(**{k: self.cfg[k] for k in VEHICLE_OPTIONS})

    @staticmethod
    def _check_start(v: list) -> str:
        if len(v) not in (0, 2, 3):
            return f'must be [], [x, y] or [x, y, yaw], got {len(v)} values'
        return ''

    def _check_planner_set(self, batch: dict[str, Any]) -> str:
        """The planner built from the new constants: its config's own checks decide."""
        if self._planner_cls is None or not any(n.startswith('planner.') for n in batch):
            return ''
        values = self.params.values('planner.')
        values.update({n[len('planner.'):]: v for n, v in batch.items()
                       if n.startswith('planner.')})
        try:
            self._candidate = (values, make_planner(self.planner_name, **values))
        except Exception as e:  # noqa: BLE001 — any build failure refuses the set
            return f'planner {self.planner_name} cannot be built: {type(e).__name__}: {e}'
        return ''

    def _rebuild_planner(self) -> TickOutput:
        values = self.params.values('planner.')
        cand, self._candidate = self._candidate, None
        if cand is not None and cand[0] == values:
            return self.ctrl.set_planner(cand[1])
        try:
            return self.ctrl.set_planner(make_planner(self.planner_name, **values))
        except Exception as e:  # noqa: BLE001 — e.g. missing weights: report, keep serving
            return self.ctrl.set_planner(None, f'planner {self.planner_name} cannot be built: '
                                               f'{type(e).__name__}: {e}')

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        self.cfg = self.params.values()
        ctrl = self.ctrl
        ctrl.options = DriveOptions.from_values(self.cfg)
        if 'rate_hz' in changed:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / self.cfg['rate_hz'], self._tick)
            self.stats.restart_schedule()
        if 'plan_rate_hz' in changed:
            self._make_plan_timer()
        if any(n in changed for n in VEHICLE_OPTIONS):
            ctrl.pose_source.set_vehicle(self._vehicle_config())
        if 'start' in changed and self.cfg['start'] and ctrl.state not in (State.RUNNING,
                                                                           State.PLANNING):
            ctrl.pose_source.unplace()   # re-place the kinematic model at the new start
        if any(n.startswith('planner.') for n in changed) or 'seed' in changed:
            self._emit(self._rebuild_planner())
        elif 'tau' in changed and ctrl.terrain is not None:
            self._emit(ctrl.set_terrain(ctrl.terrain.with_tau(self.cfg['tau']), ctrl.map_frame))

    def _make_plan_timer(self) -> None:
        if self._plan_timer is not None:
            self.destroy_timer(self._plan_timer)
            self._plan_timer = None
        if self.cfg['plan_rate_hz'] > 0:
            self._plan_timer = self.create_timer(1.0 / self.cfg['plan_rate_hz'], self.publish_plan)

    # ------------------------------------------------------------------ inputs
    def _on_map(self, msg: OccupancyGrid | bytes) -> None:
        """Everything proportional to the map's size — decoding the message, comparing it
        with the last one, converting it, the masks and components every goal reads — runs on
        the map thread; the first tick after it is done adopts the result."""
        self._counters['maps_received'] += 1
        # a map still queued is superseded by this one: only the newest is converted
        self._map_jobs = deque(j for j in self._map_jobs if not j.cancel())
        self._map_jobs.append(self._map_worker.submit(
            self._convert, msg, self.cfg['tau'], self.cfg['frame_id']))

    def _take_maps(self) -> None:
        """The map thread when it takes the maps itself (:mod:`.map_take`): the newest map
        is taken, converted here and handed to the next tick as a finished job."""
        take = self._map_take
        assert take is not None
        while not self._map_stop.wait(MAP_POLL_S):
            try:
                raw = take.take()
            except Exception:  # noqa: BLE001 — InvalidHandle: the node is being destroyed
                return
            if raw is None:
                continue
            self._counters['maps_received'] = take.taken
            job: Future = Future()
            job.set_running_or_notify_cancel()
            self._map_jobs.append(job)
            try:
                job.set_result(self._convert(raw, self.cfg['tau'], self.cfg['frame_id']))
            except Exception as e:  # noqa: BLE001 — reported by the tick that adopts it
                job.set_exception(e)
            # the terrain holds a copy of the cells: the 16 MB buffer waits for no one
            del raw
            take.release()

    def _convert(self, msg: Any, tau: float, frame: str) -> tuple:
        """(terrain | None, frame, error, digest, plan check) on the map thread, from a map
        or its CDR bytes; terrain and error both empty: the same map as the last one
        converted (identical content changes nothing)."""
        cells = None
        if not isinstance(msg, OccupancyGrid):
            try:
                msg, cells = map_from_cdr(msg)
            except MapFormatError as e:
                return None, frame, str(e), None, None
        frame = msg.header.frame_id or frame
        key = map_key(msg, cells)
        if key == self._last_map:
            return None, frame, '', key, None
        self._last_map = key
        terrain, frame, error = convert_map(msg, tau=tau, frame=frame, cells=cells)
        if terrain is None:
            self._last_map = self._map_in_use   # the same bad map again is reported again
            return None, frame, error, key, None
        prepare_terrain(terrain)
        if self.ctrl.active is None and self.ctrl.pending is None:
            for name in self.MAP_FIELDS:
                getattr(terrain, name)
        # whether it touches the plan followed now: read at adoption while it still holds
        return terrain, frame, error, key, self.ctrl.check_plan(terrain)

    def _adopt_map(self) -> TickOutput:
        out = TickOutput()
        jobs = self._map_jobs
        while jobs and jobs[0].done():
            terrain, frame, error, key, check = jobs.popleft().result()
            if error:
                self._counters['maps_rejected'] += 1
                out = out.merge(self.ctrl.fail(f'map rejected: {error}'))
            elif terrain is not None:
                self._map_in_use = key
                out = out.merge(self.ctrl.set_terrain(terrain, frame, check))
        return out

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._pending_goal is not None:
            self._counters['goals_coalesced'] += 1
        self._pending_goal = msg
        self._pending_goal_t = time.monotonic()
        self._counters['goals_received'] += 1

    def _take_goal(self) -> PoseStamped | None:
        """The goal received since the last tick. While the first map is still being
        converted the goal waits for it: that map has been received, so the goal is not one
        sent before any map (those are refused). A map thread that takes maps itself looks
        for them every MAP_POLL_S: a first goal gives it FIRST_MAP_GRACE_S to do so."""
        if self.ctrl.terrain is None and (self._map_jobs or (
                self._map_take is not None and self._pending_goal is not None
                and time.monotonic() - self._pending_goal_t < FIRST_MAP_GRACE_S)):
            return None
        goal, self._pending_goal = self._pending_goal, None
        return goal

    def _on_odom(self, msg: Odometry) -> None:
        now = time.monotonic()
        src = self.ctrl.pose_source
        try:
            src.offer(now, validate_odometry(*odometry_fields(msg), terrain=self.ctrl.terrain))
        except OdometryError as e:
            src.reject(now, str(e))
            t_warn, n_warned = self._odom_warned
            if now - t_warn >= 1.0:   # once per second, not per message
                self.ctrl.errors.report(f'odometry rejected ({src.rejected - n_warned} since '
                                        f'the last report): {e}')
                self._odom_warned = (now, src.rejected)

    # ------------------------------------------------------------------ the loop
    def _tick(self) -> None:
        wall = time.perf_counter()
        cpu = time.thread_time()
        now = time.monotonic()
        self.stats.tick_started(now, period=1.0 / self.cfg['rate_hz'],
                                late_fraction=self.cfg['late_fraction'])
        try:
            out = self._adopt_map()
            self.currents.update(self.ctrl.terrain)
            goal = self._take_goal()
            out = out.merge(self.ctrl.tick(now, None if goal is None else goal_request(goal)))
        except Exception as e:  # noqa: BLE001 — the loop must survive anything one tick does
            out = self.ctrl.fail(f'tick failed: {type(e).__name__}: {e}', State.ERROR)
        self._emit(out)
        self.stats.tick_finished((time.perf_counter() - wall) * 1e3,
                                 (time.thread_time() - cpu) * 1e3)

    # ------------------------------------------------------------------ outputs
    def _emit(self, out: TickOutput) -> None:
        if out.command is not None:
            t = Twist()
            t.linear.x, t.angular.z = out.command
            self.cmd_pub.publish(t)
            self._counters['cmd_vel_published'] += 1
        if out.plan:
            self.publish_plan()
        if out.diagnostics:
            self.publish_diagnostics()

    def publish_plan(self) -> None:
        c = self.ctrl
        if c.terrain is None or c.active is None or c.state is State.PLANNING:
            return
        pts = c.planned_points()
        if len(pts) == 0:
            return
        self.plan_pub.publish(path_cdr(c.terrain, pts, frame_id=c.map_frame,
                                       stamp=self.get_clock().now().to_msg()))
        self._counters['plans_published'] += 1

    def diagnostics_values(self) -> dict[str, str]:
        return diagnostic_values(self.ctrl, self.stats, planner=self.planner_name,
                                 counters=self._counters)

    def publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: {self.planner_name} planner'
        st.hardware_id = self.planner_name
        st.level = _LEVELS[diagnostic_level(self.ctrl)]
        st.message = diagnostic_message(self.ctrl)
        st.values = [KeyValue(key=k, value=v) for k, v in self.diagnostics_values().items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)

    def destroy_node(self) -> None:
        self._map_stop.set()
        if self._map_thread is not None and self._map_thread.is_alive():
            self._map_thread.join(10.0)
        if self._map_take is not None and not (self._map_thread and
                                               self._map_thread.is_alive()):
            self._map_take.close()
        self._map_worker.shutdown(wait=False, cancel_futures=True)
        self.ctrl.shutdown()
        super().destroy_node()


def run_node(node_factory, args: list[str] | None = None) -> int:
    """The Jazzy entry-point idiom: init, spin, clean shutdown on Ctrl-C or external shutdown.
    A bad ``-p`` value ends start-up with one line on stderr and exit status 2."""
    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (AuvPlannerError, InvalidParameterTypeException, InvalidParameterValueException) as e:
        print(f'{sys.argv[0].rsplit("/", 1)[-1]}: error: bad parameter: '
              + ' '.join(str(e).split()), file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
