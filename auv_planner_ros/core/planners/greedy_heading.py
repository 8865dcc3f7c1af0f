"""``greedy_heading``: the non-learned reactive baseline the ST-Transformer is measured against.

Each step moves ``eta`` cells along the *safe heading closest to the goal*: the goal direction
rotated by 0, +-``angle_step``, +-2 ``angle_step``, ... as long as the heading stays within the
ST-Transformer's own validity cone (its cosine with the goal direction at least
``backward_cos``), taking the first whose step passes the shared line-of-sight test
(:func:`..geometry.segment_is_free`). When none does it falls back to the raw goal direction,
unchecked -- the ST-Transformer's fallback (:mod:`.st_transformer`), so the two planners differ
only in where the candidate heading comes from: a learned prediction there, a fixed search
order here. Like the ST-Transformer it has no memory and no map beyond the step it tests, so it
can collide and can oscillate in front of a concave obstacle; ``info['fallbacks']`` counts the
unchecked steps.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar

from numba import njit
import numpy as np

from .base import StepperPlanner, StepStatus
from .stepping import first_safe_heading, SteppingLaw
from ..params import param
from ..terrain import Terrain

__all__ = ['GreedyHeadingConfig', 'GreedyHeadingStepper', 'GreedyHeadingPlanner',
           'greedy_step']


@dataclass(frozen=True)
class GreedyHeadingConfig:
    eta: float = param(2.0, "step size in cells (the ST-Transformer's)", low=0.1, high=20.0)
    goal_reach: float = param(1.0, 'distance (cells) to the goal at which the stepper reports '
                              'REACHED (the path then ends exactly at the goal)', low=1e-3)
    angle_step: float = param(10.0, 'heading increment (degrees) of the search', low=0.5,
                              high=90.0)
    backward_cos: float = param(0.5, 'headings whose cosine with the goal direction is below '
                                "this are not tried (the ST-Transformer's validity cone)",
                                low=-1.0, high=1.0)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)


@njit(cache=True, nogil=True)
def greedy_step(blocked, px, py, gx, gy, eta, angle_step, backward_cos):
    """(nx, ny, fallback): the next position of the greedy rule from (px, py) toward (gx, gy)."""
    dx = gx - px
    dy = gy - py
    dist = math.hypot(dx, dy)
    if dist <= eta:
        return gx, gy, False
    ux = dx / dist
    uy = dy / dist
    k_max = int(math.floor(math.acos(max(-1.0, min(1.0, backward_cos))) / angle_step + 1e-9))
    # Every heading up to k_max steps off lies within the cone: no cosine test (-2).
    found, nx, ny, _, _ = first_safe_heading(blocked, px, py, ux, uy, eta, angle_step, 0,
                                             2 * k_max + 1, ux, uy, -2.0)
    if found:
        return nx, ny, False
    return px + eta * ux, py + eta * uy, True


class GreedyHeadingStepper(SteppingLaw):
    """The greedy rule one step at a time (the Stepper protocol)."""

    def __init__(self, config: GreedyHeadingConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config if config is not None else GreedyHeadingConfig()
        self.step_size = float(cfg.eta)
        self._fallbacks = 0

    def _begin(self, terrain: Terrain, seed: int) -> None:
        self._blocked = terrain.unsafe_u8
        self._fallbacks = 0
        if math.hypot(*(self._goal - self._p)) <= self.config.goal_reach:
            self._status = StepStatus.REACHED

    def _advance(self) -> None:
        cfg = self.config
        st = self._state  # [x, y, vx, vy]
        nx, ny, fb = greedy_step(self._blocked, st[0], st[1], self._goal[0], self._goal[1],
                                 cfg.eta, math.radians(cfg.angle_step), cfg.backward_cos)
        new = self.clamp(np.array((nx, ny)))
        v = new - st[0:2]
        st[0:2] = new
        st[2:4] = v
        self._fallbacks += int(fb)
        self._forces = {'direction': v / max(1e-12, math.hypot(*v))}
        if math.hypot(*(self._goal - new)) <= cfg.goal_reach:
            self._status = StepStatus.REACHED

    def stats(self) -> dict[str, Any]:
        return {'fallbacks': self._fallbacks, 'model_steps': self._steps,
                'fallback_rate': self._fallbacks / self._steps if self._steps else 0.0}


class GreedyHeadingPlanner(StepperPlanner):
    """``greedy_heading``: a rollout of :class:`GreedyHeadingStepper` (no safety shield)."""

    name: ClassVar[str] = 'greedy_heading'
    Config = GreedyHeadingConfig

    def make_stepper(self) -> GreedyHeadingStepper:
        return GreedyHeadingStepper(self.config)
