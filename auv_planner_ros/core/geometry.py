"""Shared path geometry: line of sight, polyline resampling, shortcutting.

Every planner that needs one of these calls the function here, so "collision-free" means the
same thing everywhere. The line-of-sight test is a conservative supercover in the package's
cell geometry (cell ``(r, c)`` is the square ``[c - 0.5, c + 0.5) x [r - 0.5, r + 0.5)``): a
segment passes only if every cell it touches is safe, including both side cells where it runs
exactly through a cell corner. Every point on a passing segment therefore has a safe nearest
cell, so ``metrics.collision_rate`` of a path made of passing segments is exactly 0. Through
corners this is the MovingAI "no corner cutting" rule, so every 8-connected grid path that
obeys that rule passes too.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

__all__ = ['segment_is_free', 'point_is_free', 'path_is_free', 'first_blocked_segment',
           'path_length', 'arc_lengths', 'resample', 'point_at', 'shortcut', 'shortcut_mask',
           'as_path', 'bilinear_cell']

_EPS = 1e-12


def as_path(points) -> np.ndarray:
    """Validate and convert to the package's path form: (N, 2) float64, C-contiguous."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'a path is an (N, 2) array of [x, y], got shape {p.shape}')
    return p


@njit(cache=True, nogil=True)
def bilinear_cell(h, w, x, y):
    """Where a bilinear lookup at grid point (x, y) of an (h, w) grid reads, clamped to the
    grid (h, w >= 2): (x, y) clamped, the top-left corner (r0, c0) of the four cells it
    blends, and the fractions (fx, fy) of the way to the next column and row."""
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    c0 = min(int(x), w - 2)
    r0 = min(int(y), h - 2)
    return x, y, r0, c0, x - c0, y - r0


@njit(cache=True, nogil=True)
def _cell_blocked(blocked, r, c):
    h, w = blocked.shape
    if r < 0 or c < 0 or r >= h or c >= w:
        return True
    return blocked[r, c] != 0


@njit(cache=True, nogil=True)
def point_is_free(blocked, x, y):
    """True when (x, y) lies on the grid and its nearest cell is not blocked."""
    return not _cell_blocked(blocked, int(math.floor(y + 0.5)), int(math.floor(x + 0.5)))


@njit(cache=True, nogil=True)
def segment_is_free(blocked, x0, y0, x1, y1):
    """True when no cell touched by the segment (x0, y0)-(x1, y1) is blocked or off the grid.

    ``blocked``: uint8 (H, W), nonzero = unsafe (``Terrain.unsafe_u8``).
    """
    # Shift so that cell c spans [c, c + 1): the nearest cell is then floor(u).
    u0 = x0 + 0.5
    v0 = y0 + 0.5
    u1 = x1 + 0.5
    v1 = y1 + 0.5
    c = int(math.floor(u0))
    r = int(math.floor(v0))
    ce = int(math.floor(u1))
    re = int(math.floor(v1))
    du = u1 - u0
    dv = v1 - v0
    inf = np.inf
    if du > 0:
        sc = 1
        tdx = 1.0 / du
        tmx = (c + 1 - u0) * tdx
    elif du < 0:
        sc = -1
        tdx = -1.0 / du
        tmx = (u0 - c) * tdx
    else:
        sc = 0
        tdx = inf
        tmx = inf
    if dv > 0:
        sr = 1
        tdy = 1.0 / dv
        tmy = (r + 1 - v0) * tdy
    elif dv < 0:
        sr = -1
        tdy = -1.0 / dv
        tmy = (v0 - r) * tdy
    else:
        sr = 0
        tdy = inf
        tmy = inf
    # A segment lying exactly on a cell boundary line touches the cells on both sides.
    side_col = du == 0.0 and u0 == math.floor(u0)
    side_row = dv == 0.0 and v0 == math.floor(v0)
    steps_left = abs(ce - c) + abs(re - r) + 2
    while True:
        if _cell_blocked(blocked, r, c):
            return False
        if side_col and _cell_blocked(blocked, r, c - 1):
            return False
        if side_row and _cell_blocked(blocked, r - 1, c):
            return False
        if c == ce and r == re:
            return True
        steps_left -= 1
        if steps_left <= 0:
            # Floating-point drift near the end: the end cell decides.
            return not _cell_blocked(blocked, re, ce)
        if sr == 0 or (sc != 0 and tmx < tmy - _EPS * (1.0 + tmy)):
            c += sc
            tmx += tdx
        elif sc == 0 or tmy < tmx - _EPS * (1.0 + tmx):
            r += sr
            tmy += tdy
        else:
            # Exactly through a corner: both side cells are touched.
            if _cell_blocked(blocked, r, c + sc) or _cell_blocked(blocked, r + sr, c):
                return False
            c += sc
            r += sr
            tmx += tdx
            tmy += tdy
            steps_left -= 1


