"""Shared path encoding, decoders, batch evaluator and driver of the metaheuristic planners.

GA, PSO and BCO search the same space with the same fitness, so they differ only in how they
move candidates; ACO shares the corner rounding of the returned path.

Encoding. A candidate is ``K`` free control points between the fixed start and goal, stored as
(along, lateral) offsets in the start-goal aligned frame (``along`` from the start towards the
goal, ``lateral`` to its left): the straight line is ``lateral = 0``, and the bounds can be
wider sideways than along the line. ``K`` adapts to the terrain: more points when the straight
line crosses more unsafe ground (:func:`adaptive_control_points`).

Decoders (``decoder``):

- ``'waypoints'`` (default). The points are waypoints of a polyline from start to goal. Each
  waypoint in a cell with less than ``snap_clearance`` moves to the nearest cell that has it
  (an EDT feature transform); each leg that fails :func:`core.geometry.segment_is_free` is split
  at its midpoint, moved the same way, and both halves are connected in turn, up to
  ``max_depth`` splits; the chain is string-pulled with the shared shortcut. What is scored is
  that free, taut polyline; the returned path also has its corners rounded by quadratic
  fillets kept only where they stay free (:func:`round_corners`) and is resampled every
  ``output_spacing`` cells, so consecutive segments are equal and the paper's smoothness
  (second differences) is a small curvature measure. This is a decoder-based constraint
  handling in the sense of Michalewicz (*Genetic Algorithms + Data Structures*, 1996); the
  midpoint split is the node-insertion repair of Xiao et al.'s evolutionary planner/navigator
  (IEEE TEC 1(1), 1997). It is not another planner: no search, only snapping and bisection.
- ``'spline'``. The control polygon ``[start, c_1 .. c_K, goal]`` is a clamped uniform cubic
  B-spline (de Boor, *A Practical Guide to Splines*, 1978): through start and goal, C2, inside
  the convex hull of its control points (grid-clipped points keep it on the grid); collinear
  control points in order decode to the straight segment. Its repair is a gradient step on the
  clearance deficit through the basis functions (signed distance field), and its memetic step
  an elastic band (Laplacian shrink, then repair). On the default seabed's tight passages this
  decoder cannot be made collision-free even from a good route, which is why it is not the
  default.

Scoring. A batch is decoded and scored by compiled kernels that resample each polyline every
0.5 cell exactly as :func:`core.metrics.collision_rate` does (stretches far from unsafe ground
are skipped with a clearance bound that changes no count), count samples whose nearest cell is
unsafe, integrate the clearance deficit below ``clearance_margin`` (``Terrain.clearance``), and
measure length and turning (of the polyline, or of the spline's control polygon, which bounds
the curve's)::

    fitness = length + w_turn * turning + w_prox * deficit + penalty * unsafe_samples

``penalty`` exceeds the largest value the other terms can take for any candidate of the
encoding (every decoded path's length, turning and deficit are bounded by the encoding's
size), so any colliding candidate scores worse than any collision-free one however long, while
fewer unsafe samples still rank better than more.

Driver. :class:`EncodedPlanner` runs an optimiser coarse-to-fine (about ``K/2`` points, then
the population re-encoded with ``K`` by a least-squares refit), applies a memetic step to the
best few every ``local_every`` iterations (waypoint decoder: write each decoded path back into
its genome; spline decoder: the elastic band) and polishes the best at the end. The initial
population is the straight line, lateral bows and S-shapes of spread amplitudes, and random
points (:func:`initial_population`); it never uses another planner's solution. When the best
path of a search still touches unsafe ground (the supercover test of
:func:`core.geometry.first_blocked_segment`, or a collision sample), the search starts again
from a fresh population (``restarts``, continuing the seed's random stream); if every search
ends that way the planner fails and says why, rather than return a path it knows collides
(``return_colliding=True`` returns it, as the paper did).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass
import math
import time
from typing import Any, ClassVar
import weakref

from numba import njit
import numpy as np
from scipy import ndimage
from scipy.interpolate import BSpline

from .base import BasePlanner, failure
from ..errors import ParameterError
from ..geometry import (first_blocked_segment, resample, segment_is_free, shortcut,
                        shortcut_mask)
from ..metrics import COLLISION_STEP
from ..params import param
from ..terrain import Terrain

__all__ = ['spline_degree', 'clamped_knots', 'bspline_basis', 'compact_basis', 'PathEncoding',
           'BatchScore', 'PathEvaluator', 'score_polylines', 'snap_fields', 'round_corners',
           'tighten_polyline', 'densify',
           'straight_line_crossings', 'adaptive_control_points', 'initial_population',
           'MetaheuristicConfig', 'SearchState', 'EncodedPlanner', 'DECODERS']


# --------------------------------------------------------------------------- B-spline basis
_BASIS_CACHE: dict[tuple[int, int, int], np.ndarray] = {}


def spline_degree(n_ctrl: int, degree: int = 3) -> int:
    """``degree``, or ``n_ctrl - 1`` (a Bezier curve) when there are too few points."""
    return max(1, min(degree, n_ctrl - 1))


def clamped_knots(n_ctrl: int, degree: int = 3) -> np.ndarray:
    """The clamped uniform knot vector of ``n_ctrl`` control points (length n + degree + 1)."""
    k = spline_degree(n_ctrl, degree)
    inner = np.linspace(0.0, 1.0, n_ctrl - k + 1)
    return np.concatenate([np.zeros(k), inner, np.ones(k)])


def bspline_basis(n_ctrl: int, n_samples: int, degree: int = 3) -> np.ndarray:
    """(n_samples, n_ctrl) clamped uniform B-spline basis at uniform parameters in [0, 1].

    Rows sum to 1; the first row selects the first control point, the last row the last one,
    exactly.
    """
    key = (n_ctrl, n_samples, degree)
    b = _BASIS_CACHE.get(key)
    if b is None:
        if n_ctrl < 2 or n_samples < 2:
            raise ValueError('need at least 2 control points and 2 samples')
        u = np.linspace(0.0, 1.0, n_samples)
        k = spline_degree(n_ctrl, degree)
        b = BSpline.design_matrix(u, clamped_knots(n_ctrl, degree), k).toarray()
        b[0] = 0.0
        b[0, 0] = 1.0
        b[-1] = 0.0
        b[-1, -1] = 1.0
        b = np.ascontiguousarray(b)
        b.setflags(write=False)
        if len(_BASIS_CACHE) > 64:
            _BASIS_CACHE.clear()
        _BASIS_CACHE[key] = b
    return b


def _round_samples(n: float) -> int:
    """Sample counts rounded up to a multiple of 32, so the basis cache stays small."""
    return int(max(64, 32 * math.ceil(n / 32.0)))


# --------------------------------------------------------------------------- encoding
class PathEncoding:
    """``K`` control points as (along, lateral) offsets from the start in the start-goal frame.

    A genome is a flat vector ``[a_1, l_1, a_2, l_2, ...]`` of length ``2K``. ``lower`` and
    ``upper`` bound each gene (along within a margin around the segment, lateral within
    ``lateral_extent`` times the segment length); :meth:`clip` also keeps every control point on
    the grid, which keeps the whole curve on it.
    """

    def __init__(self, start: np.ndarray, goal: np.ndarray, k: int, shape: tuple[int, int], *,
                 lateral_extent: float = 0.6, degree: int = 3) -> None:
        if k < 1:
            raise ValueError(f'need at least one control point, got {k}')
        self.start = np.asarray(start, dtype=np.float64).reshape(2)
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.k = int(k)
        self.dim = 2 * self.k
        self.shape = (int(shape[0]), int(shape[1]))
        d = self.goal - self.start
        self.length = float(np.hypot(*d))
        if self.length > 0:
            self.axis = d / self.length
        else:
            self.axis = np.array([1.0, 0.0])
        self.normal = np.array([-self.axis[1], self.axis[0]])
        self.frame = np.stack([self.axis, self.normal])          # rows: unit vectors
        self.degree = spline_degree(self.k + 2, degree)
        self.knots = clamped_knots(self.k + 2, degree)
        h, w = self.shape
        diag = float(math.hypot(h - 1, w - 1))
        span = max(self.length, 1.0)
        lat = min(lateral_extent * span, diag)
        lo = np.tile([-0.15 * span, -lat], self.k)
        hi = np.tile([1.15 * span, lat], self.k)
        self.lower = lo
        self.upper = hi
        self.range = hi - lo
        self.grid_max = np.array([w - 1.0, h - 1.0])
        # Any decoded curve lies in the grid-clipped control polygon's hull: its length is at
        # most the polygon's, and every polygon leg is at most the grid diagonal.
        self.max_length = (self.k + 1) * diag

    # ------------------------------------------------------------- conversions
    def to_points(self, genomes: np.ndarray) -> np.ndarray:
        """(P, 2K) genomes -> (P, K, 2) control points in grid (x, y)."""
        g = np.asarray(genomes, dtype=np.float64).reshape(-1, self.k, 2)
        return self.start + g @ self.frame

    def from_points(self, points: np.ndarray) -> np.ndarray:
        """(P, K, 2) control points -> (P, 2K) genomes."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, self.k, 2)
        return ((p - self.start) @ self.frame.T).reshape(-1, self.dim)

    def clip(self, genomes: np.ndarray) -> np.ndarray:
        """Genomes within the gene bounds and with every control point on the grid."""
        g = np.clip(np.asarray(genomes, dtype=np.float64).reshape(-1, self.dim),
                    self.lower, self.upper)
        pts = np.clip(self.to_points(g), 0.0, self.grid_max)
        return self.from_points(pts)

    def control_polygons(self, genomes: np.ndarray) -> np.ndarray:
        """(P, K + 2, 2): start, the K control points, goal."""
        pts = self.to_points(genomes)
        n = pts.shape[0]
        s = np.broadcast_to(self.start, (n, 1, 2))
        e = np.broadcast_to(self.goal, (n, 1, 2))
        return np.concatenate([s, pts, e], axis=1)

    @staticmethod
    def polygon_lengths(polygons: np.ndarray) -> np.ndarray:
        d = np.diff(polygons, axis=1)
        return np.hypot(d[..., 0], d[..., 1]).sum(axis=1)

    def decode(self, genomes: np.ndarray, n_samples: int) -> np.ndarray:
        """(P, n_samples, 2) curve points at uniform spline parameters, start and goal exact."""
        poly = self.control_polygons(genomes)
        b = bspline_basis(poly.shape[1], int(n_samples), self.degree)
        out = np.matmul(b, poly)
        out[:, 0] = self.start
        out[:, -1] = self.goal
        return out

    def samples_for(self, genomes: np.ndarray, spacing: float) -> int:
        """A common sample count giving about ``spacing`` cells between curve samples."""
        lengths = self.polygon_lengths(self.control_polygons(genomes))
        return _round_samples(float(lengths.max()) / spacing + 2)

    def decode_path(self, genome: np.ndarray, spacing: float = 1.0) -> np.ndarray:
        """One genome as a path: the curve decoded densely, resampled every ``spacing`` cells.

        Arc-length resampling makes consecutive segments equal, so the paper's smoothness
        (second differences) measures curvature only, not parameter speed.
        """
        g = np.asarray(genome, dtype=np.float64).reshape(1, self.dim)
        n = self.samples_for(g, min(spacing, 1.0) / 4.0)
        dense = self.decode(g, n)[0]
        path = resample(dense, spacing)
        path[0] = self.start
        path[-1] = self.goal
        return path

    # ------------------------------------------------------------- constructions
    def straight_line(self, lateral: np.ndarray | float = 0.0) -> np.ndarray:
        """(P, 2K) genomes evenly spaced along the segment with the given lateral offsets.

        ``lateral`` is (P, K), (K,) or a scalar; zero gives the straight segment.
        """
        lat = np.asarray(lateral, dtype=np.float64)
        lat = np.broadcast_to(lat, (1, self.k)) if lat.ndim < 2 else lat
        along = self.length * np.arange(1, self.k + 1) / (self.k + 1)
        g = np.empty((lat.shape[0], self.k, 2))
        g[..., 0] = along
        g[..., 1] = lat
        return g.reshape(-1, self.dim)

    def fit_polyline(self, polyline: np.ndarray) -> np.ndarray:
        """The genome whose curve best fits a polyline from start to goal (least squares).

        The polyline is sampled at uniform arc length and matched to uniform spline parameters,
        the same correspondence :meth:`reencode` uses.
        """
        p = np.asarray(polyline, dtype=np.float64)
        m = max(4 * (self.k + 2), 64)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        s = np.linspace(0.0, cum[-1], m)
        pts = np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], axis=1)
        return self._fit_points(pts[None])[0]

    def _fit_points(self, curves: np.ndarray) -> np.ndarray:
        """Least-squares genomes for (P, M, 2) curve samples at uniform parameters."""
        m = curves.shape[1]
        b = bspline_basis(self.k + 2, m, self.degree)
        inner = b[:, 1:-1]
        rhs = (curves - b[None, :, 0, None] * self.start
               - b[None, :, -1, None] * self.goal)                  # (P, M, 2)
        sol, *_ = np.linalg.lstsq(inner, rhs.transpose(1, 0, 2).reshape(m, -1), rcond=None)
        pts = sol.reshape(self.k, -1, 2).transpose(1, 0, 2)
        return self.clip(self.from_points(pts))

    def reencode(self, genomes: np.ndarray, target: 'PathEncoding') -> np.ndarray:
        """Genomes of ``target`` (another K, same endpoints) approximating these curves."""
        m = max(8 * (target.k + 2), 96)
        return target._fit_points(self.decode(genomes, m))


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, nogil=True)
def _basis_funs(t, k, span, u, out, left, right):
    """The k + 1 nonzero B-spline basis values at u (Piegl & Tiller, The NURBS Book, A2.2)."""
    out[0] = 1.0
    for j in range(1, k + 1):
        left[j] = u - t[span + 1 - j]
        right[j] = t[span + j] - u
        saved = 0.0
        for r in range(j):
            tmp = out[r] / (right[r + 1] + left[j - r])
            out[r] = saved + right[r + 1] * tmp
            saved = left[j - r] * tmp
        out[j] = saved


