"""The small value types of an episode: states, prepared results, drive options, the track.

A planning job (:func:`~.episode.prepare_episode`, run off the control thread) returns one of
three typed results — :class:`PrepareFailed`, :class:`ReactivePrepared` (a stepper rolled out
ahead of the vehicle) or :class:`OneShotPrepared` (a whole path) — and the controller adopts
it by type.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
from typing import Any, Mapping, Union

import numpy as np

from .follower import SteppedReference

__all__ = ['State', 'PrepareFailed', 'ReactivePrepared', 'OneShotPrepared', 'Prepared',
           'Track', 'TickOutput', 'GoalRequest']


class State(enum.Enum):
    WAITING_FOR_MAP = 'waiting for map'
    WAITING_FOR_GOAL = 'waiting for goal'
    PLANNING = 'planning'
    RUNNING = 'running'
    REACHED = 'reached'
    STUCK = 'stuck'
    ERROR = 'error'


@dataclass(frozen=True)
class PrepareFailed:
    """No episode: the goal is unreachable or the planner found no path."""

    reason: str
    time_s: float = 0.0
    cpu_s: float = 0.0      # CPU time of the worker thread (time_s is wall time)


@dataclass(frozen=True)
class ReactivePrepared:
    """A reactive law reset at the start, to be rolled out ahead of the vehicle."""

    reference: SteppedReference
    time_s: float = 0.0
    cpu_s: float = 0.0


@dataclass(frozen=True)
class OneShotPrepared:
    """A whole path (cells) from a one-shot planner."""

    path: np.ndarray
    time_s: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)
    cpu_s: float = 0.0


Prepared = Union[PrepareFailed, ReactivePrepared, OneShotPrepared]


@dataclass(frozen=True)
class GoalRequest:
    """A goal as received: its frame and world position (metres)."""

    frame: str
    x: float
    y: float


@dataclass
class TickOutput:
    """What the node publishes after a controller call."""

    command: tuple[float, float] | None = None
    plan: bool = False
    diagnostics: bool = False

    def merge(self, other: 'TickOutput') -> 'TickOutput':
        return TickOutput(other.command if other.command is not None else self.command,
                          self.plan or other.plan, self.diagnostics or other.diagnostics)


class Track:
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
