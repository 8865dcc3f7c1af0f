"""The currents a planner node knows, handed to what plans and what drives.

A node receives a :class:`~.currents.CurrentField` on the map grid (the ``currents`` topic).
:class:`CurrentsLink` keeps it and gives each consumer its view:

- the planners get the terrain carrying it (``cost='time'`` / ``'energy'`` planners read it;
  others ignore it);
- the follower gets the current at a grid position in cells per second, for its crab-heading
  compensation (:func:`core.currents.crab_heading`);
- the vehicle model (the pose source when there is no odometry) gets it in metres per second
  at a map-frame position, so the simulated track drifts with the water.

A field whose grid is not the map's (a map of another size arrived after it) is not used:
``mismatch`` says why, and the node reports it on ``diagnostics``.
"""
from __future__ import annotations

import numpy as np

from .currents import current_sampler, CurrentField
from .follower import CurrentNear
from .terrain import Terrain
from .vehicle import CurrentAt

__all__ = ['CurrentsLink']


class CurrentsLink:
    """The latest current field of a node (or none) and its views."""

    def __init__(self) -> None:
        self.field: CurrentField | None = None
        self.received = 0

    def set(self, field: CurrentField | None) -> None:
        self.field = field
        self.received += field is not None

    def usable(self, terrain: Terrain | None) -> CurrentField | None:
        f = self.field
        if f is None or terrain is None or f.shape != terrain.shape:
            return None
        return f

    def mismatch(self, terrain: Terrain | None) -> str:
        """Why a received field is not used on this map ('' when it is, or there is none)."""
        f = self.field
        if f is None or terrain is None or f.shape == terrain.shape:
            return ''
        return f'currents are {f.shape[1]}x{f.shape[0]}, the map {terrain.width}x{terrain.height}'

    def terrain(self, terrain: Terrain) -> Terrain:
        """The terrain the planners get: carrying the field when it fits."""
        f = self.usable(terrain)
        return terrain if f is None else terrain.with_currents(f)

    def follower_current(self, terrain: Terrain) -> CurrentNear | None:
        """Current at a grid point, in cells per second (the follower's units)."""
        f = self.usable(terrain)
        if f is None:
            return None
        res = float(terrain.resolution)

        def near(p: np.ndarray) -> tuple[float, float]:
            c = f.sample(np.asarray(p, dtype=np.float64).reshape(1, 2))[0] / res
            return float(c[0]), float(c[1])
        return near

    def model_current(self, terrain: Terrain) -> CurrentAt | None:
        """Current at a map-frame point in m/s (the vehicle model's units)."""
        f = self.usable(terrain)
        return None if f is None else current_sampler(f, terrain)
