"""Where the vehicle is: validated odometry when it is fresh, else a kinematic model.

Odometry is validated field by field before anything uses it (:func:`validate_odometry`): a
finite position inside the map, a quaternion that normalises to a rotation, a finite twist
within what any configurable vehicle can do. A rejected sample never reaches the vehicle
model; it is counted, and its reason kept for a once-per-second report.

:class:`PoseSource` separates reading from writing: :meth:`PoseSource.pose` only reads, and
the places that move the model are :meth:`PoseSource.update`, called once per control tick
(sync the model to fresh odometry, or place it at the configured start), and
:meth:`PoseSource.integrate` (advance it by a command while no odometry is fresh).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import threading
from typing import Sequence

import numpy as np

from .errors import OdometryError
from .params import param_specs
from .terrain import Terrain
from .vehicle import UnicycleModel, VehicleConfig, wrap_angle

__all__ = ['Odometry2D', 'Pose', 'PoseSource', 'validate_odometry']

_SURGE_LIMIT = max(abs(s.high) for s in param_specs(VehicleConfig) if s.name == 'max_surge')
_YAW_RATE_LIMIT = max(s.high for s in param_specs(VehicleConfig) if s.name == 'max_yaw_rate')


@dataclass(frozen=True)
class Odometry2D:
    """A validated planar odometry sample (map frame, metres, radians)."""

    x: float
    y: float
    yaw: float
    surge: float
    yaw_rate: float


@dataclass(frozen=True)
class Pose:
    """The pose the controller uses, and where it came from (``odom`` or ``model``)."""

    position: np.ndarray   # world metres
    yaw: float
    source: str


def validate_odometry(position: Sequence[float], orientation: Sequence[float],
                      twist: Sequence[float], *, terrain: Terrain | None = None) -> Odometry2D:
    """A planar sample from odometry fields, or :class:`OdometryError` saying which is bad.

    ``position`` is (x, y), ``orientation`` the quaternion (x, y, z, w), ``twist`` (surge
    ``linear.x``, yaw rate ``angular.z``). The twist bound is the largest value a vehicle
    parameter may take (``max_surge``/``max_yaw_rate`` ranges): beyond it the sample is a fault.
    """
    x, y = (float(v) for v in position)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise OdometryError(f'position is not finite: ({x}, {y})')
    q = np.asarray(orientation, dtype=np.float64)
    if not np.all(np.isfinite(q)):
        raise OdometryError(f'orientation quaternion is not finite: {tuple(q)}')
    norm = float(np.linalg.norm(q))
    if norm < 1e-6:
        raise OdometryError('orientation quaternion has zero length (not a rotation)')
    qx, qy, qz, qw = q / norm
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    u, r = (float(v) for v in twist)
    if not (math.isfinite(u) and math.isfinite(r)):
        raise OdometryError(f'twist is not finite: surge {u}, yaw rate {r}')
    if abs(u) > _SURGE_LIMIT or abs(r) > _YAW_RATE_LIMIT:
        raise OdometryError(f'twist out of bounds: surge {u:g} m/s (limit {_SURGE_LIMIT:g}), '
                            f'yaw rate {r:g} rad/s (limit {_YAW_RATE_LIMIT:g})')
    if terrain is not None and not terrain.in_bounds(terrain.to_grid(np.array([x, y]))):
        h, w = terrain.shape
        o, res = terrain.origin, terrain.resolution
        raise OdometryError(f'position ({x:.2f}, {y:.2f}) m is outside the map '
                            f'[{o[0]:.2f}, {o[0] + (w - 1) * res:.2f}] x '
                            f'[{o[1]:.2f}, {o[1] + (h - 1) * res:.2f}] m')
    return Odometry2D(x, y, yaw, u, r)


class PoseSource:
    """Fresh validated odometry, else the kinematic model (placed at ``start``)."""

    def __init__(self, vehicle: VehicleConfig) -> None:
        self.model = UnicycleModel(vehicle)
        self.placed = False
        self._lock = threading.Lock()   # odometry arrives on the executor's thread
        self._odom: tuple[float, Odometry2D] | None = None
        self._rejected: tuple[float, str] | None = None
        self.rejected = 0
        self.accepted = 0

    # ------------------------------------------------------------------ inputs
    def set_vehicle(self, vehicle: VehicleConfig) -> None:
        state = self.model.state
        self.model = UnicycleModel(vehicle)
        self.model.state = state

    def offer(self, now: float, sample: Odometry2D) -> None:
        with self._lock:
            self._odom = (now, sample)
            self._rejected = None
            self.accepted += 1

    def reject(self, now: float, reason: str) -> None:
        with self._lock:
            self._rejected = (now, reason)
            self.rejected += 1

    def unplace(self) -> None:
        """The model is re-placed at the start at the next update."""
        self.placed = False

    # ------------------------------------------------------------------ reads
    def fresh_odometry(self, now: float, timeout: float) -> Odometry2D | None:
        with self._lock:
            od = self._odom
        return od[1] if od is not None and now - od[0] <= timeout else None

    def blind_reason(self, now: float, timeout: float) -> str:
        """Why there is no trustworthy pose although odometry is arriving ('' if there is one):
        the newest odometry was rejected and no valid sample is fresh."""
        with self._lock:
            rej = self._rejected
        if rej is None or now - rej[0] > timeout or self.fresh_odometry(now, timeout):
            return ''
        return f'odometry rejected: {rej[1]}'

    def last_rejection(self) -> str:
        with self._lock:
            return self._rejected[1] if self._rejected is not None else ''

    def pose(self, now: float, timeout: float) -> Pose | None:
        """The current pose (no side effects); None before odometry or a start placed it."""
        od = self.fresh_odometry(now, timeout)
        if od is not None:
            return Pose(np.array([od.x, od.y]), od.yaw, 'odom')
        if not self.placed:
            return None
        s = self.model.state
        return Pose(np.array([s.x, s.y]), s.yaw, 'model')

    # ------------------------------------------------------------------ the one write
    def update(self, now: float, *, timeout: float, start: Sequence[float]) -> None:
        """Sync the model to fresh odometry, else place it at ``start`` ([x, y] or
        [x, y, yaw]) if it is not placed yet."""
        od = self.fresh_odometry(now, timeout)
        m = self.model
        if od is not None:
            # the model continues from the measured state; its rates stay in its envelope
            u, r = m.clamp_command(od.surge, od.yaw_rate)
            m.state.x, m.state.y, m.state.yaw = od.x, od.y, wrap_angle(od.yaw)
            m.state.surge, m.state.yaw_rate = u, r
            self.placed = True
        elif not self.placed and len(start) in (2, 3):
            m.reset(start[0], start[1], start[2] if len(start) == 3 else m.state.yaw)
            self.placed = True

    def integrate(self, command: tuple[float, float], dt: float) -> Pose | None:
        """Advance the model ``dt`` seconds holding ``command``; its new pose."""
        if not self.placed:
            return None
        if dt > 0.0:
            self.model.step(command[0], command[1], dt)
        s = self.model.state
        return Pose(np.array([s.x, s.y]), s.yaw, 'model')
