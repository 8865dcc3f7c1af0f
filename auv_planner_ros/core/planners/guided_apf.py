"""APF tracking a global guide path: ``apf_astar`` (A* guide) and ``theta_star_apf`` (Theta*).

Reference: the paper's "APF + A* Hybrid" and "Theta* + APF Hybrid" rows (Tables 1 and 2),
which pair a deliberative planner with the APF of §3.1; the look-ahead tracking is the
carrot-following idea of pure pursuit (R. C. Coulter, "Implementation of the Pure Pursuit
Path Tracking Algorithm", CMU-RI-TR-92-01, 1992) applied to the APF's attractive term.

The law per step (cell units)::

    s     <- max(s, arc length of p's projection on the guide)        (only advances)
    q      = guide(s + lookahead)
    F_APF  = lambda_att (q - p) - lambda_rep grad Z(p)                (apf.attraction/repulsion)
    w     <- beta w + (1 - beta) eta F_APF / |F_APF|;  p' = p + w     (apf's momentum law)

Attracting to a point a few cells ahead instead of the far goal keeps attraction and
repulsion comparable, which is what plain APF lacks. The guide is collision free, and the
stepper never leaves it out of sight: a step is accepted only when the segment p -> p' and the
segment from p' to its projection on the guide both pass ``core.geometry.segment_is_free``.
Otherwise the step falls back to moving along the guide (to the guide point ``eta`` further on,
or to the next guide vertex, or back onto the guide at the cursor; the first visible one), so
every segment of the path passes the shared line-of-sight test and ``collision_rate == 0``.
Stagnation (§3.4: variance of recent positions) switches to guide steps for one window
instead of random kicks: the guide is a known way out. The episode ends exactly at the goal.

``GuidedAPFStepper`` takes the guide at construction or at ``reset(..., guide=)``, so a node
can run it as a stepper with any global planner's path; the two planners only choose the guide.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar, Sequence

import numpy as np

from ..geometry import arc_lengths, as_path, first_blocked_segment, path_length, segment_is_free
from ..params import param
from ..terrain import Terrain
from .base import PlanResult, StepOutcome, StepperPlanner, StepStatus, failure, rollout
from .apf import RepulsionField, StagnationDetector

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
    beta: float = param(0.7, 'beta: momentum coefficient', low=0.0, high=0.999)
    eta: float = param(1.0, 'eta: step size in cells', low=1e-3, high=50.0)
    lookahead: float = param(8.0, 'arc length (cells) ahead of the cursor of the attracting '
                             'guide point', low=0.0)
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
    p = p[keep]
    if len(p) > 2:
        d0 = p[1:-1] - p[:-2]
        d1 = p[2:] - p[1:-1]
        cross = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
        dot = np.einsum('ij,ij->i', d0, d1)
        scale = np.hypot(d0[:, 0], d0[:, 1]) * np.hypot(d1[:, 0], d1[:, 1])
        straight = (np.abs(cross) <= 1e-12 * scale) & (dot > 0)
        p = p[np.concatenate([[True], ~straight, [True]])]
    bad = first_blocked_segment(blocked, np.ascontiguousarray(p))
    if bad >= 0:
        raise ValueError(f'the guide crosses unsafe terrain at segment {bad} '
                         f'({p[bad, 0]:.2f}, {p[bad, 1]:.2f}) -> '
                         f'({p[min(bad + 1, len(p) - 1), 0]:.2f}, '
                         f'{p[min(bad + 1, len(p) - 1), 1]:.2f})')
    return np.ascontiguousarray(p)


class GuidedAPFStepper:
    """APF tracking a collision-free guide path, one step at a time (the Stepper protocol).

    The guide of an episode is, in this order: the one passed to ``reset(..., guide=)``, the
    one given at construction, or a fresh plan of the registry planner ``guide_planner`` from
    the reset's start to its goal (so ``make_stepper()`` + ``reset(terrain, start, goal)``
    works as for any stepper, e.g. in a node, which re-plans the guide at every reset).

    A position supplied to ``step`` that differs from the stepper's own re-projects the cursor
    onto the nearest point of the whole guide (a vehicle may lag behind the cursor). The
    never-unsafe guarantee assumes such positions see the guide; no step can be made safe
    from inside unsafe terrain.
    """

    def __init__(self, config: GuidedAPFConfig | None = None, *,
                 guide: np.ndarray | None = None, guide_planner: str | None = None) -> None:
        self.config = config if config is not None else GuidedAPFConfig()
        self.step_size = float(self.config.eta)
        self._guide_in = None if guide is None else as_path(guide)
        self.guide_planner = guide_planner
        self._stag = StagnationDetector(self.config.stagnation_window,
                                        self.config.stagnation_var)
        self._status = StepStatus.RUNNING
        self._field: RepulsionField | None = None
        self._forces: dict[str, np.ndarray] = {}
        self._x = self._y = self._wx = self._wy = 0.0
        self._steps = self._fallbacks = self._forced = self._stagnations = self._blocked = 0

    # ----------------------------------------------------------------- set-up
    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0, guide: np.ndarray | None = None) -> None:
        """Bind to a terrain, start, goal and guide; ``seed`` goes to the guide planner (the
        tracking law itself is deterministic). ValueError when there is no usable guide."""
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
        cfg = self.config
        g = prepare_guide(terrain, guide, goal)
        self.guide = g
        self._blocked_u8 = terrain.unsafe_u8
        self._field = RepulsionField(terrain, cfg.rep_gain_above_tau)
        self._gxs = g[:, 0].tolist()
        self._gys = g[:, 1].tolist()
        cum = arc_lengths(g)
        self._cum = cum.tolist()
        self._length = float(cum[-1])
        self._nseg = max(len(g) - 1, 1)
        d = np.diff(g, axis=0) if len(g) > 1 else np.zeros((1, 2))
        len2 = np.einsum('ij,ij->i', d, d)
        self._dxs = d[:, 0].tolist()
        self._dys = d[:, 1].tolist()
        self._inv2 = np.where(len2 > 0, 1.0 / np.where(len2 > 0, len2, 1.0), 0.0).tolist()
        if len(g) == 1:
            self._gxs.append(self._gxs[0])
            self._gys.append(self._gys[0])
            self._cum.append(0.0)
        self._goal = (float(g[-1, 0]), float(g[-1, 1]))
        self._x, self._y = float(start[0]), float(start[1])
        self._wx = self._wy = 0.0
        self._s, self._i = self._project_global(self._x, self._y)
        self._stag.reset()
        self._force_left = 0
        self._steps = self._fallbacks = self._forced = self._stagnations = self._blocked = 0
        self._forces = {}
        self._status = StepStatus.RUNNING
        self._finish_if_at_goal()

    def _project_global(self, x: float, y: float) -> tuple[float, int]:
        """Arc length and segment of the guide point nearest to (x, y), over the whole guide."""
        g = self.guide
        if len(g) == 1:
            return 0.0, 0
        a = g[:-1]
        d = np.diff(g, axis=0)
        len2 = np.einsum('ij,ij->i', d, d)
        t = np.einsum('ij,ij->i', np.array((x, y)) - a, d) / np.where(len2 > 0, len2, 1.0)
        t = np.clip(t, 0.0, 1.0)
        q = a + t[:, None] * d
        j = int(np.argmin(np.hypot(q[:, 0] - x, q[:, 1] - y)))
        return float(self._cum[j] + t[j] * math.sqrt(len2[j])), j

    # ----------------------------------------------------------------- guide walking
    def _point(self, s: float, i: int) -> tuple[float, float, int]:
        """Guide point at arc length s (clamped), walking forward from segment i.

        Incremental and scalar on purpose: the cursor only advances, so this is amortised O(1)
        per step and allocation free; ``core.geometry.point_at`` gives the same points.
        """
        cum = self._cum
        if s >= self._length:
            return self._goal[0], self._goal[1], self._nseg - 1
        while i < self._nseg - 1 and cum[i + 1] <= s:
            i += 1
        u = (s - cum[i]) * math.sqrt(self._inv2[i]) if self._inv2[i] > 0.0 else 0.0
        return self._gxs[i] + u * self._dxs[i], self._gys[i] + u * self._dys[i], i

    def _project_local(self, x: float, y: float) -> tuple[float, int, float, float]:
        """Nearest guide point to (x, y) with arc length in [s, s + lookahead + 2 eta]:
        (s', segment, qx, qy), s' >= s."""
        cum = self._cum
        s0 = self._s
        s_hi = s0 + self.config.lookahead + 2.0 * self.config.eta
        best_s, best_i = s0, self._i
        bx, by, _ = self._point(s0, self._i)
        best_d = (bx - x) ** 2 + (by - y) ** 2
        j = self._i
        while j < self._nseg and cum[j] <= s_hi:
            inv2 = self._inv2[j]
            if inv2 > 0.0:
                ax = self._gxs[j]
                ay = self._gys[j]
                dx = self._dxs[j]
                dy = self._dys[j]
                t = ((x - ax) * dx + (y - ay) * dy) * inv2
                seg_len = cum[j + 1] - cum[j]
                t_lo = (s0 - cum[j]) / seg_len if cum[j] < s0 else 0.0
                t = 1.0 if t > 1.0 else (t_lo if t < t_lo else t)
                qx = ax + t * dx
                qy = ay + t * dy
                dd = (qx - x) ** 2 + (qy - y) ** 2
                if dd < best_d:
                    best_d, best_s, best_i, bx, by = dd, cum[j] + t * seg_len, j, qx, qy
            j += 1
        return best_s, best_i, bx, by

    def _fallback(self, x: float, y: float) -> tuple[float, float, float, int]:
        """A step along the guide that is visible from (x, y): (x', y', s', segment)."""
        blocked = self._blocked_u8
        s1 = min(self._s + self.config.eta, self._length)
        px, py, i = self._point(s1, self._i)
        if segment_is_free(blocked, x, y, px, py):
            return px, py, s1, i
        nxt = self._i + 1
        if self._cum[nxt] < s1:
            vx, vy = self._gxs[nxt], self._gys[nxt]
            if segment_is_free(blocked, x, y, vx, vy):
                return vx, vy, self._cum[nxt], min(nxt, self._nseg - 1)
        px, py, i = self._point(self._s, self._i)
        if segment_is_free(blocked, x, y, px, py):
            return px, py, self._s, i
        # Only reachable from an externally supplied position that does not see the guide.
        self._blocked += 1
        return x, y, self._s, self._i

    def _finish_if_at_goal(self) -> bool:
        gx, gy = self._goal
        if (math.hypot(gx - self._x, gy - self._y) <= self.config.goal_reach
                and segment_is_free(self._blocked_u8, self._x, self._y, gx, gy)):
            self._x, self._y = gx, gy
            self._s, self._i = self._length, self._nseg - 1
            self._status = StepStatus.REACHED
            return True
        return False

    # ----------------------------------------------------------------- stepping
    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome:
        if self._field is None:
            raise RuntimeError('GuidedAPFStepper.step() called before reset()')
        if position is not None:
            px, py = float(position[0]), float(position[1])
            if px != self._x or py != self._y:
                self._x, self._y = px, py
                self._s, self._i = self._project_global(px, py)
                if self._status is StepStatus.REACHED and not self._finish_if_at_goal():
                    self._status = StepStatus.RUNNING
        if velocity is not None:
            self._wx, self._wy = float(velocity[0]), float(velocity[1])
        if self._status is not StepStatus.RUNNING:
            return StepOutcome(self.position, self.velocity, self._status, self._forces)
        cfg = self.config
        x, y = self._x, self._y
        qx, qy, _ = self._point(self._s + cfg.lookahead, self._i)
        ax, ay = qx - x, qy - y
        rx, ry = self._field.at(x, y)
        fx = cfg.lambda_att * ax - cfg.lambda_rep * rx
        fy = cfg.lambda_att * ay - cfg.lambda_rep * ry
        n = math.hypot(fx, fy)
        k = (1.0 - cfg.beta) * cfg.eta / n if n > 0.0 else 0.0
        wx = cfg.beta * self._wx + k * fx
        wy = cfg.beta * self._wy + k * fy
        nx, ny = x + wx, y + wy
        ok = self._force_left == 0
        if ok:
            ok = segment_is_free(self._blocked_u8, x, y, nx, ny)
            if ok:
                s, i, px, py = self._project_local(nx, ny)
                ok = segment_is_free(self._blocked_u8, nx, ny, px, py)
            if not ok:
                self._fallbacks += 1
        else:
            self._force_left -= 1
            self._forced += 1
        if not ok:
            nx, ny, s, i = self._fallback(x, y)
            # The vehicle moved along the guide: carry that motion, capped at one step.
            wx, wy = nx - x, ny - y
            m = math.hypot(wx, wy)
            if m > cfg.eta:
                wx *= cfg.eta / m
                wy *= cfg.eta / m
        self._x, self._y, self._wx, self._wy = nx, ny, wx, wy
        self._s, self._i = s, i
        self._steps += 1
        if not self._finish_if_at_goal() and self._stag.push_xy(nx, ny):
            self._stagnations += 1
            self._force_left = cfg.stagnation_window
        b = np.array((self._x, self._y, wx, wy, ax, ay, rx, ry, fx, fy, qx, qy))
        self._forces = {'f_att': b[4:6], 'f_rep': b[6:8], 'f_apf': b[8:10], 'target': b[10:12]}
        return StepOutcome(b[0:2], b[2:4], self._status, self._forces)

    @property
    def status(self) -> StepStatus:
        return self._status

    @property
    def position(self) -> np.ndarray:
        return np.array((self._x, self._y))

    @property
    def velocity(self) -> np.ndarray:
        """eta * v, cells/step."""
        return np.array((self._wx, self._wy))

    @property
    def cursor(self) -> float:
        """Arc length along the guide of the tracking cursor (never decreases by itself)."""
        return self._s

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
