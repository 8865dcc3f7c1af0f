"""The planner registry: the thirteen planner names in the paper's table order.

``make_planner(name, **params)`` imports the planner's module on first use, so a planner whose
module is missing (or fails to import) raises :class:`PlannerNotAvailable` naming it, and the
other planners keep working.
"""
from __future__ import annotations

import importlib
from typing import Any

from .base import BasePlanner, Planner, PlanResult, StepOutcome, Stepper, StepStatus
from ..errors import PlannerNotAvailable

__all__ = ['PLANNERS', 'make_planner', 'planner_class', 'available_planners', 'PlanResult',
           'Planner', 'BasePlanner', 'Stepper', 'StepOutcome', 'StepStatus', 'DISPLAY_NAMES']

# name -> "module:Class", in the order of the paper's Table 1.
_REGISTRY: dict[str, str] = {
    'st_transformer': 'st_transformer:STTransformerPlanner',
    'hybrid_apf_st': 'hybrid:HybridAPFSTPlanner',
    'apf': 'apf:APFPlanner',
    'apf_astar': 'guided_apf:APFAStarPlanner',
    'theta_star_apf': 'guided_apf:ThetaStarAPFPlanner',
    'theta_star': 'theta_star:ThetaStarPlanner',
    'ga': 'ga:GAPlanner',
    'pso': 'pso:PSOPlanner',
    'bco': 'bco:BCOPlanner',
    'rrt_star': 'rrt_star:RRTStarPlanner',
    'aco': 'aco:ACOPlanner',
    'astar': 'grid_search:AStarPlanner',
    'dijkstra': 'grid_search:DijkstraPlanner',
}

PLANNERS: tuple[str, ...] = tuple(_REGISTRY)

DISPLAY_NAMES: dict[str, str] = {
    'st_transformer': 'ST-Transformer',
    'hybrid_apf_st': 'Hybrid APF + ST-Transformer',
    'apf': 'APF (standalone)',
    'apf_astar': 'APF + A* Hybrid',
    'theta_star_apf': 'Theta* + APF Hybrid',
    'theta_star': 'Theta* (standalone)',
    'ga': 'GA',
    'pso': 'PSO',
    'bco': 'BCO',
    'rrt_star': 'RRT*',
    'aco': 'ACO',
    'astar': 'A*',
    'dijkstra': 'Dijkstra',
}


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
