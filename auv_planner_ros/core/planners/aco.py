"""Ant colony optimisation on a coarse lattice graph of the free seabed.

Dorigo, Maniezzo & Colorni, "Ant System", IEEE SMC-B 26, 1996, with the MAX-MIN pheromone
update of Stutzle & Hoos, "MAX-MIN Ant System", Future Gener. Comput. Syst. 16, 2000: only the
iteration-best (and periodically the best-so-far) ant deposits ``q / length``, every edge
evaporates by ``rho``, and trails stay within ``[tau_min, tau_max]``.

Graph: lattice points every ``lattice_step`` cells on safe ground with at least ``node_clearance``,
joined to their 16 neighbours (the 8 king moves and the 8 knight moves, for more headings) when
:func:`core.geometry.segment_is_free` passes; start and goal join every visible node within
``attach_radius``. A passage narrower than the spacing can leave start and goal unconnected (the
shipped ETOPO tile's 6-cell lattice does): the lattice is then rebuilt at 2/3 of the spacing, down
to ``min_lattice_step``, and with no connected one the planner fails at once, saying so, instead of
sending ants that cannot arrive. An ant walks from the start choosing among unvisited neighbours
with probability ``tau^alpha * exp(beta * progress)`` (progress towards the goal of the move, in
lattice steps), and backtracks out of dead ends (its path stays loop-free). Nothing here uses
another planner's solution.

The best route is string-pulled (:func:`core.geometry.shortcut`), pulled taut by the shared vertex
relaxation and its corners rounded with the shared free-space fillets of :mod:`core.smoothing`,
then resampled every ``output_spacing`` cells; every step keeps the path collision-free.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Any, ClassVar

from numba import njit
import numpy as np

from .base import BasePlanner, failure
from ..derived import derived
from ..geometry import first_blocked_segment, path_length, resample, segment_is_free, shortcut
from ..params import param
from ..smoothing import free_resampled, round_corners, tighten_polyline
from ..terrain import Terrain

__all__ = ['ACOPlanner', 'ACOConfig', 'LatticeGraph', 'build_lattice', 'connected_lattice']

# King moves then knight moves, in lattice units.
_OFFSETS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1),
                     (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)],
                    dtype=np.int64)


@dataclass(frozen=True)
class ACOConfig:
    ants: int = param(30, 'ants per iteration', low=1, high=1000)
    iterations: int = param(20, 'iteration budget', low=1)
    time_budget_s: float = param(0.9, 'wall-time budget in seconds; 0 = iterations only '
                                 '(results are seed-deterministic unless this budget stops '
                                 'the search)', low=0.0)
    lattice_step: int = param(6, 'lattice spacing in cells (the first tried)', low=1, high=200)
    min_lattice_step: int = param(2, 'while the lattice does not connect start and goal (a '
                                  'passage narrower than its spacing), it is rebuilt at 2/3 of '
                                  'the spacing, down to this', low=1, high=200)
    node_clearance: float = param(1.0, 'smallest clearance (cells) of a lattice node', low=0.0)
    attach_radius: float = param(30.0, 'start and goal join visible nodes within this radius',
                                 low=1.0)
    alpha: float = param(1.0, 'pheromone exponent', low=0.0, high=10.0)
    beta: float = param(0.7, 'heuristic weight: a move is favoured by exp(beta * its '
                        'progress towards the goal in lattice steps)', low=0.0, high=20.0)
    rho: float = param(0.2, 'evaporation rate per iteration', low=0.0, high=1.0)
    q: float = param(100.0, 'deposit scale: an ant deposits q / length', low=0.0)
    tau_ratio: float = param(50.0, 'tau_max / tau_min (MAX-MIN bounds)', low=1.0)
    best_every: int = param(5, 'every this many iterations the best-so-far ant deposits '
                            'instead of the iteration best', low=1)
    max_steps: int = param(6000, 'step budget of one ant walk (moves plus backtracks) on the '
                           'first lattice; a finer one scales it by the node count', low=10)
    fillet: float = param(12.0, 'corner rounding reach (cells)', low=0.0)
    output_spacing: float = param(1.0, 'arc-length spacing (cells) of the returned path',
                                  low=0.05, high=10.0)


@dataclass
class LatticeGraph:
    """Nodes (N, 2) in grid (x, y) and neighbour table (N, 16): node index or -1."""
    nodes: np.ndarray
    nbr: np.ndarray
    length: np.ndarray


@njit(cache=True, nogil=True)
def _lattice_edges(blocked, nodes, index, step, offsets, nbr, length):
    gh, gw = index.shape
    for i in range(nodes.shape[0]):
        x0 = nodes[i, 0]
        y0 = nodes[i, 1]
        gi = int(y0) // step
        gj = int(x0) // step
        for s in range(offsets.shape[0]):
            a = gi + offsets[s, 1]
            b = gj + offsets[s, 0]
            nbr[i, s] = -1
            if a < 0 or b < 0 or a >= gh or b >= gw:
                continue
            j = index[a, b]
            if j < 0:
                continue
            x1 = nodes[j, 0]
            y1 = nodes[j, 1]
            if segment_is_free(blocked, x0, y0, x1, y1):
                nbr[i, s] = j
                length[i, s] = math.hypot(x1 - x0, y1 - y0)


def build_lattice(terrain: Terrain, step: int, node_clearance: float) -> LatticeGraph:
    """The free lattice graph of a terrain (cached per terrain and parameters)."""
    def build() -> LatticeGraph:
        h, w = terrain.shape
        rows = np.arange(0, h, step)
        cols = np.arange(0, w, step)
        rr, cc = np.meshgrid(rows, cols, indexing='ij')
        ok = (~terrain.unsafe[rr, cc]) & (terrain.clearance[rr, cc] >= node_clearance)
        index = np.full(rr.shape, -1, dtype=np.int64)
        index[ok] = np.arange(int(ok.sum()))
        nodes = np.stack([cc[ok], rr[ok]], axis=1).astype(np.float64)
        nbr = np.empty((len(nodes), len(_OFFSETS)), dtype=np.int64)
        length = np.zeros((len(nodes), len(_OFFSETS)))
        _lattice_edges(terrain.unsafe_u8, nodes, index, int(step), _OFFSETS, nbr, length)
        return LatticeGraph(nodes, nbr, length)
    return derived(terrain, ('lattice', int(step), float(node_clearance)), build)


def _attach(terrain: Terrain, graph: LatticeGraph, point: np.ndarray,
            radius: float) -> np.ndarray:
    """Indices of nodes within ``radius`` of ``point`` that it sees, nearest first."""
    d = np.hypot(*(graph.nodes - point).T)
    near = np.flatnonzero(d <= radius)
    near = near[np.argsort(d[near], kind='stable')]
    blocked = terrain.unsafe_u8
    return np.array([i for i in near if segment_is_free(blocked, point[0], point[1],
                                                        graph.nodes[i, 0], graph.nodes[i, 1])],
                    dtype=np.int64)


@njit(cache=True, nogil=True)
def _reachable(nbr, sources):
    """Nodes connected to any of ``sources`` by lattice edges (which are symmetric)."""
    seen = np.zeros(nbr.shape[0], dtype=np.bool_)
    stack = np.empty(nbr.shape[0], dtype=np.int64)
    top = 0
    for s in sources:
        if not seen[s]:
            seen[s] = True
            stack[top] = s
            top += 1
    while top > 0:
        top -= 1
        i = stack[top]
        for k in range(nbr.shape[1]):
            j = nbr[i, k]
            if j >= 0 and not seen[j]:
                seen[j] = True
                stack[top] = j
                top += 1
    return seen


def connected_lattice(terrain: Terrain, start: np.ndarray, goal: np.ndarray, *, step: int,
                      min_step: int, node_clearance: float, attach_radius: float
                      ) -> tuple[LatticeGraph | None, np.ndarray, np.ndarray, int, str]:
    """The coarsest lattice (``step``, then 2/3 of it, ... down to ``min_step``) on which the
    start's and the goal's attached nodes are connected: (graph, start nodes, goal nodes, its
    step, '') or (None, ..., why not)."""
    tried = []
    while True:
        graph = build_lattice(terrain, step, node_clearance)
        starts = _attach(terrain, graph, start, attach_radius)
        goals = _attach(terrain, graph, goal, attach_radius)
        tried.append(step)
        if len(starts) and len(goals) and _reachable(graph.nbr, starts)[goals].any():
            return graph, starts, goals, step, ''
        if step <= min_step:
            break
        step = max(min_step, (2 * step) // 3)
    if len(starts) == 0 or len(goals) == 0:
        which = 'start' if len(starts) == 0 else 'goal'
        why = f'no lattice node visible within {attach_radius} cells of the {which}'
    else:
        why = 'start and goal are not connected on the lattice'
    spacing = ', '.join(str(s) for s in tried)
    return None, starts, goals, step, f'{why} (spacing {spacing} cells)'


@njit(cache=True, nogil=True)
def _walk(nbr, length, tau, eta, d_goal, beta, step, start_nodes, goal_flag, alpha, max_steps,
          rng_u, visited, stamp, path):
    """One ant: returns (node count, length); count 0 when it found no way to the goal."""
    n_slots = nbr.shape[1]
    weights = np.empty(n_slots)
    ui = 0
    nu = rng_u.shape[0]
    # The first node: any attached start node, chosen by heuristic.
    total = 0.0
    for s in range(start_nodes.shape[0]):
        total += eta[start_nodes[s]]
    r = rng_u[ui % nu] * total
    ui += 1
    first = start_nodes[start_nodes.shape[0] - 1]
    acc = 0.0
    for s in range(start_nodes.shape[0]):
        acc += eta[start_nodes[s]]
        if r <= acc:
            first = start_nodes[s]
            break
    top = 0
    path[0] = first
    visited[first] = stamp
    steps = 0
    while steps < max_steps:
        steps += 1
        cur = path[top]
        if goal_flag[cur]:
            break
        total = 0.0
        for s in range(n_slots):
            j = nbr[cur, s]
            if j < 0 or visited[j] == stamp:
                weights[s] = 0.0
            else:
                t = tau[cur, s]
                # Heuristic: progress towards the goal of this move, exp(beta * progress).
                h = math.exp(beta * (d_goal[cur] - d_goal[j]) / step)
                weights[s] = (t if alpha == 1.0 else t ** alpha) * h
                total += weights[s]
        if total <= 0.0:
            top -= 1                       # dead end: backtrack
            if top < 0:
                return 0, 0.0
            continue
        r = rng_u[ui % nu] * total
        ui += 1
        acc = 0.0
        pick = -1
        for s in range(n_slots):
            if weights[s] > 0.0:
                acc += weights[s]
                pick = s
                if r <= acc:
                    break
        j = nbr[cur, pick]
        visited[j] = stamp
        top += 1
        path[top] = j
    if not goal_flag[path[top]]:
        return 0, 0.0
    ln = 0.0
    for i in range(top):
        a = path[i]
        b = path[i + 1]
        for s in range(n_slots):
            if nbr[a, s] == b:
                ln += length[a, s]
                break
    return top + 1, ln


@njit(cache=True, nogil=True)
def _deposit(nbr, tau, path, count, amount):
    for i in range(count - 1):
        a = path[i]
        b = path[i + 1]
        for s in range(nbr.shape[1]):
            if nbr[a, s] == b:
                tau[a, s] += amount
                break


class ACOPlanner(BasePlanner):
    """``aco``: MAX-MIN ant system on a free lattice graph, then shared smoothing."""

    name: ClassVar[str] = 'aco'
    Config: ClassVar[type] = ACOConfig

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        cfg = self.config
        t0 = time.perf_counter()
        deadline = t0 + cfg.time_budget_s if cfg.time_budget_s > 0 else math.inf
        rng = np.random.default_rng(seed)
        blocked = terrain.unsafe_u8
        if segment_is_free(blocked, start[0], start[1], goal[0], goal[1]):
            path = resample(np.stack([start, goal]), cfg.output_spacing)
            return path, True, {'iterations': 0, 'generations': 0, 'evaluations': 0,
                                'history': [], 'best_fitness': path_length(path),
                                'straight_line': True}
        graph, starts, goals, step, why = connected_lattice(
            terrain, start, goal, step=cfg.lattice_step, min_step=min(cfg.min_lattice_step,
                                                                      cfg.lattice_step),
            node_clearance=cfg.node_clearance, attach_radius=cfg.attach_radius)
        if graph is None:
            return failure(start, why, lattice_step=step)
        n = len(graph.nodes)
        # A finer lattice has more nodes on the way: the walk budget grows with them.
        walk_steps = int(cfg.max_steps * (cfg.lattice_step / step) ** 2)
        goal_flag = np.zeros(n, dtype=np.bool_)
        goal_flag[goals] = True
        d_goal = np.hypot(*(graph.nodes - goal).T)
        eta = (1.0 / (1.0 + d_goal)) ** cfg.beta
        eta /= eta.max()
        tau, tau_min, tau_max = self._trails(graph, float(np.hypot(*(goal - start))))
        visited = np.zeros(n, dtype=np.int64)
        buf = np.empty(n + 1, dtype=np.int64)
        best_path: np.ndarray | None = None
        best_len = math.inf
        best_taut = math.inf
        history: list[float] = []
        walks = 0
        stamp = 0
        stopped_by = 'iterations'
        iterations = 0
        for it in range(cfg.iterations):
            it_best: np.ndarray | None = None
            it_len = math.inf
            for _ in range(cfg.ants):
                if best_path is not None and time.perf_counter() > deadline:
                    break
                stamp += 1
                u = rng.random(4096)
                count, ln = _walk(graph.nbr, graph.length, tau, eta, d_goal, cfg.beta,
                                  float(step), starts, goal_flag, cfg.alpha, walk_steps, u,
                                  visited, stamp, buf)
                walks += 1
                if count and ln < it_len:
                    it_len = ln
                    it_best = buf[:count].copy()
            iterations = it + 1
            if it_best is not None:
                # Compare routes by their string-pulled length (what they are worth once
                # taut), computed for the iteration best only; deposits use the walk length.
                taut_len = path_length(shortcut(blocked, np.vstack(
                    [start[None], graph.nodes[it_best], goal[None]])))
                if taut_len < best_taut:
                    best_taut, best_len, best_path = taut_len, it_len, it_best
            tau *= 1.0 - cfg.rho
            dep = best_path if (it + 1) % cfg.best_every == 0 else it_best
            if dep is not None:
                dep_len = best_len if dep is best_path else it_len
                _deposit(graph.nbr, tau, dep, len(dep), cfg.q / dep_len)
            np.clip(tau, tau_min, tau_max, out=tau)
            history.append(best_taut)
            if time.perf_counter() > deadline:
                stopped_by = 'time'
                break
        info: dict[str, Any] = {'iterations': iterations, 'generations': iterations,
                                'evaluations': walks, 'history': history,
                                'stopped_by': stopped_by, 'lattice_nodes': n,
                                'lattice_step': step}
        if best_path is None:
            return failure(start, 'no ant reached the goal', **info)
        path = self._smooth(blocked, np.vstack([start[None], graph.nodes[best_path], goal[None]]))
        info.update({'best_fitness': best_taut, 'lattice_length': best_len,
                     'collision_free': bool(first_blocked_segment(blocked, path) < 0)})
        return path, True, info

    def _trails(self, graph: LatticeGraph, ref: float) -> tuple[np.ndarray, float, float]:
        """The MAX-MIN trail bounds (``tau_max`` from the straight-line length) and the
        trails, all at ``tau_max`` to start."""
        cfg = self.config
        tau_max = cfg.q / (cfg.rho * ref) if cfg.rho > 0 else 1.0
        return np.full(graph.nbr.shape, tau_max), tau_max / cfg.tau_ratio, tau_max

    def _smooth(self, blocked: np.ndarray, route: np.ndarray) -> np.ndarray:
        """The lattice route string-pulled, pulled taut, its corners rounded and resampled;
        the taut route itself where the rounded one cannot be resampled free."""
        cfg = self.config
        taut = tighten_polyline(blocked, shortcut(blocked, route))
        rounded = round_corners(blocked, taut, fillet=cfg.fillet)
        smooth, free = free_resampled(blocked, rounded, route[0], route[-1],
                                      spacing=cfg.output_spacing)
        return smooth if free else taut
