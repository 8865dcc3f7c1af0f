"""APF tracking a global guide path: ``apf_astar`` (A* guide) and ``theta_star_apf`` (Theta*).

Reference: the paper's "APF + A* Hybrid" and "Theta* + APF Hybrid" rows (Tables 1 and 2),
which pair a deliberative planner with the APF of §3.1; the look-ahead tracking is the
carrot-following idea of pure pursuit (R. C. Coulter, "Implementation of the Pure Pursuit
Path Tracking Algorithm", CMU-RI-TR-92-01, 1992) applied to the APF's attractive term.

The law per step (cell units)::

    s     <- max(s, arc length of p's projection on the guide)        (only advances)
    q      = guide(s + L), L = lookahead, halved while q is not visible from p
    F_rep  = grad Z(p), scaled down so |lambda_rep F_rep| <= rep_cap |lambda_att (q - p)|
    F_APF  = lambda_att (q - p) - lambda_rep F_rep                    (apf.attraction/repulsion)
    w     <- beta w + (1 - beta) eta F_APF / |F_APF|;  p' = p + w     (apf's momentum law)

Attracting to a point a few cells ahead instead of the far goal keeps attraction and
repulsion comparable, which is what plain APF lacks. A look-ahead point behind a corner would
pull the step into the corner, hence the visibility test; the cap (rep_cap < 1) keeps F_APF
pointing to the look-ahead side, so repulsion bends the motion but cannot stall it (on binary
maps grad Z jumps to 0.5 at every wall). The guide is collision free, and the stepper never
leaves it out of sight: a step is accepted only when the segment p -> p' and the segment from
p' to its projection on the guide both pass ``core.geometry.segment_is_free``. Otherwise the
step falls back to moving along the guide (to the guide point ``eta`` further on, or to the
next guide vertex, or back onto the guide at the cursor; the first visible one), so every
segment of the path passes the shared line-of-sight test and ``collision_rate == 0``.
Stagnation (§3.4: variance of recent positions) switches to guide steps for one window
instead of random kicks: the guide is a known way out. The episode ends exactly at the goal.

``GuidedAPFStepper`` takes the guide at construction or at ``reset(..., guide=)``, so a node
can run it as a stepper with any global planner's path; the two planners only choose the guide.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar, Sequence

from numba import njit
import numpy as np

from .apf import gradient_source, repulsion_xy, StagnationDetector, step_record
from .base import failure, PlanResult, rollout, StepperPlanner, StepStatus
from .stepping import SteppingLaw
from ..geometry import arc_lengths, as_path, first_blocked_segment, path_length, segment_is_free
from ..params import param
from ..terrain import Terrain

__all__ = ['GuidedAPFConfig', 'GuidedAPFStepper', 'GuidedAPFPlanner', 'APFAStarPlanner',
           'ThetaStarAPFPlanner', 'prepare_guide']


@dataclass(frozen=True)
class GuidedAPFConfig:
    """Parameters of APF guide tracking. The force weights keep the paper's meaning; the
    attraction is to the look-ahead point, so it is a few cells long, not hundreds."""

    lambda_att: float = param(1.0, 'lambda_att: weight of the attraction to the look-ahead '
                              'point', low=0.0)
    lambda_rep: float = param(50.0, 'lambda_rep: weight of the repulsion grad Z (Z per cell)',
                              low=0.0)
    rep_gain_above_tau: float = param(
        4.0, 'amplification of F_rep where the nearest cell is unsafe (only reachable from an '
        'externally supplied position)', low=1.0)
    beta: float = param(0.5, 'beta: momentum coefficient (lighter than plain APF: the guide turns '
                        'sharply and momentum overshoots turns)', low=0.0, high=0.999)
    eta: float = param(1.0, 'eta: step size in cells', low=1e-3, high=50.0)
    lookahead: float = param(8.0, 'arc length (cells) ahead of the cursor of the attracting '
                             'guide point', low=0.0)
    rep_cap: float = param(0.5, 'largest ratio |lambda_rep F_rep| / |lambda_att F_att|: the '
                           'repulsion bends the motion but never stalls or reverses it', low=0.0)
    stagnation_window: int = param(30, 'positions whose variance detects stagnation',
                                   low=2, high=10000)
    stagnation_var: float = param(1.0, 'stagnation below this positional variance (cells^2); '
                                  'then one window of guide steps', low=0.0)
    goal_reach: float = param(1.5, 'distance (cells) from which the goal, if visible, is '
                              'stepped onto exactly', low=1e-3)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)

    # The attraction is to a point at most ``lookahead`` away: the long-range gain of plain APF
    # (apf.attraction reads these) never applies.
    d_th: ClassVar[float] = math.inf
    att_gain_far: ClassVar[float] = 1.0


def prepare_guide(terrain: Terrain, guide: np.ndarray, goal: Sequence[float]) -> np.ndarray:
    """The guide as the tracker uses it: duplicates and collinear vertices dropped, ending at
    the goal, every segment free. ValueError when it is not a collision-free path to the goal.

    Dropping collinear vertices does not change the polyline (an A* path is mostly runs of one
    direction), it only shortens the vertex walk of each step.
    """
    p = as_path(guide)
    if len(p) == 0:
        raise ValueError('the guide path is empty')
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    blocked = terrain.unsafe_u8
    if np.any(p[-1] != g):
        if not segment_is_free(blocked, p[-1, 0], p[-1, 1], g[0], g[1]):
            raise ValueError(f'the guide ends at ({p[-1, 0]:.2f}, {p[-1, 1]:.2f}), which does not '
                             f'see the goal ({g[0]:.2f}, {g[1]:.2f})')
        p = np.vstack([p, g])
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.any(p[1:] != p[:-1], axis=1)
    p = np.ascontiguousarray(p[keep])
    q = p
    if len(p) > 2:
        d0 = p[1:-1] - p[:-2]
        d1 = p[2:] - p[1:-1]
        cross = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
        dot = np.einsum('ij,ij->i', d0, d1)
        scale = np.hypot(d0[:, 0], d0[:, 1]) * np.hypot(d1[:, 0], d1[:, 1])
        straight = (np.abs(cross) <= 1e-12 * scale) & (dot > 0)
        q = np.ascontiguousarray(p[np.concatenate([[True], ~straight, [True]])])
    if first_blocked_segment(blocked, q) < 0:
        return q
    # Merging collinear segments cannot add a touched cell but for rounding; keep the original.
    bad = first_blocked_segment(blocked, p)
    if bad >= 0:
        raise ValueError(f'the guide crosses unsafe terrain at segment {bad} '
                         f'({p[bad, 0]:.2f}, {p[bad, 1]:.2f}) -> '
                         f'({p[min(bad + 1, len(p) - 1), 0]:.2f}, '
                         f'{p[min(bad + 1, len(p) - 1), 1]:.2f})')
    return p


# --------------------------------------------------------------------------- compiled kernels
# The tracking law of one step, compiled: its guide walk, projection and line-of-sight tests
# are most of a step's work. ``guide`` is a prepared guide with at least two vertices, ``cum``
# its arc lengths; the cursor is (s, i): arc length and the segment it lies on.
_STEP_APF, _STEP_REJECTED, _STEP_FORCED, _STEP_BLOCKED, _STEP_REACHED = 0, 1, 2, 4, 8


@njit(cache=True, nogil=True)
def _guide_point(guide, cum, s, i):
    """Guide point at arc length s (clamped to the end), walking forward from segment i.

    The cursor only advances, so the walk is amortised O(1) per step; the points equal
    ``core.geometry.point_at``'s."""
    n = guide.shape[0]
    if s >= cum[n - 1]:
        return guide[n - 1, 0], guide[n - 1, 1], n - 2
    while i < n - 2 and cum[i + 1] <= s:
        i += 1
    seg = cum[i + 1] - cum[i]
    u = (s - cum[i]) / seg if seg > 0.0 else 0.0
    return (guide[i, 0] + u * (guide[i + 1, 0] - guide[i, 0]),
            guide[i, 1] + u * (guide[i + 1, 1] - guide[i, 1]), i)


