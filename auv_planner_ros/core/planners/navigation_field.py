"""The hybrid's navigation field: cost-to-go to the goal, coarse first, full resolution on
demand, and the carrot queries the shielded law aims at (see :mod:`.hybrid`, item 2 and 3 of
its safety shield).

The coarse field is a Dijkstra cost-to-go (:func:`.grid_search.distance_field`) on the terrain
coarsened so that its longer side has at most ``nav_cells`` cells; where it is not faithful,
full-resolution fields on small crops take over, a coarse passage the grid does not have is
closed and the coarse field re-planned, and as the last resort the full-resolution field is
computed once and used for the rest of the episode. With ``gap_width`` the coarse route, the
guide points and the local fields keep out of gaps too narrow to turn in (:func:`close_gaps`).
"""
from __future__ import annotations

import math
from typing import Any

from numba import njit
import numpy as np

from .grid_search import distance_field
from ..geometry import segment_is_free
from ..terrain import Terrain

__all__ = ['NavigationField', 'close_gaps', 'descent', 'farthest_visible', 'warm_kernels']


@njit(cache=True, nogil=True)
def descent(nav, blocked, r, c, max_len):
    """Cells (k, 2) [row, col] of the steepest descent of a cost-to-go field from (r, c).

    Moves are the graph's: 8 neighbours, diagonals only when both orthogonal cells are free.
    The chain stops at the goal (nav 0), at max_len cells, or where no neighbour improves.
    """
    h, w = nav.shape
    out = np.empty((max_len + 1, 2), dtype=np.int64)
    out[0, 0] = r
    out[0, 1] = c
    k = 1
    while k <= max_len:
        cur = nav[r, c]
        if cur <= 0.0:
            break
        best = np.inf
        br = -1
        bc = -1
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr = r + dr
                cc = c + dc
                if rr < 0 or cc < 0 or rr >= h or cc >= w or blocked[rr, cc]:
                    continue
                step = 1.0
                if dr != 0 and dc != 0:
                    if blocked[r, cc] or blocked[rr, c]:
                        continue
                    step = 1.4142135623730951
                nv = nav[rr, cc]
                v = nv + step
                # Strict descent (nv < cur) keeps the chain finite whatever the rounding.
                if nv < cur and v < best:
                    best = v
                    br = rr
                    bc = cc
        if br < 0:
            break
        r = br
        c = bc
        out[k, 0] = r
        out[k, 1] = c
        k += 1
    return out[:k]


@njit(cache=True, nogil=True)
def farthest_visible(blocked, px, py, pts):
    """Index of the farthest (last) point of ``pts`` visible from (px, py), or -1."""
    for i in range(pts.shape[0] - 1, -1, -1):
        if segment_is_free(blocked, px, py, pts[i, 0], pts[i, 1]):
            return i
    return -1


def close_gaps(unsafe: np.ndarray, width: int) -> np.ndarray:
    """``unsafe`` with every gap of at most ``2 * width`` cells between unsafe cells closed: a
    binary closing with a (2 width + 1)^2 square, never fewer unsafe cells than given. Cells
    beyond the array count as free, so its edge closes nothing."""
    if width <= 0:
        return unsafe.copy()
    m = 2 * width
    pad = np.pad(unsafe, m, constant_values=False)
    closed = ~_dilate(~_dilate(pad, width), width)[m:-m, m:-m]
    return closed | unsafe


def _nearest_open(closed: np.ndarray, r: int, c: int, radius: int) -> tuple[int, int]:
    """The cell of ``closed`` nearest (r, c) within ``radius`` that is open; (-1, -1) if none."""
    h, w = closed.shape
    r0, r1 = max(0, r - radius), min(h, r + radius + 1)
    c0, c1 = max(0, c - radius), min(w, c + radius + 1)
    rr, cc = np.nonzero(~closed[r0:r1, c0:c1])
    if rr.size == 0:
        return -1, -1
    i = int(np.argmin(np.hypot(rr + r0 - r, cc + c0 - c)))
    return int(rr[i] + r0), int(cc[i] + c0)


@njit(cache=True, nogil=True)
def _first_free(mask, f, iy, ix, order):
    """Per f x f block of ``mask``, its first cell in ``order`` (indices into the block's
    cells, row-major: (iy, ix)) that ``mask`` leaves free, and whether there is one; read in
    place, stopping at the first free cell (no copy of the grid)."""
    hc = mask.shape[0] // f
    wc = mask.shape[1] // f
    k = np.zeros((hc, wc), dtype=np.int64)
    found = np.zeros((hc, wc), dtype=np.bool_)
    for a in range(hc):
        for b in range(wc):
            for j in range(order.shape[0]):
                o = order[j]
                if not mask[a * f + iy[o], b * f + ix[o]]:
                    k[a, b] = o
                    found[a, b] = True
                    break
    return k, found


