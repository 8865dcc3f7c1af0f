"""The hybrid's shielded law (``shield=True``): safe headings, navigation field, carrot, escape.

What it adds to the paper's law, and why, is told in :mod:`.hybrid`'s docstring (items 1-6);
this module is its code: the compiled heading search (:func:`shield_step`) and blend
(:func:`shielded_blend`), and :class:`ShieldedLaw`, the law object a :class:`.hybrid.HybridStepper`
runs when its config has ``shield`` on.
"""
from __future__ import annotations

import copy
import math
from typing import Any, TYPE_CHECKING
import weakref

from numba import njit
import numpy as np

from .apf import attraction_xy, gradient_source, repulsion_xy
from .base import StepStatus
from .navigation_field import NavigationField
from .stepping import candidate_heading
from ..geometry import segment_is_free

if TYPE_CHECKING:
    from .hybrid import HybridStepper

__all__ = ['ShieldedLaw', 'bounded_step', 'residual_direction', 'shield_step', 'shielded_blend',
           'unit']


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` over its length; zero when that is zero or not finite."""
    n = math.hypot(v[0], v[1])
    return v / n if n > 0.0 and math.isfinite(n) else np.zeros(2)


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, nogil=True, inline='always')
def _step_is_free(blocked, px, py, dx, dy):
    """The step ends on the grid (within the stepper's clamp, so clamping never moves it onto
    a segment nobody checked) and its whole segment passes the shared line-of-sight test."""
    qx = px + dx
    qy = py + dy
    h, w = blocked.shape
    if qx < 0.0 or qy < 0.0 or qx > w - 1.0 or qy > h - 1.0:
        return False
    return segment_is_free(blocked, px, py, qx, qy)


@njit(cache=True, nogil=True)
def shield_step(blocked, px, py, wx, wy, angle_step, min_len):
    """The free displacement closest in heading to (wx, wy): (wx', wy', ok).

    Tries the displacement itself (length at least ``min_len``), then rotations by
    +-angle_step, +-2 angle_step, ... up to 180 degrees; each candidate's whole segment must
    pass the shared line-of-sight test. Then the same at half length. ``ok`` False: none is
    free.
    """
    n = math.sqrt(wx * wx + wy * wy)
    if n < 1e-12:
        return 0.0, 0.0, False
    length = max(n, min_len)
    ux = wx / n
    uy = wy / n
    k_max = int(math.ceil(math.pi / angle_step))
    for scale in (1.0, 0.5):
        ll = length * scale
        for j in range(2 * k_max + 1):
            hx, hy = candidate_heading(ux, uy, j, angle_step)
            dx = ll * hx
            dy = ll * hy
            if _step_is_free(blocked, px, py, dx, dy):
                return dx, dy, True
    return 0.0, 0.0, False


@njit(cache=True, nogil=True)
def bounded_step(blocked, px, py, hx, hy, wx, wy, max_turn, angle_step, min_len):
    """The free displacement closest in heading to (wx, wy) among those at most ``max_turn``
    from the previous heading (hx, hy), unit: (dx, dy, ok).

    Headings are tried from the wanted one clamped into the bound outwards, every
    ``angle_step / 2``, at the wanted length (at least ``min_len``) and then at ``min_len``;
    ``ok`` False: none within the bound is free. The headings stay 1e-9 rad inside the bound,
    so the turn measured between the positions (rounded as they are added up) is within it.
    """
    n = math.sqrt(wx * wx + wy * wy)
    if n < 1e-12:
        return 0.0, 0.0, False
    max_turn = max_turn - 1e-9
    want = math.atan2(wy, wx) - math.atan2(hy, hx)
    want = (want + math.pi) % (2.0 * math.pi) - math.pi
    a0 = min(max(want, -max_turn), max_turn)
    base = math.atan2(hy, hx)
    step = 0.5 * angle_step
    k_max = int(math.ceil(2.0 * max_turn / step))
    for ll in (max(n, min_len), min_len):
        for k in range(0, k_max + 1):
            for sgn in (1.0, -1.0):
                if k == 0 and sgn < 0:
                    continue
                a = a0 + sgn * k * step
                if abs(a) > max_turn + 1e-12:
                    continue
                dx = ll * math.cos(base + a)
                dy = ll * math.sin(base + a)
                if _step_is_free(blocked, px, py, dx, dy):
                    return dx, dy, True
    return 0.0, 0.0, False


# ``params`` of shielded_blend: the weights and gains of HybridConfig, in this order.
_W1, _W2, _W3, _LAMBDA_ATT, _LAMBDA_REP, _REP_GAIN, _D_TH, _GAIN_FAR, _BETA, _ETA, \
    _MIN_SPEED, _ANGLE_STEP, _RESIDUAL = range(13)
# Rows of shielded_blend's ``out``.
_F_ATT, _F_REP, _F_APF, _D_FINAL, _VELOCITY, _STEP = range(6)


@njit(cache=True, nogil=True)
def residual_direction(ax, ay, hx, hy, vx, vy, beta, w2):
    """The unit d for which the momentum update ``beta v + (1 - beta) unit(a + w2 d)`` points
    as nearly along the unit heading h as it can (``learned_role='residual'``).

    First the blend direction x that would make the updated velocity point along h exactly
    (x = s h - b with b = beta / (1 - beta) v, |x| = 1, the forward root; x = h when no root
    exists); then d: exactly onto x when ``a``'s component across x is at most ``w2``
    (forward root), else straight against that component (the largest rotation toward x).
    """
    xx, xy = hx, hy
    if beta > 0.0:
        k = beta / (1.0 - beta)
        bx, by = k * vx, k * vy
        hb = hx * bx + hy * by
        disc = hb * hb - (bx * bx + by * by) + 1.0
        if disc >= 0.0:
            sc = hb + math.sqrt(disc)
            xx, xy = sc * hx - bx, sc * hy - by
            n = math.hypot(xx, xy)
            if n > 0.0:
                xx, xy = xx / n, xy / n
            else:
                xx, xy = hx, hy
    along = ax * xx + ay * xy
    cx, cy = ax - along * xx, ay - along * xy
    n = math.hypot(cx, cy)
    if n <= w2:
        f = math.sqrt(max(0.0, 1.0 - (n / w2) ** 2))
        return -cx / w2 + f * xx, -cy / w2 + f * xy
    return -cx / n, -cy / n


@njit(cache=True, nogil=True)
def shielded_blend(grad_x, grad_y, blocked, p, v, carrot, dist_goal, d_learned, d_goal, params,
                   out):
    """One shielded hybrid step, compiled: the blend, the momentum update and the heading
    search; returns whether a free heading was found. The APF terms are :mod:`.apf`'s
    kernels, with the attraction aimed at the carrot and scaled by the far gain while the
    *goal* is farther than d_th. ``out`` (6, 2) receives F_att, F_rep, F_APF, d_final, the
    new velocity v and the free step taken (rows ``_F_ATT`` ... ``_STEP``)."""
    px = p[0]
    py = p[1]
    fax, fay = attraction_xy(px, py, carrot[0], carrot[1], np.inf, 1.0)
    if dist_goal > params[_D_TH]:
        fax *= params[_GAIN_FAR]
        fay *= params[_GAIN_FAR]
    frx, fry = repulsion_xy(grad_x, grad_y, blocked, params[_REP_GAIN], px, py)
    fx = params[_LAMBDA_ATT] * fax - params[_LAMBDA_REP] * frx
    fy = params[_LAMBDA_ATT] * fay - params[_LAMBDA_REP] * fry
    n = math.hypot(fx, fy)
    ux, uy = (fx / n, fy / n) if n > 0.0 else (0.0, 0.0)
    n = math.hypot(d_learned[0], d_learned[1])
    lx, ly = (d_learned[0] / n, d_learned[1] / n) if n > 0.0 else (0.0, 0.0)
    if params[_RESIDUAL] > 0.0 and n > 0.0 and params[_W2] > 0.0:
        # the learned heading is where to go; the learned term is what brings the law there
        lx, ly = residual_direction(params[_W1] * ux + params[_W3] * d_goal[0],
                                    params[_W1] * uy + params[_W3] * d_goal[1], lx, ly,
                                    v[0], v[1], params[_BETA], params[_W2])
    dfx = params[_W1] * ux + params[_W2] * lx + params[_W3] * d_goal[0]
    dfy = params[_W1] * uy + params[_W2] * ly + params[_W3] * d_goal[1]
    n = math.hypot(dfx, dfy)
    hx, hy = (dfx / n, dfy / n) if n > 0.0 else (0.0, 0.0)
    beta = params[_BETA]
    min_speed = params[_MIN_SPEED]
    eta = params[_ETA]
    nvx = beta * v[0] + (1.0 - beta) * hx
    nvy = beta * v[1] + (1.0 - beta) * hy
    speed = math.hypot(nvx, nvy)
    if speed < min_speed:
        if speed > 0.0:
            nvx *= min_speed / speed
            nvy *= min_speed / speed
        else:
            nvx = hx * min_speed
            nvy = hy * min_speed
    wx, wy, ok = shield_step(blocked, px, py, eta * nvx, eta * nvy, params[_ANGLE_STEP],
                             min_speed * eta)
    out[_F_ATT, 0], out[_F_ATT, 1] = fax, fay
    out[_F_REP, 0], out[_F_REP, 1] = frx, fry
    out[_F_APF, 0], out[_F_APF, 1] = fx, fy
    out[_D_FINAL, 0], out[_D_FINAL, 1] = dfx, dfy
    out[_VELOCITY, 0], out[_VELOCITY, 1] = nvx, nvy
    out[_STEP, 0], out[_STEP, 1] = wx, wy
    return ok


# --------------------------------------------------------------------------- the law
class ShieldedLaw:
    """The shielded hybrid law of one episode (a fresh one per reset of its stepper).

    It is part of its :class:`.hybrid.HybridStepper` (``host``): it reads the host's config,
    goal, velocity and learned direction, and writes the host's velocity, forces and status,
    as the paper's law (:class:`.hybrid.PaperLaw`) does; what only the shield needs -- the
    navigation field, its progress bookkeeping and the escape countdown -- it keeps itself.
    """

    def __init__(self, host: HybridStepper) -> None:
        # a weak reference: the stepper owns its law, and a cycle would keep the stepper's
        # terrain (hundreds of MB on 4096^2) alive until the cyclic collector ran
        self.host = weakref.proxy(host)
        cfg = host.config
        self.nav: NavigationField | None = None
        self.shield_turns = self.recoveries = self.stalls = 0
        self.turn_limited = self.sharp_turns = self.arrival_steps = 0
        self.escape_left = 0
        self.carrot_refusals = 0
        self.rule_carrot: np.ndarray | None = None  # the rule's carrot of the last blend
        self.best_value = math.inf
        self.since_progress = 0
        self.nav_version = 0
        self.angle_step = math.radians(cfg.shield_angle)
        self.params = self._kernel_params(cfg)

    def _kernel_params(self, cfg: Any) -> np.ndarray:
        return np.array([cfg.w1, cfg.w2, cfg.w3, cfg.lambda_att, cfg.lambda_rep,
                         cfg.rep_gain_above_tau, cfg.d_th, cfg.att_gain_far, cfg.beta,
                         cfg.eta, cfg.min_speed, self.angle_step,
                         float(cfg.learned_role == 'residual')])

    def fork(self, host: HybridStepper) -> ShieldedLaw:
        """A copy of this law in its current state for ``host`` (a copy of this law's host,
        see :meth:`.hybrid.HybridStepper.preview`), reading ``host``'s config. The navigation
        field is copied shallowly: it replaces its state rather than writing into it, so the
        copy's steps leave this law's field as it was."""
        twin = copy.copy(self)
        twin.host = weakref.proxy(host)
        twin.params = self._kernel_params(host.config)
        twin.nav = copy.copy(self.nav)
        return twin

    def begin(self, seed: int) -> StepStatus:
        """The episode's navigation field; the status it starts in."""
        h = self.host
        assert h._terrain is not None
        if not h._terrain.is_safe_point(h._goal):
            return StepStatus.STUCK
        self.nav = NavigationField(h._terrain, h._start, h._goal,
                                   nav_cells=h.config.nav_cells,
                                   block_fraction=h.config.nav_block_fraction,
                                   gap_width=h.config.nav_gap_close)
        return StepStatus.REACHED if np.array_equal(h._p, h._goal) else StepStatus.RUNNING

    def prepare(self) -> None:
        if self.nav is not None:
            self.nav.prepare_fine()

    def at_goal(self, p: np.ndarray) -> bool:
        """Exactly on the goal: the shielded law lands on it."""
        goal = self.host._goal
        return bool(p[0] == goal[0] and p[1] == goal[1])

    def next_position(self, p: np.ndarray) -> np.ndarray:
        h = self.host
        cfg = h.config
        nav = self.nav
        terrain = h._terrain
        assert nav is not None and terrain is not None
        self.rule_carrot = None  # set again by a blended step
        if not terrain.is_safe_point(p):
            return self._recover(p)
        if nav.fine is not None:
            r, c = terrain.nearest_cell(p)
            if not math.isfinite(nav.fine[r, c]):
                return self._recover(p)  # a safe pocket cut off from the goal
        to_goal = h._goal - p
        dist = math.hypot(to_goal[0], to_goal[1])
        prev = unit(h._v)  # the heading of the last step (zero before the first)
        if dist <= cfg.arrive_radius and segment_is_free(h._blocked, p[0], p[1], h._goal[0],
                                                         h._goal[1]):
            return self._arrive(p, to_goal, dist, prev)
        carrot = nav.carrot(p, cfg.lookahead)
        if carrot is None:
            # Even the full field sees no way on: the goal is unreachable from here.
            h._status = StepStatus.STUCK
            return p.copy()
        d_goal = unit(to_goal)
        if self.escape_left > 0:
            self.escape_left -= 1
            wx, wy, ok, w = self._escape_step(p, carrot, d_goal)
        else:
            wx, wy, ok, w = self._blended_step(p, carrot, dist, d_goal)
        if not ok:
            # Boxed in at this step length: head straight for the (visible) carrot.
            nav.switch_to_fine('no safe heading')
            carrot = nav.carrot(p, cfg.lookahead)
            if carrot is None:
                h._status = StepStatus.STUCK
                return p.copy()
            u = carrot - p
            lim = min(cfg.eta, math.hypot(u[0], u[1]))
            wx, wy = unit(u) * lim
            self.escape_left = cfg.escape_steps
        elif abs(wx - w[0]) + abs(wy - w[1]) > 1e-9:
            self.shield_turns += 1
        wx, wy = self._limit_turn(p, prev, wx, wy)
        new = np.array((p[0] + wx, p[1] + wy))
        self._note_progress(new)
        return new

    def route_beyond(self, carrot: np.ndarray) -> np.ndarray:
        """Where the navigation field leads ``lookahead`` cells beyond ``carrot`` (the goal
        where it has no route): what a carrot+route model reads in place of the goal."""
        assert self.nav is not None
        q = self.nav.route_point(carrot, self.host.config.lookahead)
        return self.host._goal if q is None else q

    def _limit_turn(self, p: np.ndarray, prev: np.ndarray, wx: float,
                    wy: float) -> tuple[float, float]:
        """The step (wx, wy), or the free one nearest to it within ``max_turn_step`` of the
        last heading: no vehicle makes a near about-turn between two control steps. Where
        none within the bound is free the step stays as it is (``sharp_turns``)."""
        cfg = self.host.config
        lim = cfg.max_turn_step
        if lim <= 0.0 or (prev[0] == 0.0 and prev[1] == 0.0):
            return wx, wy
        n = math.hypot(wx, wy)
        if n == 0.0 or (wx * prev[0] + wy * prev[1]) / n >= math.cos(lim):
            return wx, wy
        dx, dy, ok = bounded_step(self.host._blocked, p[0], p[1], prev[0], prev[1], wx, wy,
                                  lim, self.angle_step, cfg.min_speed * cfg.eta)
        if not ok:
            self.sharp_turns += 1
            return wx, wy
        self.turn_limited += 1
        return dx, dy

    def _arrive(self, p: np.ndarray, to_goal: np.ndarray, dist: float,
                prev: np.ndarray) -> np.ndarray:
        """Arrival: straight at the visible goal, landing exactly on it (momentum and the
        other terms could otherwise make the vehicle circle it), turning at most
        ``max_turn_step`` per step -- unless that has not brought it in within
        ``4 * arrive_radius / eta`` steps (a goal inside the turning circle)."""
        h = self.host
        cfg = h.config
        u = unit(to_goal)
        h._forces = {'d_goal': u}
        self.arrival_steps += 1
        lim = cfg.max_turn_step
        free_turn = (lim <= 0.0 or (prev[0] == 0.0 and prev[1] == 0.0)
                     or self.arrival_steps > 4.0 * cfg.arrive_radius / cfg.eta)
        if free_turn or u[0] * prev[0] + u[1] * prev[1] >= math.cos(lim):
            if dist <= cfg.eta:
                return h._goal.copy()
            return p + cfg.eta * u
        length = min(cfg.eta, dist)
        wx, wy = self._limit_turn(p, prev, length * u[0], length * u[1])
        return np.array((p[0] + wx, p[1] + wy))

    def _escape_step(self, p: np.ndarray, carrot: np.ndarray,
                     d_goal: np.ndarray) -> tuple[float, float, bool, np.ndarray]:
        """Escaping: the carrot alone, no momentum; (step x, y, free?, intended step)."""
        h = self.host
        cfg = h.config
        to_carrot = carrot - p
        u = unit(to_carrot)
        h._v = u
        w = u * min(cfg.eta, math.hypot(to_carrot[0], to_carrot[1]))
        h._forces = {'carrot': carrot, 'd_goal': d_goal, 'd_final': u}
        wx, wy, ok = shield_step(h._blocked, p[0], p[1], w[0], w[1], self.angle_step,
                                 cfg.min_speed * cfg.eta)
        return wx, wy, ok, w

    def _blended_step(self, p: np.ndarray, carrot: np.ndarray, dist: float,
                      d_goal: np.ndarray) -> tuple[float, float, bool, np.ndarray]:
        """The blend of the balanced terms, shielded; (step x, y, free?, intended step)."""
        h = self.host
        assert h._terrain is not None
        self.rule_carrot = carrot
        d_learned = h.learned(p, d_goal)
        role = h.config.learned_role
        if role != 'blend' and not h.learned_valid:
            d_learned = np.zeros(2)  # no heading from the model: this step is the rule's
        elif role == 'carrot':
            carrot = self._learned_carrot(p, carrot, d_learned)
        gx, gy = gradient_source(h._terrain)
        out = np.empty((6, 2))
        ok = shielded_blend(gx, gy, h._blocked, p, h._v, carrot, dist, d_learned, d_goal,
                            self.params, out)
        vx, vy = out[_VELOCITY]
        h._v = (vx, vy)
        eta = h.config.eta
        w = np.array((eta * vx, eta * vy))
        h._forces = {'f_att': out[_F_ATT], 'f_rep': out[_F_REP], 'f_apf': out[_F_APF],
                     'd_learned': d_learned, 'd_goal': d_goal, 'd_final': out[_D_FINAL],
                     'carrot': carrot}
        return float(out[_STEP, 0]), float(out[_STEP, 1]), bool(ok), w

    def _learned_carrot(self, p: np.ndarray, carrot: np.ndarray,
                        d_learned: np.ndarray) -> np.ndarray:
        """The carrot the learned direction names: as far from ``p`` along it as the rule's
        ``carrot``, if that point is in line of sight and on the grid; else the rule's."""
        u = unit(d_learned)
        reach = math.hypot(carrot[0] - p[0], carrot[1] - p[1])
        q = np.array((p[0] + reach * u[0], p[1] + reach * u[1]))
        rows, cols = self.host._blocked.shape
        if (u[0] == 0.0 and u[1] == 0.0) or not (0.0 <= q[0] <= cols - 1 and
                                                 0.0 <= q[1] <= rows - 1):
            return carrot
        if not segment_is_free(self.host._blocked, p[0], p[1], q[0], q[1]):
            self.carrot_refusals += 1
            return carrot
        return q

    def _note_progress(self, new: np.ndarray) -> None:
        """Progress on the cost-to-go and stagnation after a shielded step to ``new``:
        a stalled or stagnating vehicle is guided out by the navigation field."""
        h = self.host
        cfg = h.config
        nav = self.nav
        assert nav is not None
        value = nav.value(new)
        if nav.version != self.nav_version:
            # A re-planned field measures progress on a new scale.
            self.nav_version = nav.version
            self.best_value = math.inf
        if value < self.best_value - 1e-9:
            self.best_value = value
            self.since_progress = 0
        else:
            self.since_progress += 1
            if self.since_progress > cfg.stall_steps:
                # No progress on the cost-to-go: guided out by the full-resolution field,
                # for good if it happens again there.
                self.stalls += 1
                self.escape_left = cfg.escape_steps if not nav.using_fine else cfg.max_steps
                nav.switch_to_fine('no progress')
                self.best_value = nav.value(new)
                self.since_progress = 0
        if h._stag.push(new):
            # First follow the carrot alone; only a repeated stagnation costs the full field.
            h._stagnations += 1
            if h._stagnations > 1:
                nav.switch_to_fine('repeated stagnation')
            self.escape_left = cfg.escape_steps

    def _recover(self, p: np.ndarray) -> np.ndarray:
        """Lead a position supplied inside unsafe (or cut-off) terrain to the nearest safe,
        reachable cell centre within a few cells."""
        h = self.host
        assert self.nav is not None and h._terrain is not None
        self.recoveries += 1
        fine = self.nav.fine
        if fine is None:
            self.nav.switch_to_fine('recovery from unsafe terrain')
            fine = self.nav.fine
        assert fine is not None
        r, c = h._terrain.nearest_cell(p)
        rows, cols = fine.shape
        for rad in (1, 2, 3, 4, 6, 8):
            r0, r1 = max(0, r - rad), min(rows, r + rad + 1)
            c0, c1 = max(0, c - rad), min(cols, c + rad + 1)
            ok = np.isfinite(fine[r0:r1, c0:c1])
            if ok.any():
                rr, cc = np.nonzero(ok)
                d = np.hypot(rr + r0 - p[1], cc + c0 - p[0])
                i = int(np.argmin(d))
                h._forces = {}
                return np.array((float(cc[i] + c0), float(rr[i] + r0)))
        h._status = StepStatus.STUCK
        return p.copy()

    def stats(self) -> dict[str, Any]:
        nav = self.nav
        coarse = nav is not None and nav.factor > 1
        bound = ({'turn_limited': self.turn_limited, 'sharp_turns': self.sharp_turns}
                 if self.host.config.max_turn_step > 0.0 else {})
        return {'shield_turns': self.shield_turns, 'recoveries': self.recoveries,
                'stalls': self.stalls, **bound,
                'local_fields': nav.local_fields if coarse else 0,
                'coarse_repairs': nav.repairs if coarse else 0,
                'nav_factor': nav.factor if nav else 0,
                'fine_field': nav.fine_reason if nav else ''}
