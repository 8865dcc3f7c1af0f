"""The planner registry: each planner's name, display name, class and node, in one table.

Everything that lists planners is generated from :data:`REGISTRY`: ``PLANNERS`` and
``DISPLAY_NAMES`` (:mod:`core.planners`), the baseline nodes' entry functions
(:mod:`ros.baseline_planner`) and the executables ``setup.py`` installs. This file imports
nothing but the standard library, so ``setup.py`` reads it by path at build time without
importing the package (whose imports need numpy and numba). Adding a planner is one file in
this folder and one line here.
"""
from __future__ import annotations

from typing import NamedTuple

__all__ = ['PlannerEntry', 'REGISTRY', 'HYBRID']


class PlannerEntry(NamedTuple):
    name: str           # the registry name: make_planner(name), bench --planners, node params
    display: str        # as the paper's tables print it
    target: str         # 'module:Class' inside core.planners, imported on first use
    node: str = ''      # the ROS executable; '' = the baseline node '<name>_planner'

    @property
    def executable(self) -> str:
        return self.node or f'{self.name}_planner'

    @property
    def entry_point(self) -> str:
        """'module:function' inside the package's ``ros`` folder that runs the node."""
        return f'{self.node}:main' if self.node else f'baseline_planner:main_{self.name}'


HYBRID = 'hybrid_apf_st'

# In the order of the paper's Table 1.
REGISTRY: tuple[PlannerEntry, ...] = (
    PlannerEntry('st_transformer', 'ST-Transformer', 'st_transformer:STTransformerPlanner'),
    PlannerEntry(HYBRID, 'Hybrid APF + ST-Transformer', 'hybrid:HybridAPFSTPlanner',
                 node='hybrid_planner'),
    PlannerEntry('apf', 'APF (standalone)', 'apf:APFPlanner'),
    PlannerEntry('apf_astar', 'APF + A* Hybrid', 'guided_apf:APFAStarPlanner'),
    PlannerEntry('theta_star_apf', 'Theta* + APF Hybrid', 'guided_apf:ThetaStarAPFPlanner'),
    PlannerEntry('theta_star', 'Theta* (standalone)', 'theta_star:ThetaStarPlanner'),
    PlannerEntry('ga', 'GA', 'ga:GAPlanner'),
    PlannerEntry('pso', 'PSO', 'pso:PSOPlanner'),
    PlannerEntry('bco', 'BCO', 'bco:BCOPlanner'),
    PlannerEntry('rrt_star', 'RRT*', 'rrt_star:RRTStarPlanner'),
    PlannerEntry('aco', 'ACO', 'aco:ACOPlanner'),
    PlannerEntry('astar', 'A*', 'grid_search:AStarPlanner'),
    PlannerEntry('dijkstra', 'Dijkstra', 'grid_search:DijkstraPlanner'),
    # Beyond the paper: the exact bound, and the non-learned baseline of the learned rows.
    PlannerEntry('optimal_any_angle', 'Exact any-angle optimum',
                 'optimal_any_angle:OptimalAnyAnglePlanner'),
    PlannerEntry('greedy_heading', 'Greedy safe heading', 'greedy_heading:GreedyHeadingPlanner'),
)