@njit(cache=True, nogil=True)
def _project_ahead(guide, cum, s0, i0, s_hi, x, y):
    """Nearest guide point to (x, y) among arc lengths [s0, ~s_hi]: (s, i, qx, qy), s >= s0."""
    bx, by, bi = _guide_point(guide, cum, s0, i0)
    best_s = s0
    best_d = (bx - x) ** 2 + (by - y) ** 2
    j = bi
    while j < guide.shape[0] - 1 and cum[j] <= s_hi:
        seg = cum[j + 1] - cum[j]
        if seg > 0.0:
            ax = guide[j, 0]
            ay = guide[j, 1]
            dx = guide[j + 1, 0] - ax
            dy = guide[j + 1, 1] - ay
            t = ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)
            t_lo = (s0 - cum[j]) / seg if cum[j] < s0 else 0.0
            t = 1.0 if t > 1.0 else (t_lo if t < t_lo else t)
            qx = ax + t * dx
            qy = ay + t * dy
            d = (qx - x) ** 2 + (qy - y) ** 2
            if d < best_d:
                best_d = d
                best_s = cum[j] + t * seg
                bi = j
                bx = qx
                by = qy
        j += 1
    return best_s, bi, bx, by


@njit(cache=True, nogil=True)
def _at_goal(blocked, guide, x, y, reach):
    n = guide.shape[0]
    gx = guide[n - 1, 0]
    gy = guide[n - 1, 1]
    return (math.hypot(gx - x, gy - y) <= reach
            and segment_is_free(blocked, x, y, gx, gy))


