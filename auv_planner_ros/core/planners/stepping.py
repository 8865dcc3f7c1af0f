"""The plumbing every stepping law shares: state, the closed-loop inputs, the protocol's reads.

A law (the Stepper protocol of :mod:`.base`) keeps a position, a velocity, a status and the
force terms of its last step; ``step`` may be handed a measured position and velocity first,
and must not run before ``reset``. :class:`SteppingLaw` does that once; a law implements
``_begin`` (after the common reset) and ``_advance`` (one step from ``self._p``).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .base import StepOutcome, StepStatus
from ..terrain import Terrain

__all__ = ['SteppingLaw']


class SteppingLaw:
    """Base of the stepping laws: ``reset`` / ``step`` / ``status`` / ``position`` / ...

    ``velocity_scale``: the stored velocity times this is the velocity the protocol reports (in
    cells/step); a supplied velocity is divided by it.
    """

    step_size: float = 1.0
    velocity_scale: float = 1.0

    def __init__(self) -> None:
        self._terrain: Terrain | None = None
        self._status = StepStatus.RUNNING
        self._p = np.zeros(2)
        self._v = np.zeros(2)
        self._start = np.zeros(2)
        self._goal = np.zeros(2)
        self._forces: dict[str, np.ndarray] = {}

    # ----------------------------------------------------------------- what a law implements
    def _begin(self, terrain: Terrain, seed: int) -> None:
        """Law-specific reset, after the common state is set (may set ``self._status``)."""

    def _advance(self) -> None:
        """One step from ``self._p`` / ``self._v`` while RUNNING: update them and the status."""
        raise NotImplementedError

    def _on_position(self, p: np.ndarray) -> None:
        """A measured position replaced ``self._p`` (before the step)."""

    # ----------------------------------------------------------------- the protocol
    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0) -> None:
        self._terrain = terrain
        self._start = np.array(start, dtype=np.float64).reshape(2)
        self._goal = np.array(goal, dtype=np.float64).reshape(2)
        self._p = self._start.copy()
        self._v = np.zeros(2)
        self._forces = {}
        self._status = StepStatus.RUNNING
        self._begin(terrain, seed)

    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome:
        if self._terrain is None:
            raise RuntimeError(f'{type(self).__name__}.step() called before reset()')
        if position is not None:
            self._p = np.array(position, dtype=np.float64).reshape(2)
            self._on_position(self._p)
        if velocity is not None:
            self._v = np.array(velocity, dtype=np.float64).reshape(2) / self.velocity_scale
        if self._status is StepStatus.RUNNING:
            self._advance()
        return StepOutcome(self._p.copy(), self.velocity, self._status, self._forces)

    def clamp(self, p: np.ndarray) -> np.ndarray:
        """``p`` clamped onto the grid (a law's step never leaves it)."""
        assert self._terrain is not None
        p[0] = min(max(p[0], 0.0), self._terrain.width - 1.0)
        p[1] = min(max(p[1], 0.0), self._terrain.height - 1.0)
        return p

    @property
    def status(self) -> StepStatus:
        return self._status

    @property
    def position(self) -> np.ndarray:
        return self._p.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.velocity_scale * self._v

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {}
