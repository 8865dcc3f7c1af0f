"""The planner interface every algorithm implements, and the stepper interface of reactive ones.

A *planner* maps (terrain, start, goal, seed) to a :class:`PlanResult`. A *stepper* is a
reactive planner's control law advanced one step at a time, from a position and velocity the
caller may supply (a node feeds back the measured pose); a reactive planner's ``plan()`` is a
rollout of its stepper (:func:`rollout`), so the benchmark and the live node run the same code.
The package's steppers implement the :class:`Stepper` protocol on one base,
:class:`.stepping.SteppingLaw`, which holds the plumbing they share.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
import enum
import time
from typing import Any, ClassVar, Protocol, runtime_checkable, Sequence

import numpy as np

from ..params import build_config, param, param_specs
from ..terrain import Terrain

__all__ = ['PlanResult', 'Planner', 'BasePlanner', 'StepStatus', 'StepOutcome', 'Stepper',
           'StepperPlanner', 'RolloutConfig', 'rollout', 'finish_rollout', 'check_endpoints',
           'failure']


@dataclass
class PlanResult:
    """``path``: (N, 2) float64 [x, y], start first, ending at the goal on success."""
    path: np.ndarray
    success: bool
    time_s: float
    info: dict = field(default_factory=dict)

    @property
    def reason(self) -> str:
        return str(self.info.get('reason', ''))


@runtime_checkable
class Planner(Protocol):
    name: str

    def plan(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
             seed: int = 0) -> PlanResult: ...


def check_endpoints(terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> str:
    """Empty string when start and goal are on the grid and safe, else the reason why not."""
    for label, p in (('start', start), ('goal', goal)):
        if not np.all(np.isfinite(p)):
            return f'{label} {tuple(p)} is not finite'
        if not terrain.in_bounds(p):
            return (f'{label} ({p[0]:.2f}, {p[1]:.2f}) lies outside the '
                    f'{terrain.width} x {terrain.height} grid')
        if not terrain.is_safe_point(p):
            return f'{label} ({p[0]:.2f}, {p[1]:.2f}) is in unsafe terrain'
    return ''


def failure(start: np.ndarray, reason: str, **info: Any) -> tuple[np.ndarray, bool, dict]:
    """What ``_plan`` returns when it finds no path: the start alone, and why."""
    path = np.asarray(start, dtype=np.float64).reshape(1, 2).copy()
    return path, False, {'reason': reason, **info}


class BasePlanner(abc.ABC):
    """Common plumbing: validated config, endpoint checks, timing, result assembly.

    Subclasses set ``name`` and ``Config`` (a dataclass of :func:`param` fields) and implement
    ``_plan``, which returns ``(path, success, info)``; on failure ``info['reason']`` says why.
    """

    name: ClassVar[str] = ''
    Config: ClassVar[type]
    reactive: ClassVar[bool] = False

    def __init__(self, **params: Any) -> None:
        self.config = build_config(self.Config, params, owner=self.name)

    @classmethod
    def param_specs(cls):
        return param_specs(cls.Config)

    def plan(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
             seed: int = 0) -> PlanResult:
        t0 = time.perf_counter()
        s = np.asarray(start, dtype=np.float64).reshape(2)
        g = np.asarray(goal, dtype=np.float64).reshape(2)
        reason = check_endpoints(terrain, s, g)
        if reason:
            path, ok, info = failure(s, reason)
        else:
            path, ok, info = self._plan(terrain, s, g, int(seed))
        path = np.ascontiguousarray(path, dtype=np.float64).reshape(-1, 2)
        info.setdefault('reason', '' if ok else 'no path found')
        return PlanResult(path=path, success=bool(ok), time_s=time.perf_counter() - t0,
                          info=info)

    @abc.abstractmethod
    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        ...

    def __repr__(self) -> str:
        return f'{type(self).__name__}({self.config})'


# --------------------------------------------------------------------------- steppers
class StepStatus(enum.Enum):
    RUNNING = 'running'
    REACHED = 'reached'
    STUCK = 'stuck'


@dataclass
class StepOutcome:
    """One step: the new position and velocity (cells, cells/step), status, the force terms."""
    position: np.ndarray
    velocity: np.ndarray
    status: StepStatus
    forces: dict[str, np.ndarray] = field(default_factory=dict)


class Stepper(Protocol):
    """A reactive control law, advanced one step at a time.

    ``reset`` binds it to a terrain, start and goal (and a seed for any randomness). ``step``
    advances one step from its own state, or from ``position`` / ``velocity`` when given (closed
    loop on a measured pose); it returns the new state and the force terms it used, which also
    stay readable in ``last_forces``. ``status`` is RUNNING until the goal is reached or the law
    declares itself stuck. ``step_size`` is the nominal distance of one step in cells.
    """

    step_size: float

    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0) -> None: ...

    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome: ...

    @property
    def status(self) -> StepStatus: ...

    @property
    def position(self) -> np.ndarray: ...

    @property
    def velocity(self) -> np.ndarray: ...

    @property
    def last_forces(self) -> dict[str, np.ndarray]: ...

    def stats(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class RolloutConfig:
    max_steps: int = param(20000, 'step budget of one rollout before giving up', low=1)


def rollout(stepper: Stepper, terrain: Terrain, start: np.ndarray, goal: np.ndarray, *,
            seed: int, max_steps: int) -> tuple[np.ndarray, bool, dict]:
    """Run a stepper from start until it reaches the goal, gets stuck, or runs out of steps.

    On arrival the goal itself is appended, so a successful path ends exactly at the goal.
    """
    stepper.reset(terrain, start, goal, seed=seed)
    points = np.empty((max_steps + 2, 2))
    points[0] = start
    n = 1
    status = StepStatus.RUNNING
    for _ in range(max_steps):
        out = stepper.step()
        points[n] = out.position
        n += 1
        status = out.status
        if status is not StepStatus.RUNNING:
            break
    return finish_rollout(stepper, points, n, status, goal, max_steps)


def finish_rollout(stepper: Stepper, points: np.ndarray, n: int, status: StepStatus,
                   goal: np.ndarray, max_steps: int) -> tuple[np.ndarray, bool, dict]:
    """``_plan``'s result from the first ``n`` rollout points (room for one more in ``points``):
    the goal appended on arrival, and the stepper's stats with the reason it stopped."""
    if status is StepStatus.REACHED and np.any(points[n - 1] != goal):
        points[n] = goal
        n += 1
    info: dict[str, Any] = {'steps': n - 1, 'status': status.value, **stepper.stats()}
    if status is StepStatus.STUCK:
        info['reason'] = 'stuck: the control law cannot make progress'
    elif status is StepStatus.RUNNING:
        info['reason'] = f'step budget of {max_steps} exhausted'
    return points[:n].copy(), status is StepStatus.REACHED, info


class StepperPlanner(BasePlanner):
    """A reactive planner: ``plan()`` is a rollout of ``make_stepper()``."""

    reactive: ClassVar[bool] = True

    @abc.abstractmethod
    def make_stepper(self) -> Stepper:
        ...

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        return rollout(self.make_stepper(), terrain, start, goal, seed=seed,
                       max_steps=self.config.max_steps)
