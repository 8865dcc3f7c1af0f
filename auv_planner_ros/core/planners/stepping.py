"""The plumbing every stepping law shares: state, the closed-loop inputs, the protocol's reads.

A law (the Stepper protocol of :mod:`.base`) keeps a position, a velocity, a status and the
force terms of its last step; ``step`` may be handed a measured position and velocity first,
and must not run before ``reset``. :class:`SteppingLaw` does that once, for every stepper of the
package (``apf``, the guided APF trackers, ``st_transformer``, ``hybrid_apf_st``,
``greedy_heading``); a law implements ``_begin`` (after the common reset) and ``_advance`` (one
step from the current state while RUNNING), and optionally ``_on_position`` (a measured
position arrived).

The state is one float64 vector, ``[x, y, vx, vy, <the law's own entries>]``
(``state_size`` long), because the compiled step kernels update it in place: ``_p`` and ``_v``
are views of its first four entries, and assigning to them writes into it. A law whose model
reads the recent positions keeps them in a :class:`TrajectoryWindow` (``self._trail``): the
base resets it at ``reset`` and puts a measured position in its last row; a step pushes the
new position (a compiled step does it itself).

In an ocean current (:meth:`SteppingLaw.set_currents`, off by default) the base turns each
step's displacement, the law's intended ground track, into the water velocity the vehicle
steers: the one whose sum with the current makes that track good, or beyond the vehicle's
speed the crab heading (:func:`core.currents.track_velocity` over
:func:`core.currents.crab_heading`, the rule the follower and the time-cost planners use too);
uncompensated, the displacement itself through the water. When the law is simulated (no
measured position handed to ``step``) the position is then where that water velocity plus the
current take the vehicle in the step's time, so an uncompensated law drifts. Every reactive
law (APF, the hybrid, the guided trackers, the learned and greedy ones) gets it from here.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar, Sequence

from numba import njit
import numpy as np

from .base import StepOutcome, StepStatus
from ..currents import CurrentField, track_velocity
from ..errors import CurrentsError
from ..geometry import point_is_free, segment_is_free
from ..terrain import Terrain

__all__ = ['SteppingLaw', 'TrajectoryWindow', 'window_push', 'candidate_heading',
           'first_safe_heading']


@njit(cache=True, nogil=True)
def window_push(buf, fill, x, y):
    """Push (x, y) onto a :class:`TrajectoryWindow`'s ``buf`` / ``fill`` (compiled callers)."""
    size = buf.shape[0]
    for i in range(size - 1):
        buf[i, 0] = buf[i + 1, 0]
        buf[i, 1] = buf[i + 1, 1]
    buf[size - 1, 0] = x
    buf[size - 1, 1] = y
    fill[0] = min(fill[0] + 1, size)


class TrajectoryWindow:
    """The last ``size`` positions, oldest first: a fixed buffer, O(size) per push.

    ``buf`` and the one-element ``fill`` are what compiled code reads and pushes to
    (:func:`window_push`); the valid rows are ``buf[size - fill[0]:]``.
    """

    __slots__ = ('buf', 'fill', 'size')

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self.buf = np.zeros((self.size, 2))
        self.fill = np.zeros(1, dtype=np.int64)

    @property
    def n(self) -> int:
        return int(self.fill[0])

    def reset(self, p: Sequence[float]) -> None:
        self.fill[0] = 0
        self.push(p)

    def push(self, p: Sequence[float]) -> None:
        window_push(self.buf, self.fill, float(p[0]), float(p[1]))

    def replace_last(self, p: Sequence[float]) -> None:
        self.buf[-1, 0] = p[0]
        self.buf[-1, 1] = p[1]

    def view(self) -> np.ndarray:
        return self.buf[self.size - self.n:]


class _StateSlice:
    """A view of entries [lo, hi) of the owner's ``_state``; assigning writes into it."""

    def __init__(self, lo: int, hi: int) -> None:
        self.lo, self.hi = lo, hi

    def __get__(self, obj: Any, owner: type | None = None) -> np.ndarray:
        return obj._state[self.lo:self.hi]

    def __set__(self, obj: Any, value: Sequence[float]) -> None:
        obj._state[self.lo:self.hi] = value


