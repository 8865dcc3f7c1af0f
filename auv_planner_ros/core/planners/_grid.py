"""Options and search grid shared by the graph and sampling planners (A*, Dijkstra, Theta*, RRT*).

Two options change what the four planners may do, and they mean the same thing in each:

- ``risk_weight`` ``w``: a move between cells ``u`` and ``v`` costs its length times
  ``1 + w * (Z_u + Z_v) / 2`` (mean normalised elevation), so paths trade length for staying
  low over the seabed. The factor is >= 1, so the octile and Euclidean heuristics stay
  admissible and A* stays optimal for the weighted cost. Any-angle segments (Theta*, RRT*)
  average ``Z`` along the segment (:func:`segment_risk_factor`), which reduces to the same
  two-cell mean for a unit move.
- ``clearance`` ``c`` (cells): cells whose distance to the nearest unsafe cell
  (``Terrain.clearance``, a Euclidean distance transform) is below ``c`` are treated as blocked,
  by the search and by the line-of-sight test alike. A vehicle that starts (or must arrive)
  closer than ``c`` to unsafe terrain could then never leave (or reach) its cell, so within a
  disc of radius ``c + 1`` around the start and goal cells only truly unsafe cells stay blocked;
  ``SearchGrid.relaxed`` names the endpoints where that happened so the planner can report it.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Hashable, Sequence
import weakref

from numba import njit
import numpy as np

from ..params import param
from ..terrain import Terrain

__all__ = ['GridOptions', 'SearchGrid', 'prepare_grid', 'segment_risk_factor', 'norm2',
           'MOVE_DX', 'MOVE_DY', 'move_target', 'derived', 'padded_mask', 'padded_cell']

# Move k: (dx, dy); 0-3 straight, 4-7 diagonal (the reference implementation's order).
MOVE_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
MOVE_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


@njit(cache=True, nogil=True, inline='always')
def move_target(b, h, w, ux, uy, k):
    """Flat index of the cell that move ``k`` reaches from cell (ux, uy), or -1 when the move
    leaves the grid, enters a blocked cell or cuts a blocked corner (a diagonal move needs both
    orthogonal neighbours free: the MovingAI rule). ``b``: flat uint8 blocked mask."""
    vx = ux + MOVE_DX[k]
    vy = uy + MOVE_DY[k]
    if vx < 0 or vy < 0 or vx >= w or vy >= h:
        return -1
    v = vy * w + vx
    if b[v] != 0:
        return -1
    if k >= 4 and (b[uy * w + vx] != 0 or b[vy * w + ux] != 0):
        return -1
    return v


@dataclass(frozen=True)
class GridOptions:
    """The options every graph/sampling planner shares (its ``Config`` derives from this)."""

    risk_weight: float = param(
        0.0, 'edge cost multiplier 1 + w * mean elevation of the cells crossed; 0 = pure length',
        low=0.0, high=1000.0)
    clearance: float = param(
        0.0, 'cells: cells closer than this to unsafe terrain count as blocked '
        '(relaxed around start and goal); 0 = only unsafe cells are blocked',
        low=0.0, high=1000.0)


@dataclass(frozen=True)
class SearchGrid:
    """What a search runs on: the blocked mask (read-only uint8 (H, W)) and the cost inputs."""

    blocked: np.ndarray
    elevation: np.ndarray
    risk_weight: float
    relaxed: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape  # type: ignore[return-value]

    def cell_index(self, point: Sequence[float]) -> int:
        """Flat index of the point's nearest cell."""
        r, c = Terrain.nearest_cell(point)
        return r * self.blocked.shape[1] + c

    def is_free(self, point: Sequence[float]) -> bool:
        r, c = Terrain.nearest_cell(point)
        h, w = self.blocked.shape
        return 0 <= r < h and 0 <= c < w and not self.blocked[r, c]


_DERIVED: dict[tuple[int, Hashable], tuple[weakref.ref, Any]] = {}
_DERIVED_SIZE = 8


def derived(source: np.ndarray, key: Hashable, build: Callable[[], Any]) -> Any:
    """``build()``, kept while ``source`` lives when it is read-only (a map's derived field).

    A terrain's unsafe mask and clearance field are read-only and live as long as the map, so
    what a planner derives from them (bit lines, a safe-radius field) is built once per map
    like the terrain's own derived fields, not once per plan; a writeable array could change
    under the cache, so it gets a fresh build every time. The last few entries are kept, each
    only while its source lives.
    """
    if source.flags.writeable:
        return build()
    entry = (id(source), key)
    hit = _DERIVED.get(entry)
    if hit is not None and hit[0]() is source:
        return hit[1]
    value = build()
    while len(_DERIVED) >= _DERIVED_SIZE:
        _DERIVED.pop(next(iter(_DERIVED)))

    def drop(ref: weakref.ref) -> None:
        # The source is gone: so goes what was derived from it (a node's padded mask of a
        # replaced map is 17 MB at 4096^2), not only when newer entries push it out.
        hit = _DERIVED.get(entry)
        if hit is not None and hit[0] is ref:   # not a newer source of the same id
            _DERIVED.pop(entry, None)

    _DERIVED[entry] = (weakref.ref(source, drop), value)
    return value


