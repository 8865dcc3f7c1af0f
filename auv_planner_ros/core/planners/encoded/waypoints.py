"""The waypoint decoder (the default): control points as waypoints of a free, taut polyline.

Each waypoint in a cell with less than ``snap_clearance`` moves to the nearest cell that has it
(an EDT feature transform); each leg that fails :func:`core.geometry.segment_is_free` is split
at its midpoint, moved the same way, and both halves are connected in turn, up to
``max_depth`` splits; the chain is string-pulled with the shared shortcut. What is scored is
that free, taut polyline; the returned path also has its corners rounded by quadratic fillets
kept only where they stay free (:func:`core.smoothing.round_corners`) and is resampled every
``output_spacing`` cells, so consecutive segments are equal and the paper's smoothness (second
differences) is a small curvature measure. This is a decoder-based constraint handling in the
sense of Michalewicz (*Genetic Algorithms + Data Structures*, 1996); the midpoint split is the
node-insertion repair of Xiao et al.'s evolutionary planner/navigator (IEEE TEC 1(1), 1997).
It is not another planner: no search, only snapping and bisection.

Its memetic step writes each decoded path back into its genome (Lamarckian), and when the best
path still collides, :meth:`WaypointDecoder.rescue` moves the waypoints next to the collision.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import ClassVar, TYPE_CHECKING

from numba import njit
import numpy as np
from scipy import ndimage

from .decoder import Decoder
from .encoding import PathEncoding
from .scoring import polygon_turning, score_polyline
from ...derived import derived
from ...geometry import (arc_lengths, first_blocked_segment, resample, segment_is_free,
                         shortcut_mask)
from ...metrics import COLLISION_STEP
from ...params import param
from ...smoothing import free_resampled, round_corners, tighten_polyline
from ...terrain import Terrain

if TYPE_CHECKING:
    from .evaluator import PathEvaluator

__all__ = ['WaypointOptions', 'WaypointDecoder', 'snap_fields']


@dataclass(frozen=True)
class WaypointOptions:
    """Options of the waypoint decoder (flat parameters of every encoded planner)."""
    snap_clearance: float = param(2.0, 'waypoint decoder: points move to the nearest cell with '
                                  'at least this clearance', low=0.0, high=50.0)
    max_depth: int = param(7, 'waypoint decoder: midpoint splits per blocked leg', low=0,
                           high=10)
    fillet: float = param(12.0, 'waypoint decoder: corner rounding reach (cells)', low=0.0)
    unblock_rounds: int = param(12, 'waypoint decoder: rounds of the final local search that '
                                'moves waypoints near a remaining collision', low=0)
    unblock_batch: int = param(16, 'random candidates per unblocking round', low=1)
    unblock_ring: float = param(96.0, 'largest ring radius (cells) of the unblocking '
                                'candidates around the waypoint nearest a collision; rings at '
                                '1/8, 1/4, 1/2 and 1 of it', low=1.0)
    unblock_sigma: float = param(12.0, 'first unblocking step (cells); it doubles each round, '
                                 'cycling over four sizes', low=0.1)


# --------------------------------------------------------------------------- compiled kernels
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
        score_polyline(buf, m, cum, blocked, clearance, margin, out[p])
        out[p, 4] = polygon_turning(buf[:m])


def snap_fields(terrain: Terrain, clearance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clear_ok, rows, cols): cells with clearance >= ``clearance`` (every safe cell when fewer
    than a quarter of them have it), and for every cell the nearest such cell (an EDT feature
    transform), cached per terrain."""
    def build() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ok = terrain.clearance >= clearance
        safe = ~terrain.unsafe
        if np.count_nonzero(ok) < 0.25 * np.count_nonzero(safe):
            # Clutter without open water (e.g. random obstacles): any safe cell will do.
            ok = safe
        _, idx = ndimage.distance_transform_edt(~ok, return_distances=True, return_indices=True)
        return (np.ascontiguousarray(ok), np.ascontiguousarray(idx[0], dtype=np.int32),
                np.ascontiguousarray(idx[1], dtype=np.int32))
    return derived(terrain, ('snap_fields', float(clearance)), build)


