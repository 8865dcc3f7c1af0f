"""Jump point search: A* for uniform-cost 8-connected grids, without touching most cells.

Harabor & Grastien, "Online Graph Pruning for Pathfinding on Grid Maps", AAAI 2011, with the
rules for grids that forbid corner cutting from Harabor & Grastien, "Improving Jump Point
Search", ICAPS 2014 (the MovingAI convention this package uses, see :mod:`.grid_search`):

- A diagonal move needs both orthogonal neighbours free, so a diagonal step has no forced
  neighbours; a diagonal jump stops at a cell from which one of its two straight components
  reaches a jump point.
- A straight step from ``p`` to ``x`` has a forced neighbour on a side ``s`` when the side cell
  ``x + s`` is free and the cell beside the parent, ``p + s``, is blocked: then ``x + s`` and
  ``x + d + s`` have no optimal path avoiding ``x``.

Successors of a jump point are the next jump points along its natural and forced directions,
at octile cost (each edge of the jump graph is a pure straight or diagonal run, so its length is
exact). The jump graph keeps every optimal length of the grid graph, so lengths equal A*'s.

Memory is proportional to the jump points generated, not to the grid: per-node state lives in
slot arrays indexed through an open-addressing hash table keyed by flat cell index (linear
probing, Fibonacci hashing; Knuth, TAOCP vol. 3, 6.4), all grown by doubling. Only the blocked
mask, which the terrain already holds, is read per cell.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from ._bitlines import _ALL, _ctz, _msb, _ONE, _S1, _S63, bit_lines
from ._heap import heap_grow, heap_new, heap_pop, heap_push

__all__ = ['jps_search']

_SQRT2 = math.sqrt(2.0)
_EMPTY = -1
_HASH_MUL = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, nogil=True, inline='always')
def _free(b, w, h, x, y):
    return 0 <= x < w and 0 <= y < h and b[y * w + x] == 0


@njit(cache=True, nogil=True)
def _scan_up(A, L, P0):
    """First event after bit ``P0`` of line ``L``, going up: ``(P, jump)``; ``jump`` True for a
    jump point (a free cell whose neighbour line ``L +- 1`` is free at P and blocked at P - 1),
    False for the first blocked cell."""
    nw = A.shape[1]
    j = P0 >> 6
    mask = ~(((_ONE << np.uint64(P0 & 63)) << _S1) - _ONE)
    while j < nw:
        a = A[L - 1, j]
        c = A[L + 1, j]
        if j > 0:
            ap = (a << _S1) | (A[L - 1, j - 1] >> _S63)
            cp = (c << _S1) | (A[L + 1, j - 1] >> _S63)
        else:
            ap = (a << _S1) | _ONE
            cp = (c << _S1) | _ONE
        stop = A[L, j] & mask
        forced = ((~a & ap) | (~c & cp)) & mask
        if stop != 0 or forced != 0:
            ps = _ctz(stop) if stop != 0 else 64
            pf = _ctz(forced) if forced != 0 else 64
            if pf < ps:
                return (j << 6) + pf, True
            return (j << 6) + ps, False
        j += 1
        mask = _ALL
    return nw << 6, False


@njit(cache=True, nogil=True)
def _scan_down(A, L, P0):
    """:func:`_scan_up` going down (the neighbour lines' blocked bit is at P + 1)."""
    nw = A.shape[1]
    j = P0 >> 6
    mask = (_ONE << np.uint64(P0 & 63)) - _ONE
    while j >= 0:
        a = A[L - 1, j]
        c = A[L + 1, j]
        if j + 1 < nw:
            an = (a >> _S1) | (A[L - 1, j + 1] << _S63)
            cn = (c >> _S1) | (A[L + 1, j + 1] << _S63)
        else:
            an = (a >> _S1) | (_ONE << _S63)
            cn = (c >> _S1) | (_ONE << _S63)
        stop = A[L, j] & mask
        forced = ((~a & an) | (~c & cn)) & mask
        if stop != 0 or forced != 0:
            ps = _msb(stop) if stop != 0 else -1
            pf = _msb(forced) if forced != 0 else -1
            if pf > ps:
                return (j << 6) + pf, True
            return (j << 6) + ps, False
        j -= 1
        mask = _ALL
    return -1, False


@njit(cache=True, nogil=True)
def _jump_straight(rows, cols, w, x, y, dx, dy, tx, ty):
    """Next jump point from (x, y) along the axis direction (dx, dy), or -1 (flat index).

    Scans 64 cells a step over the bit lines (block-based jumping; Harabor & Grastien 2014).
    """
    if dy == 0:
        if dx > 0:
            p, jump = _scan_up(rows, y + 1, x + 1)
            if ty == y and x < tx and (tx + 1 < p or (tx + 1 == p and jump)):
                return ty * w + tx
        else:
            p, jump = _scan_down(rows, y + 1, x + 1)
            if ty == y and tx < x and (tx + 1 > p or (tx + 1 == p and jump)):
                return ty * w + tx
        return y * w + (p - 1) if jump else -1
    if dy > 0:
        p, jump = _scan_up(cols, x + 1, y + 1)
        if tx == x and y < ty and (ty + 1 < p or (ty + 1 == p and jump)):
            return ty * w + tx
    else:
        p, jump = _scan_down(cols, x + 1, y + 1)
        if tx == x and ty < y and (ty + 1 > p or (ty + 1 == p and jump)):
            return ty * w + tx
    return (p - 1) * w + x if jump else -1


@njit(cache=True, nogil=True)
def _jump_diagonal(b, rows, cols, w, h, x, y, dx, dy, tx, ty):
    """Next jump point from (x, y) along the diagonal (dx, dy), or -1 (flat index)."""
    while True:
        nx = x + dx
        ny = y + dy
        if not (_free(b, w, h, nx, ny) and _free(b, w, h, nx, y) and _free(b, w, h, x, ny)):
            return -1
        if nx == tx and ny == ty:
            return ny * w + nx
        if _jump_straight(rows, cols, w, nx, ny, dx, 0, tx, ty) >= 0 or \
                _jump_straight(rows, cols, w, nx, ny, 0, dy, tx, ty) >= 0:
            return ny * w + nx
        x = nx
        y = ny


@njit(cache=True, nogil=True, inline='always')
def _hash(cell, shift):
    return np.int64((np.uint64(cell) * _HASH_MUL) >> np.uint64(shift))


@njit(cache=True, nogil=True, inline='always')
def _find_or_add(table, shift, cells, count, cell):
    """(slot of ``cell``, new count): the slot is added (count grows) when ``cell`` is new."""
    mask = table.shape[0] - 1
    i = _hash(cell, shift)
    while True:
        s = table[i]
        if s == _EMPTY:
            table[i] = count
            cells[count] = cell
            return count, count + 1
        if cells[s] == cell:
            return s, count
        i = (i + 1) & mask


@njit(cache=True, nogil=True)
def _rehash(cells, count, bits):
    table = np.full(1 << bits, _EMPTY, dtype=np.int64)
    mask = (1 << bits) - 1
    shift = 64 - bits
    for s in range(count):
        i = _hash(cells[s], shift)
        while table[i] != _EMPTY:
            i = (i + 1) & mask
        table[i] = s
    return table


@njit(cache=True, nogil=True, inline='always')
def _sign(v):
    return (v > 0) - (v < 0)


@njit(cache=True, nogil=True)
def _successor_dirs(b, w, h, x, y, px, py, out):
    """Directions to jump in from (x, y) reached from (px, py); count written into ``out``."""
    n = 0
    if px < 0:
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx != 0 or dy != 0:
                    out[n, 0] = dx
                    out[n, 1] = dy
                    n += 1
        return n
    dx = _sign(x - px)
    dy = _sign(y - py)
    if dx != 0 and dy != 0:
        out[0, 0] = dx
        out[0, 1] = 0
        out[1, 0] = 0
        out[1, 1] = dy
        out[2, 0] = dx
        out[2, 1] = dy
        return 3
    out[0, 0] = dx
    out[0, 1] = dy
    n = 1
    for s in (-1, 1):
        # side offset perpendicular to the move
        sx = s if dx == 0 else 0
        sy = s if dy == 0 else 0
        if _free(b, w, h, x + sx, y + sy) and not _free(b, w, h, x - dx + sx, y - dy + sy):
            out[n, 0] = sx
            out[n, 1] = sy
            out[n + 1, 0] = dx + sx
            out[n + 1, 1] = dy + sy
            n += 2
    return n


@njit(cache=True, nogil=True)
def _expand(b, rows, cols, w, h, target, table, shift, cells, g, parent, closed, count, keys,
            nodes, size, expanded):
    """The search loop; returns ``(count, size, expanded, found_slot)``, ``found_slot`` -1 when
    not (yet) found. Returns early when the next expansion could overflow a store, so the
    caller grows it (growth kept out of the hot loop, as in ``grid_search._expand``)."""
    tx = target % w
    ty = target // w
    heap_limit = keys.shape[0] - 8
    slot_limit = min(cells.shape[0], table.shape[0] // 2) - 8
    dirs = np.empty((8, 2), dtype=np.int64)
    while size > 0:
        if size > heap_limit or count > slot_limit:
            return count, size, expanded, -1
        _, s, size = heap_pop(keys, nodes, size)
        if closed[s]:
            continue
        closed[s] = 1
        expanded += 1
        u = cells[s]
        if u == target:
            return count, size, expanded, s
        uy = u // w
        ux = u - uy * w
        ps = parent[s]
        px = -1
        py = -1
        if ps >= 0:
            pc = cells[ps]
            py = pc // w
            px = pc - py * w
        nd = _successor_dirs(b, w, h, ux, uy, px, py, dirs)
        gu = g[s]
        for i in range(nd):
            dx = dirs[i, 0]
            dy = dirs[i, 1]
            if dx != 0 and dy != 0:
                v = _jump_diagonal(b, rows, cols, w, h, ux, uy, dx, dy, tx, ty)
            else:
                v = _jump_straight(rows, cols, w, ux, uy, dx, dy, tx, ty)
            if v < 0:
                continue
            vy = v // w
            vx = v - vy * w
            ax = abs(vx - ux)
            ay = abs(vy - uy)
            gv = gu + max(ax, ay) + (_SQRT2 - 1.0) * min(ax, ay)
            sv, count = _find_or_add(table, shift, cells, count, v)
            if closed[sv] == 1:
                continue
            if closed[sv] == 2 or gv < g[sv]:
                g[sv] = gv
                parent[sv] = s
                closed[sv] = 0
                hx = abs(vx - tx)
                hy = abs(vy - ty)
                f = gv + hx + hy + (_SQRT2 - 2.0) * min(hx, hy)
                size = heap_push(keys, nodes, size, f, sv)
    return count, size, expanded, -1


@njit(cache=True, nogil=True)
def _grow_slots(cells, g, parent, closed):
    n = cells.shape[0]
    c2 = np.empty(2 * n, dtype=np.int64)
    g2 = np.empty(2 * n)
    p2 = np.empty(2 * n, dtype=np.int64)
    k2 = np.full(2 * n, 2, dtype=np.uint8)  # 2 = slot not yet used
    c2[:n] = cells
    g2[:n] = g
    p2[:n] = parent
    k2[:n] = closed
    return c2, g2, p2, k2


@njit(cache=True, nogil=True)
def _trace(cells, parent, w, slot):
    """Cell centres (x, y) from the source to ``slot``'s cell, every cell of every jump run."""
    total = 1
    s = slot
    while parent[s] >= 0:
        a = cells[s]
        b = cells[parent[s]]
        total += max(abs(a % w - b % w), abs(a // w - b // w))
        s = parent[s]
    out = np.empty((total, 2))
    i = total - 1
    s = slot
    out[i, 0] = cells[s] % w
    out[i, 1] = cells[s] // w
    while parent[s] >= 0:
        a = cells[s]
        b = cells[parent[s]]
        ax = a % w
        ay = a // w
        bx = b % w
        by = b // w
        sx = _sign(bx - ax)
        sy = _sign(by - ay)
        steps = max(abs(ax - bx), abs(ay - by))
        for k in range(1, steps + 1):
            i -= 1
            out[i, 0] = ax + sx * k
            out[i, 1] = ay + sy * k
        s = parent[s]
    return out


def jps_search(blocked: np.ndarray, source: int, target: int) -> tuple[np.ndarray, float, int]:
    """Jump point search from flat cell ``source`` to ``target`` on a uint8 (H, W) mask.

    Returns ``(cells (N, 2) x/y from source to target, or empty when unreachable, cost,
    expanded jump points)``. The cost is recomputed from the straight and diagonal step counts
    of the path, so equal paths give bit-identical lengths.
    """
    rows, cols = bit_lines(blocked)
    return _jps(blocked, rows, cols, source, target)


@njit(cache=True, nogil=True)
def _jps(blocked, rows, cols, source, target):
    """:func:`jps_search` on given bit lines."""
    h, w = blocked.shape
    b = blocked.reshape(h * w)
    bits = 12
    table = np.full(1 << bits, _EMPTY, dtype=np.int64)
    cap = 1 << (bits - 1)
    cells = np.empty(cap, dtype=np.int64)
    g = np.empty(cap)
    parent = np.empty(cap, dtype=np.int64)
    closed = np.full(cap, 2, dtype=np.uint8)
    keys, nodes = heap_new(1024)
    s0, count = _find_or_add(table, 64 - bits, cells, 0, source)
    g[s0] = 0.0
    parent[s0] = -1
    closed[s0] = 0
    size = heap_push(keys, nodes, 0, 0.0, s0)
    expanded = 0
    found = -1
    while True:
        count, size, expanded, found = _expand(b, rows, cols, w, h, target, table, 64 - bits,
                                               cells, g, parent, closed, count, keys, nodes,
                                               size, expanded)
        if found >= 0 or size == 0:
            break
        if size > keys.shape[0] - 8:
            keys, nodes = heap_grow(keys, nodes)
        if count > cells.shape[0] - 8:
            cells, g, parent, closed = _grow_slots(cells, g, parent, closed)
        while count > (1 << bits) // 2 - 8:
            bits += 1
            table = _rehash(cells, count, bits)
    if found < 0:
        return np.empty((0, 2)), np.inf, expanded
    out = _trace(cells, parent, w, found)
    straight = 0
    diagonal = 0
    for i in range(1, out.shape[0]):
        if out[i, 0] != out[i - 1, 0] and out[i, 1] != out[i - 1, 1]:
            diagonal += 1
        else:
            straight += 1
    return out, straight + _SQRT2 * diagonal, expanded
