"""What an episode reads from a map: reachability, and whether a new map touches the plan.

Reachability is checked against the 4-connected components of the safe cells, which are
exactly the components of the 8-connected no-corner-cutting graph the grid planners search;
they are computed once per terrain (:mod:`.derived`), on the thread that converts the map
(:func:`prepare_terrain`), so no goal pays them.

A changed map on the same grid (:func:`plan_affected`) is compared with the old one only on
the cells near the rest of the plan: that costs the plan's length, not the map's size. A node
makes that comparison on its map thread too (:class:`PlanCheck`), against the plan followed
while the map was converted, so the tick that adopts the map only reads the verdict.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .derived import derived
from .geometry import first_blocked_segment, resample
from .map_kernels import label_free
from .terrain import Terrain

__all__ = ['MAP_MARGIN', 'PlanCheck', 'Reachability', 'plan_affected', 'prepare_terrain',
           'safe_components', 'same_geometry']

# A changed map is adopted without re-planning unless a cell within this many cells
# (Chebyshev) of the rest of the plan changed: pure pursuit and the surge limiter only need
# the plan's own segments free; the margin keeps the clearance the law planned with.
MAP_MARGIN = 2


def safe_components(terrain: Terrain) -> np.ndarray:
    """Labels of the 4-connected safe components (module doc), computed once per terrain:
    :func:`~.map_kernels.label_free` (scipy's labels, uint16 while they fit, compiled without
    the interpreter lock and without grid-sized temporaries)."""
    return derived(terrain, 'safe_components', lambda: label_free(terrain.unsafe_u8))


def prepare_terrain(terrain: Terrain) -> None:
    """What every goal on this terrain reads, computed now (on the thread that converts the
    map): the mask the kernels take and the safe components reachability checks."""
    terrain.unsafe_u8  # noqa: B018 — a cached property, computed here
    safe_components(terrain)


class Reachability:
    """Whether two points lie in one safe component (labels cached per terrain)."""

    def reason(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> str:
        lab = safe_components(terrain)
        rs, cs = terrain.nearest_cell(start)
        rg, cg = terrain.nearest_cell(goal)
        if lab[rg, cg] != lab[rs, cs]:
            return ('goal is unreachable: no safe route connects it to the start (they lie in '
                    'different safe regions of the map)')
        return ''


def plan_affected(old: Terrain, new: Terrain, path: np.ndarray, goal: np.ndarray, *,
                  margin: int = MAP_MARGIN) -> bool:
    """Whether a map change on the same grid touches the plan ``path`` (cells): its goal
    is unsafe now, a segment crosses a newly unsafe cell, or a cell within ``margin`` of it
    changed. Reads only cells near the path, so it costs the path's length, not the map's."""
    if not new.is_safe_point(goal):
        return True
    if len(path) == 0:
        return False
    if len(path) > 1 and first_blocked_segment(new.unsafe_u8, np.ascontiguousarray(path)) >= 0:
        return True
    pts = resample(path, 0.5)
    rows, cols = new.nearest_cells(pts)
    k = np.arange(-margin, margin + 1)
    rr = np.clip(rows[:, None, None] + k[None, :, None], 0, new.height - 1)
    cc = np.clip(cols[:, None, None] + k[None, None, :], 0, new.width - 1)
    return bool(np.any(old.unsafe[rr, cc] != new.unsafe[rr, cc]))


def same_geometry(a: Terrain, b: Terrain) -> bool:
    return a.shape == b.shape and a.resolution == b.resolution and \
        tuple(a.origin) == tuple(b.origin)


@dataclass(frozen=True)
class PlanCheck:
    """:func:`plan_affected` of a new map, computed off the control thread against the map
    in use (``old``) and the episode whose plan was followed (``episode``: a plan followed as
    a path is never changed while its episode lasts) at that time. The verdict holds while
    both are still in use: the part of the plan still ahead can only have shrunk since."""
    old: Terrain
    episode: object
    affected: bool

    def holds(self, old: Terrain, episode: object) -> bool:
        return self.old is old and self.episode is episode
