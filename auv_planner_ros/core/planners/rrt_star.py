"""RRT*: asymptotically optimal sampling-based planning, compiled with numba.

Algorithm: Karaman & Frazzoli, "Sampling-based algorithms for optimal motion planning",
IJRR 30(7), 2011 (RRT*: choose the cheapest visible parent among the nodes within
``r_n = min(gamma (log n / n)^(1/2), max_edge)``, then rewire those neighbours through the new
node; ``gamma = gamma_factor * gamma*`` with ``gamma* = 2 (1 + 1/d)^(1/d) (mu(X_free) /
zeta_d)^(1/d)`` for ``d = 2``). Goal-biased sampling (LaValle & Kuffner, "Randomized
kinodynamic planning", IJRR 20(5), 2001). Once a solution of cost ``c_best`` exists, samples are
drawn from the prolate ellipse with foci start and goal and major axis ``c_best``, the only
region that can still improve it (Informed RRT*: Gammell, Srinivasa & Barfoot, IROS 2014).

Two additions make it work on a seabed of open basins joined by narrow channels, where plain
RRT* spends its whole budget filling the first basin (the narrow-passage problem):

- dynamic domains (Yershova, Jaillet, Simeon & LaValle, "Dynamic-domain RRTs", ICRA 2005): a
  node whose extension hit terrain accepts only samples within ``domain_radius * max_edge``, and
  a blocked extension still advances as far as the way is clear;
- ``guide='astar'`` (the default): the tree starts from the cheaper of two guides, the
  string-pulled A* path and the Theta* path (a chain of nodes at most ``max_edge / 2`` apart),
  and ``guide_bias`` of the samples fall around both, in the spirit of Theta*-RRT (Palmieri,
  Koenig & Arras, ICRA 2016). The two often lie in different homotopy classes; starting from
  the cheaper one means the result is never longer than Theta*'s, and informed sampling and
  rewiring improve it from the first iteration; the uniform share of the samples keeps other
  classes reachable. A* is complete, so its failure is the planner's ("goal unreachable").
  ``guide='none'`` is textbook RRT*, which keeps sampling past ``max_iterations`` while it
  has no solution, until its time budget ends.

Then the tree path is post-processed: greedy string pulling (:func:`core.geometry.shortcut`)
and a vertex-tightening pass that slides each vertex towards the chord of its neighbours while
both new segments stay visible (a discrete version of the "path short-cutting / smoothing" of
Geraerts & Overmars, "Creating high-quality paths for motion planning", IJRR 26(8), 2007). Both
only ever shorten the path and never add a blocked segment. Every collision check is the shared
line of sight (:func:`core.geometry.segment_is_free`), so ``collision_rate`` is exactly 0.

Near neighbours come from a uniform bucket grid with bucket side ``max_edge`` (a near-set query
reads 3 x 3 buckets). Determinism: all randomness is drawn from ``np.random.default_rng(seed)``
in chunks (the stream does not depend on the chunk size), so the iteration budget gives the
same path for the same seed. The time budget covers the whole call from its start: the
fields a first plan derives from a map, the guides, the tree and the smoothing (numba's
one-off warm-up of a process comes before it). Theta* is searched only while the A* guide left
most of the budget, and abandoned at its share of it (``info['theta_guide']``); the tree is
grown in chunks and stops before a chunk that would likely end past its share
(``info['stopped_by']`` says which budget ended it); tightening stops at the deadline. The
node tables grow by doubling as the tree does, so a large iteration budget costs nothing
until it is used.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import ClassVar

from numba import njit
import numpy as np

from ._grid import derived, GridOptions, norm2, prepare_grid, SearchGrid
from ._rrt_tree import _COST, _DOMAIN, _GOAL, _ITER, _N, _REWIRES, \
    _SOLVED_AT, _X, _Y, add_node, edge_cost, grown, insert_node, near, nearest, new_tree, \
    reparent, seed_tree, tree_path
from .base import BasePlanner, failure
from .grid_search import shortest_grid_path
from .theta_star import theta_star_search
from ..geometry import first_blocked_segment, path_length, resample, segment_is_free, shortcut
from ..map_kernels import label_free
from ..params import param
from ..terrain import Terrain
from ..warmup import warm_up

__all__ = ['RRTStarPlanner', 'tighten']

_CHUNK = 128  # iterations per compiled call (the random stream does not depend on it)
_INITIAL_NODES = 4096  # node tables start this large and double as the tree grows
_EXTENT_BISECTIONS = 6  # resolution 1/64 of an edge when an extension is cut short
_MIN_EXTENSION = 1.0  # cells: shorter extensions add nodes without exploring
_GUIDE_STEP = 2.0  # cells between guide-path points sampled around


@njit(cache=True, nogil=True)
def _free_point(blocked, x, y):
    h, w = blocked.shape
    r = int(math.floor(y + 0.5))
    c = int(math.floor(x + 0.5))
    return 0 <= r < h and 0 <= c < w and blocked[r, c] == 0


@njit(cache=True, nogil=True)
def _run_chunk(blocked, elevation, risk_weight, fnode, inode, head, nbx, nby, state, cbest,
               samples, gx, gy, goal_bias, guide, guide_bias, guide_sigma, max_edge, gamma,
               informed, domain, near_buf, cost_buf, stack):
    """Run ``len(samples)`` RRT* iterations on the tree held in the arrays."""
    h, w = blocked.shape
    bucket_size = max_edge
    sx = fnode[0, _X]
    sy = fnode[0, _Y]
    c_min = math.hypot(gx - sx, gy - sy)
    cx = 0.5 * (sx + gx)
    cy = 0.5 * (sy + gy)
    if c_min > 0:
        ex = (gx - sx) / c_min
        ey = (gy - sy) / c_min
    else:
        ex = 1.0
        ey = 0.0
    cap = fnode.shape[0]
    for it in range(samples.shape[0]):
        n = state[_N]
        if n >= cap - 1:
            break
        state[_ITER] += 1
        u0 = samples[it, 0]
        u1 = samples[it, 1]
        u2 = samples[it, 2]
        # ---- sample
        if u0 < goal_bias:
            qx = gx
            qy = gy
        elif u0 < goal_bias + guide_bias and guide.shape[0] > 0:
            # Around a point of the guide path: Box-Muller normal offsets of sigma cells.
            j = min(int(samples[it, 3] * guide.shape[0]), guide.shape[0] - 1)
            rad = guide_sigma * math.sqrt(-2.0 * math.log(max(samples[it, 4], 1e-300)))
            th = 2.0 * math.pi * samples[it, 5]
            qx = min(max(guide[j, 0] + rad * math.cos(th), 0.0), w - 1.0)
            qy = min(max(guide[j, 1] + rad * math.sin(th), 0.0), h - 1.0)
        elif informed and state[_GOAL] >= 0 and cbest[0] < np.inf:
            a = 0.5 * cbest[0]
            b = 0.5 * math.sqrt(max(cbest[0] ** 2 - c_min ** 2, 0.0))
            if math.pi * a * b < h * w:
                rad = math.sqrt(u1)
                th = 2.0 * math.pi * u2
                lx = a * rad * math.cos(th)
                ly = b * rad * math.sin(th)
                qx = cx + ex * lx - ey * ly
                qy = cy + ey * lx + ex * ly
                if qx < 0 or qy < 0 or qx > w - 1 or qy > h - 1:
                    continue
            else:
                qx = u1 * (w - 1)
                qy = u2 * (h - 1)
                dx = (qx - cx) * ex + (qy - cy) * ey
                dy = -(qx - cx) * ey + (qy - cy) * ex
                if (dx / a) ** 2 + (dy / max(b, 1e-12)) ** 2 > 1.0:
                    continue
        else:
            qx = u1 * (w - 1)
            qy = u2 * (h - 1)
        if not _free_point(blocked, qx, qy):
            continue
        # ---- steer from the nearest node, within its dynamic domain
        near_i = nearest(fnode, inode, head, bucket_size, nbx, nby, qx, qy)
        nx0 = fnode[near_i, _X]
        ny0 = fnode[near_i, _Y]
        d = norm2(qx - nx0, qy - ny0)
        if d < 1e-9 or d > fnode[near_i, _DOMAIN]:
            continue
        if d > max_edge:
            qx = nx0 + (qx - nx0) * max_edge / d
            qy = ny0 + (qy - ny0) * max_edge / d
        if not segment_is_free(blocked, nx0, ny0, qx, qy):
            # Extend as far as the way is clear (visibility along a ray is monotone, so
            # bisection finds the free extent); a blocked full step would waste the sample.
            lo = 0.0
            hi = 1.0
            for _ in range(_EXTENT_BISECTIONS):
                mid = 0.5 * (lo + hi)
                if segment_is_free(blocked, nx0, ny0, nx0 + mid * (qx - nx0),
                                   ny0 + mid * (qy - ny0)):
                    lo = mid
                else:
                    hi = mid
            # A node whose extension hits terrain sits on an obstacle boundary: from now on it
            # only takes samples close to it (its Voronoi region is mostly unreachable).
            fnode[near_i, _DOMAIN] = domain
            if lo * min(d, max_edge) < _MIN_EXTENSION:
                continue
            qx = nx0 + lo * (qx - nx0)
            qy = ny0 + lo * (qy - ny0)
        # ---- choose the cheapest visible parent in the shrinking ball
        radius = min(gamma * math.sqrt(math.log(n + 1.0) / (n + 1.0)), max_edge)
        k = near(fnode, inode, head, bucket_size, nbx, nby, qx, qy, radius, near_buf)
        for j in range(k):
            i = near_buf[j]
            cost_buf[j] = fnode[i, _COST] + edge_cost(elevation, risk_weight, fnode[i, _X],
                                                      fnode[i, _Y], qx, qy)
        parent = near_i
        pedge = edge_cost(elevation, risk_weight, nx0, ny0, qx, qy)
        pcost = fnode[near_i, _COST] + pedge
        order = np.argsort(cost_buf[:k])
        for j in order:
            if cost_buf[j] >= pcost:
                break
            i = near_buf[j]
            if segment_is_free(blocked, fnode[i, _X], fnode[i, _Y], qx, qy):
                parent = i
                pcost = cost_buf[j]
                pedge = pcost - fnode[i, _COST]
                break
        v = add_node(fnode, inode, state, qx, qy, parent, pedge)
        insert_node(fnode, inode, head, bucket_size, nbx, nby, v)
        # ---- rewire the neighbours through the new node
        for j in range(k):
            i = near_buf[j]
            if i == parent or i == 0:
                continue
            e = edge_cost(elevation, risk_weight, qx, qy, fnode[i, _X], fnode[i, _Y])
            if pcost + e < fnode[i, _COST] - 1e-9:
                if segment_is_free(blocked, qx, qy, fnode[i, _X], fnode[i, _Y]):
                    reparent(fnode, inode, i, v, e, stack)
                    state[_REWIRES] += 1
        # ---- connect to the goal
        g = state[_GOAL]
        dg = norm2(gx - qx, gy - qy)
        if dg <= max_edge:
            e = edge_cost(elevation, risk_weight, qx, qy, gx, gy)
            if (g < 0 or pcost + e < fnode[g, _COST] - 1e-9) and \
                    segment_is_free(blocked, qx, qy, gx, gy):
                if g < 0:
                    g = add_node(fnode, inode, state, gx, gy, v, e)
                    state[_GOAL] = g
                    state[_SOLVED_AT] = state[_ITER]
                    insert_node(fnode, inode, head, bucket_size, nbx, nby, g)
                else:
                    reparent(fnode, inode, g, v, e, stack)
        if state[_GOAL] >= 0:
            cbest[0] = fnode[state[_GOAL], _COST]


@njit(cache=True, nogil=True)
def _tighten_sweep(blocked, elevation, risk_weight, p, keep, tol):
    """One sweep of :func:`tighten` over ``p`` (vertices, moved in place) and ``keep``
    (dropped vertices cleared); returns how far the vertices moved in total.

    Vertex i moves to the farthest point along the way from it to its projection on the chord
    (i-1, i+1) for which both new segments pass the line of sight and the cost does not rise
    (bisection to ``tol`` cells); a vertex that reaches the chord is dropped.
    """
    n = p.shape[0]
    moved = 0.0
    prev = 0
    for i in range(1, n - 1):
        if not keep[i]:
            continue
        nxt = i + 1
        while not keep[nxt]:
            nxt += 1
        ax = p[prev, 0]
        ay = p[prev, 1]
        bx = p[nxt, 0]
        by = p[nxt, 1]
        vx = p[i, 0]
        vy = p[i, 1]
        old = (edge_cost(elevation, risk_weight, ax, ay, vx, vy)
               + edge_cost(elevation, risk_weight, vx, vy, bx, by))
        dx = bx - ax
        dy = by - ay
        dd = dx * dx + dy * dy
        t = 0.0 if dd == 0.0 else min(max(((vx - ax) * dx + (vy - ay) * dy) / dd, 0.0), 1.0)
        tx = ax + t * dx
        ty = ay + t * dy
        dist = math.hypot(tx - vx, ty - vy)
        if dist < tol:
            prev = i  # (nearly) on the chord already: it stays, and anchors the next one
            continue
        if (segment_is_free(blocked, ax, ay, bx, by)
                and edge_cost(elevation, risk_weight, ax, ay, bx, by) <= old):
            keep[i] = False
            moved += dist
            continue
        lo = 0.0
        hi = 1.0
        best_x = vx
        best_y = vy
        while (hi - lo) * dist > tol:
            mid = 0.5 * (lo + hi)
            mx = vx + mid * (tx - vx)
            my = vy + mid * (ty - vy)
            if (segment_is_free(blocked, ax, ay, mx, my)
                    and segment_is_free(blocked, mx, my, bx, by)
                    and edge_cost(elevation, risk_weight, ax, ay, mx, my)
                    + edge_cost(elevation, risk_weight, mx, my, bx, by) <= old):
                lo = mid
                best_x = mx
                best_y = my
            else:
                hi = mid
        if lo > 0.0:
            moved += lo * dist
            p[i, 0] = best_x
            p[i, 1] = best_y
        prev = i
    return moved


def tighten(blocked: np.ndarray, path: np.ndarray, *, sweeps: int = 30, tol: float = 0.05,
            elevation: np.ndarray | None = None, risk_weight: float = 0.0,
            deadline: float | None = None) -> np.ndarray:
    """Locally shorten a free polyline (endpoints fixed) without adding a blocked segment:
    slide interior vertices towards their neighbours' chord while both segments stay free,
    up to ``sweeps`` sweeps or until one moves them less than ``tol`` cells.

    ``deadline`` (a ``time.perf_counter()`` time): no sweep starts that would likely end past
    it (each is expected to take as long as the one before); the path is valid after any.
    """
    p = np.array(path, dtype=np.float64, order='C')
    if len(p) < 3:
        return p
    if elevation is None:
        z = np.zeros((1, 1), dtype=np.float32)
        z.setflags(write=False)  # the same (read-only) array type as Terrain.elevation
    else:
        z = np.ascontiguousarray(elevation, dtype=np.float32)
    keep = np.ones(len(p), dtype=np.bool_)
    last = 0.0
    for _ in range(int(sweeps)):
        now = time.perf_counter()
        if deadline is not None and now + last > deadline:
            break
        moved = _tighten_sweep(blocked, z, float(risk_weight), p, keep, float(tol))
        last = time.perf_counter() - now
        if moved < tol:
            break
    return p[keep]


def _reach_labels(blocked: np.ndarray) -> np.ndarray:
    """The label of each cell's 4-connected free region, once per map.

    Free space is connected exactly as the 4-connected free cells are (a segment through a
    cell corner touches both side cells), so the labels decide reachability at once.
    """
    return derived(blocked, 'rrt_reach_labels', lambda: label_free(blocked))


_WARM_TIGHTEN = False


def _warm_tighten() -> None:
    """Load the tightening kernel once per process, before any budget runs: the warm-up plan
    (an open grid, a straight path) never reaches it."""
    global _WARM_TIGHTEN
    if _WARM_TIGHTEN:
        return
    _WARM_TIGHTEN = True
    tiny = Terrain(np.zeros((8, 8)))
    tighten(tiny.unsafe_u8, np.array([[1.0, 1.0], [2.0, 5.0], [6.0, 6.0]]),
            elevation=tiny.elevation)


# Shares of the time budget, counted from the start of the call. The Theta* guide is tried
# only while the A* guide left most of the budget, and given up at its share (the tree then
# starts from the A* guide alone); the tree stops early enough to leave the last share to
# string pulling and tightening, which may use it up to the deadline.
_THETA_START_SHARE = 0.3
_THETA_SHARE = 0.6
_POST_SHARE = 0.03
_CHUNK_MARGIN = 1.25  # a chunk is expected to take up to this many times the previous one


class RRTStarPlanner(BasePlanner):
    """RRT* with goal bias, informed sampling and path tightening on the shared line of sight."""

    name: ClassVar[str] = 'rrt_star'

    @dataclass(frozen=True)
    class Config(GridOptions):
        max_iterations: int = param(3000, 'sampling iterations (the deterministic budget)',
                                    low=1, high=10_000_000)
        time_budget_s: float = param(2.0, 'wall-time cap in seconds on the whole plan '
                                     '(guides, tree, smoothing) from the call\'s start',
                                     low=0.001, high=3600.0)
        goal_bias: float = param(0.1, 'probability of sampling the goal itself',
                                 low=0.0, high=1.0)
        max_edge: float = param(40.0, 'cells: longest tree edge, and the cap on the rewiring '
                                'radius', low=1.0, high=10_000.0)
        gamma_factor: float = param(1.1, 'rewiring constant as a multiple of Karaman & '
                                    "Frazzoli's gamma* (> 1 for asymptotic optimality)",
                                    low=0.01, high=100.0)
        informed: bool = param(True, 'sample the informed ellipse once a solution exists')
        guide: str = param('astar', "'astar': start the tree from the cheaper of the "
                           '(shortcut) A* and the Theta* path and draw guide_bias of the '
                           "samples around both; 'none': plain RRT* from the start alone, "
                           'sampling past max_iterations while it has no solution',
                           choices=('astar', 'none'))
        guide_bias: float = param(0.5, 'fraction of samples drawn around the guide path',
                                  low=0.0, high=1.0)
        guide_sigma: float = param(2.0, 'cells: spread of the samples around the guide path',
                                   low=0.0, high=1000.0)
        domain_radius: float = param(2.0, 'dynamic domain (multiples of max_edge) of a node '
                                     'whose extension hit terrain; samples farther from it '
                                     'are skipped', low=0.01, high=1e6)
        tighten_sweeps: int = param(30, 'vertex-tightening sweeps after shortcutting '
                                    '(0 = plain shortcut only)', low=0, high=10_000)
        max_near: int = param(64, 'most neighbours considered per new node', low=1,
                              high=100_000)

    def warm_up_variants(self) -> list['RRTStarPlanner']:
        """Every guide's kernels, each on a tiny budget (see core.warmup)."""
        return [RRTStarPlanner(guide=guide, max_iterations=8, time_budget_s=3600.0)
                for guide in ('astar', 'none')]

    def _guides(self, grid: SearchGrid, start: np.ndarray, goal: np.ndarray, info: dict,
                t0: float) -> tuple[np.ndarray | None, np.ndarray]:
        """(path the tree starts from or None, points samples are drawn around).

        Two guides in different homotopy classes where they differ: the string-pulled A*
        path and the Theta* path. The tree starts from the cheaper, so it is never worse than
        either, and samples fall around both, so rewiring can move between them. Theta* is
        the dear one: it runs only within its share of the time budget
        (``info['theta_guide']`` says whether it was used, skipped or given up).
        """
        cfg = self.config
        if cfg.guide != 'astar':
            return None, np.empty((0, 2))
        g = shortest_grid_path(grid, start, goal, heuristic=True)
        info['guide_expansions'] = g.expansions
        if g.path is None:
            info['reason'] = g.reason
            return None, np.empty((0, 2))
        # String pulling may cross higher ground, so not under a risk weight.
        candidates = [g.path if grid.risk_weight > 0.0 else shortcut(grid.blocked, g.path)]
        points = [resample(g.path, _GUIDE_STEP)]
        budget = cfg.time_budget_s
        if time.perf_counter() - t0 > _THETA_START_SHARE * budget:
            info['theta_guide'] = 'skipped: the A* guide used the time'
        else:
            theta, theta_info, _ = theta_star_search(grid, start, goal,
                                                     deadline=t0 + _THETA_SHARE * budget)
            if theta is not None:
                info['theta_guide'] = 'used'
                candidates.append(theta)
                points.append(resample(theta, _GUIDE_STEP))
            else:
                info['theta_guide'] = ('given up at its share of the time budget'
                                       if theta_info.get('timed_out') else 'failed')

        def cost(p: np.ndarray) -> float:
            return float(sum(edge_cost(grid.elevation, grid.risk_weight, *p[i], *p[i + 1])
                             for i in range(len(p) - 1)))

        costs = [cost(p) for p in candidates]
        best = int(np.argmin(costs))
        info['guide_seeded_from'] = ('astar', 'theta_star')[best]
        return candidates[best], np.ascontiguousarray(np.concatenate(points))

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        # Otherwise the first plan of a process spends its time budget compiling, and stops
        # early with a different tree than the iteration budget gives.
        warm_up(self)
        _warm_tighten()
        # The budget covers everything from here: the map's derived fields on a first plan,
        # the guides, the tree and the smoothing.
        t0 = time.perf_counter()
        cfg = self.config
        deadline = t0 + cfg.time_budget_s
        grid = prepare_grid(terrain, (('start', start), ('goal', goal)),
                            risk_weight=cfg.risk_weight, clearance=cfg.clearance)
        info: dict = {'clearance_relaxed_at': list(grid.relaxed)}
        if cfg.guide == 'none':
            labels = _reach_labels(grid.blocked)
            sr, sc = Terrain.nearest_cell(start)
            gr, gc = Terrain.nearest_cell(goal)
            if labels[sr, sc] != labels[gr, gc]:
                return failure(start, 'goal unreachable: start and goal lie in different safe '
                               'regions', iterations=0, expansions=0, **info)
        # mu(X_free) of gamma*: the free area of the whole map (one count, where the area of
        # the start's region alone would need the labelling above on every first plan).
        free_area = float(grid.blocked.size - np.count_nonzero(grid.blocked))
        gamma = cfg.gamma_factor * 2.0 * math.sqrt(1.5) * math.sqrt(free_area / math.pi)
        max_edge = float(cfg.max_edge)

        info['setup_s'] = time.perf_counter() - t0
        seed_path, guide = self._guides(grid, start, goal, info, t0)
        info['guides_s'] = time.perf_counter() - t0 - info['setup_s']
        if seed_path is None and cfg.guide == 'astar':  # A* is complete: no path exists
            return failure(start, info.pop('reason'), iterations=0, **info)
        tree = self._grow(grid, start, goal, seed, seed_path, guide, gamma, max_edge,
                          deadline - _POST_SHARE * cfg.time_budget_s, info)
        if tree is None:
            return failure(start, f'no path found in {info["iterations"]} iterations '
                           f'(stopped by the {info["stopped_by"]} budget)', **info)
        path = tree_path(*tree)
        info['tree_cost'] = float(tree[0][tree[2], _COST])
        info['tree_length'] = path_length(path)
        t_post = time.perf_counter()
        out = self._post_process(grid, start, path, info, deadline)
        info['post_s'] = time.perf_counter() - t_post
        return out

    def _grow(self, grid: SearchGrid, start: np.ndarray, goal: np.ndarray, seed: int,
              seed_path: np.ndarray | None, guide: np.ndarray, gamma: float, max_edge: float,
              tree_deadline: float, info: dict) -> tuple[np.ndarray, np.ndarray, int] | None:
        """Grow the tree (from ``seed_path`` when given) in chunks until the iteration budget
        is used or the next chunk would likely end past ``tree_deadline``; ``(fnode, inode,
        goal node)``, or None without a solution. Fills the tree's counters into ``info``."""
        cfg = self.config
        h, w = grid.shape
        chain = 0
        if seed_path is not None:
            seg = np.hypot(*np.diff(seed_path, axis=0).T)
            chain = int(np.sum(np.maximum(1, np.ceil(seg / (0.5 * max_edge)))))
        # Sized for the seeded chain and a first share of the iterations; grown by doubling
        # between chunks, so a large iteration budget costs nothing until it is used.
        cap = min(cfg.max_iterations, _INITIAL_NODES) + chain + 2 * _CHUNK + 2
        fnode, inode, head, nbx, nby, state, cbest = new_tree(start, cap, max_edge, h, w)
        if seed_path is not None:
            seed_tree(fnode, inode, head, nbx, nby, state, cbest, seed_path, max_edge,
                      grid.elevation, grid.risk_weight)
            info['guide_cost'] = float(cbest[0])
        near_buf = np.empty(cfg.max_near, dtype=np.int64)
        cost_buf = np.empty(cfg.max_near)
        stack = np.empty(cap, dtype=np.int64)
        guide_bias = cfg.guide_bias if len(guide) else 0.0
        rng = np.random.default_rng(seed)
        stopped_by = 'iterations'
        done = 0
        chunk_s = 0.0
        # Textbook RRT* has no solution to start from: it keeps sampling past the iteration
        # budget while it has none, until the time budget ends.
        while done < cfg.max_iterations or (cfg.guide == 'none' and state[_GOAL] < 0):
            now = time.perf_counter()
            # Stop before a chunk that would likely end past the limit (not after it).
            if now + _CHUNK_MARGIN * chunk_s > tree_deadline:
                stopped_by = 'time'
                break
            if fnode.shape[0] - state[_N] < 2 * _CHUNK + 2:  # at most 2 nodes per iteration
                fnode, inode, stack = grown(fnode, inode, stack)
            samples = rng.random((_CHUNK, 6))
            _run_chunk(grid.blocked, grid.elevation, grid.risk_weight, fnode, inode, head, nbx,
                       nby, state, cbest, samples, float(goal[0]), float(goal[1]),
                       cfg.goal_bias, guide, guide_bias, cfg.guide_sigma, max_edge, gamma,
                       cfg.informed, cfg.domain_radius * max_edge, near_buf, cost_buf, stack)
            done += _CHUNK
            chunk_s = time.perf_counter() - now
        info.update(iterations=int(state[_ITER]), expansions=int(state[_N]),
                    tree_nodes=int(state[_N]), rewires=int(state[_REWIRES]),
                    solved_at_iteration=int(state[_SOLVED_AT]), stopped_by=stopped_by,
                    node_capacity=int(fnode.shape[0]))
        if state[_GOAL] < 0:
            return None
        return fnode, inode, int(state[_GOAL])

    def _post_process(self, grid: SearchGrid, start: np.ndarray, path: np.ndarray, info: dict,
                      deadline: float) -> tuple[np.ndarray, bool, dict]:
        """String pulling (not under a risk weight: it may cross higher ground), then vertex
        tightening up to the deadline; both only shorten and never add a blocked segment."""
        cfg = self.config
        blocked = grid.blocked
        if grid.risk_weight <= 0.0:
            path = shortcut(blocked, path)
        if cfg.tighten_sweeps > 0:
            path = tighten(blocked, path, sweeps=cfg.tighten_sweeps,
                           elevation=grid.elevation, risk_weight=grid.risk_weight,
                           deadline=deadline)
        if first_blocked_segment(blocked, path) >= 0:  # a guard: every step above keeps LOS
            return failure(start, 'internal error: a path segment failed the line of sight',
                           **info)
        return path, True, info
