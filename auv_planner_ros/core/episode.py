"""A planner node's episode, without ROS: goals in, (surge, yaw rate) out.

:class:`EpisodeController` is the state machine every planner node runs (``ros.planner_node``
only converts messages and publishes what it returns):

- a goal (world metres, map frame) is checked at once — frame, on the map, safe — and then
  *prepared* off the control thread (:func:`prepare_episode`: reachability, then either a
  one-shot search or the reset of a reactive law). The result is typed: failed, reactive or
  one-shot. While a new goal is prepared, a running episode keeps running; a refused goal,
  whatever the reason, leaves it running;
- goals are kept in world coordinates and re-projected onto every new map; a goal that is off
  or unsafe on the new map ends the episode with the reason;
- each tick drives the pose (:mod:`.pose_source`) along the reference with pure pursuit: a
  reactive law is rolled out ahead of the vehicle (``SteppedReference``) and re-anchored at
  the measured pose when odometry shows the vehicle off the trail; the command then passes
  the :class:`~.surge_limiter.SurgeLimiter`;
- every stop (reached, stuck, error, refused restart) sends one zero twist.

Maps: :mod:`.episode_maps` (reachability, what a map change means for the plan).
"""
from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
import dataclasses
from dataclasses import dataclass, field
import math
import time

import numpy as np

from .current_drive import CurrentsLink
from .episode_maps import (MAP_MARGIN, plan_affected, PlanCheck, prepare_terrain,
                           Reachability, safe_components, same_geometry)
from .episode_prepare import ErrorLog, follower_config, Log, prepare_episode
from .episode_types import (GoalRequest, OneShotPrepared, Prepared,
                            PrepareFailed, ReactivePrepared, State, TickOutput, Track)
from .follower import PurePursuit, SteppedReference
from .geometry import arc_lengths, segment_is_free
from .node_config import DriveOptions
from .planners.base import BasePlanner, StepStatus
from .pose_source import Pose, PoseSource
from .surge_limiter import SurgeLimiter
from .terrain import Terrain
from .vehicle import VehicleConfig
from .warmup import freeze_heap, warm_drive, warm_up

__all__ = ['EpisodeController', 'Episode', 'Reachability', 'prepare_episode', 'ErrorLog',
           'follower_config', 'same_geometry', 'plan_affected', 'prepare_terrain',
           'safe_components', 'TRACK_SPACING', 'MAP_MARGIN']

# Longest simulated step of the control law on the kinematic model (s): at a large
# time_scale one tick covers seconds of simulated time, and pure pursuit run once per tick
# would overshoot its look-ahead; the tick runs the law in steps of at most this.
CONTROL_DT = 0.1

# Executed-track sampling (cells): chords of 0.5 cell on a 1-cell turn radius sag 0.03 cell,
# and a 1300-cell track stays a few thousand poses in `plan`.
TRACK_SPACING = 0.5


@dataclass
class Episode:
    generation: int
    goal_world: np.ndarray              # map frame, metres
    goal: np.ndarray                    # cells of the terrain it was prepared on
    start: np.ndarray                   # cells
    why: str
    reference: SteppedReference | None = None
    path: np.ndarray | None = None      # one-shot plan, cells
    follower: PurePursuit | None = None
    plan_time_s: float = 0.0
    plan_cpu_s: float = 0.0
    info: dict = field(default_factory=dict)
    t_start: float = 0.0
    keep_track: bool = False            # a re-plan of the running goal: the track goes on
    # a reactive law rolled out to its end (it is then followed as a path, its stepper
    # released): the steps it took, its step-time p99 (ms) and how it ended
    law_steps: int = 0
    law_step_p99_ms: float = 0.0
    law_status: StepStatus | None = None
    adopted_at: float = math.nan        # time.monotonic() when it became the followed one


@dataclass
class _Job:
    generation: int
    future: Future
    terrain: Terrain
    goal_world: np.ndarray


