"""The spline decoder: control points as the polygon of a clamped uniform cubic B-spline.

The control polygon ``[start, c_1 .. c_K, goal]`` is a clamped uniform cubic B-spline
(:mod:`.bspline`): through start and goal, C2, inside the convex hull of its control points
(grid-clipped points keep it on the grid); collinear control points in order decode to the
straight segment. Its repair is a gradient step on the clearance deficit through the basis
functions (signed distance field), and its memetic step an elastic band (Laplacian shrink, then
repair). The scored turning is the control polygon's, an upper bound of the curve's. On the
default seabed's tight passages this decoder cannot be made collision-free even from a good
route, which is why it is not the default.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import ClassVar, TYPE_CHECKING

from numba import njit
import numpy as np
from scipy import ndimage

from .bspline import compact_basis, curve_points, round_samples
from .decoder import Decoder
from .encoding import PathEncoding
from .scoring import polygon_turning, score_polyline
from ...derived import derived
from ...params import param
from ...terrain import Terrain

if TYPE_CHECKING:
    from .evaluator import PathEvaluator

__all__ = ['SplineOptions', 'SplineDecoder']


@dataclass(frozen=True)
class SplineOptions:
    """Options of the spline decoder (flat parameters of every encoded planner)."""
    eval_spacing: float = param(1.0, 'spline decoder: curve sample spacing (cells) while '
                                'scoring', low=0.05, high=10.0)
    repair_steps: int = param(1, 'spline decoder: repair passes applied to each new '
                              'candidate', low=0, high=50)
    repair_gain: float = param(1.5, 'spline decoder: repair step amplification', low=0.0,
                               high=10.0)
    repair_spacing: float = param(2.0, 'spline decoder: curve sample spacing (cells) while '
                                  'repairing', low=0.1, high=20.0)
    local_steps: int = param(8, 'spline decoder: shrink-and-repair rounds of one memetic '
                             'step', low=1)
    local_shrink: float = param(0.3, 'spline decoder: Laplacian shrink of one tightening '
                                'round', low=0.0, high=1.0)


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, nogil=True)
def _score_batch(ctrl, weights, first, unsafe, clearance, margin, out):
    n_paths = ctrl.shape[0]
    m = weights.shape[0]
    buf = np.empty((m, 2))
    cum = np.empty(m)
    for p in range(n_paths):
        curve_points(ctrl[p], weights, first, buf)
        score_polyline(buf, m, cum, unsafe, clearance, margin, out[p])
        out[p, 4] = polygon_turning(ctrl[p])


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


def _signed_distance(terrain: Terrain) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Signed distance (+ outside unsafe, - inside) and its unit gradient; None if all safe."""
    def build() -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if not terrain.unsafe.any():
            return None
        inside = ndimage.distance_transform_edt(terrain.unsafe)
        sd = terrain.clearance - inside
        gy, gx = np.gradient(sd)
        norm = np.maximum(np.hypot(gx, gy), 1e-9)
        return (sd.astype(np.float32), (gx / norm).astype(np.float32),
                (gy / norm).astype(np.float32))
    return derived(terrain, 'signed_distance', build)


class SplineDecoder(Decoder):
    """Control polygon -> clamped cubic B-spline (see the module docstring)."""

    name: ClassVar[str] = 'spline'
    Options: ClassVar[type] = SplineOptions

    def bounds(self, encoding: PathEncoding) -> tuple[float, int]:
        # Any curve lies in its grid-clipped control polygon's hull; it turns no more than it.
        return encoding.max_length, encoding.k

    def _basis_for(self, ev: 'PathEvaluator', ctrl: np.ndarray,
                   spacing: float) -> tuple[np.ndarray, np.ndarray]:
        longest = float(PathEncoding.polygon_lengths(ctrl).max()) if len(ctrl) else 0.0
        return compact_basis(ctrl.shape[1], round_samples(longest / spacing + 2),
                             ev.encoding.degree)

    def raw_scores(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> np.ndarray:
        out = np.empty((ctrl.shape[0], 5))
        if len(ctrl):
            weights, first = self._basis_for(ev, ctrl, self.options.eval_spacing)
            _score_batch(ctrl, weights, first, ev.blocked, self.terrain.clearance, ev.margin,
                         out)
        return out

    def polylines(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> list[np.ndarray]:
        weights, first = self._basis_for(ev, ctrl, self.options.eval_spacing)
        out = np.empty((len(ctrl), len(weights), 2))
        for i, c in enumerate(ctrl):
            curve_points(c, weights, first, out[i])
        return list(out)

    def repair(self, ev: 'PathEvaluator', genomes: np.ndarray) -> np.ndarray:
        """Push control points out of the clearance deficit (``repair_steps`` gradient passes).

        Each interior control point moves by the basis-weighted mean of the escape vectors
        ``(margin - sd) * grad(sd) / |grad(sd)|`` over the curve samples (about every
        ``repair_spacing`` cells) closer than ``margin`` to unsafe ground, ``sd`` being the
        signed distance to unsafe ground. The curve moves less than its control points, so the
        step is amplified by ``repair_gain``. Candidates already clear are returned unchanged.
        """
        opt = self.options
        enc = ev.encoding
        fields = _signed_distance(self.terrain)
        if fields is None or opt.repair_steps <= 0 or opt.repair_gain <= 0 or len(genomes) == 0:
            return genomes
        sd, ux, uy = fields
        ctrl = ev.control_polygons(genomes)
        weights, first = self._basis_for(ev, ctrl, opt.repair_spacing)
        _repair_batch(ctrl, weights, first, sd, ux, uy, ev.margin, opt.repair_gain,
                      int(opt.repair_steps), enc.grid_max[0], enc.grid_max[1])
        return enc.clip(enc.from_points(ctrl[:, 1:-1]))

    def tighten(self, ev: 'PathEvaluator', genomes: np.ndarray, shrink: float) -> np.ndarray:
        """``local_steps`` rounds of shrink-then-repair (an elastic band).

        The shrink moves every interior control point ``shrink`` of the way to the midpoint of
        its neighbours, which shortens and straightens the polygon (hence the curve); the repair
        pass then pushes the curve back out of the clearance deficit.
        """
        opt = self.options
        enc = ev.encoding
        fields = _signed_distance(self.terrain)
        if fields is None:
            sd = np.full((2, 2), np.inf, dtype=np.float32)
            ux = uy = np.zeros((2, 2), dtype=np.float32)
        else:
            sd, ux, uy = fields
        if opt.local_steps <= 0 or len(genomes) == 0:
            return genomes
        ctrl = ev.control_polygons(genomes)
        weights, first = self._basis_for(ev, ctrl, opt.repair_spacing)
        _tighten_batch(ctrl, weights, first, sd, ux, uy, ev.margin, opt.repair_gain,
                       float(shrink), int(opt.local_steps), enc.grid_max[0], enc.grid_max[1])
        return enc.clip(enc.from_points(ctrl[:, 1:-1]))

    @property
    def first_shrink(self) -> float:
        return float(self.options.local_shrink)

    def next_shrink(self, shrink: float) -> float | None:
        return shrink * 0.5 if shrink > 0.02 else None

    def final_path(self, ev: 'PathEvaluator', genome: np.ndarray, spacing: float) -> np.ndarray:
        return ev.encoding.decode_path(genome, spacing)