@njit(cache=True, nogil=True)
def _along_guide(blocked, guide, cum, s, i, x, y, eta):
    """A step along the guide instead of the law's, from (x, y) with the cursor at (s, i): to
    the first visible of the guide point eta further, the next guide vertex, the cursor point
    itself. (x', y', s', i', seen); ``seen`` False: none is visible, it stays put."""
    s1 = min(s + eta, cum[guide.shape[0] - 1])
    px, py, i1 = _guide_point(guide, cum, s1, i)
    nxt = i + 1
    if segment_is_free(blocked, x, y, px, py):
        return px, py, s1, i1, True
    if cum[nxt] < s1 and segment_is_free(blocked, x, y, guide[nxt, 0], guide[nxt, 1]):
        return guide[nxt, 0], guide[nxt, 1], cum[nxt], min(nxt, guide.shape[0] - 2), True
    px, py, i1 = _guide_point(guide, cum, s, i)
    if segment_is_free(blocked, x, y, px, py):
        return px, py, s, i1, True
    # Only from a supplied position that does not see the guide.
    return x, y, s, i, False


@njit(cache=True, nogil=True)
def _track_step(blocked, grad_x, grad_y, guide, cum, state, params, forced):
    """One step of the tracking law; updates ``state`` = [x, y, wx, wy, s, i] in place.

    ``params`` = [lambda_att, lambda_rep, rep_gain_above_tau, beta, eta, lookahead,
    goal_reach, rep_cap]. Returns (out, code): out = [x, y, wx, wy, f_att, f_rep, f_apf, target]
    (12 floats), code = one of _STEP_APF/_REJECTED/_FORCED, plus _BLOCKED and _REACHED bits.
    """
    x = state[0]
    y = state[1]
    wx = state[2]
    wy = state[3]
    s = state[4]
    i = int(state[5])
    lam_att = params[0]
    lam_rep = params[1]
    beta = params[3]
    eta = params[4]
    look = params[5]
    n = guide.shape[0]
    length = cum[n - 1]
    # The paper's APF with the attraction to the look-ahead point (apf.attraction/repulsion).
    # The point must be visible: behind a corner it would pull the step into the corner, so
    # the look-ahead is halved until it is (down to one step).
    qx, qy, _ = _guide_point(guide, cum, s + look, i)
    while look > eta and not segment_is_free(blocked, x, y, qx, qy):
        look *= 0.5
        qx, qy, _ = _guide_point(guide, cum, s + look, i)
    ax = qx - x
    ay = qy - y
    rx, ry = repulsion_xy(grad_x, grad_y, blocked, params[2], x, y)
    # Capped relative to the attraction, so F_APF always points towards the look-ahead side.
    rep = lam_rep * math.hypot(rx, ry)
    cap = params[7] * lam_att * math.hypot(ax, ay)
    scale = lam_rep * cap / rep if rep > cap else lam_rep
    fx = lam_att * ax - scale * rx
    fy = lam_att * ay - scale * ry
    norm = math.hypot(fx, fy)
    k = (1.0 - beta) * eta / norm if norm > 0.0 else 0.0
    wx = beta * wx + k * fx
    wy = beta * wy + k * fy
    nx = x + wx
    ny = y + wy
    s2 = s
    i2 = i
    code = _STEP_FORCED if forced else _STEP_APF
    if not forced:
        if not segment_is_free(blocked, x, y, nx, ny):
            code = _STEP_REJECTED
        else:
            s2, i2, px, py = _project_ahead(guide, cum, s, i, s + params[5] + 2.0 * eta, nx, ny)
            if not segment_is_free(blocked, nx, ny, px, py):
                code = _STEP_REJECTED
    if code != _STEP_APF:
        nx, ny, s2, i2, seen = _along_guide(blocked, guide, cum, s, i, x, y, eta)
        if not seen:
            code += _STEP_BLOCKED
        # The vehicle moved along the guide: carry that motion, capped at one step.
        wx = nx - x
        wy = ny - y
        m = math.hypot(wx, wy)
        if m > eta:
            wx *= eta / m
            wy *= eta / m
    if _at_goal(blocked, guide, nx, ny, params[6]):
        nx = guide[n - 1, 0]
        ny = guide[n - 1, 1]
        s2 = length
        i2 = n - 2
        code += _STEP_REACHED
    state[4] = s2
    state[5] = i2
    out = step_record(state, 12, nx, ny, wx, wy, ax, ay, rx, ry, fx, fy)
    out[10] = qx
    out[11] = qy
    return out, code


