"""The expert the ST-Transformer imitates: the string-pulled descent of an exact cost-to-go.

One full-resolution Dijkstra cost-to-go to the goal (:func:`..core.planners.grid_search.
distance_field`, ~0.2 s on 992 x 992) labels *any* state in O(lookahead): the expert heading at
``p`` points at the farthest point, within ``lookahead`` cells along the field's steepest
descent from ``p``'s cell, that ``p`` sees (:func:`..core.planners.navigation_field.descent` and
``farthest_visible``, the hybrid carrot's own queries, here on the exact field). Followed
step by step this is a string-pulled, near any-angle shortest path that never enters an unsafe
cell; it is defined off the expert's own path too, which is what closed-loop data aggregation
(:mod:`.dagger`) needs: states the learner visits get the heading an optimal planner would take
from there.

The heading is then limited to the planners' validity cone: a learned direction more than
``acos(backward_cos)`` off the goal direction is rejected by both the standalone
ST-Transformer and the hybrid (:func:`..core.planners.st_transformer.prediction_ok`), so a
label outside it could never be used; it is rotated onto ``cone_deg`` (a little inside).

With ``margin`` > 0 the expert keeps that many cells off unsafe terrain where it can: from a
position at least ``margin`` cells clear (Euclidean, cell centres) of every unsafe cell it
follows a second cost-to-go over only such cells (:func:`..core.planners.grid_search.
distance_field` with ``clearance``), string-pulled against them too; elsewhere (inside the
margin, or where the margin closes every way on) the plain field's heading. A string-pulled
shortest path touches the obstacles' corners, so a learner's heading a few degrees off it
fails the standalone planner's unsafe-step test and hands the step to the unchecked fallback;
a heading a margin off the corners leaves the learner's error in free water.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.geometry import resample
from ..core.planners.grid_search import distance_field
from ..core.planners.navigation_field import descent, farthest_visible
from ..core.terrain import Terrain

__all__ = ['FieldExpert', 'LocalFieldExpert', 'clip_to_cone', 'heading_toward']


def clip_to_cone(d: np.ndarray, to_goal: np.ndarray, cone_deg: float) -> np.ndarray:
    """Unit heading ``d`` rotated, if needed, to at most ``cone_deg`` from ``to_goal``."""
    n = math.hypot(to_goal[0], to_goal[1])
    if n < 1e-9 or cone_deg >= 180.0:
        return d
    g = math.atan2(to_goal[1], to_goal[0])
    a = math.atan2(d[1], d[0]) - g
    a = (a + math.pi) % (2.0 * math.pi) - math.pi
    lim = math.radians(cone_deg)
    if abs(a) <= lim:
        return d
    a = math.copysign(lim, a) + g
    return np.array((math.cos(a), math.sin(a)))


def heading_toward(p: np.ndarray, q: np.ndarray, goal: np.ndarray, cone_deg: float | None
                   ) -> np.ndarray | None:
    """Unit heading from ``p`` at the aim point ``q`` (at the goal where ``q`` is ``p``),
    limited to ``cone_deg`` around the goal direction unless that is None; None at the goal."""
    d = q - p
    if math.hypot(d[0], d[1]) < 1e-9:
        d = goal - p
    n = math.hypot(d[0], d[1])
    if n < 1e-9:
        return None
    d = d / n
    return d if cone_deg is None else clip_to_cone(d, goal - p, cone_deg)


class FieldExpert:
    """Expert headings toward one goal on one terrain (one cost-to-go, computed here)."""

    def __init__(self, terrain: Terrain, goal, *, lookahead: float = 64.0,
                 cone_deg: float = 55.0, margin: float = 0.0) -> None:
        self.terrain = terrain
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.lookahead = float(lookahead)
        self.cone_deg = float(cone_deg)
        self.margin = float(margin)
        self.blocked = terrain.unsafe_u8
        self.field = distance_field(terrain, self.goal)
        self._wide: tuple[np.ndarray, np.ndarray] | None = None
        if self.margin > 0.0:
            wide = distance_field(terrain, self.goal, clearance=self.margin)
            # Every cell the margin's graph cannot use blocks its sight lines too.
            self._wide = (wide, np.ascontiguousarray(
                (~np.isfinite(wide) | terrain.unsafe).astype(np.uint8)))

    def reachable(self, p) -> bool:
        r, c = self.terrain.nearest_cell(p)
        return bool(math.isfinite(self.field[r, c]))

    def clearance_ok(self, p) -> bool:
        return bool(self.terrain.is_safe_point(p)) and self.reachable(p)

    def aim(self, p) -> np.ndarray | None:
        """The farthest visible point along the descent from ``p`` (None: cut off)."""
        p = np.asarray(p, dtype=np.float64)
        r, c = self.terrain.nearest_cell(p)
        if not math.isfinite(self.field[r, c]):
            return None
        field, blocked = self.field, self.blocked
        if self._wide is not None and math.isfinite(self._wide[0][r, c]):
            field, blocked = self._wide
        chain = descent(field, blocked, r, c, max(1, int(self.lookahead)))
        pts = chain[:, ::-1].astype(np.float64)
        gr, gc = self.terrain.nearest_cell(self.goal)
        if chain[-1, 0] == gr and chain[-1, 1] == gc:
            pts[-1] = self.goal
        i = farthest_visible(blocked, float(p[0]), float(p[1]), pts)
        if i <= 0:
            i = min(1, len(pts) - 1)  # inside or hugging a blocked cell: the next cell on
        return pts[i]

    def heading(self, p, *, cone: bool = True) -> np.ndarray | None:
        """Unit expert heading at ``p`` (limited to the validity cone), or None."""
        p = np.asarray(p, dtype=np.float64)
        q = self.aim(p)
        if q is None:
            return None
        return heading_toward(p, q, self.goal, self.cone_deg if cone else None)

    def path(self, start, step: float, max_points: int = 100_000) -> np.ndarray | None:
        """The expert followed from ``start`` (no cone), resampled every ``step`` cells."""
        p = np.asarray(start, dtype=np.float64).reshape(2)
        if not self.reachable(p):
            return None
        pts = [p]
        for _ in range(max_points):
            if math.hypot(*(self.goal - p)) < 1e-9:
                break
            q = self.aim(p)
            if q is None or math.hypot(*(q - p)) < 1e-9:
                return None
            p = q
            pts.append(p)
        return resample(np.array(pts), step)


class LocalFieldExpert:
    """The field expert that knows only the unsafe cells within ``radius`` cells (a square in
    grid axes) of where it last looked, and takes open water beyond: what an expert with the
    standalone model's view could do. It looks again (one cost-to-go over the whole grid with
    only those cells unsafe) whenever the vehicle is more than ``refresh`` cells from where it
    last looked. A diagnostic of :mod:`.st_pilot` (``oracle:field-local-R``), not a label."""

    def __init__(self, terrain: Terrain, goal, *, radius: int = 112, refresh: float = 16.0,
                 lookahead: float = 64.0, cone_deg: float = 55.0) -> None:
        self.terrain = terrain
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.radius, self.refresh = int(radius), float(refresh)
        self.lookahead, self.cone_deg = float(lookahead), float(cone_deg)
        self._expert: FieldExpert | None = None
        self._centre = np.zeros(2)

    def _look(self, p: np.ndarray) -> FieldExpert:
        r, c = self.terrain.nearest_cell(p)
        k = self.radius
        seen = np.zeros(self.terrain.shape, dtype=bool)
        window = (slice(max(0, r - k), r + k + 1), slice(max(0, c - k), c + k + 1))
        seen[window] = self.terrain.unsafe[window]
        self._centre = p.copy()
        return FieldExpert(Terrain.from_occupancy(seen), self.goal, lookahead=self.lookahead,
                           cone_deg=self.cone_deg)

    def heading(self, p, *, cone: bool = True) -> np.ndarray | None:
        p = np.asarray(p, dtype=np.float64)
        if self._expert is None or math.hypot(*(p - self._centre)) > self.refresh:
            self._expert = self._look(p)
        return self._expert.heading(p, cone=cone)
