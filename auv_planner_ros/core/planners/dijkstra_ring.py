"""Uniform-cost Dijkstra on a ring of unit buckets, its distances held only on the wavefront.

Dial, "Algorithm 360: shortest-path forest with topological ordering", CACM 12(11), 1969.
Every move costs at least 1, so every cell whose distance falls in bucket i = floor(g) has its
final distance when bucket i is reached (its predecessor on a shortest path lies at least one
unit closer, so was settled and relaxed it; Dinic 1978 for buckets narrower than the smallest
edge), and the cells of one bucket may leave in any order: push and pop are O(1) instead of
O(log n). A move costs at most sqrt(2), so only buckets cur + 1 and cur + 2 receive cells
while bucket cur drains: a ring of 4 contiguous arrays, filled and drained in order (FIFO, so
neighbours in memory are expanded together).

The search runs on the mask with a one-cell blocked border (:func:`._grid.padded_mask`): a
neighbour is then a fixed offset of the flat index, with no bounds test and no division to
recover the row, and a settled cell is marked in the high bit of its arrival byte instead of
a separate closed array. Those two took a fifth of the loop's time.

Memory: a settled cell is never relaxed again (its distance is below any neighbour's plus a
move, see :func:`_expand_ring`), so its float64 distance is never read again either. The
distances live only for the cells reached and not yet settled, in chunks of 64 consecutive
cells taken from a pool when a chunk's first cell is reached and returned when its last
reached cell is settled: the wavefront's chunks, not the grid (8 bytes a cell, 134 MB at
4096², before). The values, the order of expansion and the arrival moves are those of a full
distance array, so the paths are too.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from ._grid import MOVE_DX, MOVE_DY

__all__ = ['dial_search', 'CLOSED']

_SQRT2 = math.sqrt(2.0)
_RING = 4
CLOSED = 0x80
# Cells per chunk of the distance pool (a power of two: the chunk and the offset in it are a
# shift and a mask of the flat index).
_CHUNK_BITS = 6
_CHUNK = 1 << _CHUNK_BITS


@njit(cache=True, nogil=True)
def _expand_ring(bp, pw, target, came, ring, counts, queue, pool, slot_of, live, free, g_all):
    """The loop on the padded mask ``bp`` (flat, row width ``pw``); ``queue`` = [current
    bucket, read position in it, expanded, free slots, slots used] (in and out).

    Distances: ``pool[slot_of[v >> 6], v & 63]`` for a reached, unsettled cell ``v``;
    ``live[s]``: the reached, unsettled cells of slot ``s``; ``free[:queue[3]]``: slots given
    back. ``g_all`` (when not empty) receives every settled cell's distance.

    Returns ``(found, full, g of the target)``: ``full`` when a bucket could overflow on the
    next expansion (it pushes at most 8 cells) or fewer than 8 slots are left, so the caller
    grows them and calls again. A settled cell is never relaxed again: its distance is at
    most a neighbour's plus the move, as relaxing it would need, because buckets are one unit
    wide and moves at least one long (in float64 too: a settled ``g_v < floor(g_u) + 1 <=
    fl(g_u + 1)``), so skipping it by its closed bit decides as comparing the distances did.
    """
    cur, pos, expanded = queue[0], queue[1], queue[2]
    n_free, used = queue[3], queue[4]
    cap = ring.shape[1] - 8
    n_slots = pool.shape[0]
    keep_all = g_all.shape[0] > 0
    found = False
    full = False
    g_target = np.inf
    off_x = MOVE_DX
    off_y = MOVE_DY * pw
    off = off_x + off_y
    mask = _CHUNK - 1
    while True:
        slot = cur & (_RING - 1)
        if pos == counts[slot]:
            counts[slot] = 0
            pos = 0
            if counts[(cur + 1) & (_RING - 1)] == 0 and counts[(cur + 2) & (_RING - 1)] == 0:
                break
            cur += 1
            continue
        if counts[(cur + 1) & (_RING - 1)] > cap or counts[(cur + 2) & (_RING - 1)] > cap \
                or n_free + n_slots - used < 8:
            full = True
            break
        u = ring[slot, pos]
        pos += 1
        cu = came[u]
        if cu & CLOSED:
            continue  # a stale entry: u was pushed again with a lower distance
        came[u] = cu | CLOSED
        expanded += 1
        s = slot_of[u >> _CHUNK_BITS]
        gu = pool[s, u & mask]
        live[s] -= 1
        if live[s] == 0:  # the chunk's last open cell: its distances are no longer needed
            slot_of[u >> _CHUNK_BITS] = -1
            free[n_free] = s
            n_free += 1
        if keep_all:
            g_all[u] = gu
        if u == target:
            found = True
            g_target = gu
            break
        for k in range(8):
            v = u + off[k]
            if bp[v] != 0:
                continue
            if k >= 4 and (bp[u + off_x[k]] != 0 or bp[u + off_y[k]] != 0):
                continue  # a cut corner
            cv = came[v]
            if cv & CLOSED:
                continue  # settled (docstring)
            gv = gu + (_SQRT2 if k >= 4 else 1.0)
            c = v >> _CHUNK_BITS
            s = slot_of[c]
            if cv == 0:  # first reached: its distance was infinite
                if s < 0:
                    if n_free > 0:
                        n_free -= 1
                        s = free[n_free]
                    else:
                        s = used
                        used += 1
                    slot_of[c] = s
                    live[s] = 0
                live[s] += 1
            elif not gv < pool[s, v & mask]:
                continue
            pool[s, v & mask] = gv
            came[v] = k + 1
            b = int(gv) & (_RING - 1)
            ring[b, counts[b]] = v
            counts[b] += 1
    queue[0], queue[1], queue[2], queue[3], queue[4] = cur, pos, expanded, n_free, used
    return found, full, g_target


@njit(cache=True, nogil=True)
def _grown_pool(pool, live, free):
    slots = pool.shape[0]
    p = np.empty((2 * slots, _CHUNK))
    p[:slots] = pool
    lv = np.zeros(2 * slots, dtype=np.int32)
    lv[:slots] = live
    fr = np.empty(2 * slots, dtype=np.int32)
    fr[:slots] = free
    return p, lv, fr


@njit(cache=True, nogil=True)
def dial_search(bp, source, target, keep_all, first_slots=256):
    """Dijkstra on the bucket ring over the padded mask ``bp``, flat cells of the padded grid
    (``target`` -1: every reachable cell); returns ``(came, g_all, g of the target, expanded,
    found)``. ``came``: the move index + 1 by which each cell was reached, ``CLOSED`` set on
    settled cells; ``g_all``: every settled cell's distance (inf elsewhere) when
    ``keep_all``, else empty. The pool starts with ``first_slots`` plus the grid's height and
    width chunks and doubles when full."""
    ph, pw = bp.shape
    n = ph * pw
    came = np.zeros(n, dtype=np.uint8)
    ring = np.empty((_RING, 1024 + 8 * (ph + pw)), dtype=np.int64)
    counts = np.zeros(_RING, dtype=np.int64)
    queue = np.zeros(5, dtype=np.int64)
    slot_of = np.full((n >> _CHUNK_BITS) + 1, -1, dtype=np.int32)
    slots = max(8, first_slots + ph + pw)
    pool = np.empty((slots, _CHUNK))
    live = np.zeros(slots, dtype=np.int32)
    free = np.empty(slots, dtype=np.int32)
    g_all = np.full(n if keep_all else 0, np.inf)
    slot_of[source >> _CHUNK_BITS] = 0
    live[0] = 1
    pool[0, source & (_CHUNK - 1)] = 0.0
    queue[4] = 1
    ring[0, 0] = source
    counts[0] = 1
    b = bp.reshape(n)
    while True:
        found, full, g_target = _expand_ring(b, pw, target, came, ring, counts, queue, pool,
                                             slot_of, live, free, g_all)
        if not full:
            return came, g_all, g_target, queue[2], found
        if queue[3] + pool.shape[0] - queue[4] < 8:
            pool, live, free = _grown_pool(pool, live, free)
        if max(counts[0], counts[1], counts[2], counts[3]) > ring.shape[1] - 8:
            grown = np.empty((_RING, 2 * ring.shape[1]), dtype=np.int64)
            grown[:, :ring.shape[1]] = ring
            ring = grown
