"""A binary min-heap over preallocated arrays, for the compiled graph searches.

(A* with per-cell costs, Theta*, jump point search; uniform-cost Dijkstra uses the bucket ring
of :mod:`.grid_search`.)

The graph searches (A*, Dijkstra, Theta*) keep their open list here instead of in Python
objects: an entry is a float64 key in one array and an int64 node (flat cell index) in a
parallel one. Decrease-key is done lazily, as in the C++ reference and most fast grid
planners: a node whose key improves is pushed again and the stale entry is skipped when popped
(the caller keeps a closed flag per cell). That keeps each sift step to two array moves, with
no position map to maintain. Capacity grows by doubling, so a search allocates in proportion
to the entries it actually pushes. Layout after Cormen et al., *Introduction to Algorithms*,
ch. 6 (binary heaps); lazy deletion as in Chen et al., "Priority queues and Dijkstra's
algorithm", UTCS TR-07-54, 2007.

All functions are ``@njit`` and take the arrays explicitly. Only :func:`heap_grow` returns
arrays: returning an array from a compiled function costs reference counting, which the hot
push/pop paths avoid.
"""
from __future__ import annotations

from numba import njit
import numpy as np

__all__ = ['heap_new', 'heap_grow', 'heap_push', 'heap_pop']


@njit(cache=True, nogil=True)
def heap_new(capacity):
    """(keys, nodes): empty storage for at least ``capacity`` entries."""
    capacity = max(16, capacity)
    return np.empty(capacity, dtype=np.float64), np.empty(capacity, dtype=np.int64)


@njit(cache=True, nogil=True)
def heap_grow(keys, nodes):
    """(keys, nodes) with twice the capacity and the same entries."""
    size = keys.shape[0]
    grown_k = np.empty(2 * size, dtype=np.float64)
    grown_n = np.empty(2 * size, dtype=np.int64)
    grown_k[:size] = keys
    grown_n[:size] = nodes
    return grown_k, grown_n


@njit(cache=True, nogil=True, inline='always')
def heap_push(keys, nodes, size, key, node):
    """Push ``(key, node)``; returns the new size. The caller grows a full heap first::

        if size == keys.shape[0]:
            keys, nodes = heap_grow(keys, nodes)
    """
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        pk = keys[parent]
        if pk <= key:
            break
        keys[i] = pk
        nodes[i] = nodes[parent]
        i = parent
    keys[i] = key
    nodes[i] = node
    return size + 1


@njit(cache=True, nogil=True, inline='always')
def heap_pop(keys, nodes, size):
    """Remove the minimum entry; returns ``(key, node, new_size)``. ``size`` must be > 0."""
    top_key = keys[0]
    top_node = nodes[0]
    size -= 1
    if size > 0:
        key = keys[size]
        node = nodes[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            ck = keys[child]
            right = child + 1
            if right < size:
                rk = keys[right]
                if rk < ck:
                    child = right
                    ck = rk
            if ck >= key:
                break
            keys[i] = ck
            nodes[i] = nodes[child]
            i = child
        keys[i] = key
        nodes[i] = node
    return top_key, top_node, size