def padded_mask(blocked: np.ndarray) -> np.ndarray:
    """The uint8 mask with a blocked border one cell wide, once per map (read-only)."""
    def build() -> np.ndarray:
        out = np.pad(blocked != 0, 1, constant_values=True).view(np.uint8)
        out.setflags(write=False)
        return out
    return derived(blocked, 'padded_mask', build)


def padded_cell(cell: int, w: int) -> int:
    """The flat index in the padded grid (:func:`padded_mask`) of flat cell ``cell``."""
    return (cell // w + 1) * (w + 2) + cell % w + 1


def _readonly(a: np.ndarray) -> np.ndarray:
    # The compiled kernels are specialised on array mutability: one type keeps one compilation.
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _flat(terrain: Terrain) -> np.ndarray:
    # Without a risk weight the edge cost is 1 + 0 * Z whatever Z is: the kernels get zeros
    # (calloc'd pages that are never written cost no memory), so a terrain whose elevation
    # is computed lazily (Terrain.from_codes) never computes it for a pure-length search.
    def build() -> np.ndarray:
        return _readonly(np.zeros(terrain.shape, dtype=np.float32))
    return derived(terrain.unsafe_u8, 'flat_elevation', build)


def prepare_grid(terrain: Terrain, endpoints: Sequence[tuple[str, Sequence[float]]], *,
                 risk_weight: float = 0.0, clearance: float = 0.0) -> SearchGrid:
    """The search grid for one query; ``endpoints`` are ``(label, (x, y))`` pairs to exempt."""
    elevation = _readonly(terrain.elevation) if risk_weight > 0.0 else _flat(terrain)
    if clearance <= 0.0:
        return SearchGrid(terrain.unsafe_u8, elevation, float(risk_weight), ())
    unsafe = terrain.unsafe
    blocked = unsafe | (terrain.clearance < clearance)
    relaxed = []
    h, w = terrain.shape
    rad = float(clearance) + 1.0
    k = int(math.ceil(rad))
    for label, p in endpoints:
        r, c = Terrain.nearest_cell(p)
        if not (0 <= r < h and 0 <= c < w) or unsafe[r, c]:
            continue  # the endpoint check reports these
        if not blocked[r, c]:
            continue
        relaxed.append(label)
        r0, r1 = max(0, r - k), min(h, r + k + 1)
        c0, c1 = max(0, c - k), min(w, c + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (rr - r) ** 2 + (cc - c) ** 2 <= rad * rad
        window = blocked[r0:r1, c0:c1]
        window[disc] = unsafe[r0:r1, c0:c1][disc]
    return SearchGrid(_readonly(blocked.astype(np.uint8)), elevation, float(risk_weight),
                      tuple(relaxed))


@njit(cache=True, nogil=True, inline='always')
def norm2(dx, dy):
    """sqrt(dx^2 + dy^2) for the compiled loops.

    libm's ``hypot`` guards against overflow and underflow and costs several times more; grid
    distances (< 1e7 cells) need no such guard, and in the line-of-sight trace the difference
    was a quarter of the run time.
    """
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True)
def segment_risk_factor(elevation, risk_weight, x0, y0, x1, y1):
    """``1 + w * mean Z`` along the segment, Z at the nearest cells of evenly spaced samples.

    ``n = round(length)`` intervals (at least one): a unit move samples exactly its two cells,
    matching the grid searches' edge cost; longer segments sample about once per cell.
    """
    if risk_weight <= 0.0:
        return 1.0
    length = norm2(x1 - x0, y1 - y0)
    n = max(1, int(length + 0.5))
    h, w = elevation.shape
    total = 0.0
    for i in range(n + 1):
        t = i / n
        r = int(math.floor(y0 + t * (y1 - y0) + 0.5))
        c = int(math.floor(x0 + t * (x1 - x0) + 0.5))
        r = min(max(r, 0), h - 1)
        c = min(max(c, 0), w - 1)
        total += elevation[r, c]
    return 1.0 + risk_weight * total / (n + 1)