@njit(cache=True, nogil=True)
def _dilate(mask, width):
    """Cells within ``width`` (Chebyshev) of a True cell of the bool ``mask``: sliding-window
    counts, a row pass then a column pass, a few operations per cell whatever ``width`` (a
    generic morphology call takes many times longer on 4096^2, and the episode's reset pays
    it)."""
    h, w = mask.shape
    rows = np.zeros((h, w), dtype=np.bool_)
    for r in range(h):
        n = 0
        for c in range(min(width, w)):
            n += mask[r, c]
        for c in range(w):
            if c + width < w:
                n += mask[r, c + width]
            if c - width - 1 >= 0:
                n -= mask[r, c - width - 1]
            rows[r, c] = n > 0
    out = np.zeros((h, w), dtype=np.bool_)
    count = np.zeros(w, dtype=np.int64)
    for r in range(min(width, h)):
        for c in range(w):
            count[c] += rows[r, c]
    for r in range(h):
        add = r + width
        sub = r - width - 1
        for c in range(w):
            if add < h:
                count[c] += rows[add, c]
            if sub >= 0:
                count[c] -= rows[sub, c]
            out[r, c] = count[c] > 0
    return out


def _guide_cells(pad: np.ndarray, f: int, gap_width: int) -> tuple[np.ndarray, np.ndarray]:
    """Each coarse cell's guide point (rows, cols): its safe cell nearest to the block centre (a
    block centre itself may well be unsafe), with ``gap_width`` preferring one with no unsafe
    cell within ``gap_width``: a guide point inside a one-cell slot sends the vehicle into a
    dead end it can only leave by an about-turn."""
    hc, wc = pad.shape[0] // f, pad.shape[1] // f
    # the first safe cell in the order of distance to the centre (a stable sort keeps the
    # tie order of the cells)
    iy, ix = np.divmod(np.arange(f * f), f)
    order = np.argsort(np.hypot(iy - (f - 1) / 2.0, ix - (f - 1) / 2.0), kind='stable')
    # an all-unsafe block keeps cell 0
    k, _ = _first_free(pad, f, iy, ix, order)
    if gap_width > 0:
        kr, roomy = _first_free(_dilate(pad, gap_width), f, iy, ix, order)
        k = np.where(roomy, kr, k)
    return np.arange(hc)[:, None] * f + iy[k], np.arange(wc)[None, :] * f + ix[k]


def warm_kernels() -> None:
    """Compile (or load) the kernels only a coarsened field runs, with the argument types it
    passes: the start-up warm-up plans on a grid too small to be coarsened."""
    order = np.arange(4, dtype=np.int64)
    iy, ix = np.divmod(order, 2)
    _first_free(_dilate(np.zeros((4, 4), dtype=bool), 1), 2, iy, ix, order)


def _readonly_mask(blocked: np.ndarray) -> np.ndarray:
    """A coarse mask in the form of ``Terrain.unsafe_u8`` (contiguous, read-only uint8): the
    kernels then run on one compiled signature for both fields, the one the start-up warm-up
    compiles on a grid too small to be coarsened."""
    m = np.ascontiguousarray(blocked, dtype=np.uint8)
    m.setflags(write=False)
    return m


