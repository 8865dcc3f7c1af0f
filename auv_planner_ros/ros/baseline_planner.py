"""The twelve baseline planners as nodes with the hybrid's interface: ``<name>_planner``.

One :class:`BaselinePlannerNode` class serves every planner of the paper's table other than
the hybrid. Reactive planners (``apf``, ``apf_astar``, ``theta_star_apf``,
``st_transformer``) run their stepper ahead of the vehicle like the hybrid; one-shot planners
(``astar``, ``dijkstra``, ``theta_star``, ``rrt_star``, ``ga``, ``pso``, ``aco``, ``bco``)
plan on a worker thread — the executor keeps serving callbacks and diagnostics meanwhile —
publish ``plan``, then a pure-pursuit follower tracks it at ``rate_hz``. A planner whose
implementation is not built starts anyway and reports the reason on ``diagnostics``.
Topics, parameters and diagnostics: ``msg_docs/baseline_planners.md``.
"""
from __future__ import annotations

import sys
from typing import Any, Callable

from .planner_node import PlannerNode, run_node
from ..core.planners.registry import REGISTRY

# Every registered planner without a node of its own (all but the hybrid).
BASELINES: tuple[str, ...] = tuple(e.name for e in REGISTRY if not e.node)

__all__ = ['BaselinePlannerNode', 'BASELINES', 'main'] + [f'main_{n}' for n in BASELINES]


class BaselinePlannerNode(PlannerNode):
    """A baseline planner node; the node is named ``<planner>_planner`` unless told."""

    def __init__(self, planner: str, node_name: str | None = None, **kwargs: Any) -> None:
        if planner not in BASELINES:
            raise ValueError(f'unknown baseline planner {planner!r}; known: '
                             f'{", ".join(BASELINES)}')
        super().__init__(planner, node_name or f'{planner}_planner', **kwargs)


def main(args: list[str] | None = None, planner: str = 'astar') -> int:
    return run_node(lambda: BaselinePlannerNode(planner), args)


def _entry(name: str) -> Callable[[], int]:
    def entry(args: list[str] | None = None) -> int:
        return main(args, planner=name)
    entry.__name__ = f'main_{name}'
    entry.__doc__ = f'Entry point of ``{name}_planner``.'
    return entry


# main_<name>: the console-script entry of each baseline node (setup.py names them).
globals().update({f'main_{n}': _entry(n) for n in BASELINES})

if __name__ == '__main__':
    sys.exit(main(sys.argv))
