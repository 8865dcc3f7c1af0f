"""The lengths a scenario's paths are judged against, and the check that none beats them.

Per scenario: the straight line (no path reaching the goal is shorter), A*'s octile optimum
(the shortest safe 8-connected path), Theta*'s any-angle length (a feasible path: an *upper*
bound of the any-angle optimum) and the exact any-angle optimum (``optimal_any_angle``: the
shortest path whose segments pass the shared line of sight). The exact optimum is the lower
bound of every table: a collision-free path shorter than it means a planner, the line of
sight or the exact planner is wrong, and :func:`bound_check` says so.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Sequence, TYPE_CHECKING

from .geometry import path_length
from .planners import planner_class
from .scenarios import Scenario
from .terrain import Terrain

if TYPE_CHECKING:  # the benchmark's row; bench imports this module
    from .bench import BenchRow

__all__ = ['LengthBounds', 'length_bounds', 'bound_violations', 'bound_check',
           'EXACT_TOLERANCE']

# Options of the grid planners that would change their cost model; the bounds turn them
# off so that "octile optimum" means exactly the DESIGN.md graph.
_BOUNDS_OFF = {'risk_weight': 0.0, 'clearance': 0}


@dataclass(frozen=True)
class LengthBounds:
    """The bounds a scenario's path lengths are judged against (cells)."""
    scenario: str
    euclid: float      # straight line: no successful path is shorter (minus the tolerance)
    octile: float      # A*'s optimum on the 8-connected grid: the shortest safe grid path
    any_angle: float   # Theta*'s any-angle length: a feasible upper bound of the optimum
    note: str = ''
    exact: float = math.nan  # optimal_any_angle: the exact shortest safe any-angle length


_NO_BOUND = LengthBounds('', math.nan, math.nan, math.nan)


def length_bounds(terrain: Terrain,
                  scenarios: Sequence[Scenario]) -> dict[str, LengthBounds]:
    """Per scenario: the straight line, A*'s octile optimum, Theta*'s any-angle length (an
    upper bound) and the exact any-angle optimum (``optimal_any_angle``: the lower bound)."""
    names = ('astar', 'theta_star', 'optimal_any_angle')
    planners: dict[str, Any] = {}
    notes: dict[str, str] = {}
    for name in names:
        try:
            cls = planner_class(name)
            specs = {s.name for s in cls.param_specs()}
            planners[name] = cls(**{k: v for k, v in _BOUNDS_OFF.items() if k in specs})
        except Exception as e:  # noqa: BLE001 - a missing planner leaves NaN, says why
            notes[name] = f'{name} unavailable: {e}'
    out: dict[str, LengthBounds] = {}
    for sc in scenarios:
        lengths = {}
        why = list(notes.values())
        for name in names:
            lengths[name] = math.nan
            if name in planners:
                res = planners[name].plan(terrain, sc.start, sc.goal, seed=0)
                if res.success:
                    lengths[name] = path_length(res.path)
                else:
                    why.append(f'{name}: {res.reason}')
        out[sc.name] = LengthBounds(sc.name, sc.euclid, lengths['astar'],
                                    lengths['theta_star'], '; '.join(why),
                                    lengths['optimal_any_angle'])
    return out


# A path this much (relative) shorter than the exact optimum is a bug, not rounding.
EXACT_TOLERANCE = 1e-6


def bound_violations(rows: Sequence[BenchRow],
                     bounds: Mapping[tuple[str, str], LengthBounds]) -> list[BenchRow]:
    """The successful collision-free rows shorter than their scenario's exact any-angle
    optimum (``bounds`` keyed by (terrain, scenario)): each one means a planner, the line
    of sight or the exact planner is wrong. A path ending short of the goal counts its gap."""
    out = []
    for r in rows:
        ref = bounds.get((r.terrain, r.scenario))
        if ref is None or not math.isfinite(ref.exact) or not r.success:
            continue
        if r.collision_rate == 0.0 and math.isfinite(r.length):
            reach = r.length + (r.final_distance if math.isfinite(r.final_distance) else 0.0)
            if reach < ref.exact * (1.0 - EXACT_TOLERANCE):
                out.append(r)
    return out


def bound_check(rows: Sequence[BenchRow],
                bounds: Mapping[tuple[str, str], LengthBounds]) -> dict[str, Any]:
    """The exact-bound check of a run, as the report and the CLI read it: how many
    collision-free successful paths were checked, and every one that beats its bound."""
    checked = [r for r in rows if r.success and r.collision_rate == 0.0
               and math.isfinite(bounds.get((r.terrain, r.scenario), _NO_BOUND).exact)]
    bad = bound_violations(rows, bounds)
    return {'tolerance': EXACT_TOLERANCE, 'checked': len(checked),
            'violations': [{'planner': r.planner, 'terrain': r.terrain,
                            'scenario': r.scenario, 'seed': r.seed, 'length': r.length,
                            'final_distance': r.final_distance,
                            'exact': bounds[(r.terrain, r.scenario)].exact} for r in bad]}