class NavigationField:
    """Cost-to-go to the goal, coarse first, full resolution on demand; carrot queries."""

    def __init__(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray, *,
                 nav_cells: int, block_fraction: float, gap_width: int = 0) -> None:
        self.terrain = terrain
        self.gap_width = int(gap_width)
        self.gaps_closed = 0  # local fields that took the gap-closed mask
        self.goal = goal
        self.blocked = terrain.unsafe_u8
        h, w = terrain.shape
        self.factor = max(1, int(math.ceil(max(h, w) / nav_cells)))
        self.fine: np.ndarray | None = None
        self._fine_ready: np.ndarray | None = None
        self.version = 0  # bumped whenever the cost-to-go changes (repair, full field)
        self.fine_reason = ''
        self.fine_computations = 0
        if self.factor == 1:
            self._use_fine('grid small enough')
        else:
            f = self.factor
            hc, wc = -(-h // f), -(-w // f)
            # One byte per cell of the padded grid and nothing larger (a float copy of a
            # 4096^2 mask is 134 MB): blocks are read as (hc, f, wc, f) views of it.
            pad = np.ones((hc * f, wc * f), dtype=bool)
            pad[:h, :w] = terrain.unsafe
            # The coarse route keeps out of passages too narrow to turn in where it can: it is
            # planned on the mask with those gaps closed.
            route = pad if self.gap_width <= 0 else close_gaps(pad, self.gap_width)
            # count / (f f): the same float as the mean of the block's 0/1 values
            frac = route.reshape(hc, f, wc, f).sum(axis=(1, 3), dtype=np.int64) / float(f * f)
            cb = frac > block_fraction
            for q in (start, goal):
                r, c = terrain.nearest_cell(q)
                cb[r // f, c // f] = False
            self.coarse_blocked = _readonly_mask(cb)
            rows, cols = _guide_cells(pad, f, self.gap_width)
            self.guide = np.stack([cols, rows], axis=-1).astype(np.float64)
            self._local: tuple | None = None
            self._prev: tuple | None = None
            self.local_fields = 0
            self.repairs = 0
            self.max_repairs = 12
            gr, gc = terrain.nearest_cell(goal)
            ct = Terrain.from_occupancy(cb)
            self.coarse = distance_field(ct, (float(gc // f), float(gr // f)))
            self.goal_coarse = (gr // f, gc // f)

    @property
    def using_fine(self) -> bool:
        return self.fine is not None

    def _use_fine(self, why: str = '') -> None:
        if self.fine is None:
            self.version += 1
            self.fine_reason = why
            self.fine = self.prepare_fine()

    def prepare_fine(self) -> np.ndarray:
        """The full-resolution field, computed once (~0.2 s on 992 x 992) and kept, without
        switching to it: what the episode's last resort needs, done ahead when asked."""
        if self._fine_ready is None:
            self._fine_ready = distance_field(self.terrain, self.goal)
            self.fine_computations += 1
        return self._fine_ready

    def switch_to_fine(self, why: str) -> None:
        self._use_fine(why)

    def value(self, p: np.ndarray) -> float:
        """Cost-to-go (cells) at p on the field in use: the progress measure."""
        r, c = self.terrain.nearest_cell(p)
        if self.fine is not None:
            return float(self.fine[r, c])
        f = self.factor
        return float(self.coarse[r // f, c // f]) * f

    def route_point(self, q: np.ndarray, cells: float) -> np.ndarray | None:
        """The point about ``cells`` on from ``q`` along the descent of the field in use (the
        coarse guide points, or the full field), the goal where the descent reaches it; None
        where ``q`` has no finite cost-to-go. No visibility test and no state: where the route
        goes beyond a carrot, for a model that reads it (``ModelConfig.context``)."""
        r, c = self.terrain.nearest_cell(q)
        if self.fine is not None:
            if not math.isfinite(self.fine[r, c]):
                return None
            chain = descent(self.fine, self.blocked, r, c, max(1, int(cells)))
            gr, gc = self.terrain.nearest_cell(self.goal)
            if chain[-1, 0] == gr and chain[-1, 1] == gc:
                return np.array(self.goal, dtype=np.float64)
            return chain[-1, ::-1].astype(np.float64)
        f = self.factor
        cr, cc = r // f, c // f
        if not math.isfinite(self.coarse[cr, cc]):
            return None
        chain = descent(self.coarse, self.coarse_blocked, cr, cc, max(1, int(cells / f)))
        if chain[-1, 0] == self.goal_coarse[0] and chain[-1, 1] == self.goal_coarse[1]:
            return np.array(self.goal, dtype=np.float64)
        return self.guide[chain[-1, 0], chain[-1, 1]].copy()

    def carrot(self, p: np.ndarray, lookahead: float) -> np.ndarray | None:
        """The farthest visible point along the descent path within ``lookahead``, or None.

        A None from the coarse field switches to the full one and retries there.
        """
        r, c = self.terrain.nearest_cell(p)
        if self.fine is None and self._local is not None:
            # A local field in use is followed to its target unless the coarse guide offers a
            # visible point farther on (lower cost-to-go): switching back and forth between
            # the guides of two neighbouring coarse cells could otherwise cycle.
            seen = self._coarse_carrot(p, r, c, lookahead, visible_only=True)
            key = self._local[0]
            f = self.factor
            target_value = float(self.coarse[int(round(key[1])) // f, int(round(key[0])) // f])
            if seen is not None and seen[1] < target_value:
                self._local = None
                self._prev = (seen[0].copy(), seen[1])
                return seen[0]
            got = self._local_descent(p, lookahead)
            if got is not None:
                return got
            self._local = None
        if self.fine is None and math.hypot(self.goal[0] - p[0],
                                            self.goal[1] - p[1]) <= lookahead:
            # Near the goal the coarse cells are at their least faithful (the goal's own cell
            # is forced free): a full-resolution field to the goal on a crop decides.
            got = self._local_carrot(p, self.goal, lookahead, margin=24)
            if got is not None:
                return got
        if self.fine is None:
            got = self._coarse_carrot(p, r, c, lookahead)
            if got is not None:
                return got
            self._use_fine('no visible guide point on the coarse field')
        assert self.fine is not None
        if not math.isfinite(self.fine[r, c]):
            return None
        chain = descent(self.fine, self.blocked, r, c, max(1, int(lookahead)))
        pts = chain[:, ::-1].astype(np.float64)
        if chain[-1, 0] == self.terrain.nearest_cell(self.goal)[0] and \
                chain[-1, 1] == self.terrain.nearest_cell(self.goal)[1]:
            pts[-1] = self.goal
        i = farthest_visible(self.blocked, float(p[0]), float(p[1]), pts)
        return None if i < 0 else pts[i]

    def _coarse_carrot(self, p: np.ndarray, r: int, c: int, lookahead: float,
                       depth: int = 0, visible_only: bool = False) -> Any:
        f = self.factor
        cr, cc = r // f, c // f
        nav = self.coarse
        hc, wc = nav.shape
        if not math.isfinite(nav[cr, cc]):
            best = math.inf
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, c2 = cr + dr, cc + dc
                    if 0 <= rr < hc and 0 <= c2 < wc and nav[rr, c2] < best:
                        best, br, bc = nav[rr, c2], rr, c2
            if not math.isfinite(best):
                return None
            cr, cc = br, bc
        chain = descent(nav, self.coarse_blocked, cr, cc, max(1, int(lookahead / f)))
        pts = self.guide[chain[:, 0], chain[:, 1]]
        if chain[-1, 0] == self.goal_coarse[0] and chain[-1, 1] == self.goal_coarse[1]:
            pts[-1] = self.goal
        i = farthest_visible(self.blocked, float(p[0]), float(p[1]), pts)
        if visible_only:
            if i >= 1 or (i == 0 and len(pts) == 1):
                return pts[i], float(nav[chain[i, 0], chain[i, 1]])
            return None
        prev = self._prev
        if prev is not None and math.hypot(prev[0][0] - p[0], prev[0][1] - p[1]) <= 1.5:
            prev = self._prev = None  # reached: it no longer holds the vehicle
        # Hysteresis: neighbouring coarse cells may descend on different sides of a fine
        # obstacle; never trade a visible, unreached carrot for one with a higher cost-to-go,
        # or the vehicle can dither between the two.
        keep_prev = prev is not None and segment_is_free(self.blocked, p[0], p[1], prev[0][0],
                                                         prev[0][1])
        if i >= 1 or (i == 0 and len(pts) == 1):
            value = float(nav[chain[i, 0], chain[i, 1]])
            if keep_prev and value > prev[1]:
                return prev[0]
            self._prev = (pts[i].copy(), value)
            self._local = None
            return pts[i]
        if keep_prev:
            return prev[0]
        self._prev = None
        if len(chain) < 2:
            return None  # a coarse dead end: the full field decides
        # First a small crop to a guide point two coarse cells on (well under a millisecond),
        # then a larger one to the farthest point of the chain.
        k = min(2, len(pts) - 1)
        got = self._local_carrot(p, pts[k], lookahead, margin=12)
        if got is None:
            got = self._local_carrot(p, pts[-1], lookahead, margin=max(16, int(lookahead / 2)))
        if got is None and depth < 3 and self.repairs < self.max_repairs:
            # The coarse field shows a passage the full grid does not have: close the coarse
            # cell that leads into it and re-plan the coarse field (~10-20 ms) before resorting
            # to the full-resolution one (~0.2 s on 992 x 992).
            cell = (int(chain[k, 0]), int(chain[k, 1]))
            if cell != self.goal_coarse:
                self._block_coarse(cell)
                return self._coarse_carrot(p, r, c, lookahead, depth + 1)
        return got

    def _block_coarse(self, cell: tuple[int, int]) -> None:
        self.repairs += 1
        self.version += 1
        cb = self.coarse_blocked.copy()
        cb[cell] = 1
        self.coarse_blocked = _readonly_mask(cb)
        gr, gc = self.goal_coarse
        self.coarse = distance_field(Terrain.from_occupancy(cb), (float(gc), float(gr)))
        self._prev = None
        self._local = None

    def _local_carrot(self, p: np.ndarray, target: np.ndarray, lookahead: float, *,
                      margin: int) -> np.ndarray | None:
        """No coarse guide point in sight: a full-resolution field toward the farthest one,
        on a crop around the vehicle and that point only (a few ms), cached while in use."""
        if self._local is not None:
            # Keep the field in use while it still guides the vehicle to its target.
            got = self._local_descent(p, lookahead)
            if got is not None:
                return got
        key = (float(target[0]), float(target[1]), margin)
        if self._local is None or self._local[0] != key:
            m = margin
            h, w = self.terrain.shape
            x0 = max(0, int(min(p[0], target[0])) - m)
            y0 = max(0, int(min(p[1], target[1])) - m)
            x1 = min(w, int(max(p[0], target[0])) + m + 2)
            y1 = min(h, int(max(p[1], target[1])) + m + 2)
            field, blocked = self._crop_field(p, target, x0, y0, x1, y1)
            self._local = (key, field, blocked, x0, y0)
            self.local_fields += 1
        return self._local_descent(p, lookahead)

    def _crop_field(self, p: np.ndarray, target: np.ndarray, x0: int, y0: int, x1: int,
                    y1: int) -> tuple[np.ndarray, np.ndarray]:
        """The cost-to-go to ``target`` on the crop [y0:y1, x0:x1] and the mask it was taken on.

        With ``gap_width`` the field is first taken with the crop's narrow gaps closed: a
        one- or two-cell slot the descent would thread (or a dead end the carrot would lead
        into) leaves no room to turn, and aiming through it ends in a near about-turn. Where
        the closed mask cuts the vehicle or the target off, the raw crop decides.
        """
        tgt = (target[0] - x0, target[1] - y0)
        if self.gap_width > 0:
            raw = self.terrain.unsafe[y0:y1, x0:x1]
            closed = close_gaps(raw, self.gap_width)
            r, c = self.terrain.nearest_cell(p)
            tr, tc = self.terrain.nearest_cell(target)
            tr, tc = tr - y0, tc - x0
            if closed[tr, tc] and self._is_guide(target):
                # A guide point inside a slot: aim at the nearest open cell of its block.
                tr, tc = _nearest_open(closed, tr, tc, self.factor)
            if tr >= 0 and not closed[r - y0, c - x0] and not closed[tr, tc]:
                ct = Terrain.from_occupancy(closed)
                field = distance_field(ct, (float(tc), float(tr)))
                if math.isfinite(field[r - y0, c - x0]):
                    self.gaps_closed += 1
                    return field, ct.unsafe_u8
        sub = Terrain(self.terrain.elevation[y0:y1, x0:x1], tau=self.terrain.tau)
        return distance_field(sub, tgt), sub.unsafe_u8

    def _is_guide(self, q: np.ndarray) -> bool:
        """Whether ``q`` is a coarse guide point (the goal is not: it must be reached)."""
        return not (q[0] == self.goal[0] and q[1] == self.goal[1])

    def _local_descent(self, p: np.ndarray, lookahead: float) -> np.ndarray | None:
        assert self._local is not None
        key, field, blocked, x0, y0 = self._local
        target = np.array(key[:2])
        r, c = self.terrain.nearest_cell(p)
        r -= y0
        c -= x0
        if not (0 <= r < field.shape[0] and 0 <= c < field.shape[1]) or \
                not math.isfinite(field[r, c]) or field[r, c] <= 1.0:
            return None  # outside its crop, cut off, or arrived: this field is done
        chain = descent(field, blocked, r, c, max(1, int(lookahead)))
        pts = chain[:, ::-1].astype(np.float64) + np.array((x0, y0), dtype=np.float64)
        if len(chain) and chain[-1, 0] + y0 == int(round(target[1])) and \
                chain[-1, 1] + x0 == int(round(target[0])):
            pts[-1] = target
        i = farthest_visible(self.blocked, float(p[0]), float(p[1]), pts)
        return None if i < 0 else pts[i]