@njit(cache=True, nogil=True)
def _compact_basis_kernel(t, k, n, weights, first):
    m = weights.shape[0]
    nb = np.empty(k + 1)
    left = np.empty(k + 1)
    right = np.empty(k + 1)
    for i in range(m):
        u = i / (m - 1)
        span = n - 1 if u >= 1.0 else min(k + int(u * (n - k)), n - 1)
        _basis_funs(t, k, span, u, nb, left, right)
        weights[i, :] = nb
        first[i] = span - k


_COMPACT_CACHE: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}


def compact_basis(n_ctrl: int, n_samples: int, degree: int = 3
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero band of :func:`bspline_basis`: weights (M, degree + 1) and first index (M,).

    Curve point i is ``sum_r weights[i, r] * ctrl[first[i] + r]``.
    """
    key = (n_ctrl, n_samples, degree)
    hit = _COMPACT_CACHE.get(key)
    if hit is None:
        k = spline_degree(n_ctrl, degree)
        weights = np.empty((n_samples, k + 1))
        first = np.empty(n_samples, dtype=np.int64)
        _compact_basis_kernel(clamped_knots(n_ctrl, degree), k, n_ctrl, weights, first)
        weights.setflags(write=False)
        first.setflags(write=False)
        if len(_COMPACT_CACHE) > 256:
            _COMPACT_CACHE.clear()
        hit = _COMPACT_CACHE[key] = (weights, first)
    return hit


@njit(cache=True, nogil=True)
def _curve(ctrl, weights, first, buf):
    """Curve points into buf[:M] (M = len(weights)); the ends are the end points exactly."""
    m = weights.shape[0]
    kp1 = weights.shape[1]
    n = ctrl.shape[0]
    for i in range(m):
        f = first[i]
        x = 0.0
        y = 0.0
        for r in range(kp1):
            x += weights[i, r] * ctrl[f + r, 0]
            y += weights[i, r] * ctrl[f + r, 1]
        buf[i, 0] = x
        buf[i, 1] = y
    buf[0, 0] = ctrl[0, 0]
    buf[0, 1] = ctrl[0, 1]
    buf[m - 1, 0] = ctrl[n - 1, 0]
    buf[m - 1, 1] = ctrl[n - 1, 1]


@njit(cache=True, nogil=True)
def _polygon_turning(ctrl):
    """Total absolute heading change of a polyline's vertices (zero-length legs skipped)."""
    turn = 0.0
    have = False
    prev = 0.0
    for i in range(1, ctrl.shape[0]):
        dx = ctrl[i, 0] - ctrl[i - 1, 0]
        dy = ctrl[i, 1] - ctrl[i - 1, 1]
        if math.hypot(dx, dy) <= 1e-9:
            continue
        hd = math.atan2(dy, dx)
        if have:
            turn += abs((hd - prev + math.pi) % (2.0 * math.pi) - math.pi)
        prev = hd
        have = True
    return turn


@njit(cache=True, nogil=True)
def _n_samples(total, step):
    """Sample count of metrics' resample(): s = 0, step, ... < total, then total."""
    n = int(math.floor(total / step + 1e-9))
    if total - n * step > 1e-9 * max(1.0, total):
        return n + 2
    return n + 1


@njit(cache=True, nogil=True)
def _score_polyline(poly, m, cum, unsafe, clearance, margin, out):
    """out[:4] = (length, unsafe samples, samples, clearance deficit) of poly[:m].

    The samples are metrics' 0.5-cell resampling (same arc lengths, same interpolation), but
    stretches far from unsafe ground are skipped: a sample whose cell has clearance ``C`` proves
    every sample within ``C - margin - 1.5`` cells of arc length is safe and clear (the EDT is
    1-Lipschitz and a point is within sqrt(2)/2 of its nearest cell centre), so skipping changes
    no count.
    """
    h = unsafe.shape[0]
    w = unsafe.shape[1]
    cum[0] = 0.0
    for i in range(1, m):
        dx = poly[i, 0] - poly[i - 1, 0]
        dy = poly[i, 1] - poly[i - 1, 1]
        cum[i] = cum[i - 1] + math.sqrt(dx * dx + dy * dy)
    total = cum[m - 1]
    count = _n_samples(total, 0.5)
    bad = 0
    deficit = 0.0
    seg = 0
    j = 0
    while j < count:
        s = total if j == count - 1 else j * 0.5
        while seg + 1 <= m - 2 and cum[seg + 1] <= s:
            seg += 1
        ln = cum[seg + 1] - cum[seg]
        f = (s - cum[seg]) / ln if ln > 0 else 0.0
        x = poly[seg, 0] + f * (poly[seg + 1, 0] - poly[seg, 0])
        y = poly[seg, 1] + f * (poly[seg + 1, 1] - poly[seg, 1])
        r = int(math.floor(y + 0.5))
        c = int(math.floor(x + 0.5))
        if r < 0 or c < 0 or r >= h or c >= w or unsafe[r, c] != 0:
            bad += 1
            deficit += margin
            j += 1
            continue
        cl = clearance[r, c]
        if cl < margin:
            deficit += margin - cl
            j += 1
            continue
        free = min(cl - margin - 1.5, x + 0.4, w - 0.6 - x, y + 0.4, h - 0.6 - y)
        if free >= 1.0:
            j += int(min(free * 2.0, count))
        else:
            j += 1
    out[0] = total
    out[1] = bad
    out[2] = count
    out[3] = deficit * 0.5


@njit(cache=True, nogil=True)
def _score_batch(ctrl, weights, first, unsafe, clearance, margin, out):
    n_paths = ctrl.shape[0]
    m = weights.shape[0]
    buf = np.empty((m, 2))
    cum = np.empty(m)
    for p in range(n_paths):
        _curve(ctrl[p], weights, first, buf)
        _score_polyline(buf, m, cum, unsafe, clearance, margin, out[p])
        out[p, 4] = _polygon_turning(ctrl[p])


@njit(cache=True, nogil=True)
def _repair_one(c, weights, first, sd, ux, uy, margin, gain, xmax, ymax, acc, wsum):
    """One repair pass on one control polygon, in place; False when it was already clear."""
    n = c.shape[0]
    m = weights.shape[0]
    kp1 = weights.shape[1]
    h = sd.shape[0]
    w = sd.shape[1]
    acc[:] = 0.0
    wsum[:] = 0.0
    hit = False
    for i in range(m):
        f = first[i]
        x = 0.0
        y = 0.0
        for r in range(kp1):
            x += weights[i, r] * c[f + r, 0]
            y += weights[i, r] * c[f + r, 1]
        row = min(max(int(math.floor(y + 0.5)), 0), h - 1)
        col = min(max(int(math.floor(x + 0.5)), 0), w - 1)
        d = margin - sd[row, col]
        if d <= 0.0:
            continue
        hit = True
        gx = d * ux[row, col]
        gy = d * uy[row, col]
        for r in range(kp1):
            acc[f + r, 0] += weights[i, r] * gx
            acc[f + r, 1] += weights[i, r] * gy
            wsum[f + r] += weights[i, r]
    if hit:
        for j in range(1, n - 1):
            if wsum[j] > 0.0:
                c[j, 0] = min(max(c[j, 0] + gain * acc[j, 0] / wsum[j], 0.0), xmax)
                c[j, 1] = min(max(c[j, 1] + gain * acc[j, 1] / wsum[j], 0.0), ymax)
    return hit


@njit(cache=True, nogil=True)
def _repair_batch(ctrl, weights, first, sd, ux, uy, margin, gain, steps, xmax, ymax):
    """In place: move interior control points out of the clearance deficit (see repair())."""
    n = ctrl.shape[1]
    acc = np.empty((n, 2))
    wsum = np.empty(n)
    for p in range(ctrl.shape[0]):
        for _ in range(steps):
            if not _repair_one(ctrl[p], weights, first, sd, ux, uy, margin, gain, xmax, ymax,
                               acc, wsum):
                break


@njit(cache=True, nogil=True)
def _tighten_batch(ctrl, weights, first, sd, ux, uy, margin, gain, shrink, steps, xmax, ymax):
    """In place: alternate a Laplacian shrink of the control polygon with a repair pass."""
    n = ctrl.shape[1]
    acc = np.empty((n, 2))
    wsum = np.empty(n)
    old = np.empty((n, 2))
    for p in range(ctrl.shape[0]):
        c = ctrl[p]
        for _ in range(steps):
            old[:] = c
            for j in range(1, n - 1):
                c[j, 0] += shrink * (0.5 * (old[j - 1, 0] + old[j + 1, 0]) - old[j, 0])
                c[j, 1] += shrink * (0.5 * (old[j - 1, 1] + old[j + 1, 1]) - old[j, 1])
            _repair_one(c, weights, first, sd, ux, uy, margin, gain, xmax, ymax, acc, wsum)


def score_polylines(terrain: Terrain, polylines, margin: float) -> np.ndarray:
    """(P, 4) per polyline: length, unsafe samples, samples, clearance deficit.

    Samples are the 0.5-cell resampling of ``metrics.collision_rate``, so ``unsafe / samples``
    is the polyline's ``collision_rate``. The deficit is the clearance shortfall below
    ``margin`` integrated along the path (cells^2); an unsafe sample counts the full margin.
    """
    out = np.empty((len(polylines), 5))
    for i, poly in enumerate(polylines):
        p = np.ascontiguousarray(poly, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise ValueError(f'a polyline is (M >= 2, 2), got shape {p.shape}')
        _score_polyline(p, len(p), np.empty(len(p)), terrain.unsafe_u8, terrain.clearance,
                        float(margin), out[i])
    return out[:, :4]


assert COLLISION_STEP == 0.5, 'the scoring kernel hard-codes the metric step'


@dataclass
class BatchScore:
    """Scores of a batch, one entry per candidate.

    ``turning`` is the control polygon's total turning, an upper bound of the decoded curve's
    (a B-spline curve turns no more than its control polygon), cheap and sampling-free.
    """
    fitness: np.ndarray
    length: np.ndarray
    unsafe: np.ndarray
    samples: np.ndarray
    deficit: np.ndarray
    turning: np.ndarray

    @property
    def collision_rate(self) -> np.ndarray:
        return self.unsafe / np.maximum(self.samples, 1)


# --------------------------------------------------------------------------- waypoint decoder
@njit(cache=True, nogil=True)
def _snap(x, y, clear_ok, snap_r, snap_c):
    """(x, y) itself when its cell is clear, else the centre of the nearest clear cell."""
    h, w = clear_ok.shape
    r = min(max(int(math.floor(y + 0.5)), 0), h - 1)
    c = min(max(int(math.floor(x + 0.5)), 0), w - 1)
    if clear_ok[r, c]:
        return x, y
    return float(snap_c[r, c]), float(snap_r[r, c])


@njit(cache=True, nogil=True)
def _split_point(blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c, ends, ax, ay, bx,
                 by):
    """Where to split a blocked segment AB: (x, y, found).

    Candidates are the midpoint and the midpoint moved sideways by 1/2, 1, 2, 4, 8 and 16 times
    max(|AB|, 8) either way (only for legs up to 48 cells, offsets up to 96), each moved to the
    nearest clear cell (near the start or goal, where passages may be narrower than the snap
    clearance, to the nearest safe one). The first that leaves both halves free wins, else the
    one leaving fewer blocked halves, then the shorter: a split beside a thin wall goes round it
    instead of bouncing on it.
    """
    dx = bx - ax
    dy = by - ay
    ln = math.sqrt(dx * dx + dy * dy)
    cx = 0.5 * (ax + bx)
    cy = 0.5 * (ay + by)
    # Sideways unit normal, scaled so that short legs at a pinch still probe some cells away.
    scale = max(ln, 8.0) / max(ln, 1e-12)
    nx = -dy * scale
    ny = dx * scale
    best_x = 0.0
    best_y = 0.0
    best_bad = 3
    best_len = math.inf
    for k in range(13):
        f = (0.0, 0.5, -0.5, 1.0, -1.0, 2.0, -2.0, 4.0, -4.0, 8.0, -8.0, 16.0, -16.0)[k]
        if k > 0 and (ln > 48.0 or abs(f) * max(ln, 8.0) > 96.0):
            continue       # long legs just bisect; sideways probes are for pinches
        px = cx + f * nx
        py = cy + f * ny
        mx, my = _snap(px, py, clear_ok, snap_r, snap_c)
        if ((abs(mx - ax) + abs(my - ay) < 0.5) or (abs(mx - bx) + abs(my - by) < 0.5)) and (
                (px - ends[0]) ** 2 + (py - ends[1]) ** 2 <= ends[4] ** 2
                or (px - ends[2]) ** 2 + (py - ends[3]) ** 2 <= ends[4] ** 2):
            # Near the start or goal only: their approach channels may be narrower than the
            # snap clearance. Elsewhere a passage that narrow is treated as closed, which keeps
            # paths out of diagonal pinches that only corner cutting could pass.
            mx, my = _snap(px, py, safe_ok, safe_r, safe_c)
        if (abs(mx - ax) + abs(my - ay) < 0.5) or (abs(mx - bx) + abs(my - by) < 0.5):
            continue
        nb = 0
        if not segment_is_free(blocked, ax, ay, mx, my):
            nb += 1
        if not segment_is_free(blocked, mx, my, bx, by):
            nb += 1
        total = math.hypot(mx - ax, my - ay) + math.hypot(bx - mx, by - my)
        if nb < best_bad or (nb == best_bad and total < best_len):
            best_bad = nb
            best_len = total
            best_x = mx
            best_y = my
        if nb == 0:
            break      # the candidates come in order of growing offset: the nearest wins
    return best_x, best_y, best_bad < 3 and ln > 0


@njit(cache=True, nogil=True)
def _connect(blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c, ends, x0, y0, x1, y1,
             max_depth, out, cnt, stack):
    """Append a chain of free segments from (x0, y0) to (x1, y1) to out[cnt:].

    A blocked segment is split at its midpoint, moved to the nearest clear cell, and both halves
    are connected in turn, down to ``max_depth`` splits. Returns (new count, halves left blocked).
    """
    top = 0
    stack[0, 0] = x0
    stack[0, 1] = y0
    stack[0, 2] = x1
    stack[0, 3] = y1
    stack[0, 4] = 0.0
    bad = 0
    while top >= 0:
        ax = stack[top, 0]
        ay = stack[top, 1]
        bx = stack[top, 2]
        by = stack[top, 3]
        d = int(stack[top, 4])
        top -= 1
        if d >= max_depth or cnt >= out.shape[0] - 2 or segment_is_free(blocked, ax, ay, bx, by):
            if d >= max_depth or cnt >= out.shape[0] - 2:
                if not segment_is_free(blocked, ax, ay, bx, by):
                    bad += 1
            out[cnt, 0] = bx
            out[cnt, 1] = by
            cnt += 1
            continue
        mx, my, ok = _split_point(blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c,
                                  ends, ax, ay, bx, by)
        if not ok:
            bad += 1
            out[cnt, 0] = bx
            out[cnt, 1] = by
            cnt += 1
            continue
        top += 1
        stack[top, 0] = mx
        stack[top, 1] = my
        stack[top, 2] = bx
        stack[top, 3] = by
        stack[top, 4] = d + 1
        top += 1
        stack[top, 0] = ax
        stack[top, 1] = ay
        stack[top, 2] = mx
        stack[top, 3] = my
        stack[top, 4] = d + 1
    return cnt, bad


@njit(cache=True, nogil=True)
def _decode_waypoints(ctrl, blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c, ends,
                      max_depth, out, stack):
    """Waypoints (start, K points, goal) -> free, string-pulled polyline in out; its length."""
    n = ctrl.shape[0]
    out[0, 0] = ctrl[0, 0]
    out[0, 1] = ctrl[0, 1]
    cnt = 1
    bad = 0
    for i in range(1, n):
        if i < n - 1:
            bx, by = _snap(ctrl[i, 0], ctrl[i, 1], clear_ok, snap_r, snap_c)
        else:
            bx = ctrl[i, 0]
            by = ctrl[i, 1]
        ax = out[cnt - 1, 0]
        ay = out[cnt - 1, 1]
        if abs(bx - ax) + abs(by - ay) < 1e-9:
            continue
        cnt, b = _connect(blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c, ends, ax, ay,
                          bx, by, max_depth, out, cnt, stack)
        bad += b
    if cnt < 2:
        out[1, 0] = ctrl[n - 1, 0]
        out[1, 1] = ctrl[n - 1, 1]
        cnt = 2
    keep = shortcut_mask(blocked, out[:cnt])
    j = 0
    for i in range(cnt):
        if keep[i]:
            out[j, 0] = out[i, 0]
            out[j, 1] = out[i, 1]
            j += 1
    return j


@njit(cache=True, nogil=True)
def _score_waypoints(ctrl, blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r, safe_c, ends,
                     max_depth, clearance, margin, out, paths, counts):
    n_paths = ctrl.shape[0]
    stack = np.empty((2 * max_depth + 4, 5))
    cum = np.empty(paths.shape[1])
    for p in range(n_paths):
        buf = paths[p]
        m = _decode_waypoints(ctrl[p], blocked, clear_ok, snap_r, snap_c, safe_ok, safe_r,
                              safe_c, ends, max_depth, buf, stack)
        counts[p] = m
        _score_polyline(buf, m, cum, blocked, clearance, margin, out[p])
        out[p, 4] = _polygon_turning(buf[:m])


_SNAP_CACHE: 'weakref.WeakKeyDictionary[Terrain, dict]' = weakref.WeakKeyDictionary()


def snap_fields(terrain: Terrain, clearance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clear_ok, rows, cols): cells with clearance >= ``clearance`` (every safe cell when fewer
    than a quarter of them have it), and for every cell the nearest such cell (an EDT feature
    transform), cached per terrain."""
    per = _SNAP_CACHE.setdefault(terrain, {})
    hit = per.get(clearance)
    if hit is None:
        ok = terrain.clearance >= clearance
        safe = ~terrain.unsafe
        if np.count_nonzero(ok) < 0.25 * np.count_nonzero(safe):
            # Clutter without open water (e.g. random obstacles): any safe cell will do.
            ok = safe
        _, idx = ndimage.distance_transform_edt(~ok, return_distances=True, return_indices=True)
        hit = (np.ascontiguousarray(ok), np.ascontiguousarray(idx[0], dtype=np.int32),
               np.ascontiguousarray(idx[1], dtype=np.int32))
        per[clearance] = hit
    return hit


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


# --------------------------------------------------------------------------- evaluator
DECODERS = ('waypoints', 'spline')

_SIGNED_CACHE: 'weakref.WeakKeyDictionary[Terrain, tuple]' = weakref.WeakKeyDictionary()


def _signed_distance(terrain: Terrain) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Signed distance (+ outside unsafe, - inside) and its unit gradient; None if all safe."""
    hit = _SIGNED_CACHE.get(terrain)
    if hit is None:
        if not terrain.unsafe.any():
            hit = (None,)
        else:
            inside = ndimage.distance_transform_edt(terrain.unsafe)
            sd = terrain.clearance - inside
            gy, gx = np.gradient(sd)
            norm = np.maximum(np.hypot(gx, gy), 1e-9)
            hit = (sd.astype(np.float32), (gx / norm).astype(np.float32),
                   (gy / norm).astype(np.float32))
        _SIGNED_CACHE[terrain] = hit
    return None if hit[0] is None else hit  # type: ignore[return-value]


class PathEvaluator:
    """Scores and repairs whole populations of one encoding on one terrain.

    A batch is decoded at one common number of uniform spline parameters, enough for about
    ``eval_spacing`` cells between samples on the longest control polygon of the batch, and
    those polylines are scored; :meth:`polylines` returns exactly them. ``evaluations`` counts
    every candidate scored.
    """

    def __init__(self, terrain: Terrain, encoding: PathEncoding, *, margin: float = 3.0,
                 proximity_weight: float = 1.0, turning_weight: float = 2.0,
                 eval_spacing: float = 1.0, repair_gain: float = 1.5,
                 repair_spacing: float = 2.0, inflate: float = 0.0,
                 endpoint_radius: float = 40.0, decoder: str = 'waypoints',
                 snap_clearance: float = 2.0, max_depth: int = 7) -> None:
        if decoder not in DECODERS:
            raise ValueError(f'decoder must be one of {DECODERS}, got {decoder!r}')
        self.decoder = decoder
        self.max_depth = int(max_depth)
        if decoder == 'waypoints':
            self.snap = snap_fields(terrain, float(snap_clearance)) + snap_fields(terrain, 1.0)
        else:
            self.snap = None
        self.terrain = terrain
        self.inflate = float(inflate)
        self.endpoint_radius = float(endpoint_radius)
        self.blocked = self._search_mask(terrain, encoding)
        self.margin = float(margin)
        self.proximity_weight = float(proximity_weight)
        self.turning_weight = float(turning_weight)
        self.eval_spacing = float(eval_spacing)
        self.repair_gain = float(repair_gain)
        self.repair_spacing = float(repair_spacing)
        self.evaluations = 0
        self.set_encoding(encoding)

    def _search_mask(self, terrain: Terrain, encoding: PathEncoding) -> np.ndarray:
        """The mask whose samples count as collisions while searching (uint8).

        With ``inflate > 0``, cells within ``inflate`` of unsafe ground count too, except near
        the start and goal (within ``endpoint_radius``, where narrow approach channels must stay
        open): a gap too narrow then looks closed, so the search does not settle on a path that
        clips its corners. The returned path is always judged on the
        true unsafe mask.
        """
        if self.inflate <= 0:
            return terrain.unsafe_u8
        mask = terrain.unsafe | (terrain.clearance <= self.inflate)
        h, w = terrain.shape
        r = self.endpoint_radius
        for p in (encoding.start, encoding.goal):
            r0, r1 = max(int(p[1] - r), 0), min(int(p[1] + r) + 1, h)
            c0, c1 = max(int(p[0] - r), 0), min(int(p[0] + r) + 1, w)
            yy, xx = np.ogrid[r0:r1, c0:c1]
            near = (yy - p[1]) ** 2 + (xx - p[0]) ** 2 <= r * r
            mask[r0:r1, c0:c1][near] = terrain.unsafe[r0:r1, c0:c1][near]
        return np.ascontiguousarray(mask, dtype=np.uint8)

    def set_encoding(self, encoding: PathEncoding) -> None:
        self.encoding = encoding
        lmax = encoding.max_length
        if self.decoder == 'waypoints':
            # A decoded polyline has at most path_capacity vertices, each leg on the grid.
            self.path_capacity = (encoding.k + 1) * 2 ** self.max_depth + 2
            lmax = self.path_capacity * math.hypot(*encoding.shape)
        samples = 2.0 * lmax + 2.0
        # Upper bounds of the other terms over every candidate of the encoding: length;
        # turning (at most pi per interior control point); deficit (at most the margin per
        # 0.5-cell sample).
        corners = self.path_capacity if self.decoder == 'waypoints' else encoding.k
        bound = (lmax + self.turning_weight * math.pi * corners
                 + self.proximity_weight * self.margin * 0.5 * samples)
        self.penalty = float(bound + 1.0)

    def fitness_of(self, raw: np.ndarray) -> np.ndarray:
        """Fitness of (P, 5) raw scores (see the module docstring)."""
        return (raw[:, 0] + self.turning_weight * raw[:, 4] + self.proximity_weight * raw[:, 3]
                + self.penalty * raw[:, 1])

    def _ctrl(self, genomes: np.ndarray) -> np.ndarray:
        g = np.asarray(genomes, dtype=np.float64).reshape(-1, self.encoding.dim)
        return np.ascontiguousarray(self.encoding.control_polygons(g))

    def _basis_for(self, ctrl: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        longest = float(PathEncoding.polygon_lengths(ctrl).max()) if len(ctrl) else 0.0
        return compact_basis(ctrl.shape[1], _round_samples(longest / spacing + 2),
                             self.encoding.degree)

    def _decode_waypoints(self, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ok, rows, cols, sok, srows, scols = self.snap  # type: ignore[misc]
        out = np.empty((ctrl.shape[0], 5))
        paths = np.empty((ctrl.shape[0], self.path_capacity, 2))
        counts = np.empty(ctrl.shape[0], dtype=np.int64)
        if len(ctrl):
            e = self.encoding
            ends = np.array([e.start[0], e.start[1], e.goal[0], e.goal[1], self.endpoint_radius])
            _score_waypoints(ctrl, self.blocked, ok, rows, cols, sok, srows, scols, ends,
                             self.max_depth, self.terrain.clearance, self.margin, out, paths,
                             counts)
        return out, paths, counts

    def raw_scores(self, genomes: np.ndarray) -> np.ndarray:
        """(P, 5): length, unsafe samples, samples, clearance deficit, turning.

        Turning is the control polygon's (spline decoder) or the decoded polyline's (waypoint
        decoder).
        """
        ctrl = self._ctrl(genomes)
        if self.decoder == 'waypoints':
            self.evaluations += ctrl.shape[0]
            return self._decode_waypoints(ctrl)[0]
        out = np.empty((ctrl.shape[0], 5))
        if len(ctrl):
            weights, first = self._basis_for(ctrl, self.eval_spacing)
            _score_batch(ctrl, weights, first, self.blocked, self.terrain.clearance,
                         self.margin, out)
        self.evaluations += ctrl.shape[0]
        return out

    def score(self, genomes: np.ndarray) -> BatchScore:
        """Decode and score a (P, 2K) batch."""
        raw = self.raw_scores(genomes)
        return BatchScore(self.fitness_of(raw), raw[:, 0], raw[:, 1], raw[:, 2], raw[:, 3],
                          raw[:, 4])

    def polylines(self, genomes: np.ndarray) -> list[np.ndarray]:
        """The polylines :meth:`score` scores for this batch, one per genome."""
        ctrl = self._ctrl(genomes)
        if self.decoder == 'waypoints':
            _, paths, counts = self._decode_waypoints(ctrl)
            return [paths[i, :counts[i]].copy() for i in range(len(ctrl))]
        weights, first = self._basis_for(ctrl, self.eval_spacing)
        out = np.empty((len(ctrl), len(weights), 2))
        for i, c in enumerate(ctrl):
            _curve(c, weights, first, out[i])
        return list(out)

    def writeback(self, genomes: np.ndarray) -> np.ndarray:
        """Genomes whose waypoints lie on their own decoded polylines (Lamarckian repair).

        Each decoded polyline (pulled taut first when it is free) is sampled at K evenly spaced
        interior arc lengths; the decoder maps the result back to (nearly) the same free, taut
        polyline, so what was repaired is inherited.
        """
        enc = self.encoding
        g = np.asarray(genomes, dtype=np.float64).reshape(-1, enc.dim)
        out = np.empty_like(g)
        frac = np.arange(1, enc.k + 1) / (enc.k + 1)
        blocked = self.terrain.unsafe_u8
        for i, poly in enumerate(self.polylines(g)):
            if len(poly) > 2 and first_blocked_segment(blocked, poly) < 0:
                poly = tighten_polyline(blocked, poly, rounds=10)
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
            s = frac * cum[-1]
            pts = np.stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])], 1)
            out[i] = enc.from_points(pts[None])[0]
        return enc.clip(out)

    def final_path(self, genome: np.ndarray, spacing: float, fillet: float) -> np.ndarray:
        """The returned path of a genome: decoded, corners rounded, resampled, still free."""
        enc = self.encoding
        if self.decoder == 'spline':
            return enc.decode_path(genome, spacing)
        poly = self.polylines(np.asarray(genome)[None])[0]
        poly[0] = enc.start
        poly[-1] = enc.goal
        blocked = self.terrain.unsafe_u8
        if first_blocked_segment(blocked, np.ascontiguousarray(poly)) < 0:
            poly = tighten_polyline(blocked, poly)
        rounded = round_corners(blocked, poly, fillet=fillet)
        even = resample(rounded, spacing)
        for cand in (even, densify(rounded, spacing)):
            cand[0] = enc.start
            cand[-1] = enc.goal
            if first_blocked_segment(blocked, np.ascontiguousarray(cand)) < 0:
                return cand
        # Still blocked somewhere: return it evenly resampled all the same (the collision is
        # reported by the caller and measured by the metrics, not hidden).
        return even

    def repair(self, genomes: np.ndarray, steps: int = 1) -> np.ndarray:
        """Push control points out of the clearance deficit (``steps`` gradient passes).

        Each interior control point moves by the basis-weighted mean of the escape vectors
        ``(margin - sd) * grad(sd) / |grad(sd)|`` over the curve samples (about every
        ``repair_spacing`` cells) closer than ``margin`` to unsafe ground, ``sd`` being the
        signed distance to unsafe ground. The curve moves less than its control points, so the
        step is amplified by ``repair_gain``. Candidates already clear are returned unchanged.
        """
        enc = self.encoding
        g = np.array(genomes, dtype=np.float64).reshape(-1, enc.dim)
        if self.decoder == 'waypoints':
            # The waypoint decoder repairs inside the decode; the write-back is the memetic
            # step (tighten).
            return g
        fields = _signed_distance(self.terrain)
        if fields is None or steps <= 0 or self.repair_gain <= 0 or len(g) == 0:
            return g
        sd, ux, uy = fields
        ctrl = self._ctrl(g)
        weights, first = self._basis_for(ctrl, self.repair_spacing)
        _repair_batch(ctrl, weights, first, sd, ux, uy, self.margin, self.repair_gain,
                      int(steps), enc.grid_max[0], enc.grid_max[1])
        return enc.clip(enc.from_points(ctrl[:, 1:-1]))

    def tighten(self, genomes: np.ndarray, steps: int, shrink: float = 0.3) -> np.ndarray:
        """Local improvement: ``steps`` rounds of shrink-then-repair (an elastic band).

        The shrink moves every interior control point ``shrink`` of the way to the midpoint of
        its neighbours, which shortens and straightens the polygon (hence the curve); the repair
        pass then pushes the curve back out of the clearance deficit. Used as the memetic step
        on the best candidates; the caller keeps a result only if it scores better.
        """
        enc = self.encoding
        g = np.array(genomes, dtype=np.float64).reshape(-1, enc.dim)
        if self.decoder == 'waypoints':
            return self.writeback(g) if steps > 0 and len(g) else g
        fields = _signed_distance(self.terrain)
        if fields is None:
            sd = np.full((2, 2), np.inf, dtype=np.float32)
            ux = uy = np.zeros((2, 2), dtype=np.float32)
        else:
            sd, ux, uy = fields
        if steps <= 0 or len(g) == 0:
            return g
        ctrl = self._ctrl(g)
        weights, first = self._basis_for(ctrl, self.repair_spacing)
        _tighten_batch(ctrl, weights, first, sd, ux, uy, self.margin, self.repair_gain,
                       float(shrink), int(steps), enc.grid_max[0], enc.grid_max[1])
        return enc.clip(enc.from_points(ctrl[:, 1:-1]))


