"""The RRT* tree of :mod:`.rrt_star` in flat arrays: node tables, a bucket grid, rewiring.

A node is a row of ``fnode`` (float: x, y, cost from the root, cost of the edge to its parent,
dynamic-domain radius) and of ``inode`` (int: parent, first child, next sibling, next node in
the same bucket). Children form linked lists so that a rewired node's subtree costs can be
propagated without scanning the tree; the uniform bucket grid (side ``bucket_size``) answers
nearest and near-set queries.
"""
from __future__ import annotations

from numba import njit
import numpy as np

__all__ = ['_X', '_Y', '_COST', '_EDGE', '_DOMAIN', '_PARENT', '_CHILD', '_SIBLING', '_NEXT',
           '_N', '_GOAL', '_ITER', '_SOLVED_AT', '_REWIRES', 'insert_node', 'attach',
           'reparent', 'nearest', 'near']

# Columns of the float and int node tables.
_X, _Y, _COST, _EDGE, _DOMAIN = 0, 1, 2, 3, 4
_PARENT, _CHILD, _SIBLING, _NEXT = 0, 1, 2, 3
# Entries of the int64 state vector.
_N, _GOAL, _ITER, _SOLVED_AT, _REWIRES = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True)
def _bucket(x, y, bucket_size, nbx, nby):
    bx = min(max(int(x / bucket_size), 0), nbx - 1)
    by = min(max(int(y / bucket_size), 0), nby - 1)
    return bx, by


@njit(cache=True, nogil=True)
def insert_node(fnode, inode, head, bucket_size, nbx, nby, i):
    bx, by = _bucket(fnode[i, _X], fnode[i, _Y], bucket_size, nbx, nby)
    b = by * nbx + bx
    inode[i, _NEXT] = head[b]
    head[b] = i


@njit(cache=True, nogil=True)
def attach(fnode, inode, child, parent, edge):
    """Make ``parent`` the parent of ``child`` (which must be detached)."""
    inode[child, _PARENT] = parent
    inode[child, _SIBLING] = inode[parent, _CHILD]
    inode[parent, _CHILD] = child
    fnode[child, _EDGE] = edge
    fnode[child, _COST] = fnode[parent, _COST] + edge


@njit(cache=True, nogil=True)
def _detach(inode, child):
    parent = inode[child, _PARENT]
    prev = -1
    c = inode[parent, _CHILD]
    while c != child:
        prev = c
        c = inode[c, _SIBLING]
    if prev < 0:
        inode[parent, _CHILD] = inode[child, _SIBLING]
    else:
        inode[prev, _SIBLING] = inode[child, _SIBLING]
    inode[child, _SIBLING] = -1
    inode[child, _PARENT] = -1


@njit(cache=True, nogil=True)
def _propagate(fnode, inode, root, stack):
    """Recompute the costs of ``root``'s descendants after its own cost changed."""
    top = 0
    c = inode[root, _CHILD]
    while c >= 0:
        stack[top] = c
        top += 1
        c = inode[c, _SIBLING]
    while top > 0:
        top -= 1
        v = stack[top]
        fnode[v, _COST] = fnode[inode[v, _PARENT], _COST] + fnode[v, _EDGE]
        c = inode[v, _CHILD]
        while c >= 0:
            stack[top] = c
            top += 1
            c = inode[c, _SIBLING]


@njit(cache=True, nogil=True)
def reparent(fnode, inode, v, parent, edge, stack):
    _detach(inode, v)
    attach(fnode, inode, v, parent, edge)
    _propagate(fnode, inode, v, stack)


@njit(cache=True, nogil=True)
def nearest(fnode, inode, head, bucket_size, nbx, nby, x, y):
    bx, by = _bucket(x, y, bucket_size, nbx, nby)
    best = -1
    best_d2 = np.inf
    ring = 0
    limit = max(nbx, nby)
    while ring <= limit:
        for qy in range(by - ring, by + ring + 1):
            if qy < 0 or qy >= nby:
                continue
            on_edge_row = qy == by - ring or qy == by + ring
            step = 1 if on_edge_row else 2 * ring
            qx = bx - ring
            while qx <= bx + ring:
                if 0 <= qx < nbx:
                    i = head[qy * nbx + qx]
                    while i >= 0:
                        d2 = (fnode[i, _X] - x) ** 2 + (fnode[i, _Y] - y) ** 2
                        if d2 < best_d2:
                            best_d2 = d2
                            best = i
                        i = inode[i, _NEXT]
                if step == 0:
                    break
                qx += step
        # Nodes in ring + 1 lie at least ring * bucket_size away from any point of this bucket.
        if best >= 0 and best_d2 <= (ring * bucket_size) ** 2:
            break
        ring += 1
    return best


@njit(cache=True, nogil=True)
def near(fnode, inode, head, bucket_size, nbx, nby, x, y, radius, out):
    """Indices of nodes within ``radius`` (<= bucket_size) of (x, y) into ``out``; count."""
    bx, by = _bucket(x, y, bucket_size, nbx, nby)
    r2 = radius * radius
    k = 0
    for qy in range(max(by - 1, 0), min(by + 2, nby)):
        for qx in range(max(bx - 1, 0), min(bx + 2, nbx)):
            i = head[qy * nbx + qx]
            while i >= 0:
                if (fnode[i, _X] - x) ** 2 + (fnode[i, _Y] - y) ** 2 <= r2 and k < out.shape[0]:
                    out[k] = i
                    k += 1
                i = inode[i, _NEXT]
    return k
