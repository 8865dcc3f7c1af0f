"""Priority queues over preallocated arrays, for the compiled graph searches.

A binary min-heap (A* with per-cell costs, Theta*, jump point search) and a bucket queue
(Dijkstra, below).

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

__all__ = ['heap_new', 'heap_grow', 'heap_push', 'heap_pop', 'buckets_new', 'buckets_grow',
           'buckets_push', 'buckets_pop']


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


# --- Bucket queue (Dial's algorithm) ----------------------------------------------------------
# Dijkstra's keys only grow, and on this package's grid graph every edge costs at least 1 (a
# unit move times a risk factor >= 1). With buckets one unit wide, every cell whose distance
# falls in bucket i has its final distance when bucket i is reached (its predecessor on a
# shortest path lies at least one unit closer, so was settled and relaxed it), so cells of one
# bucket may leave in any order: push and pop are O(1) instead of O(log n). Dial, "Algorithm
# 360: shortest-path forest with topological ordering", CACM 12(11), 1969; Dinic, "Economical
# algorithms for finding shortest paths in a network", 1978, for buckets narrower than the
# smallest edge. A bucket is a singly linked list through a pool of entries, with popped entries
# reused, so the pool holds as many entries as are live at once. The caller keeps the scalars
# in local variables (the loop then keeps them in registers): ``cur`` the current bucket,
# ``free`` the first reusable entry (-1 none), ``used`` the entries ever allocated.

@njit(cache=True, nogil=True)
def buckets_new(n_buckets, capacity):
    """(head, nxt, nodes): an empty queue of ``n_buckets`` unit buckets; cur = 0, free = -1,
    used = 0."""
    head = np.full(max(16, n_buckets), -1, dtype=np.int64)
    capacity = max(16, capacity)
    return head, np.empty(capacity, dtype=np.int64), np.empty(capacity, dtype=np.int64)


@njit(cache=True, nogil=True)
def buckets_grow(head, nxt, nodes, n_buckets):
    """The same queue with room for ``n_buckets`` buckets and twice the entries."""
    grown_h = np.full(max(n_buckets, head.shape[0]), -1, dtype=np.int64)
    grown_h[:head.shape[0]] = head
    size = nxt.shape[0]
    grown_x = np.empty(2 * size, dtype=np.int64)
    grown_n = np.empty(2 * size, dtype=np.int64)
    grown_x[:size] = nxt
    grown_n[:size] = nodes
    return grown_h, grown_x, grown_n


@njit(cache=True, nogil=True, inline='always')
def buckets_push(head, nxt, nodes, free, used, key, node):
    """Push ``node`` with ``key >= 0``; returns ``(free, used)``. The caller keeps
    ``int(key) < len(head)`` and an entry available (``free >= 0`` or ``used < len(nxt)``)."""
    if free >= 0:
        e = free
        free = nxt[e]
    else:
        e = used
        used += 1
    bucket = int(key)
    nodes[e] = node
    nxt[e] = head[bucket]
    head[bucket] = e
    return free, used


@njit(cache=True, nogil=True, inline='always')
def buckets_pop(head, nxt, nodes, cur, free):
    """Remove a node of the lowest non-empty bucket at or after ``cur`` (one must exist);
    returns ``(node, cur, free)``."""
    while head[cur] < 0:
        cur += 1
    e = head[cur]
    head[cur] = nxt[e]
    nxt[e] = free
    return nodes[e], cur, e
