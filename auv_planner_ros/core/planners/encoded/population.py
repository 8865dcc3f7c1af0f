"""The first population and the number of control points, from the terrain alone.

The initial population is the straight line, lateral bows and S-shapes of spread amplitudes,
and random points; it never uses another planner's solution. ``K`` adapts to the terrain: more
points when the straight line crosses more unsafe ground.
"""
from __future__ import annotations

import numpy as np

from .encoding import PathEncoding
from ...geometry import resample
from ...metrics import COLLISION_STEP
from ...terrain import Terrain

__all__ = ['straight_line_crossings', 'adaptive_control_points', 'initial_population']


def straight_line_crossings(terrain: Terrain, start: np.ndarray, goal: np.ndarray
                            ) -> tuple[int, float]:
    """(number of separate unsafe stretches, unsafe fraction) along the straight segment."""
    seg = np.stack([np.asarray(start, float), np.asarray(goal, float)])
    pts = resample(seg, COLLISION_STEP)
    bad = terrain.is_unsafe_at(pts)
    runs = int(np.count_nonzero(bad[1:] & ~bad[:-1]) + (1 if bad[0] else 0))
    return runs, float(bad.mean())


def adaptive_control_points(terrain: Terrain, start: np.ndarray, goal: np.ndarray, *,
                            k_min: int, k_max: int, per_crossing: float = 2.0,
                            per_unsafe: float = 12.0) -> int:
    """K grows with the unsafe stretches and the unsafe share of the straight segment.

    A free straight line needs no more than ``k_min``; every obstacle crossed needs about two
    more points to bend around it, and long blocked stretches more still.
    """
    runs, frac = straight_line_crossings(terrain, start, goal)
    k = k_min + per_crossing * runs + per_unsafe * frac
    return int(np.clip(round(k), k_min, k_max))


def initial_population(encoding: PathEncoding, size: int, rng: np.random.Generator, *,
                       random_share: float = 0.25, jitter: float = 0.04) -> np.ndarray:
    """Straight-line-based and random genomes; never another planner's path.

    Row 0 is the straight segment; then lateral bows ``A sin(pi t)`` (and S-shapes) with
    amplitudes spread over the lateral bounds, jittered; the last ``random_share`` are control
    points drawn uniformly in the bounds, sorted along the segment.
    """
    enc = encoding
    size = int(size)
    n_random = int(round(random_share * size)) if size > 2 else 0
    n_line = size - n_random
    t = np.arange(1, enc.k + 1) / (enc.k + 1)
    lat_max = enc.upper[1]
    amps = np.linspace(-lat_max, lat_max, max(n_line - 1, 1)) if n_line > 1 else np.zeros(0)
    amps = amps[np.argsort(np.abs(amps), kind='stable')]
    profiles = [np.zeros(enc.k)]
    for i, a in enumerate(amps):
        shape = np.sin(np.pi * t) if i % 3 != 2 else np.sin(2.0 * np.pi * t)
        profiles.append(a * shape)
    lat = np.array(profiles[:n_line])
    g = enc.straight_line(lat)
    if n_line > 1:
        noise = rng.normal(0.0, jitter, size=(n_line - 1, enc.dim)) * enc.range
        g[1:] += noise
    if n_random:
        r = rng.uniform(enc.lower, enc.upper, size=(n_random, enc.dim)).reshape(n_random, enc.k, 2)
        r[..., 0] = np.sort(r[..., 0], axis=1)
        g = np.concatenate([g, r.reshape(n_random, enc.dim)])
    return enc.clip(g)