# --------------------------------------------------------------------------- terrain analysis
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


# --------------------------------------------------------------------------- driver
@dataclass(frozen=True)
class MetaheuristicConfig:
    """Options every encoded metaheuristic shares."""
    population: int = param(30, 'candidates per generation (swarm / colony size)', low=4,
                            high=2000)
    max_iterations: int = param(150, 'iteration budget over all coarse-to-fine stages', low=1)
    time_budget_s: float = param(0.9, 'wall-time budget of one search in seconds (a restart gets '
                                 'its own); 0 = iterations only '
                                 '(results are seed-deterministic unless this budget stops '
                                 'the search)', low=0.0)
    patience: int = param(40, 'stop a stage after this many iterations without improvement',
                          low=1)
    control_points: int = param(0, 'free control points K; 0 = adapt to the terrain', low=0,
                                high=200)
    min_control_points: int = param(4, 'smallest adaptive K', low=1, high=200)
    max_control_points: int = param(18, 'largest adaptive K', low=1, high=200)
    coarse_to_fine: bool = param(True, 'search with about K/2 control points first, then K')
    coarse_share: float = param(0.4, 'share of the iteration budget for the coarse stage',
                                low=0.0, high=1.0)
    lateral_extent: float = param(0.6, 'lateral search bound as a share of the start-goal '
                                  'distance', low=0.01, high=5.0)
    clearance_margin: float = param(3.0, 'clearance (cells) below which the path pays a '
                                    'deficit and repair pushes it out', low=0.0, high=100.0)
    decoder: str = param('waypoints', 'genome to path: waypoints (polyline through the '
                         'points, blocked legs split at snapped midpoints, string-pulled, '
                         'corners rounded) or spline (clamped cubic B-spline)',
                         choices=('waypoints', 'spline'))
    snap_clearance: float = param(2.0, 'waypoint decoder: points move to the nearest cell with '
                                  'at least this clearance', low=0.0, high=50.0)
    max_depth: int = param(7, 'waypoint decoder: midpoint splits per blocked leg', low=0,
                           high=10)
    fillet: float = param(12.0, 'waypoint decoder: corner rounding reach (cells)', low=0.0)
    inflate: float = param(0.0, 'while searching, cells this close to unsafe ground count as '
                           'collisions (narrow pinches look closed); 0 = the true mask only',
                           low=0.0, high=50.0)
    endpoint_radius: float = param(40.0, 'within this distance of start and goal the search '
                                   'keeps narrow approach channels open (no inflation; split '
                                   'points may use any safe cell)', low=0.0)
    proximity_weight: float = param(1.0, 'fitness weight of the clearance deficit', low=0.0)
    turning_weight: float = param(2.0, 'fitness weight of turning (cells per radian): of the '
                                  'decoded polyline, or of the spline control polygon',
                                  low=0.0)
    eval_spacing: float = param(1.0, 'spline decoder: curve sample spacing (cells) while '
                                'scoring', low=0.05, high=10.0)
    repair_steps: int = param(1, 'spline decoder: repair passes applied to each new '
                              'candidate', low=0, high=50)
    repair_gain: float = param(1.5, 'spline decoder: repair step amplification', low=0.0,
                               high=10.0)
    repair_spacing: float = param(2.0, 'spline decoder: curve sample spacing (cells) while '
                                  'repairing', low=0.1, high=20.0)
    local_every: int = param(5, 'memetic step every this many iterations (0 = never)', low=0)
    local_count: int = param(3, 'best candidates improved by each memetic step (waypoint '
                             'decoder: write-back of the taut decoded path)', low=1)
    local_steps: int = param(8, 'spline decoder: shrink-and-repair rounds of one memetic '
                             'step', low=1)
    local_shrink: float = param(0.3, 'spline decoder: Laplacian shrink of one tightening '
                                'round', low=0.0, high=1.0)
    polish_rounds: int = param(30, 'final memetic rounds on the best candidate, each kept '
                               'only if it improves the fitness', low=0)
    unblock_rounds: int = param(12, 'waypoint decoder: rounds of the final local search that '
                                'moves waypoints near a remaining collision', low=0)
    unblock_batch: int = param(16, 'random candidates per unblocking round', low=1)
    unblock_ring: float = param(96.0, 'largest ring radius (cells) of the unblocking '
                                'candidates around the waypoint nearest a collision; rings at '
                                '1/8, 1/4, 1/2 and 1 of it', low=1.0)
    unblock_sigma: float = param(12.0, 'first unblocking step (cells); it doubles each round, '
                                 'cycling over four sizes', low=0.1)
    output_spacing: float = param(1.0, 'arc-length spacing (cells) of the returned path',
                                  low=0.05, high=10.0)
    restarts: int = param(2, 'fresh searches (a new initial population, the same seed stream, '
                          'the full budgets again) while the best path still touches unsafe '
                          'ground', low=0, high=20)
    return_colliding: bool = param(False, 'when the best path of every search still touches '
                                   'unsafe ground, return it as a success (the protocol of the '
                                   'paper, whose metaheuristic rows collide) instead of failing')

    def check(self) -> None:
        if self.min_control_points > self.max_control_points:
            raise ParameterError('min_control_points must not exceed max_control_points')
        if self.inflate >= self.clearance_margin and self.inflate > 0:
            raise ParameterError('inflate must be below clearance_margin')


