"""The planners by name: the thirteen of :mod:`.registry`, in the paper's table order.

``make_planner(name, **params)`` imports the planner's module on first use, so a planner whose
module is missing (or fails to import) raises :class:`PlannerNotAvailable` naming it, and the
other planners keep working.
"""
from __future__ import annotations

import importlib
from typing import Any

from .base import BasePlanner, Planner, PlanResult, StepOutcome, Stepper, StepStatus
from .registry import REGISTRY
from ..errors import PlannerNotAvailable

__all__ = ['PLANNERS', 'make_planner', 'planner_class', 'available_planners', 'PlanResult',
           'Planner', 'BasePlanner', 'Stepper', 'StepOutcome', 'StepStatus', 'DISPLAY_NAMES']

_REGISTRY: dict[str, str] = {e.name: e.target for e in REGISTRY}

PLANNERS: tuple[str, ...] = tuple(e.name for e in REGISTRY)

DISPLAY_NAMES: dict[str, str] = {e.name: e.display for e in REGISTRY}


def planner_class(name: str) -> type[BasePlanner]:
    """The class implementing a planner name."""
    if name not in _REGISTRY:
        raise ValueError(f'unknown planner {name!r}; known planners: {", ".join(PLANNERS)}')
    module, cls = _REGISTRY[name].split(':')
    try:
        mod = importlib.import_module(f'{__name__}.{module}')
        return getattr(mod, cls)
    except (ImportError, AttributeError) as e:
        raise PlannerNotAvailable(f'planner {name!r} is not available: {e}') from e


def make_planner(name: str, **params: Any) -> BasePlanner:
    """A planner by name, configured with keyword parameters (validated, unknown ones refused)."""
    return planner_class(name)(**params)


def available_planners() -> list[str]:
    """The names whose implementation imports, in table order."""
    out = []
    for n in PLANNERS:
        try:
            planner_class(n)
            out.append(n)
        except PlannerNotAvailable:
            pass
    return out