class EpisodeController:
    """Goals, map changes and ticks in; commands and what to publish out (see module doc)."""

    def __init__(self, options: DriveOptions, vehicle: VehicleConfig, *, warn: Log,
                 info: Log, worker_name: str = 'episode') -> None:
        self.options = options
        self.pose_source = PoseSource(vehicle)
        self.errors = ErrorLog(warn)
        self._info = info
        self.state = State.WAITING_FOR_MAP
        self.terrain: Terrain | None = None
        self.map_frame = 'map'
        self.planner: BasePlanner | None = None
        self.unavailable = ''
        self.active: Episode | None = None
        self.pending: Episode | None = None
        self.track = Track(TRACK_SPACING)
        self.limiter = SurgeLimiter()
        self.goals_rejected = 0
        self.unsafe_track_points = 0
        self.replans = 0        # re-plans of a running goal (changed map, off the plan, ...)
        self.maps_kept = 0      # changed maps adopted without re-planning (plan unaffected)
        self.warm_up = True
        self._generation = 0
        self._job: _Job | None = None
        self._reach = Reachability()
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=worker_name)
        self._warm_job: Future | None = None
        self._last_cmd = (0.0, 0.0)
        self._zero_sent = False
        self.currents = CurrentsLink()   # ocean currents on the map grid, if any

    # ------------------------------------------------------------------ configuration
    def set_planner(self, planner: BasePlanner | None, reason: str = '') -> TickOutput:
        """A (re)built planner, or None with the reason it cannot run (state error)."""
        self.planner = planner
        self.unavailable = reason
        if planner is None:
            return self.fail(reason, State.ERROR)
        if self.warm_up:
            # kernels compile on the worker now, before any goal: the first goal after start
            # costs what any later goal costs (episode jobs queue behind it)
            self._warm_job = self._worker.submit(self._warm, planner)
        if self.state is State.ERROR:
            self.errors.clear()
            self.state = State.WAITING_FOR_GOAL if self.terrain is not None \
                else State.WAITING_FOR_MAP
        return self.restart('planner parameters changed')

    def check_plan(self, terrain: Terrain) -> PlanCheck | None:
        """What a new map means for the plan followed now (:class:`PlanCheck`), or None when
        nothing is followed on this grid: run it where the map is converted, so the tick that
        adopts the map (:meth:`set_terrain`) does not pay for it."""
        old, ep = self.terrain, self.active
        f = ep.follower if ep is not None else None
        if old is None or ep is None or ep.path is None or f is None or \
                not same_geometry(old, terrain):
            return None
        return PlanCheck(old, ep, plan_affected(old, terrain, self._remaining(ep), ep.goal))

    def set_terrain(self, terrain: Terrain, frame: str,
                    check: PlanCheck | None = None) -> TickOutput:
        """Adopt a (valid) map. A plan followed on the same grid is kept unless the map
        changed near the rest of it (:func:`plan_affected`, or ``check`` made for this map
        while it still holds); then, or on another grid, the goal is re-planned from the
        current pose (on the same grid the vehicle keeps following the old plan until the new
        one is ready)."""
        old = self.terrain
        self.terrain = terrain
        self.map_frame = frame
        if self.planner is None:
            return TickOutput(diagnostics=True)   # stays in state error: it cannot plan
        current = self.pending or self.active
        ep = self.active
        if old is not None and ep is not None and not same_geometry(old, terrain):
            self.active = None   # its cells mean other places on this grid
            self.state = State.PLANNING
        elif (old is not None and ep is not None and self.pending is None
              and ep.path is not None and ep.follower is not None
              and not self._affected(old, terrain, ep, check)):
            self.maps_kept += 1
            return TickOutput(diagnostics=True)
        if current is not None:
            return self.restart('new map', current).merge(TickOutput(diagnostics=True))
        if self.state in (State.WAITING_FOR_MAP, State.ERROR):
            self.state = State.WAITING_FOR_GOAL
        return TickOutput(diagnostics=True)

    def _affected(self, old: Terrain, terrain: Terrain, ep: Episode,
                  check: PlanCheck | None) -> bool:
        if check is not None and check.holds(old, ep):
            return check.affected
        return plan_affected(old, terrain, self._remaining(ep), ep.goal)

    def fail(self, msg: str, state: State | None = None) -> TickOutput:
        """Report an error; entering ``error`` stops the vehicle (one zero twist)."""
        self.errors.report(msg)
        out = TickOutput(diagnostics=True)
        if state is not None:
            self.state = state
        if state is State.ERROR:
            self.active = self.pending = None
            out = out.merge(self._stop())
        return out

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float, goal: GoalRequest | None) -> TickOutput:
        """One control period at monotonic time ``now``, with the goal received since the
        last tick (if any)."""
        if self.terrain is None:
            if goal is not None:
                return self._refuse_goal('no map has been received yet')
            return TickOutput()
        o = self.options
        self.pose_source.update(now, timeout=o.node.odom_timeout, start=o.node.start)
        pose = self.pose_source.pose(now, o.node.odom_timeout)
        out = TickOutput()
        if goal is not None:
            out = out.merge(self._take_goal(goal, pose))
        out = out.merge(self._poll(pose))
        if self.state is State.PLANNING:
            if pose is not None and pose.source == 'model':
                self.pose_source.integrate(self._last_cmd, self.sim_dt)
            return out.merge(self._command(0.0, 0.0))
        if self.state is not State.RUNNING or self.active is None:
            return out
        blind = self.pose_source.blind_reason(now, o.node.odom_timeout)
        if pose is None or blind:
            why = blind or 'no pose: odometry is stale and no start is set'
            return out.merge(self._end(State.STUCK, f'stuck: {why}'))
        if pose.source == 'odom':
            return out.merge(self._drive(self.active, pose, 2.0 * self.sim_dt))
        # the model: one period of simulated time per tick, whatever the wall clock did, so
        # the track depends on the seed and the options only, never on the machine's timing
        n = max(1, math.ceil(self.sim_dt / CONTROL_DT - 1e-9))
        h = self.sim_dt / n
        for _ in range(n):
            pose = self.pose_source.integrate(self._last_cmd, h)
            assert pose is not None
            step = self._drive(self.active, pose, 2.0 * h)
            out = out.merge(step)
            if self.state is not State.RUNNING:
                break
        return out

    @property
    def warm_state(self) -> str:
        """'off', 'running' or 'done': the start-up warm-up of the kernels and the model."""
        job = self._warm_job
        return 'off' if job is None else 'done' if job.done() else 'running'

    @property
    def sim_dt(self) -> float:
        """Simulated seconds the kinematic model advances per tick."""
        return self.options.period * self.options.node.time_scale

    def _command(self, surge: float, yaw_rate: float) -> TickOutput:
        u, r = self.pose_source.model.clamp_command(surge, yaw_rate)
        self._last_cmd = (u, r)
        self._zero_sent = u == 0.0 and r == 0.0
        return TickOutput(command=(u, r))

    def _stop(self) -> TickOutput:
        self._last_cmd = (0.0, 0.0)
        if self._zero_sent:
            return TickOutput()
        return self._command(0.0, 0.0)

    def _end(self, state: State, msg: str = '') -> TickOutput:
        """The active episode ends in ``state`` (reached/stuck): one zero twist, final plan."""
        self.state = state
        if msg:
            self.errors.report(msg)
        return self._stop().merge(TickOutput(plan=True, diagnostics=True))

    # ------------------------------------------------------------------ goals
    def goal_reason(self, goal: GoalRequest, terrain: Terrain) -> tuple[np.ndarray | None, str]:
        """The goal in cells, or why it is refused on this map."""
        if goal.frame != self.map_frame:
            return None, (f"goal frame '{goal.frame}' is not the map frame '{self.map_frame}' "
                          '(no transform is applied)')
        wx, wy = goal.x, goal.y
        if not (math.isfinite(wx) and math.isfinite(wy)):
            return None, f'goal pose position is not finite: ({wx}, {wy})'
        g = terrain.to_grid(np.array([wx, wy]))
        if not terrain.in_bounds(g):
            h, w = terrain.shape
            o, r = terrain.origin, terrain.resolution
            return None, (f'goal ({wx:.2f}, {wy:.2f}) m is outside the map '
                          f'[{o[0]:.2f}, {o[0] + (w - 1) * r:.2f}] x '
                          f'[{o[1]:.2f}, {o[1] + (h - 1) * r:.2f}] m')
        if not terrain.is_safe_point(g):
            row, col = terrain.nearest_cell(g)
            return None, (f'goal ({wx:.2f}, {wy:.2f}) m is in unsafe terrain (cell {row}, '
                          f'{col}: elevation {terrain.cell_elevation(row, col):.2f} > tau '
                          f'{terrain.tau:.2f})')
        return g, ''

    def _refuse_goal(self, reason: str) -> TickOutput:
        self.goals_rejected += 1
        self.errors.report(f'goal rejected: {reason}')
        if self.terrain is not None and self.planner is not None and (
                self.state in (State.REACHED, State.STUCK, State.ERROR)
                or (self.active is None and self.pending is None)):
            self.state = State.WAITING_FOR_GOAL
        return TickOutput(diagnostics=True)   # tell now, not at the next 1 Hz report

    def _take_goal(self, req: GoalRequest, pose: Pose | None) -> TickOutput:
        assert self.terrain is not None
        if self.planner is None:
            return self._refuse_goal(f'the planner is not available: {self.unavailable}')
        goal, reason = self.goal_reason(req, self.terrain)
        if not reason and pose is None:
            reason = 'no start: neither fresh odometry nor parameter start [x, y] is set'
        if reason:
            return self._refuse_goal(reason)
        assert goal is not None and pose is not None
        self.errors.clear()   # an accepted goal: earlier refusals are history (`errors`)
        self._begin(np.array([req.x, req.y]), goal, self.terrain.to_grid(pose.position),
                    'new goal')
        return TickOutput()

    def _begin(self, goal_world: np.ndarray, goal: np.ndarray, start: np.ndarray,
               why: str, *, keep_track: bool = False) -> None:
        self._generation += 1
        self.pending = Episode(self._generation, goal_world.copy(), goal.copy(), start.copy(),
                               why, t_start=time.monotonic())
        if self.active is None:
            self.state = State.PLANNING
            self._zero_sent = False
        elif keep_track and self.state is State.RUNNING:
            self.pending.keep_track = True
        self._info(f'{why}: planning from ({start[0]:.2f}, {start[1]:.2f}) to '
                   f'({goal[0]:.2f}, {goal[1]:.2f}) (cells)')
        self._submit()

    def restart(self, why: str, ep: Episode | None = None) -> TickOutput:
        """Re-plan the current goal (re-projected from world metres) from the current pose."""
        ep = ep or self.pending or self.active
        if ep is None or self.terrain is None or self.planner is None:
            return TickOutput()
        pose = self.pose_source.pose(time.monotonic(), self.options.node.odom_timeout)
        if pose is None:
            self.active = self.pending = None
            return self.fail(f'{why}: no start (neither fresh odometry nor parameter start)',
                             State.WAITING_FOR_GOAL).merge(self._stop())
        req = GoalRequest(self.map_frame, float(ep.goal_world[0]), float(ep.goal_world[1]))
        goal, reason = self.goal_reason(req, self.terrain)
        if reason:
            self.active = self.pending = None
            return self.fail(f'{why}: the current goal is refused on it: {reason}',
                             State.WAITING_FOR_GOAL).merge(self._stop())
        assert goal is not None
        # re-planning the running goal continues its track; a goal not yet adopted that is
        # re-planned (a new map while it was prepared) still starts its own
        self._begin(ep.goal_world, goal, self.terrain.to_grid(pose.position), why,
                    keep_track=ep is self.active or ep.keep_track)
        return TickOutput()

    # ------------------------------------------------------------------ preparation
    def _submit(self) -> None:
        """Prepare the pending episode unless the worker is still busy with an older one (the
        next tick submits it then: at most one job in flight, so a flood of goals cannot queue
        up work)."""
        ep = self.pending
        if ep is None or self.terrain is None or self.planner is None:
            return
        if self._job is not None and not self._job.future.done():
            return
        terrain = self.currents.terrain(self.terrain)
        fut = self._worker.submit(self._prepare, terrain, self.planner, ep.start, ep.goal,
                                  self.options.node.seed)
        self._job = _Job(ep.generation, fut, terrain, ep.goal_world)

    def _prepare(self, terrain: Terrain, planner: BasePlanner, start: np.ndarray,
                 goal: np.ndarray, seed: int) -> Prepared:
        cpu = time.thread_time()
        result = prepare_episode(terrain, planner, start, goal, seed=seed,
                                 reachability=self._reach,
                                 rollout=math.isinf(self.options.lead))
        return dataclasses.replace(result, cpu_s=time.thread_time() - cpu)

    def _warm(self, planner: BasePlanner) -> None:
        try:
            warm_drive()
            warm_up(planner)
        except Exception as e:  # noqa: BLE001 — its first real plan reports the failure
            self._info(f'warm-up of {planner.name} failed: {type(e).__name__}: {e}')
        freeze_heap()

    def _poll(self, pose: Pose | None) -> TickOutput:
        ep, job = self.pending, self._job
        if ep is None:
            return TickOutput()
        if job is None or (job.future.done() and job.generation != ep.generation):
            self._job = None
            if job is not None and self._still_valid(job, ep):
                return self._adopt(ep, job.future.result(), pose)
            self._submit()   # a newer goal or map superseded it
            return TickOutput()
        if not job.future.done():
            return TickOutput()
        self._job = None
        try:
            result = job.future.result()
        except Exception as e:  # noqa: BLE001 — a planner bug is reported, the node lives
            self.goals_rejected += 1
            return self.fail(f'planning failed: {type(e).__name__}: {e}', State.ERROR)
        return self._adopt(ep, result, pose)

    def _still_valid(self, job: _Job, ep: Episode) -> bool:
        """A re-plan for the same goal that a newer map superseded still counts when that map
        did not change its plan (:func:`plan_affected`): maps arriving faster than a re-plan
        takes would otherwise never let one land."""
        if ep.why != 'new map' or not np.array_equal(job.goal_world, ep.goal_world) or \
                self.terrain is None or not same_geometry(job.terrain, self.terrain) or \
                job.future.exception() is not None:
            return False
        result = job.future.result()
        if isinstance(result, ReactivePrepared):
            if not (result.reference.done and math.isinf(self.options.lead)):
                return False
            path = result.reference.points
        elif isinstance(result, OneShotPrepared):
            path = result.path
        else:
            return False
        return not plan_affected(job.terrain, self.terrain, path, ep.goal)

    def _adopt(self, ep: Episode, result: Prepared, pose: Pose | None) -> TickOutput:
        assert self.terrain is not None
        self.pending = None
        if ep.why != 'new goal':
            self.replans += 1
        if isinstance(result, PrepareFailed):
            self.goals_rejected += 1
            out = TickOutput(diagnostics=True)
            self.errors.report(f'goal rejected: {result.reason}')
            if self.active is None or ep.why != 'new goal':
                # nothing runs, or the running plan is invalid (new map / planner): stop
                self.active = None
                self.state = State.WAITING_FOR_GOAL
                out = out.merge(self._stop())
            return out
        f = PurePursuit(follower_config(self.options, self.terrain.resolution))
        f.current = self.currents.follower_current(self.terrain)
        self.pose_source.model.current = self.currents.model_current(self.terrain)
        ep.follower = f
        ep.plan_time_s = float(result.time_s)
        ep.plan_cpu_s = float(result.cpu_s)
        if isinstance(result, ReactivePrepared):
            ref = result.reference
            ep.law_steps, ep.law_status = ref.steps, ref.status
            if ref.step_times:
                ep.law_step_p99_ms = 1e3 * float(np.percentile(
                    np.fromiter(ref.step_times, float), 99))
            if ref.done and math.isinf(self.options.lead):
                # rolled out to its end: followed as a path; the stepper and what it holds
                # (fields over the whole map) go now
                ep.path = ref.points
                f.set_path(ep.path)
            else:
                ep.reference = ref
                f.set_path(ref.points)
        else:
            path = np.asarray(result.path, dtype=np.float64)
            ep.info = dict(result.info)
            here = self.terrain.to_grid(pose.position) if pose is not None else None
            if here is not None and np.hypot(*(path[0] - here)) > 1e-6:
                path = np.vstack([here, path])
            ep.path = path
            f.set_path(path)
        if not ep.keep_track:
            self.track.clear()
            self.track.add(ep.start, force=True)
        ep.adopted_at = time.monotonic()
        self.active = ep
        self.state = State.RUNNING
        self.errors.clear()
        return TickOutput(plan=True)

    # ------------------------------------------------------------------ driving
    def _advance_reference(self, ep: Episode, here: np.ndarray, source: str) -> None:
        f, ref = ep.follower, ep.reference
        assert f is not None and ref is not None and self.terrain is not None
        o = self.options
        if source == 'odom' and f.length > 0:
            off = np.hypot(*(f.point_at(f.progress) - here)) * self.terrain.resolution
            if off > o.node.reanchor_distance:
                f.set_path(ref.reanchor(here))
        new = ref.advance(progress=f.progress, trail_length=f.length,
                          lead=o.lead / self.terrain.resolution, max_steps=o.node.steps_per_tick,
                          time_budget=o.node.step_budget_ms * 1e-3)
        if new:
            f.extend(new)

    def _replan_if_off(self, ep: Episode, here: np.ndarray) -> None:
        """Odometry far off a rolled-out plan: the law is rolled out again from the
        measured pose on the worker, while this plan is followed on."""
        f = ep.follower
        assert f is not None and self.terrain is not None
        if self.pending is not None or f.length == 0:
            return
        off = np.hypot(*(f.point_at(f.progress) - here)) * self.terrain.resolution
        if off > self.options.node.reanchor_distance:
            self.restart('off the plan', ep)

    def _remaining(self, ep: Episode) -> np.ndarray:
        """The part of the followed plan still ahead of the vehicle (cells)."""
        f = ep.follower
        assert f is not None
        path = f.path
        if len(path) == 0:
            return path
        i = int(np.searchsorted(arc_lengths(path), f.progress, side='right'))
        return path[max(0, i - 1):]

    def _drive(self, ep: Episode, pose: Pose, horizon: float) -> TickOutput:
        """One control step from ``pose``; ``horizon`` (s) is how long the command may
        hold (the surge limiter checks the arc it sweeps in that time)."""
        terrain = self.terrain
        assert terrain is not None and ep.follower is not None
        res = terrain.resolution
        here = terrain.to_grid(pose.position)
        f, ref = ep.follower, ep.reference
        if ref is not None:
            self._advance_reference(ep, here, pose.source)
        elif pose.source == 'odom' and ep.law_status is not None:
            self._replan_if_off(ep, here)
        self.track.add(here)
        if not terrain.is_safe_point(here):
            self.unsafe_track_points += 1
        dist_goal = float(np.hypot(*(ep.goal - here))) * res
        if dist_goal <= self.options.node.goal_tolerance:
            self.track.add(here, force=True)
            self.errors.clear()
            self._info(f'goal reached: {dist_goal:.2f} m from it, '
                       f'{time.monotonic() - ep.t_start:.1f} s')
            return self._end(State.REACHED)
        blocked = terrain.unsafe_u8

        def line_free(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(segment_is_free(blocked, a[0], a[1], b[0], b[1]))

        cmd = f.command(here, pose.yaw, line_free=line_free)
        if cmd.done and (ref is None or ref.done):
            # the reference ended short of the goal: the law got stuck or ran out of steps
            status = ref.status if ref is not None else ep.law_status
            why = 'the reactive law is stuck' if status is StepStatus.STUCK \
                else 'the reference ends short of the goal'
            return self._end(State.STUCK, f'stuck: {why} ({dist_goal:.2f} m from the goal)')
        # follower units are cells; cmd_vel is metres
        u, r = self.limiter.limit(terrain, self.pose_source.model, cmd.surge * res,
                                  cmd.yaw_rate, here, horizon=horizon)
        return self._command(u, r)

    # ------------------------------------------------------------------ outputs
    def planned_points(self) -> np.ndarray:
        """Executed track followed by the rest of the reference (cells)."""
        ep = self.active
        track = self.track.points
        if ep is None or ep.follower is None or self.state in (State.REACHED, State.STUCK):
            return track
        if len(ep.follower.path) == 0:
            return track
        rest = self._remaining(ep)[1:]
        return np.vstack([track, rest]) if len(rest) else track

    def shutdown(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
