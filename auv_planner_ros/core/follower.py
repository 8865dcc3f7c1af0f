"""Path tracking: a pure-pursuit follower, and a reference path grown step by step by a stepper.

:class:`PurePursuit` is the geometric tracker of Coulter, *Implementation of the Pure Pursuit
Path Tracking Algorithm* (CMU-RI-TR-92-01, 1992): steer along the arc through a look-ahead
point on the path, curvature ``k = 2 sin(alpha) / L``. Two additions make it safe to run on a
grid with obstacles: the look-ahead point is pulled back along the path until the straight line
to it passes the package's line-of-sight test (so the chord the vehicle cuts is free), and a
large heading error turns the vehicle in place instead of sweeping a wide arc. Speed saturation
keeps the curvature (the surge is reduced, not the turn), so the track stays on the pursuit arc.

:class:`SteppedReference` runs a reactive planner's :class:`~.planners.base.Stepper` ahead of
the vehicle in the stepper's own step units, the same law the benchmark's rollout runs, and
hands the growing trail to the follower. It is how the live nodes turn a stepper into
(surge, yaw rate): the law is never stretched to the control rate, so its step size, momentum
and stagnation windows mean what they mean in the benchmark. When the measured pose drifts off
the trail, the law is re-anchored at the measured pose (closed loop).

In a current (``PurePursuit.current`` set, ``compensate_current`` on) the follower steers the
crab heading whose water velocity plus the current points at the pursuit point
(:func:`core.currents.crab_heading`), so the ground track, not the bow, follows the path.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import time
from typing import Callable, Sequence

import numpy as np

from .currents import crab_heading
from .params import build_config, param
from .planners.base import Stepper, StepStatus
from .terrain import Terrain
from .vehicle import wrap_angle

__all__ = ['FollowerConfig', 'FollowCommand', 'PurePursuit', 'SteppedReference', 'LineFree',
           'CurrentNear']

LineFree = Callable[[np.ndarray, np.ndarray], bool]
# position (path units) -> the water velocity there (path units per second)
CurrentNear = Callable[[np.ndarray], tuple[float, float]]


@dataclass(frozen=True)
class FollowerConfig:
    look_ahead: float = param(2.0, 'distance along the path to the pursuit point (path units)',
                              low=1e-3, high=1e6)
    max_surge: float = param(1.0, 'largest commanded surge (path units per second)', low=1e-6,
                             high=1e6)
    max_yaw_rate: float = param(1.0, 'largest commanded yaw rate (rad/s)', low=1e-6, high=100.0)
    turn_in_place_angle: float = param(
        1.0, 'heading error (rad) above which the vehicle stops and turns in place',
        low=0.05, high=math.pi)
    yaw_gain: float = param(2.0, 'yaw rate per radian of heading error when turning in place',
                            low=1e-3, high=100.0)
    slow_distance: float = param(3.0, 'distance to the path end over which surge ramps down '
                                 '(path units)', low=0.0, high=1e6)
    min_speed_fraction: float = param(0.15, 'floor of that ramp, as a fraction of max_surge, '
                                      'so the vehicle still arrives', low=0.0, high=1.0)
    goal_tolerance: float = param(0.5, 'the path end counts as reached within this distance',
                                  low=1e-6, high=1e6)
    search_window: float = param(8.0, 'how far ahead of the current progress the projection '
                                 'looks (path units); prevents jumping across loops',
                                 low=1e-3, high=1e6)
    compensate_current: bool = param(True, 'in a known current, steer the crab heading whose '
                                     'water velocity plus the current points along the path')


@dataclass(frozen=True)
class FollowCommand:
    surge: float
    yaw_rate: float
    target: np.ndarray
    progress: float
    remaining: float
    heading_error: float
    done: bool


class PurePursuit:
    """Tracks a polyline that may grow at its end while it is being followed."""

    def __init__(self, config: FollowerConfig | None = None, **params) -> None:
        if config is None:
            config = build_config(FollowerConfig, params, owner='follower')
        self.config = config
        self._pts = np.zeros((16, 2))
        self._cum = np.zeros(16)
        self._n = 0
        self.progress = 0.0
        self.current: CurrentNear | None = None

    # ------------------------------------------------------------------ the path
    def set_path(self, path: np.ndarray | Sequence[Sequence[float]]) -> None:
        """Replace the path; progress restarts at its beginning."""
        self._n = 0
        self.progress = 0.0
        self.extend(path)

    def extend(self, points: np.ndarray | Sequence[Sequence[float]]) -> None:
        """Append points to the path's end (a growing reference)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            return
        if not np.all(np.isfinite(p)):
            raise ValueError('path points must be finite')
        need = self._n + len(p)
        if need > len(self._pts):
            cap = max(need, 2 * len(self._pts))
            pts = np.zeros((cap, 2))
            cum = np.zeros(cap)
            pts[:self._n] = self._pts[:self._n]
            cum[:self._n] = self._cum[:self._n]
            self._pts, self._cum = pts, cum
        self._pts[self._n:need] = p
        start = self._n
        if start == 0:
            self._cum[0] = 0.0
            start = 1
        if need > start:
            seg = np.hypot(*(self._pts[start:need] - self._pts[start - 1:need - 1]).T)
            self._cum[start:need] = self._cum[start - 1] + np.cumsum(seg)
        self._n = need

    @property
    def path(self) -> np.ndarray:
        return self._pts[:self._n]

    @property
    def length(self) -> float:
        return float(self._cum[self._n - 1]) if self._n else 0.0

    @property
    def remaining(self) -> float:
        return max(0.0, self.length - self.progress)

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length ``s`` (clamped to the path)."""
        n = self._n
        if n == 1:
            return self._pts[0].copy()
        cum = self._cum[:n]
        s = min(max(s, 0.0), float(cum[-1]))
        i = int(np.searchsorted(cum, s, side='right')) - 1
        i = min(max(i, 0), n - 2)
        seg = cum[i + 1] - cum[i]
        f = (s - cum[i]) / seg if seg > 0 else 0.0
        return self._pts[i] + f * (self._pts[i + 1] - self._pts[i])

    def _project(self, pos: np.ndarray) -> float:
        """Arc length of the path point nearest ``pos`` within the search window ahead."""
        n = self._n
        if n < 2:
            return 0.0
        cum = self._cum[:n]
        # (at most the last segment: progress can reach the end before the vehicle does)
        i0 = min(max(int(np.searchsorted(cum, self.progress, side='right')) - 1, 0), n - 2)
        i1 = int(np.searchsorted(cum, self.progress + self.config.search_window, side='right'))
        i1 = min(max(i1, i0 + 1), n - 1)
        a = self._pts[i0:i1]
        b = self._pts[i0 + 1:i1 + 1]
        d = b - a
        dd = np.einsum('ij,ij->i', d, d)
        t = np.where(dd > 0, np.einsum('ij,ij->i', pos - a, d) / np.where(dd > 0, dd, 1.0), 0.0)
        np.clip(t, 0.0, 1.0, out=t)
        q = a + t[:, None] * d
        k = int(np.argmin(np.einsum('ij,ij->i', q - pos, q - pos)))
        return float(cum[i0 + k] + t[k] * math.sqrt(dd[k]))

    # ------------------------------------------------------------------ control
    def command(self, position: Sequence[float], yaw: float, *,
                line_free: LineFree | None = None) -> FollowCommand:
        """(surge, yaw rate) that steer the vehicle at ``position``/``yaw`` along the path.

        ``line_free(a, b)`` (optional) says whether the straight line a-b is safe; the pursuit
        point is then chosen so that it is.
        """
        c = self.config
        pos = np.asarray(position, dtype=np.float64).reshape(2)
        if self._n == 0:
            raise ValueError('the follower has no path')
        self.progress = max(self.progress, self._project(pos))
        end = self._pts[self._n - 1]
        remaining = self.remaining
        to_end = float(np.hypot(*(end - pos)))
        if remaining <= c.goal_tolerance and to_end <= c.goal_tolerance:
            return FollowCommand(0.0, 0.0, end.copy(), self.progress, remaining, 0.0, True)
        target = self.point_at(self.progress + c.look_ahead)
        if line_free is not None and not line_free(pos, target):
            for frac in (0.75, 0.5, 0.25, 0.0):
                target = self.point_at(self.progress + frac * c.look_ahead)
                if line_free(pos, target):
                    break
        dx, dy = target - pos
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            # on the pursuit point already (the path's head): hold, the reference must grow
            return FollowCommand(0.0, 0.0, target, self.progress, remaining, 0.0, False)
        floor = c.min_speed_fraction
        bearing = math.atan2(dy, dx)
        current = self.current(pos) if self.current is not None and c.compensate_current \
            else None
        if current is not None:
            # slower than the current, the vehicle is the current's: the ramp stays above it
            floor = max(floor, min(1.0, 1.25 * math.hypot(*current) / c.max_surge))
        ramp = 1.0
        if c.slow_distance > 0:
            ramp = max(floor, min(1.0, to_end / c.slow_distance))
        if current is not None:
            bearing, _ = crab_heading(dx, dy, current[0], current[1], c.max_surge * ramp)
        alpha = wrap_angle(bearing - yaw)
        if abs(alpha) > c.turn_in_place_angle:
            r = min(max(c.yaw_gain * alpha, -c.max_yaw_rate), c.max_yaw_rate)
            return FollowCommand(0.0, r, target, self.progress, remaining, alpha, False)
        u = c.max_surge * math.cos(alpha) * ramp
        kappa = 2.0 * math.sin(alpha) / dist
        r = u * kappa
        if abs(r) > c.max_yaw_rate:
            u = c.max_yaw_rate / abs(kappa)
            r = math.copysign(c.max_yaw_rate, r)
        return FollowCommand(u, r, target, self.progress, remaining, alpha, False)


class SteppedReference:
    """A reactive planner's stepper rolled out ahead of the vehicle, a few steps per tick.

    ``reset`` may be expensive (a planner can build fields over the whole grid): call it off
    the control thread. It also runs the stepper's optional ``prepare()`` (work a later step
    might otherwise do on the spot, such as the hybrid's full-resolution navigation field), so
    ``advance`` then costs at most its step and time budget per call.
    """

    def __init__(self, stepper: Stepper, *, max_steps: int) -> None:
        self.stepper = stepper
        self.max_steps = int(max_steps)
        self.goal = np.zeros(2)
        self._points: list[np.ndarray] = []
        self.steps = 0
        self.reanchors = 0
        self.status = StepStatus.RUNNING
        self.exhausted = False
        self.step_times: deque[float] = deque(maxlen=4096)
        self._typical_step = 0.0

    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0, prepare: bool = True) -> None:
        """``prepare=False`` skips the stepper's ``prepare()``: a rollout run to its end
        off the control thread computes whatever it needs on the way."""
        s = np.asarray(start, dtype=np.float64).reshape(2)
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.stepper.reset(terrain, s, self.goal, seed=seed)
        ahead = getattr(self.stepper, 'prepare', None)
        if prepare and ahead is not None:
            ahead()
        self._points = [s.copy()]
        self.steps = 0
        self.reanchors = 0
        self.status = StepStatus.RUNNING
        self.exhausted = False
        self.step_times.clear()

    @property
    def done(self) -> bool:
        """No more points will come: reached, stuck or out of step budget."""
        return self.status is not StepStatus.RUNNING or self.exhausted

    @property
    def points(self) -> np.ndarray:
        return np.asarray(self._points)

    def _append(self, out_pos: np.ndarray, status: StepStatus) -> list[np.ndarray]:
        new = [np.array(out_pos, dtype=np.float64)]
        self.status = status
        if status is StepStatus.REACHED and np.any(new[-1] != self.goal):
            new.append(self.goal.copy())
        self._points.extend(new)
        return new

    def advance(self, *, progress: float, trail_length: float, lead: float, max_steps: int,
                time_budget: float) -> list[np.ndarray]:
        """Step until the trail is ``lead`` ahead of ``progress`` (inf: to the end), or a budget
        runs out. Returns the new points."""
        new: list[np.ndarray] = []
        if self.done:
            return new
        t_end = time.perf_counter() + time_budget
        ahead = trail_length - progress
        last = self._points[-1]
        n = 0
        while ahead < lead and n < max_steps and not self.done:
            t0 = time.perf_counter()
            # a step that would probably overrun the budget waits for the next tick
            if n and t0 + self._typical_step > t_end:
                break
            out = self.stepper.step()
            t1 = time.perf_counter()
            self.step_times.append(t1 - t0)
            # running estimate of a typical step (median-like: outliers move it little)
            self._typical_step += 0.05 * (min(t1 - t0, 4.0 * self._typical_step + 1e-4)
                                          - self._typical_step)
            self.steps += 1
            n += 1
            pts = self._append(out.position, out.status)
            for p in pts:
                ahead += float(np.hypot(*(p - last)))
                last = p
            new.extend(pts)
            if self.steps >= self.max_steps:
                self.exhausted = True
            if t1 >= t_end:
                break
        return new

    def reanchor(self, position: Sequence[float]) -> list[np.ndarray]:
        """Restart the trail at the measured position with one step of the law from there."""
        p = np.asarray(position, dtype=np.float64).reshape(2)
        self.reanchors += 1
        self._points = [p.copy()]
        if self.exhausted:
            return [p.copy()]
        self.status = StepStatus.RUNNING
        t0 = time.perf_counter()
        out = self.stepper.step(position=p)
        self.step_times.append(time.perf_counter() - t0)
        self.steps += 1
        if self.steps >= self.max_steps:
            self.exhausted = True
        return [p.copy()] + self._append(out.position, out.status)
