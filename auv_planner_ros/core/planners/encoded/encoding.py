"""The genome of the encoded metaheuristics: K control points in the start-goal frame.

A candidate is ``K`` free control points between the fixed start and goal, stored as
(along, lateral) offsets in the start-goal aligned frame (``along`` from the start towards the
goal, ``lateral`` to its left): the straight line is ``lateral = 0``, and the bounds can be
wider sideways than along the line. The same points are the waypoints of the waypoint decoder
and the control polygon of the spline decoder (:mod:`.decoders`).
"""
from __future__ import annotations

import math

import numpy as np

from .bspline import bspline_basis, clamped_knots, round_samples, spline_degree
from ...geometry import arc_lengths, resample

__all__ = ['PathEncoding']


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
        return round_samples(float(lengths.max()) / spacing + 2)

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
        cum = arc_lengths(p)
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
