"""Clamped uniform B-splines: knots, basis matrices, and the compiled curve evaluation.

A clamped uniform cubic B-spline (de Boor, *A Practical Guide to Splines*, 1978) passes through
its first and last control points, is C2, and stays inside the convex hull of its control
points. The encoding fits and re-encodes with the dense basis (:func:`bspline_basis`); the
compiled kernels use its nonzero band (:func:`compact_basis`).
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np
from scipy.interpolate import BSpline

__all__ = ['spline_degree', 'clamped_knots', 'bspline_basis', 'compact_basis', 'round_samples',
           'curve_points']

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


def round_samples(n: float) -> int:
    """Sample counts rounded up to a multiple of 32, so the basis cache stays small."""
    return int(max(64, 32 * math.ceil(n / 32.0)))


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
def curve_points(ctrl, weights, first, buf):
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
