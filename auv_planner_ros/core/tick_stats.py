"""Timing of a fixed-rate control loop: ticks late or skipped, tick compute percentiles.

Lateness is measured on the schedule the first tick anchors (a timer keeps its period grid):
a tick starting more than ``late_fraction`` of a period after its slot, or a slot skipped
altogether, counts as late. The grid's phase is learnt, not assumed: the first tick may itself
be late, so the anchor moves earlier whenever a tick arrives before the slot it predicts.
"""
from __future__ import annotations

from collections import deque
from typing import Iterable

import numpy as np

__all__ = ['TickStats', 'percentiles']


def percentiles(values: Iterable[float]) -> tuple[float, float, float]:
    """(p50, p99, max) of the values; zeros when there are none."""
    a = np.fromiter(values, dtype=np.float64)
    if a.size == 0:
        return 0.0, 0.0, 0.0
    p50, p99 = np.percentile(a, [50, 99])
    return float(p50), float(p99), float(a.max())


class TickStats:
    """Counts ticks against the period grid and keeps the last ``window`` tick durations.

    Both the wall time of each tick and the CPU time its thread spent in it are kept: on a
    loaded machine the two differ by the time the scheduler gave to other processes.
    """

    def __init__(self, *, window: int = 4096) -> None:
        self.tick_ms: deque[float] = deque(maxlen=window)
        self.cpu_ms: deque[float] = deque(maxlen=window)
        self.ticks = 0
        self.late = 0
        self.skipped = 0
        self._t0: float | None = None
        self._last_slot = -1

    def reset(self) -> None:
        """Forget everything (e.g. to measure a running phase only)."""
        self.tick_ms.clear()
        self.cpu_ms.clear()
        self.ticks = self.late = self.skipped = 0
        self.restart_schedule()

    def restart_schedule(self) -> None:
        """The next tick anchors a new period grid (the period changed)."""
        self._t0 = None
        self._last_slot = -1

    def tick_started(self, now: float, *, period: float, late_fraction: float) -> None:
        """Account one tick starting at monotonic time ``now``."""
        self.ticks += 1
        if self._t0 is None:
            self._t0 = now
            self._last_slot = 0
            return
        slot = self._last_slot + 1
        delay = now - (self._t0 + slot * period)
        if delay < 0.0:
            self._t0 += delay
            delay = 0.0
        skipped = int(delay // period)
        if skipped:
            slot += skipped
            delay -= skipped * period
            self.skipped += skipped
        if skipped or delay > late_fraction * period:
            self.late += 1
        self._last_slot = slot

    def tick_finished(self, wall_ms: float, cpu_ms: float) -> None:
        self.tick_ms.append(wall_ms)
        self.cpu_ms.append(cpu_ms)

    def values(self) -> dict[str, str]:
        """The diagnostics keys of the loop timing."""
        p50, p99, mx = percentiles(self.tick_ms)
        ticks = max(self.ticks, 1)
        return {
            'ticks': str(self.ticks),
            'ticks_late': str(self.late),
            'ticks_skipped': str(self.skipped),
            'ticks_on_time_pct': f'{100.0 * (1 - self.late / ticks):.2f}',
            'tick_compute_p50_ms': f'{p50:.3f}',
            'tick_compute_p99_ms': f'{p99:.3f}',
            'tick_compute_max_ms': f'{mx:.3f}',
            'tick_cpu_p99_ms': f'{percentiles(self.cpu_ms)[1]:.3f}',
        }