@njit(cache=True, nogil=True)
def candidate_heading(ux, uy, j, angle_step):
    """The ``j``-th heading a safe-heading search tries around the unit direction (ux, uy):
    j = 0 the direction itself, then rotations by +angle_step, -angle_step, +2 angle_step,
    -2 angle_step, ... (in order of deviation, the positive turn first); a unit vector."""
    k = (j + 1) // 2
    sgn = 1.0 if j % 2 == 1 or j == 0 else -1.0
    a = sgn * k * angle_step
    ca = math.cos(a)
    sa = math.sin(a)
    return ux * ca - uy * sa, ux * sa + uy * ca


@njit(cache=True, nogil=True)
def first_safe_heading(blocked, px, py, bx, by, eta, angle_step, j0, j1, cx, cy, cone_cos):
    """(found, nx, ny, hx, hy): the first of the candidate headings ``j0 .. j1 - 1`` around
    the unit direction (bx, by) (:func:`candidate_heading`) whose cosine with (cx, cy) is at
    least ``cone_cos`` and whose ``eta`` step from (px, py) is safe: it passes the shared
    line-of-sight test, or -- from inside unsafe terrain -- it ends on a safe cell (the way
    out). ``found`` False when none is."""
    inside = not point_is_free(blocked, px, py)
    for j in range(j0, j1):
        hx, hy = candidate_heading(bx, by, j, angle_step)
        if hx * cx + hy * cy < cone_cos:
            continue
        nx = px + eta * hx
        ny = py + eta * hy
        if segment_is_free(blocked, px, py, nx, ny) or (
                inside and point_is_free(blocked, nx, ny)):
            return True, nx, ny, hx, hy
    return False, px, py, bx, by


@dataclass(frozen=True)
class _Flight:
    """A law flown in a current: the field, the speed through the water, the options."""
    field: CurrentField
    speed: float
    compensate: bool
    drift: bool


