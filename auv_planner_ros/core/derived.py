"""Arrays derived from a terrain, computed once per terrain and key.

Planners derive fields from a terrain (snap targets, signed distances, lattice graphs) that
cost milliseconds to build and are reused by every plan on that terrain. They live here, keyed
weakly by the terrain, so they go when the terrain goes; a :class:`~core.terrain.Terrain` is
immutable after construction, so a derived value never goes stale.
"""
from __future__ import annotations

from typing import Callable, Hashable, TypeVar
import weakref

import numpy as np

from .terrain import Terrain

__all__ = ['derived', 'derived_arrays']

T = TypeVar('T')

_CACHE: 'weakref.WeakKeyDictionary[Terrain, dict]' = weakref.WeakKeyDictionary()


def derived(terrain: Terrain, key: Hashable, build: Callable[[], T]) -> T:
    """``build()`` for this terrain and key, computed on the first call only."""
    per = _CACHE.setdefault(terrain, {})
    if key not in per:
        per[key] = build()
    return per[key]


def derived_arrays(terrain: Terrain) -> list:
    """The numpy arrays derived for this terrain so far (to report the memory a map holds)."""
    return [v for v in _CACHE.get(terrain, {}).values() if isinstance(v, np.ndarray)]
