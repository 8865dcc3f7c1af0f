"""Compiled kernels a map's conversion runs on a node's map thread, without the interpreter lock.

:func:`lookup_codes`: a grid of one-byte codes (OccupancyGrid cells) through a 256-entry table
(their float32 elevations) in one pass, counting codes the table marks invalid: numpy's
``table[codes]`` casts the index grid to intp first and holds the lock for the gather.

:func:`copy_codes_and_mask`: the same codes copied (out of a buffer the next message
overwrites) and their unsafe mask through a table of flags, in one pass.

:func:`label_free`: the 4-connected components of a grid's free cells. The same labels as
``scipy.ndimage.label(free)`` (its default cross structure), numbered in the order of each
component's first cell in row-major order, 0 on blocked cells. Two reasons not
to call scipy on a node's map thread: scipy holds the interpreter lock for the whole
labelling (~0.1 s at 4096^2, during which the control timer cannot run), and it needs its
input as a bool array of free cells and an intermediate label grid (~100 MB of temporaries
at 4096^2).

The labelling works on runs: pass one finds each row's runs of free cells and joins every run
with the runs of the row above that it touches (union-find over runs, the smaller run id the
root, so a component's root is its first run); pass two numbers the roots in run order and
writes the labels. The only grid-sized array is the output, in uint16 when the labels fit
(a seabed has a few thousand components), else uint32.
"""
from __future__ import annotations

from numba import njit
import numpy as np

__all__ = ['copy_codes_and_mask', 'label_free', 'lookup_codes']


@njit(cache=True, nogil=True)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:   # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(cache=True, nogil=True)
def _count_runs(blocked):
    h, w = blocked.shape
    n = 0
    for r in range(h):
        br = blocked[r]
        c = 0
        while c < w:
            if br[c]:
                c += 1
                continue
            while c < w and br[c] == 0:
                c += 1
            n += 1
    return n


@njit(cache=True, nogil=True)
def _runs(blocked, runs, parent):
    """Pass one: the runs (row, first col, end col) of free cells into ``runs``, row-major,
    and the union-find ``parent`` of each run after joining runs that touch across rows.
    The arrays are sized by :func:`_count_runs` (growing them here, inside the scan, would
    make the scan several times slower)."""
    h, w = blocked.shape
    n = 0
    prev_first = prev_end = 0          # the runs of the row above: [prev_first, prev_end)
    for r in range(h):
        br = blocked[r]
        first = n
        c = 0
        while c < w:
            if br[c]:
                c += 1
                continue
            s = c
            while c < w and br[c] == 0:
                c += 1
            runs[n, 0] = r
            runs[n, 1] = s
            runs[n, 2] = c
            parent[n] = n
            # runs above that share a column with [s, c): 4-connectivity
            for k in range(prev_first, prev_end):
                if runs[k, 2] <= s:
                    prev_first = k + 1    # no later run of this row reaches back to it
                    continue
                if runs[k, 1] >= c:
                    break
                a = _find(parent, k)
                b = _find(parent, n)
                if a < b:
                    parent[b] = a
                elif b < a:
                    parent[a] = b
            n += 1
        prev_first, prev_end = first, n


@njit(cache=True, nogil=True)
def _number(parent):
    """Pass two: each run's final label, roots numbered 1, 2, ... in run order; the count."""
    n = parent.shape[0]
    label = np.zeros(n, dtype=np.int64)
    count = 0
    for i in range(n):
        root = _find(parent, i)
        if root == i:
            count += 1
            label[i] = count
        else:
            label[i] = label[root]   # root < i: already numbered
    return label, count


@njit(cache=True, nogil=True)
def _paint(out, runs, label):
    for i in range(runs.shape[0]):
        out[runs[i, 0], runs[i, 1]:runs[i, 2]] = label[i]


def label_free(blocked: np.ndarray) -> np.ndarray:
    """Labels (uint16, or uint32 past 65535 components) of the 4-connected components of the
    cells where ``blocked`` (bool or uint8, (H, W)) is 0; 0 on blocked cells. Equal to
    ``scipy.ndimage.label(blocked == 0)[0]``; runs without the interpreter lock."""
    b = np.ascontiguousarray(blocked)
    if b.ndim != 2:
        raise ValueError(f'blocked must be a 2-D grid, got shape {b.shape}')
    if b.dtype == np.bool_:
        b = b.view(np.uint8)
    n = _count_runs(b)
    runs = np.empty((n, 3), dtype=np.int32)
    parent = np.empty(n, dtype=np.int64)
    _runs(b, runs, parent)
    label, count = _number(parent)
    del parent
    out = np.zeros(b.shape, dtype=np.uint16 if count <= 0xFFFF else np.uint32)
    _paint(out, runs, label)
    return out


@njit(cache=True, nogil=True)
def _lookup(codes, table, out):
    first = -1
    bad = 0
    for i in range(codes.shape[0]):
        v = table[codes[i]]
        if v != v:          # NaN: an invalid code
            if first < 0:
                first = i
            bad += 1
        out[i] = v
    return first, bad


def lookup_codes(codes: np.ndarray, table: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``table[codes]`` for uint8 ``codes`` (any shape) and a 256-entry float ``table`` in
    which NaN marks an invalid code: (the looked-up grid, the flat index of the first invalid
    code or -1, how many there are)."""
    c = np.ascontiguousarray(codes)
    if c.dtype != np.uint8 or table.shape != (256,):
        raise ValueError('lookup_codes takes uint8 codes and a 256-entry table')
    out = np.empty(c.shape, dtype=table.dtype)
    first, bad = _lookup(c.reshape(-1), np.ascontiguousarray(table), out.reshape(-1))
    return out, int(first), int(bad)


@njit(cache=True, nogil=True)
def _copy_mask(codes, flags, own, mask):
    first = -1
    bad = 0
    for i in range(codes.shape[0]):
        c = codes[i]
        own[i] = c
        f = flags[c]
        if f > 1:           # an invalid code
            if first < 0:
                first = i
            bad += 1
            f = 0
        mask[i] = f
    return first, bad


def copy_codes_and_mask(codes: np.ndarray,
                        flags: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """A copy of uint8 ``codes`` and the bool mask ``flags[codes] == 1`` for 256 uint8
    ``flags`` (0, 1, or 255 for an invalid code): (copy, mask, flat index of the first
    invalid code or -1, how many there are)."""
    c = np.ascontiguousarray(codes)
    if c.dtype != np.uint8 or flags.shape != (256,) or flags.dtype != np.uint8:
        raise ValueError('copy_codes_and_mask takes uint8 codes and 256 uint8 flags')
    own = np.empty(c.shape, dtype=np.uint8)
    mask = np.empty(c.shape, dtype=np.bool_)
    first, bad = _copy_mask(c.reshape(-1), flags, own.reshape(-1),
                            mask.view(np.uint8).reshape(-1))
    return own, mask, int(first), int(bad)