class SteppingLaw:
    """Base of the stepping laws: ``reset`` / ``step`` / ``status`` / ``position`` / ...

    ``velocity_scale``: the stored velocity times this is the velocity the protocol reports (in
    cells/step); a supplied velocity is divided by it. ``state_size``: length of the state
    vector (at least 4). ``_steps`` counts the steps taken since the reset.
    """

    step_size: float = 1.0
    velocity_scale: float = 1.0
    state_size: ClassVar[int] = 4

    def __init__(self) -> None:
        self._terrain: Terrain | None = None
        self._status = StepStatus.RUNNING
        self._state = np.zeros(max(4, self.state_size))
        self._start = np.zeros(2)
        self._goal = np.zeros(2)
        self._forces: dict[str, np.ndarray] = {}
        self._trail: TrajectoryWindow | None = None
        self._steps = 0
        self._flight: _Flight | None = None
        self._clock = 0.0  # seconds flown since the reset, the clock of a time-varying field
        self._heading = math.nan

    _p = _StateSlice(0, 2)  # position, cells
    _v = _StateSlice(2, 4)  # velocity, cells/step over velocity_scale

    # ----------------------------------------------------------------- what a law implements
    def _begin(self, terrain: Terrain, seed: int) -> None:
        """Law-specific reset, after the common state is set (may set ``self._status``)."""

    def _advance(self) -> None:
        """One step from ``self._p`` / ``self._v`` while RUNNING: update them and the status."""
        raise NotImplementedError

    def _on_position(self, moved: bool) -> None:
        """A measured position replaced ``self._p`` (``moved``: it differs from the law's own)."""

    def _at_goal(self) -> bool:
        """Whether ``self._p`` counts as arrived (for :meth:`_resume_if_off_goal`)."""
        raise NotImplementedError

    def _resume_if_off_goal(self) -> None:
        """REACHED, but a measured position is off the goal again: back to RUNNING."""
        if self._status is StepStatus.REACHED and not self._at_goal():
            self._status = StepStatus.RUNNING

    # ----------------------------------------------------------------- the protocol
    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0) -> None:
        self._terrain = terrain
        self._start = np.array(start, dtype=np.float64).reshape(2)
        self._goal = np.array(goal, dtype=np.float64).reshape(2)
        self._state[:] = 0.0
        self._p = self._start
        self._forces = {}
        self._steps = 0
        self._clock = 0.0
        self._heading = math.nan
        self._status = StepStatus.RUNNING
        if self._flight is not None:
            self._flight.field.check_terrain(terrain)
        if self._trail is not None:
            self._trail.reset(self._start)
        self._begin(terrain, seed)

    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome:
        if self._terrain is None:
            raise RuntimeError(f'{type(self).__name__}.step() called before reset()')
        if position is not None:
            p = np.array(position, dtype=np.float64).reshape(2)
            moved = bool(p[0] != self._p[0] or p[1] != self._p[1])
            self._p = p
            if self._trail is not None:
                self._trail.replace_last(p)
            self._on_position(moved)
        if velocity is not None:
            self._v = np.array(velocity, dtype=np.float64).reshape(2) / self.velocity_scale
        if self._status is StepStatus.RUNNING:
            before = self._p.copy() if self._flight is not None else None
            self._advance()
            self._steps += 1
            if before is not None:
                self._fly(before, simulated=position is None)
        return StepOutcome(self._state[0:2].copy(), self.velocity, self._status, self._forces)

    # ----------------------------------------------------------------- a current (optional)
    def set_currents(self, field: CurrentField | None, *, vehicle_speed: float = 1.0,
                     compensate: bool = True, drift: bool = True) -> None:
        """Fly the law in the current ``field`` (on the terrain's grid; ``None``: still water,
        the default, where nothing changes).

        A step lasts the time a full step (``step_size`` cells) takes at ``vehicle_speed`` m/s;
        the law's displacement is the ground track it asks for in that time. With
        ``compensate`` the vehicle steers the water velocity that makes it good
        (:func:`core.currents.track_velocity`: exact while that is within the vehicle's speed,
        else the crab heading at full speed); without, it steers the displacement itself
        through the water and the current adds to it. With ``drift``, a simulated step (no
        measured position) moves the law to where water velocity plus current take it; a
        measured position is the world's answer and replaces that. In still water both give
        the law's own displacement. ``last_heading`` is the heading steered.
        """
        if field is None:
            self._flight = None
            return
        if not (math.isfinite(vehicle_speed) and vehicle_speed > 0.0):
            raise CurrentsError(f'vehicle_speed must be a positive number of m/s, got '
                                f'{vehicle_speed}')
        self._flight = _Flight(field, float(vehicle_speed), bool(compensate), bool(drift))

    @property
    def last_heading(self) -> float:
        """The heading steered through the water on the last step in a current (rad, ccw from
        +x; nan without a current, before the first step, or with no water speed)."""
        return self._heading

    def _fly(self, before: np.ndarray, *, simulated: bool) -> None:
        """The step from ``before`` to the law's new position, flown in the current."""
        fl = self._flight
        assert fl is not None and self._terrain is not None
        dt = self.step_size * self._terrain.resolution / fl.speed
        per = self._terrain.resolution / dt  # m/s per cell of displacement
        dx, dy = (self._p - before).tolist()
        cu, cv = fl.field.sample(before.reshape(1, 2), self._clock)[0].tolist()
        self._clock += dt
        asked = math.hypot(dx, dy) * per
        if fl.compensate:  # a faster step than a full one asks for more speed: granted
            wu, wv = track_velocity(dx, dy, asked, cu, cv, max(fl.speed, asked))
        else:
            wu, wv = dx * per, dy * per
        self._heading = math.atan2(wv, wu) if wu != 0.0 or wv != 0.0 else math.nan
        if not (simulated and fl.drift):
            return
        p = self.clamp(np.array([before[0] + (wu + cu) / per, before[1] + (wv + cv) / per]))
        self._p = p
        if self._trail is not None:
            self._trail.replace_last(p)
        self._on_position(True)

    def clamp(self, p: np.ndarray) -> np.ndarray:
        """``p`` clamped onto the grid (a law's step never leaves it)."""
        assert self._terrain is not None
        p[0] = min(max(p[0], 0.0), self._terrain.width - 1.0)
        p[1] = min(max(p[1], 0.0), self._terrain.height - 1.0)
        return p

    @property
    def status(self) -> StepStatus:
        return self._status

    @property
    def position(self) -> np.ndarray:
        return self._p.copy()

    @property
    def velocity(self) -> np.ndarray:
        v = self._state[2:4]
        # A copy where the scale is 1 (the same numbers, at a third of the cost per step).
        return v.copy() if self.velocity_scale == 1.0 else self.velocity_scale * v

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {}
