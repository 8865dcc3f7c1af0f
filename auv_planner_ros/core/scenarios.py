"""The paper's five start/goal pairs on a 992 x 992 grid (cell units, x = column, y = row).

Their straight-line distances equal the paper's straight-line rows (Table 2: the Theta* and
untrained ST-Transformer lengths), which is how these coordinates were recovered.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['Scenario', 'SCENARIOS', 'SCENARIO_GRID', 'scaled_scenario']

SCENARIO_GRID = 992


@dataclass(frozen=True)
class Scenario:
    name: str
    start: tuple[float, float]
    goal: tuple[float, float]

    @property
    def euclid(self) -> float:
        """Straight-line start-goal distance: a lower bound on any successful path length."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])


SCENARIOS: dict[str, Scenario] = {
    s.name: s for s in (
        Scenario('diagonal', (71.0, 71.0), (921.0, 921.0)),
        Scenario('cross', (846.0, 146.0), (146.0, 846.0)),
        Scenario('medium', (200.0, 300.0), (665.0, 765.0)),
        Scenario('reverse', (800.0, 800.0), (300.0, 300.0)),
        Scenario('long', (46.0, 946.0), (946.0, 46.0)),
    )
}


def scaled_scenario(scenario: Scenario, shape: tuple[int, int]) -> Scenario:
    """The scenario's endpoints scaled from the 992 grid to another (H, W), rounded to cells."""
    h, w = shape
    sx = (w - 1) / (SCENARIO_GRID - 1)
    sy = (h - 1) / (SCENARIO_GRID - 1)

    def f(p):
        return (float(round(p[0] * sx)), float(round(p[1] * sy)))

    return Scenario(scenario.name, f(scenario.start), f(scenario.goal))
