"""An expert for planners that may only head within a cone around the goal direction.

The standalone ST-Transformer (and the greedy rule it is measured against) rejects any heading more
than ``acos(cos_min)`` off the goal direction (the paper's fallback). Around an obstacle wider than
that cone allows, the exact field's string-pulled heading (:mod:`.expert`) is out of reach, and
limiting it to the cone leads into the obstacle. This expert plans *within* the cone: on the grid
with 16 moves (8 neighbours, 8 knight moves), a move from cell ``u`` is allowed when its cosine
with the goal direction at ``u`` is at least ``cos_min``; its cost is its length inside unsafe
cells plus ``length_weight`` times its length. The reversed moves from the goal give every cell's
least cost to the goal -- an allowed move always brings the vehicle closer to the goal (cosine >=
0.5, one cell: the distance drops wherever it exceeds 1.5 cells), so the moves form a DAG and one
pass over the cells in order of distance does it -- so the expert knows, from any state -- inside
an obstacle too -- the least-collision way on that the cone allows; its heading points ``horizon``
moves ahead along that way (then limited to ``cone_deg``, as :class:`.expert.FieldExpert`'s).
With ``pull`` > 0 the heading is string-pulled instead: it aims at the farthest of the next
``pull`` cells of the way that the position sees (every cell between passes the planners'
line-of-sight test) within ``cone_deg``, so a step along it is neither refused by the unsafe-step
test nor cut across a corner; only where no such cell exists does the ``horizon`` aim apply.
"""
from __future__ import annotations

import math

from numba import njit
import numpy as np

from .expert import FieldExpert, heading_toward
from ..core.geometry import resample, segment_is_free
from ..core.learning.features import ModelConfig
from ..core.terrain import Terrain

__all__ = ['ConeExpert', 'CombinedExpert', 'ExpertOracle', 'stepper_path']


# The 16 moves: 8 neighbours and the 8 knight moves, so that headings near 26.6 and 63.4 degrees
# exist too (with 45-degree steps only, many detours the cone allows are cut off).
_MOVES = np.array([(dr, dc) for dr in range(-2, 3) for dc in range(-2, 3)
                   if (dr or dc) and max(abs(dr), abs(dc)) <= 2 and abs(dr) + abs(dc) <= 3
                   and not (abs(dr) == 2 and dc == 0) and not (abs(dc) == 2 and dr == 0)
                   and not (abs(dr) == 2 and abs(dc) == 2)], dtype=np.int64)


@njit(cache=True, nogil=True)
def _cone_cost_to_go(unsafe, gr, gc, cos_min, length_weight):
    """(cost to go (H, W), next cell index (H, W)) over the cone's moves, in distance order."""
    h, w = unsafe.shape
    d2 = np.empty(h * w)
    for r in range(h):
        for c in range(w):
            d2[r * w + c] = (r - gr) ** 2 + (c - gc) ** 2
    order = np.argsort(d2, kind='mergesort')
    ctg = np.full(h * w, np.inf)
    nxt = np.arange(h * w)
    ctg[gr * w + gc] = 0.0
    for k in range(h * w):
        i = order[k]
        r = i // w
        c = i % w
        if r == gr and c == gc:
            continue
        gy = gr - r
        gx = gc - c
        gn = np.sqrt(gx * gx + gy * gy)
        best = np.inf
        for m in range(_MOVES.shape[0]):
            dr = _MOVES[m, 0]
            dc = _MOVES[m, 1]
            r2 = r + dr
            c2 = c + dc
            if r2 < 0 or c2 < 0 or r2 >= h or c2 >= w:
                continue
            j = r2 * w + c2
            if d2[j] >= d2[i]:
                continue  # only toward the goal: the DAG's order
            length = np.sqrt(dr * dr + dc * dc)
            if (dc * gx + dr * gy) / (gn * length) < cos_min:
                continue
            # Unsafe share of the move: its end cells and, for a knight move, the two cells
            # its middle passes between.
            u = unsafe[r, c] + unsafe[r2, c2]
            n = 2.0
            if abs(dr) + abs(dc) == 3:
                mr = r + dr // 2 if abs(dr) == 2 else r
                mc = c + dc // 2 if abs(dc) == 2 else c
                u += unsafe[mr, mc] + unsafe[mr + (dr if abs(dr) == 1 else 0),
                                             mc + (dc if abs(dc) == 1 else 0)]
                n = 4.0
            v = ctg[j] + length * (u / n + length_weight)
            if v < best:
                best = v
                nxt[i] = j
        ctg[i] = best
    return ctg.reshape(h, w), nxt.reshape(h, w)


