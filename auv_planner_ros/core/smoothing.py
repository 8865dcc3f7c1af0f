"""Polyline smoothing that keeps a free path free: vertex relaxation, densifying, fillets.

Every planner that smooths its route calls these (the waypoint decoder of the encoded
metaheuristics and ACO), so "smoothed" means the same thing everywhere. Each step only moves a
vertex while both of its legs pass :func:`core.geometry.segment_is_free`, or inserts pieces of
segments already free, so a collision-free input stays collision-free.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from .geometry import first_blocked_segment, resample, segment_is_free, shortcut

__all__ = ['tighten_polyline', 'densify', 'round_corners', 'free_resampled']


@njit(cache=True, nogil=True)
def _tighten_polyline(blocked, path, rounds, pull):
    """In place: slide each interior vertex towards the chord of its neighbours while both of
    its legs stay free; returns how many moves were made."""
    n = path.shape[0]
    moves = 0
    for _ in range(rounds):
        moved = False
        for i in range(1, n - 1):
            x = path[i, 0] + pull * (0.5 * (path[i - 1, 0] + path[i + 1, 0]) - path[i, 0])
            y = path[i, 1] + pull * (0.5 * (path[i - 1, 1] + path[i + 1, 1]) - path[i, 1])
            if abs(x - path[i, 0]) + abs(y - path[i, 1]) < 1e-3:
                continue
            if (segment_is_free(blocked, path[i - 1, 0], path[i - 1, 1], x, y)
                    and segment_is_free(blocked, x, y, path[i + 1, 0], path[i + 1, 1])):
                path[i, 0] = x
                path[i, 1] = y
                moved = True
                moves += 1
        if not moved:
            break
    return moves


def tighten_polyline(blocked: np.ndarray, path: np.ndarray, *, rounds: int = 30,
                     pull: float = 0.5) -> np.ndarray:
    """A free polyline pulled taut: vertex relaxation towards the neighbours' chord, then the
    shared string pulling, alternately. Every move keeps both legs of the vertex free, and
    moving a vertex towards the chord of its neighbours never lengthens the path, so a free
    input stays free and gets no longer. Greedy string pulling alone leaves the zigzags of a
    route that hugs a rough shore; this removes most of them.
    """
    p = np.array(path, dtype=np.float64)
    if len(p) < 3:
        return p
    for _ in range(3):
        moved = _tighten_polyline(blocked, p, int(rounds), float(pull))
        p = shortcut(blocked, p)
        if moved == 0 or len(p) < 3:
            break
    return p


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """The polyline with points inserted so that no segment is longer than ``step``.

    Unlike arc-length resampling it keeps every vertex, so each new segment is a piece of an old
    one: a free polyline stays free.
    """
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 2:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    n = np.maximum(1, np.ceil(seg / step - 1e-9).astype(np.intp))
    parts = [p[i] + (p[i + 1] - p[i]) * (np.arange(n[i])[:, None] / n[i])
             for i in range(len(p) - 1)]
    return np.vstack(parts + [p[-1:]])


def round_corners(blocked: np.ndarray, path: np.ndarray, *, fillet: float = 12.0,
                  step: float = 1.0) -> np.ndarray:
    """Replace each corner of a free polyline by a quadratic Bezier fillet that stays free.

    The fillet starts ``d`` before and ends ``d`` after the vertex (``d`` at most ``fillet`` and
    0.45 of either leg), is sampled every ``step`` cells, and is kept only if every piece of it
    passes ``segment_is_free``; otherwise ``d`` halves, down to a sharp corner. The legs between
    fillets are sub-segments of free legs, so a free input stays free.
    """
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 3 or fillet <= 0:
        return p.copy()
    out = [p[0]]
    for i in range(1, len(p) - 1):
        a, v, b = p[i - 1], p[i], p[i + 1]
        la = float(np.hypot(*(v - a)))
        lb = float(np.hypot(*(b - v)))
        d = min(fillet, 0.45 * la, 0.45 * lb)
        placed = False
        while d >= 1.0:
            s = v + (a - v) * (d / la)
            e = v + (b - v) * (d / lb)
            n = max(2, int(math.ceil(2.0 * d / step)))
            t = np.linspace(0.0, 1.0, n + 1)[:, None]
            bez = (1 - t) ** 2 * s + 2 * (1 - t) * t * v + t ** 2 * e
            chain = np.vstack([out[-1][None], bez])
            if first_blocked_segment(blocked, np.ascontiguousarray(chain)) < 0:
                out.extend(bez)
                placed = True
                break
            d *= 0.5
        if not placed:
            out.append(v)
    out.append(p[-1])
    return np.asarray(out)


def free_resampled(blocked: np.ndarray, path: np.ndarray, start: np.ndarray, goal: np.ndarray,
                   *, spacing: float) -> tuple[np.ndarray, bool]:
    """The path resampled every ``spacing`` cells with its exact endpoints, and whether it is
    free. Arc-length resampling (equal segments, so the paper's smoothness measures curvature
    only) is preferred; where it cuts a corner, the densified polyline (every vertex kept) is
    used; when both are blocked, the resampled one is returned with ``False``.
    """
    even = resample(path, spacing)
    for cand in (even, densify(path, spacing)):
        cand[0] = start
        cand[-1] = goal
        if first_blocked_segment(blocked, np.ascontiguousarray(cand)) < 0:
            return cand, True
    return even, False