@njit(cache=True, nogil=True)
def first_blocked_segment(blocked, path):
    """Index i of the first segment path[i]-path[i+1] that is not free, or -1."""
    for i in range(path.shape[0] - 1):
        if not segment_is_free(blocked, path[i, 0], path[i, 1], path[i + 1, 0], path[i + 1, 1]):
            return i
    if path.shape[0] == 1:
        r = int(math.floor(path[0, 1] + 0.5))
        c = int(math.floor(path[0, 0] + 0.5))
        if _cell_blocked(blocked, r, c):
            return 0
    return -1


def path_is_free(blocked: np.ndarray, path: np.ndarray) -> bool:
    """Every segment of the polyline passes the line-of-sight test."""
    return first_blocked_segment(blocked, as_path(path)) < 0


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths, cells."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex, starting at 0."""
    p = np.asarray(path, dtype=np.float64)
    s = np.zeros(len(p))
    if len(p) > 1:
        np.cumsum(np.hypot(*np.diff(p, axis=0).T), out=s[1:])
    return s


def point_at(path: np.ndarray, s: np.ndarray | float, cum: np.ndarray | None = None) -> np.ndarray:
    """Point(s) at arc length ``s`` along the polyline (clamped to its ends)."""
    p = np.asarray(path, dtype=np.float64)
    if cum is None:
        cum = arc_lengths(p)
    s_arr = np.clip(np.asarray(s, dtype=np.float64), 0.0, cum[-1])
    if len(p) == 1:
        return np.broadcast_to(p[0], np.shape(s_arr) + (2,)).copy()
    i = np.clip(np.searchsorted(cum, s_arr, side='right') - 1, 0, len(p) - 2)
    seg = cum[i + 1] - cum[i]
    f = np.where(seg > 0, (s_arr - cum[i]) / np.where(seg > 0, seg, 1.0), 0.0)
    return p[i] + f[..., None] * (p[i + 1] - p[i])


def resample(path: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` of arc length from the start, plus the end point.

    Samples at s = 0, step, 2 step, ... < L, then L: endpoints always included, every sample
    on the polyline. A single-point path returns itself.
    """
    if step <= 0:
        raise ValueError(f'resample step must be positive, got {step}')
    p = as_path(path)
    if len(p) < 2:
        return p.copy()
    cum = arc_lengths(p)
    total = cum[-1]
    n = int(math.floor(total / step + 1e-9))
    s = np.arange(n + 1) * step
    if total - s[-1] > 1e-9 * max(1.0, total):
        s = np.append(s, total)
    else:
        s[-1] = total
    return point_at(p, s, cum)


@njit(cache=True, nogil=True)
def shortcut_mask(blocked, path):
    """bool mask of the vertices greedy string pulling keeps (compiled; see :func:`shortcut`)."""
    n = path.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and segment_is_free(blocked, path[i, 0], path[i, 1],
                                            path[j + 1, 0], path[j + 1, 1]):
            j += 1
        keep[j] = True
        i = j
    return keep


def shortcut(blocked: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Greedy string pulling: from each kept vertex, jump to the farthest visible successor.

    Never adds a blocked segment, never lengthens the path (triangle inequality), keeps the
    endpoints. Input segments should already be free; those that are not stay as they are.
    """
    p = as_path(path)
    if len(p) < 3:
        return p.copy()
    return p[shortcut_mask(blocked, p)]