class ConeExpert:
    """Least-collision headings within the validity cone toward one goal on one terrain."""

    def __init__(self, terrain: Terrain, goal, *, cos_min: float = 0.5,
                 length_weight: float = 0.02, horizon: int = 8,
                 cone_deg: float = 55.0, pull: int = 0) -> None:
        self.terrain = terrain
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.horizon = int(horizon)
        self.cone_deg = float(cone_deg)
        self.pull = int(pull)
        self.cos_cone = math.cos(math.radians(self.cone_deg))
        self.blocked = terrain.unsafe_u8
        gr, gc = terrain.nearest_cell(self.goal)
        self.cost_to_go, self.next_cell = _cone_cost_to_go(
            terrain.unsafe.astype(np.float64), gr, gc, float(cos_min), float(length_weight))
        self.shape = terrain.shape

    def reachable(self, p) -> bool:
        r, c = self.terrain.nearest_cell(p)
        return bool(math.isfinite(self.cost_to_go[r, c]))

    def clearance_ok(self, p) -> bool:
        """Every state the cone allows a way on from is labelled, inside obstacles too."""
        return self.reachable(p)

    def _ahead(self, r: int, c: int, k: int) -> tuple[int, int]:
        w = self.shape[1]
        i = r * w + c
        for _ in range(k):
            j = int(self.next_cell.ravel()[i])
            if j == i:
                break
            i = j
        return divmod(i, w)

    def _pulled(self, p: np.ndarray, r: int, c: int) -> np.ndarray | None:
        """The farthest of the next ``pull`` cells of the way that ``p`` sees within the cone
        (a step toward it passes the line-of-sight test the planners apply); None if none."""
        w = self.shape[1]
        i = r * w + c
        flat = self.next_cell.ravel()
        pts = []
        for _ in range(self.pull):
            j = int(flat[i])
            if j == i:
                break
            i = j
            pts.append((float(i % w), float(i // w)))
        g = self.goal - p
        gn = math.hypot(g[0], g[1])
        for q in reversed(pts):
            d = np.array(q) - p
            n = math.hypot(d[0], d[1])
            if n < 1e-9 or (gn > 0 and float(d @ g) / (n * gn) < self.cos_cone):
                continue
            if segment_is_free(self.blocked, p[0], p[1], q[0], q[1]):
                return d / n
        return None

    def heading(self, p, *, cone: bool = True) -> np.ndarray | None:
        p = np.asarray(p, dtype=np.float64)
        r, c = self.terrain.nearest_cell(p)
        if not math.isfinite(self.cost_to_go[r, c]):
            return None
        if self.pull > 0:
            u = self._pulled(p, r, c)
            if u is not None:
                return u
        ar, ac = self._ahead(r, c, self.horizon)
        return heading_toward(p, np.array((float(ac), float(ar))), self.goal,
                              self.cone_deg if cone else None)

    def path(self, start, step: float, max_points: int = 100_000) -> np.ndarray | None:
        """The expert's cells from ``start`` to the goal, resampled every ``step`` cells."""
        r, c = self.terrain.nearest_cell(start)
        if not math.isfinite(self.cost_to_go[r, c]):
            return None
        cells = [(r, c)]
        gr, gc = self.terrain.nearest_cell(self.goal)
        for _ in range(max_points):
            if cells[-1] == (gr, gc):
                break
            nr, nc = self._ahead(*cells[-1], 1)
            if (nr, nc) == cells[-1]:
                return None
            cells.append((nr, nc))
        pts = np.array([(float(cc), float(rr)) for rr, cc in cells])
        pts[0] = np.asarray(start, dtype=np.float64)
        pts[-1] = self.goal
        return resample(pts, step)


class CombinedExpert:
    """The field expert where the cone allows its heading, else the cone expert's way.

    :class:`.expert.FieldExpert`'s heading (the string-pulled exact cost-to-go) is the shortest
    safe way on wherever it lies within ``cone_deg`` of the goal direction; where it does not,
    limiting it to the cone leads into the obstacle, and the least-collision way the cone allows
    (:class:`ConeExpert`, string-pulled with ``pull`` cells) takes over (``margin``: the field
    expert's, :class:`.expert.FieldExpert`). ``path`` is this
    expert driving the standalone stepper itself (its validity test and fallback), so the
    expert's states are the ones a cone-limited planner following it visits.
    """

    def __init__(self, terrain: Terrain, goal, *, lookahead: float = 64.0,
                 cone_deg: float = 55.0, pull: int = 32, margin: float = 0.0) -> None:
        self.terrain = terrain
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.cone_deg = float(cone_deg)
        self._cos = math.cos(math.radians(self.cone_deg))
        self.field = FieldExpert(terrain, goal, lookahead=lookahead, cone_deg=cone_deg,
                                 margin=margin)
        self.cone = ConeExpert(terrain, goal, cone_deg=cone_deg, pull=pull)

    def reachable(self, p) -> bool:
        return self.cone.reachable(p)

    def clearance_ok(self, p) -> bool:
        return self.cone.clearance_ok(p)

    def heading(self, p, *, cone: bool = True) -> np.ndarray | None:
        p = np.asarray(p, dtype=np.float64)
        u = self.field.heading(p, cone=False) if self.field.reachable(p) else None
        g = self.goal - p
        gn = math.hypot(g[0], g[1])
        if u is not None and (gn < 1e-9 or float(u @ g) / gn >= self._cos):
            return u
        return self.cone.heading(p, cone=cone)

    def path(self, start, step: float, max_points: int = 100_000) -> np.ndarray | None:
        return stepper_path(self, start, step, max_points)


def stepper_path(expert, start, step: float, max_points: int = 100_000) -> np.ndarray | None:
    """The path of ``expert`` (any expert of this package) driving the standalone stepper from
    ``start`` at steps of ``step`` cells (None: not reachable, or the goal not reached)."""
    from ..core.planners.base import rollout
    from ..core.planners.st_transformer import STTransformerConfig, STTransformerStepper
    if not expert.reachable(start):
        return None
    cfg = STTransformerConfig(eta=float(step))
    stepper = STTransformerStepper(cfg, ExpertOracle(expert, step))
    path, ok, _ = rollout(stepper, expert.terrain, np.asarray(start, dtype=np.float64),
                          expert.goal, seed=0, max_steps=min(max_points, cfg.max_steps))
    return path if ok else None


class ExpertOracle:
    """An expert's heading as the standalone model's prediction (the predictor interface:
    ``cfg``, ``bind``, ``predict``): what a model that learned the expert perfectly would
    predict. Where the expert has none, an invalid prediction (the stepper's fallback)."""

    def __init__(self, expert, step: float = 2.0) -> None:
        self.cfg = ModelConfig()
        self.expert = expert
        self.step = float(step)

    def bind(self, terrain: Terrain) -> None:
        """Nothing to bind: the expert holds its terrain."""

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = np.asarray(window[-1], dtype=np.float64)
        h = self.expert.heading(p)
        return p.copy() if h is None else p + self.step * h
