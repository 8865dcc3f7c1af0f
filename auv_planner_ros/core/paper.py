"""The seed paper's published values, and the ones below their scenario's lower bound.

The paper's values come from the shipped copy of its tables (``data/paper_results.json``). A
published length below the Euclidean lower bound of its scenario(s) is flagged: the paper
reports every planner reaching its goal, and no path that reaches a goal is shorter than the
straight line to it.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import math
from pathlib import Path
import statistics
from typing import Any

from .planners import PLANNERS
from .scenarios import SCENARIOS

__all__ = ['paper_results', 'paper_table1', 'paper_table2', 'BoundFlag', 'paper_bound_flags',
           'BOUND_TOLERANCE']

# The paper prints lengths to 2 decimals; a value within this of the bound is rounding, not a
# violation (its straight-line rows equal the bound to the last digit).
BOUND_TOLERANCE = 0.01
_PAPER_FILE = Path(__file__).resolve().parents[1] / 'data' / 'paper_results.json'


def paper_results(path: Path | None = None) -> dict[str, Any]:
    """The paper's Tables 1 and 2 (the copy shipped in ``auv_planner_ros/data``)."""
    return json.loads((path or _PAPER_FILE).read_text())


def paper_table2(paper: dict[str, Any], planner: str, scenario: str, key: str) -> float:
    t2 = paper.get('table2_per_scenario', {})
    try:
        return float(t2[planner][key][t2['scenarios'].index(scenario)])
    except (KeyError, ValueError, IndexError):
        return math.nan


def paper_table1(paper: dict[str, Any], planner: str, key: str) -> float:
    try:
        return float(paper['table1_average_over_5_scenarios'][planner][key])
    except KeyError:
        return math.nan


@dataclass(frozen=True)
class BoundFlag:
    """A published length shorter than the straight line its scenario(s) allow."""
    table: str        # 'Table 1' or 'Table 2'
    planner: str
    scenario: str     # a scenario name, or 'average' for Table 1
    length: float
    bound: float

    @property
    def deficit(self) -> float:
        return self.bound - self.length


def paper_bound_flags(paper: dict[str, Any] | None = None) -> list[BoundFlag]:
    """Every published length below its Euclidean lower bound (beyond rounding).

    Table 2 values are checked against their scenario's straight line; Table 1's averages
    against the average straight line of the five scenarios.
    """
    paper = paper or paper_results()
    flags: list[BoundFlag] = []
    avg_bound = statistics.fmean(s.euclid for s in SCENARIOS.values())
    for p in PLANNERS:
        v = paper_table1(paper, p, 'length')
        if math.isfinite(v) and v < avg_bound - BOUND_TOLERANCE:
            flags.append(BoundFlag('Table 1', p, 'average', v, avg_bound))
    for p in PLANNERS:
        for s, sc in SCENARIOS.items():
            v = paper_table2(paper, p, s, 'length')
            if math.isfinite(v) and v < sc.euclid - BOUND_TOLERANCE:
                flags.append(BoundFlag('Table 2', p, s, v, sc.euclid))
    return flags