class WaypointDecoder(Decoder):
    """Waypoints -> snapped, bisected, string-pulled free polyline (see the module docstring)."""

    name: ClassVar[str] = 'waypoints'
    Options: ClassVar[type] = WaypointOptions

    def __init__(self, terrain: Terrain, options: WaypointOptions | None = None) -> None:
        super().__init__(terrain, options)
        opt = self.options
        self.snap = (snap_fields(terrain, float(opt.snap_clearance))
                     + snap_fields(terrain, 1.0))

    def capacity(self, encoding: PathEncoding) -> int:
        """Most vertices a decoded polyline can have (each leg split ``max_depth`` times)."""
        return (encoding.k + 1) * 2 ** self.options.max_depth + 2

    def bounds(self, encoding: PathEncoding) -> tuple[float, int]:
        cap = self.capacity(encoding)
        return cap * math.hypot(*encoding.shape), cap

    def _decode(self, ev: 'PathEvaluator', ctrl: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ok, rows, cols, sok, srows, scols = self.snap
        out = np.empty((ctrl.shape[0], 5))
        paths = np.empty((ctrl.shape[0], self.capacity(ev.encoding), 2))
        counts = np.empty(ctrl.shape[0], dtype=np.int64)
        if len(ctrl):
            e = ev.encoding
            ends = np.array([e.start[0], e.start[1], e.goal[0], e.goal[1], ev.endpoint_radius])
            _score_waypoints(ctrl, ev.blocked, ok, rows, cols, sok, srows, scols, ends,
                             self.options.max_depth, self.terrain.clearance, ev.margin, out,
                             paths, counts)
        return out, paths, counts

    def raw_scores(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> np.ndarray:
        return self._decode(ev, ctrl)[0]

    def polylines(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> list[np.ndarray]:
        _, paths, counts = self._decode(ev, ctrl)
        return [paths[i, :counts[i]].copy() for i in range(len(ctrl))]

    def tighten(self, ev: 'PathEvaluator', genomes: np.ndarray, shrink: float) -> np.ndarray:
        """The write-back (the shrink is the spline decoder's; a write-back has none)."""
        return self.writeback(ev, genomes) if len(genomes) else genomes

    def next_shrink(self, shrink: float) -> float | None:
        return None        # a repeated write-back of the same genome gives the same genome

    def writeback(self, ev: 'PathEvaluator', genomes: np.ndarray) -> np.ndarray:
        """Genomes whose waypoints lie on their own decoded polylines (Lamarckian repair).

        Each decoded polyline (pulled taut first when it is free) is sampled at K evenly spaced
        interior arc lengths; the decoder maps the result back to (nearly) the same free, taut
        polyline, so what was repaired is inherited.
        """
        enc = ev.encoding
        g = np.asarray(genomes, dtype=np.float64).reshape(-1, enc.dim)
        out = np.empty_like(g)
        frac = np.arange(1, enc.k + 1) / (enc.k + 1)
        blocked = self.terrain.unsafe_u8
        for i, poly in enumerate(ev.polylines(g)):
            if len(poly) > 2 and first_blocked_segment(blocked, poly) < 0:
                poly = tighten_polyline(blocked, poly, rounds=10)
            cum = arc_lengths(poly)
            s = frac * cum[-1]
            pts = np.stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])], 1)
            out[i] = enc.from_points(pts[None])[0]
        return enc.clip(out)

    def final_path(self, ev: 'PathEvaluator', genome: np.ndarray, spacing: float) -> np.ndarray:
        """Decoded, pulled taut, corners rounded, resampled; still free when it was. A path
        still blocked somewhere is returned all the same (the collision is reported by the
        caller and measured by the metrics, not hidden)."""
        enc = ev.encoding
        poly = ev.polylines(np.asarray(genome)[None])[0]
        poly[0] = enc.start
        poly[-1] = enc.goal
        blocked = self.terrain.unsafe_u8
        if first_blocked_segment(blocked, np.ascontiguousarray(poly)) < 0:
            poly = tighten_polyline(blocked, poly)
        rounded = round_corners(blocked, poly, fillet=self.options.fillet)
        return free_resampled(blocked, rounded, enc.start, enc.goal, spacing=spacing)[0]

    def rescue(self, ev: 'PathEvaluator', genome: np.ndarray, fitness: float,
               rng: np.random.Generator, deadline: float) -> tuple[np.ndarray, float]:
        """Local search on the waypoints next to the best path's remaining collisions.

        Each round takes the waypoint nearest to a collision and tries it, and it with either
        neighbour, shifted along rings up to ``unblock_ring`` (16 directions each), and a
        batch of random moves of it and its neighbours; the best candidate is kept when it
        scores better, else the next nearest waypoint is tried (three at most). It stops once
        the path is collision-free, when a round brings nothing, or at the deadline.
        """
        opt = self.options
        enc = ev.encoding
        ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        ring = np.concatenate([opt.unblock_ring * f * np.stack([np.cos(ang), np.sin(ang)], 1)
                               for f in (0.125, 0.25, 0.5, 1.0)])
        for rnd in range(opt.unblock_rounds):
            if time.perf_counter() > deadline:
                break
            poly = ev.polylines(genome[None])[0]
            samples = resample(poly, COLLISION_STEP)
            bad = samples[self.terrain.is_unsafe_at(samples)]
            if len(bad) == 0:
                break
            pts = enc.to_points(genome[None])[0]
            dist = np.hypot(*(pts[:, None] - bad[None]).transpose(2, 0, 1)).min(axis=1)
            sigma = opt.unblock_sigma * (2.0 ** (rnd % 4))
            for j in np.argsort(dist, kind='stable')[:3]:
                g = enc.clip(enc.from_points(self._moves(pts, int(j), ring, sigma, enc.k, rng)))
                f = ev.score(g).fitness
                i = int(np.argmin(f))
                if f[i] < fitness:
                    genome, fitness = g[i], float(f[i])
                    break
            else:
                break
        return genome, fitness

    def _moves(self, pts: np.ndarray, j: int, ring: np.ndarray, sigma: float, k: int,
               rng: np.random.Generator) -> np.ndarray:
        """Candidate waypoint sets around waypoint ``j``: ring shifts of it alone, with either
        neighbour, and random moves of it and its neighbours."""
        nr = len(ring)
        batch = self.options.unblock_batch
        cand = np.repeat(pts[None], 3 * nr + batch, axis=0)
        cand[:nr, j] += ring                      # the waypoint alone
        cand[nr:2 * nr, j] += ring                # with its neighbours: a shifted pair
        cand[nr:2 * nr, max(j - 1, 0)] += ring
        cand[2 * nr:3 * nr, j] += ring
        cand[2 * nr:3 * nr, min(j + 1, k - 1)] += ring
        lo, hi = max(j - 1, 0), min(j + 2, k)
        cand[3 * nr:, lo:hi] += rng.normal(0.0, sigma, (batch, hi - lo, 2))
        return cand
