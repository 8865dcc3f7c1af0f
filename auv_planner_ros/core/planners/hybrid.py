"""``hybrid_apf_st``: the paper's Hybrid APF + ST-Transformer (§3.3-3.5), with a safety shield.

Reference: the paper's §3.1 (APF, from :mod:`.apf`), §3.2 (the model, :mod:`..learning`),
§3.3 (the hybrid control law), §3.4 (long-scenario adaptation, stagnation detection) and §3.5.

The control law, as the paper writes it (``shield=False`` runs exactly this)::

    F_APF     = lambda_att F_att - lambda_rep F_rep           (apf.apf_force, attraction to g;
                                                               F_att scaled beyond d_th)
    d_learned = p_hat_{t+1} - p_t                             (the model; goal direction when
                                                               the prediction is invalid)
    d_goal    = (g - p) / |g - p|
    d_final   = w1 F_APF + w2 d_learned + w3 d_goal,          w1 > w2 > w3 (validated)
    v <- beta v + (1 - beta) d_final / |d_final|,   p <- p + eta v

and on stagnation (variance of recent positions below a threshold) a seeded random kick; after
``max_perturbations`` kicks the stepper reports STUCK.

**Safety shield** (``shield=True``, the default; beyond the paper, each choice below is ours):

1. *Safe heading.* The intended step ``eta v`` is tested with the shared line-of-sight test
   (:func:`..geometry.segment_is_free`); if it would end in or cross an unsafe cell, headings
   rotated by +-k * ``shield_angle`` are tried in order of deviation and the closest free one
   is taken; the velocity becomes the step actually taken. So no step ever touches an unsafe
   cell, and the path's ``collision_rate`` is exactly 0.
2. *Navigation field.* At reset a Dijkstra cost-to-go from the goal is computed
   (:func:`.grid_search.distance_field`) on the terrain coarsened so that its longer side has at
   most ``nav_cells`` cells (a coarse cell is blocked when more than ``nav_block_fraction`` of its
   cells are unsafe; its guide point is its safe cell nearest the block centre): on 992 x 992 the
   full field costs ~0.2 s here (more under load), the 248 x 248 one ~10-20 ms. Where the coarse
   guide is not faithful, full-resolution fields on small crops take over: within ``lookahead`` of
   the goal, one to the goal itself; where no coarse guide point is in sight, one to a guide point
   two coarse cells on (margin 12 cells, well under a millisecond), then one to the farthest
   (larger crop); a local field in use is followed to its target unless the coarse guide shows a
   visible point farther on. Where no crop connects, the coarse field shows a passage the grid does
   not have: that coarse cell is closed and the coarse field re-planned (~10-20 ms, at most 12
   times). The full field is computed lazily, only as the last resort (repairs exhausted, a second
   stagnation, no safe heading, ``stall_steps`` steps without a lower cost-to-go, or an unreachable
   start) and is then used for the rest of the episode: on the held-out seabeds in about one
   episode in six. The node computes it ahead, off the control thread
   (:meth:`HybridStepper.prepare`), so that no control tick pays it. Following the full field's
   descent always makes progress, so every goal reachable from the start is reached (given the step
   budget); a start cut off from the goal reports STUCK.
3. *Carrot.* The attraction aims at the farthest point along the field's descent path (up to
   ``lookahead`` cells) that is in line of sight, instead of at the raw goal. This string-pulls
   the field's grid path toward an any-angle one, which is what gets the length close to
   Theta*'s. A visible, unreached carrot is kept rather than traded for one with a higher
   cost-to-go (neighbouring coarse cells may descend on different sides of an obstacle). The
   long-scenario gain still scales the attraction while ``|g - p| > d_th``.
4. *Balanced terms.* F_APF and d_learned are normalised to unit length before weighting
   (the paper's raw ``g - p`` is hundreds of cells long and would make w2, w3 irrelevant),
   and a step is at least ``min_speed * eta`` long. Repulsion is lighter than the standalone
   APF's (``lambda_rep`` 50): the shield, not the gradient, keeps the vehicle safe, and a
   strong gradient term only lengthens the path.
5. *Escape.* A stagnation makes the vehicle follow the carrot alone (no momentum, no other
   term) for ``escape_steps`` steps, instead of a random kick; a second one also switches to
   the full-resolution field.
6. *Arrival.* Within ``arrive_radius`` of a visible goal the vehicle heads straight for it
   and lands exactly on it.

The model runs every ``model_every`` steps (default 2; its direction is held in between),
which keeps an episode on the default seabed near 0.15 s of CPU. Weights (0.8, 0.15, 0.05):
with the carrot in the APF term, the learned direction (which sees only +-42 cells) mostly
adds small heading changes -- on the default seabed w = (0.7, 0.2, 0.1) gives paths 1.03 x
Theta*'s with ~35 rad of total turning, (0.8, 0.15, 0.05) 1.02 x with ~25 rad.

The stepper takes an externally supplied position / velocity each step (the node closes the
loop on odometry); a supplied position inside unsafe terrain is led out to the nearest
reachable safe cell (``info['recoveries']``). A successful episode ends exactly at the goal.
Per step: at most one model inference over a bounded window, one APF evaluation, a carrot
search and the heading test -- independent of the trajectory length.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Sequence

from numba import njit
import numpy as np

from .apf import apf_force, attraction_xy, repulsion_xy, StagnationDetector
from .base import StepOutcome, StepStatus
from .navigation_field import NavigationField
from .st_transformer import ModelStepperPlanner, prediction_ok, TrajectoryWindow
from ..errors import ParameterError
from ..geometry import segment_is_free
from ..learning.weights import Predictor, predictor_for
from ..params import param
from ..terrain import Terrain

__all__ = ['HybridConfig', 'HybridStepper', 'HybridAPFSTPlanner', 'NavigationField',
           'shield_step']  # NavigationField: re-exported from .navigation_field


@dataclass(frozen=True)
class HybridConfig:
    """Parameters of the hybrid law (paper §3.3-3.4) and of the safety shield (ours)."""

    w1: float = param(0.8, 'w1: weight of the APF force (safety dominates: w1 > w2 > w3)',
                      low=0.0)
    w2: float = param(0.15, 'w2: weight of the learned direction d_learned (0 = the '
                      'ablation without the model)', low=0.0)
    w3: float = param(0.05, 'w3: weight of the goal direction d_goal', low=0.0)
    lambda_att: float = param(1.0, 'lambda_att of the APF term', low=0.0)
    lambda_rep: float = param(50.0, 'lambda_rep of the APF term (grad Z is ~1e-2 per cell; the '
                              'shield, not repulsion, keeps the vehicle safe)', low=0.0)
    rep_gain_above_tau: float = param(4.0, 'repulsion amplification on unsafe cells', low=1.0)
    beta: float = param(0.5, 'beta: momentum coefficient', low=0.0, high=0.999)
    eta: float = param(2.0, 'eta: step size in cells (the shipped model was trained at 2)',
                       low=0.1, high=20.0)
    d_th: float = param(300.0, 'd_th: goal distance (cells) beyond which the attraction is '
                        'scaled by att_gain_far (long-scenario adaptation)', low=0.0)
    att_gain_far: float = param(2.0, 'attraction gain while |g - p| > d_th', low=1.0)
    stagnation_window: int = param(20, 'positions whose variance detects stagnation',
                                   low=2, high=10000)
    stagnation_var: float = param(1.0, 'stagnation when that variance (cells^2) is below this',
                                  low=0.0)
    perturbation: float = param(2.0, 'random kick (cells) on stagnation, shield off', low=0.0)
    max_perturbations: int = param(10, 'kicks per episode before STUCK, shield off', low=0)
    goal_reach: float = param(1.0, 'REACHED within this distance (cells), shield off; the '
                              'shielded stepper steps exactly onto the goal', low=1e-3)
    weights: str = param('', 'ST-Transformer weights file; empty = the shipped trained model')
    untrained: bool = param(False, 'use the untrained model (fixed torch seed)')
    untrained_seed: int = param(0, 'torch seed of the untrained model', low=0)
    backward_cos: float = param(0.5, 'the model falls back to the goal direction when its '
                                "direction's cosine with the goal direction is below this",
                                low=-1.0, high=1.0)
    model_every: int = param(2, 'run the model every this many steps (the learned direction '
                             'is held in between: a 2-cell step changes it little)',
                             low=1, high=100)
    shield: bool = param(True, 'safety shield: safe headings, navigation field, carrot '
                         "(False = the paper's method as written)")
    shield_angle: float = param(10.0, 'heading increment (degrees) of the safe-heading search',
                                low=0.5, high=90.0)
    lookahead: float = param(128.0, 'carrot look-ahead along the navigation path, cells',
                             low=1.0)
    nav_cells: int = param(256, 'the coarse navigation field has at most this many cells per '
                           'side', low=16)
    nav_block_fraction: float = param(0.5, 'a coarse cell is blocked when more than this '
                                      'fraction of its cells is unsafe', low=0.0, high=1.0)
    min_speed: float = param(0.5, 'shielded steps are at least min_speed * eta long',
                             low=0.0, high=1.0)
    arrive_radius: float = param(6.0, 'shielded: within this distance (cells) of a visible '
                                 'goal, head straight for it', low=0.0)
    stall_steps: int = param(40, 'shielded: steps without a lower cost-to-go that count as a '
                             'stall (then the full-resolution field guides)', low=1)
    escape_steps: int = param(30, 'steps of pure field following after a stagnation', low=1)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)

    def check(self) -> None:
        # The ordering applies to the terms in use: w2 = 0 (no learned term) or w3 = 0 is an
        # ablation, not a violation; the APF term always leads.
        used = [w for w in (self.w1, self.w2, self.w3) if w > 0.0]
        if self.w1 <= 0.0 or any(a <= b for a, b in zip(used, used[1:])):
            raise ParameterError(
                f'hybrid weights must satisfy w1 > w2 > w3 over the terms in use (w1 > 0; a '
                f'zero weight switches its term off), got w1={self.w1}, w2={self.w2}, '
                f'w3={self.w3}')


# --------------------------------------------------------------------------- compiled kernels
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
        for k in range(0, k_max + 1):
            for sgn in (1.0, -1.0):
                if k == 0 and sgn < 0:
                    continue
                a = sgn * k * angle_step
                ca = math.cos(a)
                sa = math.sin(a)
                dx = ll * (ux * ca - uy * sa)
                dy = ll * (ux * sa + uy * ca)
                if segment_is_free(blocked, px, py, px + dx, py + dy):
                    return dx, dy, True
    return 0.0, 0.0, False


@njit(cache=True, nogil=True)
def _shielded_law(grad_x, grad_y, blocked, px, py, vx, vy, cx, cy, dist_goal, dlx, dly, dgx,
                  dgy, w1, w2, w3, lambda_att, lambda_rep, rep_gain, d_th, gain_far, beta, eta,
                  min_speed, angle_step):
    """One shielded hybrid step, compiled: the blend, the momentum update and the heading
    search. The APF terms are :mod:`.apf`'s kernels, with the attraction aimed at the carrot
    (cx, cy) and scaled by ``gain_far`` while the *goal* is farther than ``d_th``."""
    fax, fay = attraction_xy(px, py, cx, cy, np.inf, 1.0)
    if dist_goal > d_th:
        fax *= gain_far
        fay *= gain_far
    frx, fry = repulsion_xy(grad_x, grad_y, blocked, rep_gain, px, py)
    fx = lambda_att * fax - lambda_rep * frx
    fy = lambda_att * fay - lambda_rep * fry
    n = math.hypot(fx, fy)
    ux, uy = (fx / n, fy / n) if n > 0.0 else (0.0, 0.0)
    n = math.hypot(dlx, dly)
    lx, ly = (dlx / n, dly / n) if n > 0.0 else (0.0, 0.0)
    dfx = w1 * ux + w2 * lx + w3 * dgx
    dfy = w1 * uy + w2 * ly + w3 * dgy
    n = math.hypot(dfx, dfy)
    hx, hy = (dfx / n, dfy / n) if n > 0.0 else (0.0, 0.0)
    nvx = beta * vx + (1.0 - beta) * hx
    nvy = beta * vy + (1.0 - beta) * hy
    speed = math.hypot(nvx, nvy)
    if speed < min_speed:
        if speed > 0.0:
            nvx *= min_speed / speed
            nvy *= min_speed / speed
        else:
            nvx = hx * min_speed
            nvy = hy * min_speed
    wx, wy, ok = shield_step(blocked, px, py, eta * nvx, eta * nvy, angle_step, min_speed * eta)
    return wx, wy, ok, nvx, nvy, fax, fay, frx, fry, fx, fy, dfx, dfy


# --------------------------------------------------------------------------- stepper
def _unit(v: np.ndarray) -> np.ndarray:
    n = math.hypot(v[0], v[1])
    return v / n if n > 0.0 and math.isfinite(n) else np.zeros(2)


class HybridStepper:
    """The hybrid law one step at a time (the Stepper protocol); see the module docstring.

    ``velocity`` is the last step's displacement (cells/step, = eta v); a supplied velocity is
    read in the same unit.
    """

    def __init__(self, config: HybridConfig | None = None,
                 predictor: Predictor | None = None) -> None:
        self.config = cfg = config if config is not None else HybridConfig()
        self.predictor = predictor if predictor is not None else predictor_for(cfg)
        self.step_size = float(cfg.eta)
        self._window = TrajectoryWindow(self.predictor.cfg.window)
        self._stag = StagnationDetector(cfg.stagnation_window, cfg.stagnation_var)
        self._terrain: Terrain | None = None
        self._nav: NavigationField | None = None
        self._status = StepStatus.RUNNING
        self._p = np.zeros(2)
        self._v = np.zeros(2)
        self._start = np.zeros(2)
        self._goal = np.zeros(2)
        self._forces: dict[str, np.ndarray] = {}
        self._reset_counters()

    def prepare(self) -> None:
        """After :meth:`reset`: compute now what a later step might otherwise compute on the
        spot -- the full-resolution navigation field, the shield's last resort -- so that no
        step pays it. Optional (the same path either way); the node's episode worker calls it
        (:class:`..follower.SteppedReference`), ``plan()`` does not."""
        if self._nav is not None:
            self._nav.prepare_fine()

    def _reset_counters(self) -> None:
        self._steps = self._fallbacks = self._kicks = self._stagnations = 0
        self._shield_turns = self._recoveries = self._escape_left = self._stalls = 0
        self._best_value = math.inf
        self._since_progress = 0
        self._nav_version = 0
        self._inferences = 0
        self._learned_last: np.ndarray | None = None

    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0) -> None:
        cfg = self.config
        self._terrain = terrain
        self._blocked = terrain.unsafe_u8
        self.predictor.bind(terrain)
        self._start = np.array(start, dtype=np.float64).reshape(2)
        self._goal = np.array(goal, dtype=np.float64).reshape(2)
        self._p = self._start.copy()
        self._v = np.zeros(2)
        self._window.reset(self._p)
        self._stag.reset()
        self._rng = np.random.default_rng(seed)
        self._reset_counters()
        self._forces = {}
        self._status = StepStatus.RUNNING
        self._nav = None
        if cfg.shield:
            if not terrain.is_safe_point(self._goal):
                self._status = StepStatus.STUCK
                return
            self._nav = NavigationField(terrain, self._start, self._goal,
                                        nav_cells=cfg.nav_cells,
                                        block_fraction=cfg.nav_block_fraction)
            if np.array_equal(self._p, self._goal):
                self._status = StepStatus.REACHED
        elif np.hypot(*(self._goal - self._p)) <= cfg.goal_reach:
            self._status = StepStatus.REACHED

    # ----------------------------------------------------------------- the step
    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome:
        if self._terrain is None:
            raise RuntimeError('HybridStepper.step() called before reset()')
        cfg = self.config
        if position is not None:
            self._p = np.array(position, dtype=np.float64).reshape(2)
            self._window.replace_last(self._p)
            if self._status is StepStatus.REACHED and not self._at_goal(self._p):
                self._status = StepStatus.RUNNING  # pushed off the goal: go back
        if velocity is not None:
            self._v = np.array(velocity, dtype=np.float64).reshape(2) / cfg.eta
        if self._status is not StepStatus.RUNNING:
            return StepOutcome(self._p.copy(), cfg.eta * self._v, self._status, self._forces)
        new = self._shielded(self._p) if cfg.shield else self._paper(self._p)
        new[0] = min(max(new[0], 0.0), self._terrain.width - 1.0)
        new[1] = min(max(new[1], 0.0), self._terrain.height - 1.0)
        self._v = (new - self._p) / cfg.eta
        self._p = new
        self._window.push(new)
        self._steps += 1
        if self._status is StepStatus.RUNNING and self._at_goal(new):
            self._status = StepStatus.REACHED
        return StepOutcome(new.copy(), cfg.eta * self._v, self._status, self._forces)

    def _at_goal(self, p: np.ndarray) -> bool:
        if self.config.shield:
            return bool(p[0] == self._goal[0] and p[1] == self._goal[1])
        return math.hypot(self._goal[0] - p[0], self._goal[1] - p[1]) <= self.config.goal_reach

    def _learned(self, p: np.ndarray, d_goal: np.ndarray) -> np.ndarray:
        if self.config.w2 == 0.0:
            return np.zeros(2)  # the ablation: no learned term, so no inference either
        every = self.config.model_every
        if every > 1 and self._learned_last is not None and self._steps % every:
            return self._learned_last  # between inferences: the last learned direction
        self._inferences += 1
        p_hat = self.predictor.predict(self._window.view(), self._start, self._goal)
        if prediction_ok(p, p_hat, self._goal, min_disp=1e-3,
                         backward_cos=self.config.backward_cos):
            self._learned_last = p_hat - p
        else:
            self._fallbacks += 1
            self._learned_last = d_goal.copy()
        return self._learned_last

    def _paper(self, p: np.ndarray) -> np.ndarray:
        """§3.3-3.4 exactly: no collision checks."""
        cfg = self.config
        assert self._terrain is not None
        to_goal = self._goal - p
        d_goal = _unit(to_goal)
        f_att, f_rep, f_apf = apf_force(self._terrain, p, self._goal, cfg)
        d_learned = self._learned(p, d_goal)
        d_final = cfg.w1 * f_apf + cfg.w2 * d_learned + cfg.w3 * d_goal
        self._v = cfg.beta * self._v + (1.0 - cfg.beta) * _unit(d_final)
        new = p + cfg.eta * self._v
        if self._stag.push(new):
            self._stagnations += 1
            if self._kicks >= cfg.max_perturbations:
                self._status = StepStatus.STUCK
            else:
                self._kicks += 1
                a = self._rng.uniform(0.0, 2.0 * math.pi)
                new = new + cfg.perturbation * np.array((math.cos(a), math.sin(a)))
        self._forces = {'f_att': f_att, 'f_rep': f_rep, 'f_apf': f_apf,
                        'd_learned': d_learned, 'd_goal': d_goal, 'd_final': d_final}
        return new

    def _shielded(self, p: np.ndarray) -> np.ndarray:
        cfg = self.config
        nav = self._nav
        terrain = self._terrain
        assert nav is not None and terrain is not None
        if not terrain.is_safe_point(p):
            return self._recover(p)
        if nav.fine is not None:
            r, c = terrain.nearest_cell(p)
            if not math.isfinite(nav.fine[r, c]):
                return self._recover(p)  # a safe pocket cut off from the goal
        to_goal = self._goal - p
        dist = math.hypot(to_goal[0], to_goal[1])
        if dist <= cfg.arrive_radius and segment_is_free(self._blocked, p[0], p[1],
                                                         self._goal[0], self._goal[1]):
            # Arrival: straight at the visible goal, landing exactly on it (momentum and the
            # other terms could otherwise make the vehicle circle it).
            u = _unit(to_goal)
            self._forces = {'d_goal': u}
            if dist <= cfg.eta:
                return self._goal.copy()
            self._v = u
            return p + cfg.eta * u
        carrot = nav.carrot(p, cfg.lookahead)
        if carrot is None:
            # Even the full field sees no way on: the goal is unreachable from here.
            self._status = StepStatus.STUCK
            return p.copy()
        d_goal = _unit(to_goal)
        to_carrot = carrot - p
        self._escape_left_used = self._escape_left > 0
        if self._escape_left > 0:
            self._escape_left -= 1
            u = _unit(to_carrot)
            self._v = u
            w = u * min(cfg.eta, math.hypot(to_carrot[0], to_carrot[1]))
            self._forces = {'carrot': carrot, 'd_goal': d_goal, 'd_final': u}
        else:
            d_learned = self._learned(p, d_goal)
            gx, gy = terrain.gradient
            (wx, wy, ok, vx, vy, fax, fay, frx, fry, fx, fy, dfx, dfy) = _shielded_law(
                gx, gy, self._blocked, p[0], p[1], self._v[0], self._v[1], carrot[0],
                carrot[1], dist, d_learned[0], d_learned[1], d_goal[0], d_goal[1], cfg.w1,
                cfg.w2, cfg.w3, cfg.lambda_att, cfg.lambda_rep, cfg.rep_gain_above_tau,
                cfg.d_th, cfg.att_gain_far, cfg.beta, cfg.eta, cfg.min_speed,
                math.radians(cfg.shield_angle))
            self._v = np.array((vx, vy))
            w = (cfg.eta * vx, cfg.eta * vy)
            terms = np.array(((fax, fay), (frx, fry), (fx, fy), (dfx, dfy)))
            self._forces = {'f_att': terms[0], 'f_rep': terms[1], 'f_apf': terms[2],
                            'd_learned': d_learned, 'd_goal': d_goal, 'd_final': terms[3],
                            'carrot': carrot}
        if self._escape_left_used:
            wx, wy, ok = shield_step(self._blocked, p[0], p[1], w[0], w[1],
                                     math.radians(cfg.shield_angle), cfg.min_speed * cfg.eta)
        if not ok:
            # Boxed in at this step length: head straight for the (visible) carrot.
            nav.switch_to_fine('no safe heading')
            carrot = nav.carrot(p, cfg.lookahead)
            if carrot is None:
                self._status = StepStatus.STUCK
                return p.copy()
            u = carrot - p
            lim = min(cfg.eta, math.hypot(u[0], u[1]))
            wx, wy = _unit(u) * lim
            self._escape_left = cfg.escape_steps
        elif abs(wx - w[0]) + abs(wy - w[1]) > 1e-9:
            self._shield_turns += 1
        new = np.array((p[0] + wx, p[1] + wy))
        self._note_progress(new)
        return new

    def _note_progress(self, new: np.ndarray) -> None:
        """Progress on the cost-to-go and stagnation after a shielded step to ``new``:
        a stalled or stagnating vehicle is guided out by the navigation field."""
        cfg = self.config
        nav = self._nav
        assert nav is not None
        value = nav.value(new)
        if nav.version != self._nav_version:
            # A re-planned field measures progress on a new scale.
            self._nav_version = nav.version
            self._best_value = math.inf
        if value < self._best_value - 1e-9:
            self._best_value = value
            self._since_progress = 0
        else:
            self._since_progress += 1
            if self._since_progress > cfg.stall_steps:
                # No progress on the cost-to-go: guided out by the full-resolution field,
                # for good if it happens again there.
                self._stalls += 1
                self._escape_left = cfg.escape_steps if not nav.using_fine else cfg.max_steps
                nav.switch_to_fine('no progress')
                self._best_value = nav.value(new)
                self._since_progress = 0
        if self._stag.push(new):
            # First follow the carrot alone; only a repeated stagnation costs the full field.
            self._stagnations += 1
            if self._stagnations > 1:
                nav.switch_to_fine('repeated stagnation')
            self._escape_left = cfg.escape_steps

    def _recover(self, p: np.ndarray) -> np.ndarray:
        """Lead a position supplied inside unsafe (or cut-off) terrain to the nearest safe,
        reachable cell centre within a few cells."""
        assert self._nav is not None and self._terrain is not None
        self._recoveries += 1
        fine = self._nav.fine if self._nav.fine is not None else None
        if fine is None:
            self._nav.switch_to_fine('recovery from unsafe terrain')
            fine = self._nav.fine
        assert fine is not None
        r, c = self._terrain.nearest_cell(p)
        h, w = fine.shape
        for rad in (1, 2, 3, 4, 6, 8):
            r0, r1 = max(0, r - rad), min(h, r + rad + 1)
            c0, c1 = max(0, c - rad), min(w, c + rad + 1)
            win = fine[r0:r1, c0:c1]
            ok = np.isfinite(win)
            if ok.any():
                rr, cc = np.nonzero(ok)
                d = np.hypot(rr + r0 - p[1], cc + c0 - p[0])
                i = int(np.argmin(d))
                self._forces = {}
                return np.array((float(cc[i] + c0), float(rr[i] + r0)))
        self._status = StepStatus.STUCK
        return p.copy()

    # ----------------------------------------------------------------- protocol
    @property
    def status(self) -> StepStatus:
        return self._status

    @property
    def position(self) -> np.ndarray:
        return self._p.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.config.eta * self._v

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """The terms of the last step: f_att, f_rep, f_apf, d_learned, d_goal, d_final and,
        shielded, the carrot."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {'fallbacks': self._fallbacks, 'stagnations': self._stagnations,
                               'hybrid_steps': self._steps, 'inferences': self._inferences}
        if self.config.shield:
            nav = self._nav
            out.update({'shield_turns': self._shield_turns, 'recoveries': self._recoveries,
                        'stalls': self._stalls, 'local_fields': nav.local_fields
                        if nav and nav.factor > 1 else 0,
                        'coarse_repairs': nav.repairs if nav and nav.factor > 1 else 0,
                        'nav_factor': nav.factor if nav else 0,
                        'fine_field': nav.fine_reason if nav else ''})
        else:
            out['perturbations'] = self._kicks
        return out


class HybridAPFSTPlanner(ModelStepperPlanner):
    """``hybrid_apf_st``: a rollout of :class:`HybridStepper`."""

    name = 'hybrid_apf_st'
    Config = HybridConfig
    stepper_type = HybridStepper
