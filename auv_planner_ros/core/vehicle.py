"""A kinematic unicycle model of the vehicle, for running the planner nodes without odometry.

The planar part of an AUV at constant depth is modelled as a unicycle: the state is the pose
``(x, y, yaw)`` and the body rates ``(surge u, yaw rate r)``; commands are rates, clamped to
their limits and reached through first-order acceleration limits (the slew-rate model common
in marine guidance, e.g. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
2011, ch. 12, with the dynamics reduced to rate limits). The pose is integrated exactly along
the arc the constant rates describe over each sub-step, so a straight command gives a straight
track and a turn in place stays in place.

Units are whatever the caller uses consistently (the nodes use metres, seconds, radians in the
map frame). Nothing here knows about ROS.

Ocean current: with ``model.current`` set (``f(x, y, t) -> (u, v)``, e.g.
:func:`core.currents.current_sampler`), the ground velocity is the body velocity plus the
current at the sub-step's start, so a vehicle that steers at its goal drifts off its track.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from .params import build_config, param

__all__ = ['VehicleConfig', 'VehicleState', 'UnicycleModel', 'wrap_angle', 'CurrentAt']

# (x, y, seconds since the model started) -> the water velocity there, in the model's units
CurrentAt = Callable[[float, float, float], tuple[float, float]]


def wrap_angle(a: float) -> float:
    """The angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class VehicleConfig:
    max_surge: float = param(1.0, 'largest forward speed (m/s)', low=1e-3, high=100.0)
    min_surge: float = param(0.0, 'smallest speed (m/s); negative allows reversing', low=-100.0,
                             high=0.0)
    max_yaw_rate: float = param(1.0, 'largest yaw rate magnitude (rad/s)', low=1e-3, high=20.0)
    max_surge_accel: float = param(1.0, 'largest change of surge per second (m/s^2)', low=1e-3,
                                   high=1000.0)
    max_yaw_accel: float = param(4.0, 'largest change of yaw rate per second (rad/s^2)',
                                 low=1e-3, high=1000.0)
    max_substep: float = param(0.05, 'longest integration sub-step (s): a long tick is split '
                               'so acceleration limits act smoothly', low=1e-4, high=1.0)


@dataclass
class VehicleState:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    surge: float = 0.0
    yaw_rate: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])


class UnicycleModel:
    """Integrates commanded (surge, yaw rate) into a pose, honouring speed and accel limits."""

    def __init__(self, config: VehicleConfig | None = None, **params) -> None:
        if config is None:
            config = build_config(VehicleConfig, params, owner='vehicle')
        self.config = config
        self.state = VehicleState()
        self.current: CurrentAt | None = None
        self.elapsed = 0.0  # seconds stepped, the clock of a time-varying current

    def reset(self, x: float, y: float, yaw: float = 0.0) -> None:
        """Place the vehicle at rest at a pose."""
        self.state = VehicleState(float(x), float(y), wrap_angle(float(yaw)), 0.0, 0.0)

    def clamp_command(self, surge: float, yaw_rate: float) -> tuple[float, float]:
        """The command limited to the speed envelope (not yet to the acceleration limits)."""
        c = self.config
        u = min(max(float(surge), c.min_surge), c.max_surge)
        r = min(max(float(yaw_rate), -c.max_yaw_rate), c.max_yaw_rate)
        return u, r

    def step(self, surge: float, yaw_rate: float, dt: float) -> VehicleState:
        """Advance ``dt`` seconds holding the command; returns the new state."""
        self.state, _ = self._integrate(self.state, surge, yaw_rate, dt, record=False)
        self.elapsed += max(float(dt), 0.0)
        return self.state

    def predict(self, surge: float, yaw_rate: float, dt: float) -> np.ndarray:
        """Positions (one per sub-step, the current one first) the vehicle would pass through
        holding the command for ``dt`` seconds; the state is not changed."""
        _, pts = self._integrate(self.state, surge, yaw_rate, dt, record=True)
        return pts

    def _integrate(self, s: VehicleState, surge: float, yaw_rate: float, dt: float, *,
                   record: bool) -> tuple[VehicleState, np.ndarray]:
        if not (math.isfinite(surge) and math.isfinite(yaw_rate)):
            raise ValueError(f'vehicle command must be finite, got ({surge}, {yaw_rate})')
        if dt <= 0.0:
            return s, np.array([[s.x, s.y]])
        c = self.config
        u_cmd, r_cmd = self.clamp_command(surge, yaw_rate)
        n = max(1, int(math.ceil(dt / c.max_substep - 1e-9)))
        h = dt / n
        du = c.max_surge_accel * h
        dr = c.max_yaw_accel * h
        x, y, yaw, u, r = s.x, s.y, s.yaw, s.surge, s.yaw_rate
        pts = np.empty((n + 1, 2)) if record else np.empty((1, 2))
        pts[0] = x, y
        current = self.current
        for i in range(n):
            if current is not None:  # drift with the water over the sub-step
                cu, cv = current(x, y, self.elapsed + i * h)
                x += cu * h
                y += cv * h
            u = u + min(max(u_cmd - u, -du), du)
            r = r + min(max(r_cmd - r, -dr), dr)
            dyaw = r * h
            if abs(dyaw) < 1e-9:
                # straight segment (the arc formula's limit)
                x += u * h * math.cos(yaw + 0.5 * dyaw)
                y += u * h * math.sin(yaw + 0.5 * dyaw)
            else:
                radius = u / r
                x += radius * (math.sin(yaw + dyaw) - math.sin(yaw))
                y -= radius * (math.cos(yaw + dyaw) - math.cos(yaw))
            yaw = wrap_angle(yaw + dyaw)
            if record:
                pts[i + 1] = x, y
        return VehicleState(x, y, yaw, u, r), pts
