"""``hybrid_planner``: the Hybrid APF + ST-Transformer as a live fixed-rate controller node.

The paper's proposed method (its §3.5; ``core.planners.hybrid``) as a fixed-rate controller:
the law's rollout to the goal is computed on a worker thread when a goal (or a changed map)
arrives and published as ``plan`` as soon as it exists; a ``create_timer`` timer at
``rate_hz`` tracks it with pure pursuit and publishes ``cmd_vel``, re-anchoring the law at
the measured pose when odometry shows the vehicle off the trail (then the trail regrows a
bounded number of steps per tick). ``plan`` (executed track + the rest of the rollout) is
refreshed at ``plan_rate_hz``. Reaching the goal publishes
one zero twist and holds. All of it is :class:`~.planner_node.PlannerNode`; this module only
names the planner. Topics, parameters and diagnostics: ``msg_docs/hybrid_planner.md``.
"""
from __future__ import annotations

import sys
from typing import Any

from .planner_node import PlannerNode, run_node

__all__ = ['HybridPlannerNode', 'main']


class HybridPlannerNode(PlannerNode):
    """The ``hybrid_apf_st`` planner behind the standard planner-node interface."""

    PLANNER = 'hybrid_apf_st'
    MAP_FIELDS = ('elevation',)   # its law reads it (a map's elevation is computed lazily)

    def __init__(self, node_name: str = 'hybrid_planner', **kwargs: Any) -> None:
        super().__init__(self.PLANNER, node_name, **kwargs)


def main(args: list[str] | None = None) -> int:
    return run_node(HybridPlannerNode, args)


if __name__ == '__main__':
    sys.exit(main())
