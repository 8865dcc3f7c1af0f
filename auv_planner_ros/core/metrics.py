"""Path metrics: the paper's four columns plus sampling-free and lower-bound figures.

Definitions (the package contract; the README repeats them):

- ``length``: sum of segment lengths of the polyline, cells.
- ``smoothness`` (the paper's column; lower is smoother): mean over interior points of
  ``|p[i+1] - 2 p[i] + p[i-1]|`` on the path as returned. It depends on how densely the path is
  sampled, hence also:
- ``turning``: total absolute heading change (rad) after resampling at 1-cell arc length, and
  ``max_turn``: the largest single heading change (rad) on that resampling.
- ``collision_rate``: the polyline resampled every 0.5 cell (endpoints included); the fraction
  of samples whose nearest cell is unsafe (a sample off the grid counts as unsafe).
- ``success``: ``|path[-1] - goal| < goal_tolerance`` and, when a start is given, the path
  starts there.
- ``min_clearance``: the smallest distance (cells) from a sample's nearest cell to the nearest
  unsafe cell (``Terrain.clearance``); 0 when a sample is unsafe.
- ``euclid``: the straight-line start-goal distance, a lower bound on any successful length.
- ``optimality``: length / reference shortest safe length, when a reference is given.
- With ``currents`` (a :class:`~.currents.CurrentField`) the result is a
  :class:`FlowPathMetrics`: also ``travel_time_s`` (s, at through-water ``vehicle_speed`` m/s,
  crabbing against the current; inf when a piece cannot be made good) and ``energy``
  (``V^3 t``), see :func:`.currents.path_travel_time`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Sequence

import numpy as np

from .geometry import as_path, path_length, resample
from .terrain import Terrain

__all__ = ['PathMetrics', 'FlowPathMetrics', 'evaluate_path',
           'smoothness', 'turning', 'collision_rate',
           'COLLISION_STEP', 'TURNING_STEP']

COLLISION_STEP = 0.5
TURNING_STEP = 1.0


@dataclass(frozen=True)
class PathMetrics:
    length: float
    smoothness: float
    collision_rate: float
    success: bool
    turning: float
    max_turn: float
    min_clearance: float
    euclid: float
    optimality: float
    final_distance: float
    n_points: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class FlowPathMetrics(PathMetrics):
    travel_time_s: float
    energy: float


def smoothness(path: np.ndarray) -> float:
    """Mean second-difference norm over interior points (the paper's smoothness)."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    d2 = p[2:] - 2.0 * p[1:-1] + p[:-2]
    return float(np.mean(np.hypot(d2[:, 0], d2[:, 1])))


def turning(path: np.ndarray, step: float = TURNING_STEP) -> tuple[float, float]:
    """(total, largest) absolute heading change in radians, resampled at ``step`` arc length."""
    p = as_path(path)
    if len(p) < 2:
        return 0.0, 0.0
    q = resample(p, step)
    d = np.diff(q, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    d = d[seg > 1e-9]
    if len(d) < 2:
        return 0.0, 0.0
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = np.abs((np.diff(h) + np.pi) % (2.0 * np.pi) - np.pi)
    return float(dh.sum()), float(dh.max())


def _samples(path: np.ndarray) -> np.ndarray:
    return resample(as_path(path), COLLISION_STEP)


def collision_rate(terrain: Terrain, path: np.ndarray) -> float:
    """Fraction of the 0.5-cell samples whose nearest cell is unsafe (or off the grid)."""
    s = _samples(path)
    if len(s) == 0:
        return 0.0
    return float(np.mean(terrain.is_unsafe_at(s)))


def evaluate_path(terrain: Terrain, path: np.ndarray, goal: Sequence[float],
                  goal_tolerance: float = 2.0, *, start: Sequence[float] | None = None,
                  reference_length: float | None = None, currents=None,
                  vehicle_speed: float = 1.0) -> PathMetrics:
    """Every metric of one path (see the module docstring for the definitions)."""
    base = _evaluate(terrain, path, goal, goal_tolerance, start, reference_length)
    if currents is None:
        return base
    from .currents import path_travel_time
    currents.check_terrain(terrain)
    t, e = path_travel_time(currents, as_path(path), vehicle_speed=vehicle_speed,
                            resolution=terrain.resolution)
    return FlowPathMetrics(**base.to_dict(), travel_time_s=t, energy=e)


def _evaluate(terrain: Terrain, path: np.ndarray, goal: Sequence[float], goal_tolerance: float,
              start: Sequence[float] | None, reference_length: float | None) -> PathMetrics:
    p = as_path(path)
    g = np.asarray(goal, dtype=np.float64)
    if len(p) == 0:
        nan = math.nan
        return PathMetrics(0.0, 0.0, 0.0, False, 0.0, 0.0, nan, nan, nan, math.inf, 0)
    origin = np.asarray(start, dtype=np.float64) if start is not None else p[0]
    length = path_length(p)
    samples = _samples(p)
    unsafe = terrain.is_unsafe_at(samples)
    rows, cols = terrain.nearest_cells(samples)
    clear = np.where(unsafe, 0.0, terrain.clearance[rows, cols])
    final_distance = float(np.hypot(*(p[-1] - g)))
    ok = final_distance < goal_tolerance
    if start is not None:
        ok = ok and bool(np.hypot(*(p[0] - origin)) < 1e-6)
    total_turn, max_turn = turning(p)
    euclid = float(np.hypot(*(g - origin)))
    optimality = (length / reference_length) if reference_length else math.nan
    return PathMetrics(
        length=length,
        smoothness=smoothness(p),
        collision_rate=float(unsafe.mean()),
        success=bool(ok),
        turning=total_turn,
        max_turn=max_turn,
        min_clearance=float(clear.min()) if len(clear) else math.nan,
        euclid=euclid,
        optimality=float(optimality),
        final_distance=final_distance,
        n_points=len(p),
    )
