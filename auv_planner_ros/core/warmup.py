"""Warm-up: compile (or load from numba's cache) a planner's kernels once per process.

The first plan of a process would otherwise spend its time compiling: a time-budgeted planner
would stop early with a different result than its iteration budget gives, a node would miss
its first control ticks, and a benchmark would time the compiler. :func:`warm_up` plans once on
a tiny open grid, at most once per process for each planner class and options. A planner
class whose kernels depend on options it is not run with may list the planners to warm
instead (a ``warm_up_variants()`` method returning planner instances, e.g. every guide of
RRT*, each with a tiny budget).

A node's ticks have kernels of their own (the line-of-sight tests of the follower and the
surge limiter), and so has its map thread (an OccupancyGrid's conversion, the safe components'
labelling): :func:`warm_drive` loads them once per process, with the argument types a tick and
a map pass (read-only masks), so neither the first driving tick nor the first map pays it.

What it does not do is prepare a particular terrain: the fields a planner derives from a
terrain are computed on its first plan on that terrain (:mod:`core.derived`).

:func:`freeze_heap` ends a node's warm-up: the ~270 000 objects a node process holds by then
(numba's compiled dispatchers, torch, rclpy: all kept for the process's life) are moved out of
the cyclic garbage collector's reach (``gc.freeze``). A full collection walks them all, holding
the interpreter lock ~0.4 s on this machine, and the collector starts one on its own now and
then: a control tick waiting behind it misses a dozen periods.
"""
from __future__ import annotations

import gc
import time
from typing import Any, Hashable

import numpy as np

from .episode_maps import prepare_terrain
from .geometry import segment_is_free
from .maps import occupancy_terrain
from .surge_limiter import SurgeLimiter
from .terrain import Terrain
from .vehicle import UnicycleModel

__all__ = ['warm_up', 'warm_drive', 'freeze_heap', 'TINY_GRID']

TINY_GRID = 16
"""Side (cells) of the open grid the warm-up plans on, from (2, 2) to (13, 13)."""

_WARM: set[Hashable] = set()


def _key(planner: Any) -> Hashable:
    return (type(planner), repr(getattr(planner, 'config', None)))


def warm_up(planner: Any) -> float:
    """Plan once on a tiny open grid (as elevation and as OccupancyGrid codes) unless this
    planner class and options are warm already; returns the seconds spent (0.0 when already
    warm). A planner that fails there raises, as
    it would on its first real plan; it is not tried again."""
    key = _key(planner)
    if key in _WARM:
        return 0.0
    variants = getattr(planner, 'warm_up_variants', None)
    runs = list(variants()) if variants is not None else [planner]
    # Marked before running: a planner may warm itself from inside plan().
    _WARM.update({key} | {_key(p) for p in runs})
    t0 = time.perf_counter()
    # Both kinds of map a node is given: an elevation grid, and an OccupancyGrid's codes (the
    # laws read its elevation through the codes, another compiled specialisation).
    for tiny in (Terrain(np.zeros((TINY_GRID, TINY_GRID))),
                 occupancy_terrain(np.zeros((TINY_GRID, TINY_GRID), dtype=np.int8), tau=0.6)):
        for p in runs:
            p.plan(tiny, (2.0, 2.0), (TINY_GRID - 3.0, TINY_GRID - 3.0), seed=0)
    return time.perf_counter() - t0


_DRIVE_WARM = False


def warm_drive() -> None:
    """Run the kernels a driving tick and a map's preparation call once, on a tiny open grid
    (once per process)."""
    global _DRIVE_WARM
    if _DRIVE_WARM:
        return
    _DRIVE_WARM = True
    tiny = occupancy_terrain(np.zeros((TINY_GRID, TINY_GRID), dtype=np.int8), tau=0.6)
    prepare_terrain(tiny)
    segment_is_free(tiny.unsafe_u8, 2.0, 2.0, 5.0, 5.0)
    model = UnicycleModel()
    model.reset(2.0, 2.0)
    SurgeLimiter().limit(tiny, model, 1.0, 0.1, np.array((2.0, 2.0)), horizon=0.1)


_FROZEN = False


def freeze_heap() -> int:
    """Exempt every object alive now from the cyclic collector (module doc), once per process
    (a later call could freeze an episode's garbage, fields and all); returns how many objects
    are exempt. Garbage created later is collected as before."""
    global _FROZEN
    if not _FROZEN:
        _FROZEN = True
        gc.freeze()
    return gc.get_freeze_count()