# --------------------------------------------------------------------------- stepper
class GuidedAPFStepper(SteppingLaw):
    """APF tracking a collision-free guide path, one step at a time (the Stepper protocol).

    The guide of an episode is, in this order: the one passed to ``reset(..., guide=)``, the
    one given at construction, or a fresh plan of the registry planner ``guide_planner`` from
    the reset's start to its goal (so ``make_stepper()`` + ``reset(terrain, start, goal)``
    works as for any stepper, e.g. in a node, which re-plans the guide at every reset).

    A position supplied to ``step`` that differs from the stepper's own re-projects the cursor
    onto the nearest point of the whole guide (a vehicle may lag behind the cursor). The
    never-unsafe guarantee assumes such positions see the guide; no step can be made safe
    from inside unsafe terrain. The status is REACHED on arrival; the law never declares
    itself STUCK (the guide always offers a next step), the step budget bounds an episode.
    """

    state_size = 6  # [x, y, wx, wy, cursor arc length, cursor segment], as _track_step reads it

    def __init__(self, config: GuidedAPFConfig | None = None, *,
                 guide: np.ndarray | None = None, guide_planner: str | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else GuidedAPFConfig()
        self.step_size = float(self.config.eta)
        self._guide_in = None if guide is None else as_path(guide)
        self.guide_planner = guide_planner
        c = self.config
        self._params = np.array([c.lambda_att, c.lambda_rep, c.rep_gain_above_tau, c.beta,
                                 c.eta, c.lookahead, c.goal_reach, c.rep_cap])
        self._stag = StagnationDetector(c.stagnation_window, c.stagnation_var)
        self.guide = np.empty((0, 2))
        self._length = 0.0
        self._fallbacks = self._forced = self._stagnations = self._blocked = 0
        self._force_left = 0

    # ----------------------------------------------------------------- set-up
    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0, guide: np.ndarray | None = None) -> None:
        """Bind to a terrain, start, goal and guide; ``seed`` goes to the guide planner (the
        tracking law itself is deterministic). ValueError when there is no usable guide (the
        stepper is then left as it was)."""
        if guide is None:
            guide = self._guide_in
        if guide is None and self.guide_planner:
            from . import make_planner  # the registry imports this module lazily
            res = make_planner(self.guide_planner).plan(terrain, start, goal, seed=seed)
            if not res.success:
                raise ValueError(f'guide planner {self.guide_planner} found no path: '
                                 f'{res.reason}')
            guide = res.path
        if guide is None:
            raise ValueError('GuidedAPFStepper needs a guide path (at construction or reset) '
                             'or a guide_planner')
        g = prepare_guide(terrain, guide, goal)
        self.guide = g
        # The kernels walk segments: a one-point guide (start == goal) becomes a null segment.
        self._g2 = np.ascontiguousarray(g if len(g) > 1 else np.vstack([g, g]))
        self._cum = arc_lengths(self._g2)
        self._length = float(self._cum[-1])
        super().reset(terrain, start, goal, seed=seed)

    def _begin(self, terrain: Terrain, seed: int) -> None:
        self._blocked_u8 = terrain.unsafe_u8
        self._grad_x, self._grad_y = gradient_source(terrain)
        st = self._state
        st[4], st[5] = self._project_global(st[0], st[1])
        self._stag.reset()
        self._force_left = 0
        self._fallbacks = self._forced = self._stagnations = self._blocked = 0
        self._finish_if_at_goal()

    def _project_global(self, x: float, y: float) -> tuple[float, int]:
        """Arc length and segment of the guide point nearest to (x, y), over the whole guide."""
        g = self._g2
        a = g[:-1]
        d = np.diff(g, axis=0)
        len2 = np.einsum('ij,ij->i', d, d)
        t = np.einsum('ij,ij->i', np.array((x, y)) - a, d) / np.where(len2 > 0, len2, 1.0)
        t = np.clip(t, 0.0, 1.0)
        q = a + t[:, None] * d
        j = int(np.argmin(np.hypot(q[:, 0] - x, q[:, 1] - y)))
        return float(self._cum[j] + t[j] * math.sqrt(len2[j])), j

    def _finish_if_at_goal(self) -> bool:
        st = self._state
        if _at_goal(self._blocked_u8, self._g2, st[0], st[1], self.config.goal_reach):
            st[0], st[1] = self._g2[-1]
            st[4], st[5] = self._length, len(self._g2) - 2
            self._status = StepStatus.REACHED
            return True
        return False

    # ----------------------------------------------------------------- stepping
    def _on_position(self, moved: bool) -> None:
        if moved:
            st = self._state
            st[4], st[5] = self._project_global(st[0], st[1])
            if self._status is StepStatus.REACHED and not self._finish_if_at_goal():
                self._status = StepStatus.RUNNING

    def _advance(self) -> None:
        forced = self._force_left > 0
        if forced:
            self._force_left -= 1
        out, code = _track_step(self._blocked_u8, self._grad_x, self._grad_y, self._g2,
                                self._cum, self._state, self._params, forced)
        kind = code & 3
        if kind == _STEP_REJECTED:
            self._fallbacks += 1
        elif kind == _STEP_FORCED:
            self._forced += 1
        if code & _STEP_BLOCKED:
            self._blocked += 1
        if code & _STEP_REACHED:
            self._status = StepStatus.REACHED
        elif self._stag.push_xy(out[0], out[1]):
            # §3.4's stagnation test; the way out is the guide, for one window.
            self._stagnations += 1
            self._force_left = self.config.stagnation_window
        self._forces = {'f_att': out[4:6], 'f_rep': out[6:8], 'f_apf': out[8:10],
                        'target': out[10:12]}

    @property
    def cursor(self) -> float:
        """Arc length along the guide of the tracking cursor (never decreases by itself)."""
        return float(self._state[4])

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """``f_att``, ``f_rep``, ``f_apf`` and the look-ahead ``target`` of the last step."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {'apf_steps': self._steps, 'fallback_steps': self._fallbacks,
                'forced_guide_steps': self._forced, 'stagnations': self._stagnations,
                'blocked_steps': self._blocked,
                'fallback_used': self._fallbacks + self._forced > 0,
                'guide_length': self._length, 'guide_vertices': len(self.guide)}


class GuidedAPFPlanner(StepperPlanner):
    """Plan a guide with ``guide_planner`` (a registry name), then roll out the tracker."""

    Config = GuidedAPFConfig
    guide_planner: ClassVar[str] = ''

    def make_stepper(self, guide: np.ndarray | None = None) -> GuidedAPFStepper:
        """A tracker of ``guide``; without one, each reset plans it with ``guide_planner``."""
        return GuidedAPFStepper(self.config, guide=guide, guide_planner=self.guide_planner)

    def plan_guide(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
                   seed: int = 0) -> PlanResult:
        """The global guide this planner tracks."""
        from . import make_planner  # the registry imports this module lazily
        return make_planner(self.guide_planner).plan(terrain, start, goal, seed=seed)

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        guide = self.plan_guide(terrain, start, goal, seed=seed)
        ginfo = {'guide_planner': self.guide_planner, 'guide_time_s': guide.time_s}
        if not guide.success:
            return failure(start, f'guide planner {self.guide_planner} found no path: '
                           f'{guide.reason}', **ginfo)
        path, ok, info = rollout(self.make_stepper(guide.path), terrain, start, goal, seed=seed,
                                 max_steps=self.config.max_steps)
        info.update(ginfo)
        info['guide_length'] = path_length(guide.path)
        return path, ok, info


class APFAStarPlanner(GuidedAPFPlanner):
    """``apf_astar``: APF tracking the A* path (8-connected, octile optimal)."""

    name = 'apf_astar'
    guide_planner = 'astar'


class ThetaStarAPFPlanner(GuidedAPFPlanner):
    """``theta_star_apf``: APF tracking Theta*'s any-angle path."""

    name = 'theta_star_apf'
    guide_planner = 'theta_star'
