"""Scoring of decoded polylines: the compiled collision, clearance and turning kernels.

A decoded polyline is resampled every 0.5 cell exactly as :func:`core.metrics.collision_rate`
does (stretches far from unsafe ground are skipped with a clearance bound that changes no
count); samples whose nearest cell is unsafe are counted, the clearance deficit below the
margin (``Terrain.clearance``) is integrated, and length and turning are measured. The fitness
that weighs these terms is the evaluator's (:mod:`.evaluator`).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from numba import njit
import numpy as np

from ...metrics import COLLISION_STEP
from ...terrain import Terrain

__all__ = ['polygon_turning', 'score_polyline', 'score_polylines', 'BatchScore']


@njit(cache=True, nogil=True)
def polygon_turning(ctrl):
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
def score_polyline(poly, m, cum, unsafe, clearance, margin, out):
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
        score_polyline(p, len(p), np.empty(len(p)), terrain.unsafe_u8, terrain.clearance,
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
