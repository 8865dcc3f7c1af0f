"""The command's last safety check: slow the surge until the arc it sweeps is free.

Pure pursuit keeps the chord to its pursuit point free, but the vehicle moves on an arc, and a
late tick holds the command longer: the arc the vehicle model predicts over the horizon (two
periods, the most the model integrates per tick) must pass the line-of-sight test, else the
surge is halved — three times, then zero (turn in place, which sweeps nothing).
"""
from __future__ import annotations

import numpy as np

from .geometry import first_blocked_segment
from .terrain import Terrain
from .vehicle import UnicycleModel

__all__ = ['SurgeLimiter']


class SurgeLimiter:
    """Counts the commands it had to stop (``stops``)."""

    def __init__(self) -> None:
        self.stops = 0

    def limit(self, terrain: Terrain, model: UnicycleModel, surge: float, yaw_rate: float,
              position: np.ndarray, *, horizon: float) -> tuple[float, float]:
        """(surge, yaw rate) with the surge reduced until the predicted arc is free.

        ``position`` is the vehicle in cells; from an unsafe cell every arc starts blocked, so
        the command is left alone there (the law leads it out).
        """
        if surge <= 0.0 or not terrain.is_safe_point(position):
            return surge, yaw_rate
        blocked = terrain.unsafe_u8
        for _ in range(3):
            arc = terrain.to_grid(model.predict(surge, yaw_rate, horizon))
            if first_blocked_segment(blocked, np.ascontiguousarray(arc)) < 0:
                return surge, yaw_rate
            surge *= 0.5
        self.stops += 1
        return 0.0, yaw_rate