class SearchState(abc.ABC):
    """What the driver needs from an optimiser's state."""

    best_genome: np.ndarray
    best_fitness: float

    @abc.abstractmethod
    def population(self) -> np.ndarray:
        """The genomes that carry the search (re-encoded at a stage change)."""

    @abc.abstractmethod
    def elite(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``count`` best distinct genomes the state holds, and their fitness."""

    @abc.abstractmethod
    def inject(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        """Take improved genomes from the memetic step (each optimiser decides where)."""

    def offer_best(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        if len(fitness):
            i = int(np.argmin(fitness))
            if fitness[i] < self.best_fitness:
                self.best_fitness = float(fitness[i])
                self.best_genome = np.array(genomes[i], dtype=np.float64)


class EncodedPlanner(BasePlanner):
    """A population metaheuristic over :class:`PathEncoding` genomes.

    Subclasses implement :meth:`_start` (build the optimiser state from an initial population)
    and :meth:`_iterate` (one generation). The driver owns the coarse-to-fine stages, the
    budgets, the memetic step (tightening the best few every ``local_every`` iterations), the
    final polish, the fitness history and the returned path.
    """

    Config: ClassVar[type] = MetaheuristicConfig

    @abc.abstractmethod
    def _start(self, genomes: np.ndarray, evaluator: PathEvaluator,
               rng: np.random.Generator) -> SearchState:
        ...

    @abc.abstractmethod
    def _iterate(self, state: Any, evaluator: PathEvaluator, rng: np.random.Generator,
                 progress: float) -> None:
        ...

    # Hook for planners that build their own first population (ACO).
    def _initial_genomes(self, terrain: Terrain, encoding: PathEncoding,
                         rng: np.random.Generator, info: dict) -> np.ndarray:
        return initial_population(encoding, self.config.population, rng)

    def _schedule(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> list[int]:
        cfg = self.config
        k = cfg.control_points or adaptive_control_points(
            terrain, start, goal, k_min=cfg.min_control_points, k_max=cfg.max_control_points)
        if cfg.coarse_to_fine and k >= 4 and cfg.coarse_share > 0:
            return [max(2, (k + 1) // 2), k]
        return [k]

    def _memetic(self, state: SearchState, ev: PathEvaluator) -> None:
        cfg = self.config
        genomes, fitness = state.elite(cfg.local_count)
        tight = ev.tighten(genomes, cfg.local_steps, cfg.local_shrink)
        f = ev.score(tight).fitness
        better = f < fitness
        if better.any():
            state.inject(tight[better], f[better])
            state.offer_best(tight[better], f[better])

    def _unblock(self, genome: np.ndarray, fitness: float, ev: PathEvaluator,
                 rng: np.random.Generator, deadline: float) -> tuple[np.ndarray, float]:
        """Local search on the waypoints next to the best path's remaining collisions.

        Each round takes the waypoint nearest to a collision and tries it, and it with either
        neighbour, shifted along rings up to ``unblock_ring`` (16 directions each), and a
        batch of random moves of it and its neighbours; the best candidate is kept when it
        scores better, else the next nearest waypoint is tried (three at most). It stops once
        the path is collision-free, when a round brings nothing, or at the deadline. It runs
        on the best at the end of the coarse stage and once more at the end.
        """
        cfg = self.config
        enc = ev.encoding
        ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        ring = np.concatenate([cfg.unblock_ring * f * np.stack([np.cos(ang), np.sin(ang)], 1)
                               for f in (0.125, 0.25, 0.5, 1.0)])
        for rnd in range(cfg.unblock_rounds):
            if time.perf_counter() > deadline:
                break
            poly = ev.polylines(genome[None])[0]
            samples = resample(poly, COLLISION_STEP)
            bad = samples[ev.terrain.is_unsafe_at(samples)]
            if len(bad) == 0:
                break
            pts = enc.to_points(genome[None])[0]
            dist = np.hypot(*(pts[:, None] - bad[None]).transpose(2, 0, 1)).min(axis=1)
            improved = False
            for j in np.argsort(dist, kind='stable')[:3]:
                nr = len(ring)
                cand = np.repeat(pts[None], 3 * nr + cfg.unblock_batch, axis=0)
                cand[:nr, j] += ring                      # the waypoint alone
                cand[nr:2 * nr, j] += ring                # with its neighbours: a shifted pair
                cand[nr:2 * nr, max(j - 1, 0)] += ring
                cand[2 * nr:3 * nr, j] += ring
                cand[2 * nr:3 * nr, min(j + 1, enc.k - 1)] += ring
                lo, hi = max(j - 1, 0), min(j + 2, enc.k)
                sigma = cfg.unblock_sigma * (2.0 ** (rnd % 4))
                cand[3 * nr:, lo:hi] += rng.normal(0.0, sigma, (cfg.unblock_batch, hi - lo, 2))
                g = enc.clip(enc.from_points(cand))
                f = ev.score(g).fitness
                i = int(np.argmin(f))
                if f[i] < fitness:
                    genome, fitness = g[i], float(f[i])
                    improved = True
                    break
            if not improved:
                break
        return genome, fitness

    def _polish(self, genome: np.ndarray, fitness: float, ev: PathEvaluator,
                deadline: float) -> tuple[np.ndarray, float, int]:
        cfg = self.config
        rounds = 0
        shrink = cfg.local_shrink
        for _ in range(cfg.polish_rounds):
            if time.perf_counter() > deadline:
                break
            g = ev.tighten(genome[None], cfg.local_steps, shrink)
            f = float(ev.score(g).fitness[0])
            if f < fitness - 1e-9:
                genome, fitness = g[0], f
                rounds += 1
            elif shrink > 0.02:
                shrink *= 0.5
            else:
                break
        return genome, fitness, rounds

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        cfg = self.config
        rng = np.random.default_rng(seed)
        for attempt in range(1, cfg.restarts + 2):
            path, info = self._search(terrain, start, goal, rng)
            if info['collision_free']:
                break
        info['attempts'] = attempt
        if info['collision_free'] or cfg.return_colliding:
            # The path ends at the goal by construction: success is by goal tolerance; with
            # return_colliding, a collision left is reported in info and by the metrics.
            return path, True, info
        return failure(start, f'no collision-free path in {attempt} search(es): the best '
                       f'touches unsafe ground (segment {info["first_blocked_segment"]})',
                       **info)

    def _search(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
                rng: np.random.Generator) -> tuple[np.ndarray, dict]:
        """One search from a fresh initial population: its path (start to goal) and info."""
        cfg = self.config
        t0 = time.perf_counter()
        # The search stops at 85 % of the budget, leaving the rest for the final unblocking.
        hard = t0 + cfg.time_budget_s if cfg.time_budget_s > 0 else math.inf
        deadline = t0 + 0.85 * cfg.time_budget_s if cfg.time_budget_s > 0 else math.inf
        schedule = self._schedule(terrain, start, goal)
        if len(schedule) > 1:
            budgets = [max(1, int(round(cfg.coarse_share * cfg.max_iterations)))]
            budgets.append(max(1, cfg.max_iterations - budgets[0]))
        else:
            budgets = [cfg.max_iterations]
        enc = PathEncoding(start, goal, schedule[0], terrain.shape,
                           lateral_extent=cfg.lateral_extent)
        ev = PathEvaluator(terrain, enc, margin=cfg.clearance_margin,
                           proximity_weight=cfg.proximity_weight,
                           turning_weight=cfg.turning_weight, eval_spacing=cfg.eval_spacing,
                           repair_gain=cfg.repair_gain, repair_spacing=cfg.repair_spacing,
                           inflate=cfg.inflate, endpoint_radius=cfg.endpoint_radius,
                           decoder=cfg.decoder, snap_clearance=cfg.snap_clearance,
                           max_depth=cfg.max_depth)
        info: dict[str, Any] = {'control_points': schedule}
        genomes = self._initial_genomes(terrain, enc, rng, info)
        genomes = ev.repair(genomes, cfg.repair_steps)
        history: list[float] = []
        kept: tuple[float, PathEncoding, np.ndarray] | None = None
        generations = 0
        stopped_by = 'iterations'
        state = self._start(genomes, ev, rng)
        history.append(float(state.best_fitness))
        total_budget = sum(budgets)
        done = 0
        for stage, (k, budget) in enumerate(zip(schedule, budgets)):
            if stage > 0:
                if cfg.decoder == 'waypoints' and state.best_fitness >= ev.penalty:
                    # Start the fine stage from a collision-free route if one is near.
                    g, f = self._unblock(state.best_genome, float(state.best_fitness), ev, rng,
                                         deadline)
                    state.offer_best(g[None], np.array([f]))
                # Keep the coarse stage's best: re-encoding may lose a little of it.
                kept = (float(state.best_fitness), enc, state.best_genome.copy())
                new_enc = PathEncoding(start, goal, k, terrain.shape,
                                       lateral_extent=cfg.lateral_extent)
                pop = enc.reencode(state.population(), new_enc)
                best = enc.reencode(state.best_genome[None], new_enc)
                enc = new_enc
                ev.set_encoding(enc)
                pop[0] = best[0]
                pop = ev.repair(pop, cfg.repair_steps)
                state = self._start(pop, ev, rng)
            stall = 0
            best_seen = float(state.best_fitness)
            for _ in range(budget):
                self._iterate(state, ev, rng, done / max(total_budget - 1, 1))
                done += 1
                generations += 1
                if cfg.local_every and generations % cfg.local_every == 0:
                    self._memetic(state, ev)
                f = float(state.best_fitness)
                history.append(min(f, kept[0]) if kept is not None else f)
                if f < best_seen - 1e-9 * max(1.0, abs(best_seen)):
                    best_seen = f
                    stall = 0
                else:
                    stall += 1
                if time.perf_counter() > deadline:
                    stopped_by = 'time'
                    break
                if stall >= cfg.patience:
                    stopped_by = 'converged'
                    break
            if stopped_by == 'time':
                break
        best, best_f = state.best_genome, float(state.best_fitness)
        if cfg.decoder == 'waypoints' and best_f >= ev.penalty:
            best, best_f = self._unblock(best, best_f, ev, rng, hard)
        best, best_f, polished = self._polish(best, best_f, ev, hard)
        if kept is not None and kept[0] < best_f:
            best_f, enc, best = kept
            ev.set_encoding(enc)
        history.append(min(best_f, history[-1]) if history else best_f)
        path = ev.final_path(best, cfg.output_spacing, cfg.fillet)
        final = score_polylines(terrain, [path], cfg.clearance_margin)[0]
        blocked = int(first_blocked_segment(terrain.unsafe_u8, path))
        info.update({
            'generations': generations,
            'evaluations': ev.evaluations,
            'best_fitness': best_f,
            'history': history,
            'stopped_by': stopped_by,
            'polish_rounds': polished,
            'unsafe_samples': int(final[1]),
            'collision_free': blocked < 0 and final[1] == 0,
            'first_blocked_segment': blocked,
            'control_polygon': enc.control_polygons(best[None])[0].tolist(),
        })
        return path, info
