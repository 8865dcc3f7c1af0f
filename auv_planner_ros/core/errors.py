"""Domain errors of the core. All derive from ValueError so callers may catch either."""
from __future__ import annotations

__all__ = ['AuvPlannerError', 'TerrainError', 'MapFormatError', 'PlannerNotAvailable',
           'ParameterError', 'OdometryError', 'WeightsError', 'CurrentsError']


class AuvPlannerError(ValueError):
    """Base class of every error this package raises on bad input."""


class TerrainError(AuvPlannerError):
    """An elevation grid or its parameters are invalid."""


class MapFormatError(AuvPlannerError):
    """A map file is missing, malformed or truncated."""


class ParameterError(AuvPlannerError):
    """A planner or node parameter is unknown or outside its range."""


class PlannerNotAvailable(AuvPlannerError):
    """A planner name is known but its implementation is not built (or failed to import)."""


class OdometryError(AuvPlannerError):
    """An odometry sample is not a usable pose (non-finite, not a rotation, off the map)."""


class WeightsError(AuvPlannerError):
    """A model weights file is unreadable, unsafe (pickled objects) or for another model."""


class CurrentsError(AuvPlannerError):
    """A current field spec, file or array is invalid or does not fit the terrain."""
