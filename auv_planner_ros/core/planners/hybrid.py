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
   times). Gaps too narrow to turn in (up to ``2 * nav_gap_close`` cells between unsafe
   cells, default 4) are kept out of the guidance: the coarse route is planned on the mask
   with them closed, a coarse cell's guide point is a cell with no unsafe cell within
   ``nav_gap_close`` where its block has one, and a local field closes them too unless that
   cuts the vehicle or the target off. Before this, the guide point of a coarse cell could lie
   in a one-cell dead-end slot and the vehicle followed it in and turned about (3.03 rad on the
   default seabed's medium scenario); held-out (seabeds 1-50 x 5, ``w2=0``) it also cut the
   total turning from 15.6 to 10.5 rad and the length by 0.9 %. On a grid small enough for the
   full field, and for the full field of the last resort, the raw mask decides. The full
   field is computed lazily, only as the last resort (repairs exhausted, a second stagnation,
   no safe heading, ``stall_steps`` steps without a lower cost-to-go, or an unreachable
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
7. *Turn bound* (``max_turn_step``, 1.0 rad by default). Each step's heading is kept within
   ``max_turn_step`` of the last one: the free heading nearest the wanted one inside the bound
   is taken (:func:`.hybrid_shield.bounded_step`), and where none is free the step is left as
   it is (``info['sharp_turns']``). No vehicle makes a near about-turn between two control
   steps. On the default seabed's five scenarios the largest turn is then 0.97 rad without the
   model and 0.99 with it, 1.03 rad unbounded with the shipped model at w2 0.5; on
   held-out seabeds a bound cannot cap every turn (where no free heading within it exists the
   step turns more; docs/learning.md). ``0`` turns unbounded.
8. *Learned role* (``learned_role``; ours). ``blend`` is the paper's term above: d_learned is
   one more direction in d_final. ``residual``: d_learned is the heading the vehicle should
   take, and the learned term becomes the unit direction that turns the blend, after the
   momentum update, onto it as far as ``w2`` allows
   (:func:`.hybrid_shield.residual_direction`): a correction of the law's own wiggles.
   ``carrot``: the APF attraction aims along d_learned, as far as the rule's carrot, when that
   point is in line of sight. The model of the residual role is the hybrid's own
   (``training.hybrid_model``: it reads the carrot as its first context point -- and, for
   ``ModelConfig.context = 'carrot+route'``, the field's route beyond the carrot in place of
   the goal, :meth:`ShieldedLaw.route_beyond` -- and imitates the heading of pure pursuit
   along where the law alone would go from the visited state, string-pulled: a
   :meth:`HybridStepper.preview` of the ``w2=0`` law). Oracles of each role: ``python -m
   auv_planner_ros.training.oracle`` (docs/learning.md). With w2 = 0 every role is the same
   law. ``learned_smoothing`` low-passes the learned direction (off by default).

Defaults: the residual role with the hybrid's own model (``data/hybrid_residual.pt``, an
ensemble of three models whose headings are averaged), queried every step (``model_every`` 1;
a held heading turns the residual in steps), no validity cone (``backward_cos`` -1: the heading
of a path round an obstacle may point away from the goal), weights (0.8, 0.5, 0.05)
(``training.hybrid_model.RESIDUAL_OPTIONS``) and the 1 rad turn bound: on the held-out seabeds
it turns less than ``w2=0`` (the same law without the model, bound included) at a slightly
shorter length, and on the default seabed too (docs/learning.md). The paper's blend with the
standalone model is ``learned_role=blend, w2=0.15, model_every=2, backward_cos=0.5`` (the
previous default: with the carrot in the APF term, the blended direction only added heading
changes, x 1.296 the turning of ``w2=0`` held-out).

The stepper takes an externally supplied position / velocity each step (the node closes the
loop on odometry); a supplied position inside unsafe terrain is led out to the nearest
reachable safe cell (``info['recoveries']``). A successful episode ends exactly at the goal.
Per step: at most one model inference (one per member of an ensemble) over a bounded window,
one APF evaluation, a carrot search and the heading test -- independent of the trajectory
length.

In code the two laws are two objects, one chosen per episode by ``shield``: :class:`PaperLaw`
here and :class:`.hybrid_shield.ShieldedLaw`; :class:`HybridStepper` holds what they share.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace
import math
from typing import Any
import weakref

import numpy as np

from .apf import apf_force, PerturbationKicks, StagnationDetector
from .base import StepStatus
from .hybrid_shield import shield_step, ShieldedLaw, unit
from .navigation_field import NavigationField, warm_kernels
from .st_transformer import ModelStepperPlanner, prediction_ok
from .stepping import SteppingLaw, TrajectoryWindow
from ..errors import ParameterError
from ..learning.weights import HYBRID_WEIGHTS, Predictor, predictor_for, SHIPPED_WEIGHTS
from ..params import param
from ..terrain import Terrain

# NavigationField, shield_step: re-exported from .navigation_field, .hybrid_shield
__all__ = ['HybridConfig', 'HybridStepper', 'HybridAPFSTPlanner', 'PaperLaw', 'ShieldedLaw',
           'NavigationField', 'hybrid_predictor', 'shield_step']


@dataclass(frozen=True)
class HybridConfig:
    """Parameters of the hybrid law (paper §3.3-3.4) and of the safety shield (ours)."""

    w1: float = param(0.8, 'w1: weight of the APF force (safety dominates: w1 > w2 > w3)',
                      low=0.0)
    w2: float = param(0.5, 'w2: weight of the learned direction d_learned (0 = the '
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
    weights: str = param('', 'ST-Transformer weights file; empty = the shipped trained model '
                         '(st_transformer.pt for learned_role blend and for shield false, '
                         'the hybrid\'s own hybrid_residual.pt for the other roles)')
    untrained: bool = param(False, 'use the untrained model (fixed torch seed)')
    untrained_seed: int = param(0, 'torch seed of the untrained model', low=0)
    backward_cos: float = param(-1.0, 'the model falls back (to the goal direction in the '
                                "blend, to the rule's step otherwise) when its direction's "
                                'cosine with the goal direction is below this (-1: never)',
                                low=-1.0, high=1.0)
    model_every: int = param(1, 'run the model every this many steps (the learned direction '
                             'is held in between; a held heading turns the residual role in '
                             'steps, so it queries every step)',
                             low=1, high=100)
    learned_smoothing: float = param(0.0, 'low-pass of the learned direction: each query '
                                     'takes this share of the last valid direction and the '
                                     'rest of the model\'s (0 = the model\'s own)',
                                     low=0.0, high=0.95)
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
    nav_gap_close: int = param(2, 'shielded: the navigation field keeps out of gaps of up to '
                               'twice this many cells between unsafe cells, too narrow to turn '
                               'in: the coarse route and its guide points avoid them, local '
                               'fields close them unless that cuts the vehicle off (0 = off)',
                               low=0, high=8)
    min_speed: float = param(0.5, 'shielded steps are at least min_speed * eta long',
                             low=0.0, high=1.0)
    arrive_radius: float = param(6.0, 'shielded: within this distance (cells) of a visible '
                                 'goal, head straight for it', low=0.0)
    stall_steps: int = param(40, 'shielded: steps without a lower cost-to-go that count as a '
                             'stall (then the full-resolution field guides)', low=1)
    escape_steps: int = param(30, 'steps of pure field following after a stagnation', low=1)
    max_turn_step: float = param(1.0, 'shielded: largest heading change (rad) between two '
                                 'steps where a free heading within it exists (0 = unbounded; '
                                 'see the module docstring, item 7)',
                                 low=0.0, high=3.1416)
    learned_role: str = param('residual', 'shielded: what the learned direction does -- blend: '
                              'the paper\'s term of d_final; residual: it is the heading the '
                              'vehicle should take and the learned term is the unit direction '
                              'that turns the blend (after momentum) onto it as far as w2 '
                              'allows; carrot: it also aims the APF attraction (module '
                              'docstring, item 8). w2 = 0 is the same law in every role',
                              choices=('blend', 'residual', 'carrot'))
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


# --------------------------------------------------------------------------- the laws
class PaperLaw:
    """The paper's law of one episode (``shield=False``), §3.3-3.4 exactly: no collision
    checks, a seeded random kick on stagnation, STUCK after ``max_perturbations`` kicks.

    Part of its :class:`HybridStepper` (``host``), like :class:`.hybrid_shield.ShieldedLaw`:
    it reads the host's state and learned direction and writes its velocity, forces and
    status; the kicks (:class:`.apf.PerturbationKicks`, as the standalone APF's) are its own.
    """

    def __init__(self, host: HybridStepper) -> None:
        # a weak reference: the stepper owns its law, and a cycle would keep the stepper's
        # terrain (hundreds of MB on 4096^2) alive until the cyclic collector ran
        self.host = weakref.proxy(host)
        self.kicks = PerturbationKicks(host.config.perturbation, host.config.max_perturbations)

    def begin(self, seed: int) -> StepStatus:
        h = self.host
        self.kicks.reset(seed)
        return (StepStatus.REACHED if np.hypot(*(h._goal - h._p)) <= h.config.goal_reach
                else StepStatus.RUNNING)

    def prepare(self) -> None:
        """Nothing to compute ahead."""

    def at_goal(self, p: np.ndarray) -> bool:
        h = self.host
        return math.hypot(h._goal[0] - p[0], h._goal[1] - p[1]) <= h.config.goal_reach

    def next_position(self, p: np.ndarray) -> np.ndarray:
        h = self.host
        cfg = h.config
        assert h._terrain is not None
        d_goal = unit(h._goal - p)
        f_att, f_rep, f_apf = apf_force(h._terrain, p, h._goal, cfg)
        d_learned = h.learned(p, d_goal)
        d_final = cfg.w1 * f_apf + cfg.w2 * d_learned + cfg.w3 * d_goal
        h._v = cfg.beta * h._v + (1.0 - cfg.beta) * unit(d_final)
        new = p + cfg.eta * h._v
        if h._stag.push(new):
            h._stagnations += 1
            kick = self.kicks.next()
            if kick is None:
                h._status = StepStatus.STUCK
            else:
                new = new + np.array(kick)
        h._forces = {'f_att': f_att, 'f_rep': f_rep, 'f_apf': f_apf,
                     'd_learned': d_learned, 'd_goal': d_goal, 'd_final': d_final}
        return new

    def stats(self) -> dict[str, Any]:
        return {'perturbations': self.kicks.count}


# --------------------------------------------------------------------------- stepper
def hybrid_predictor(cfg: HybridConfig) -> Predictor:
    """The model ``cfg`` names; ``weights=''`` reads the shipped file of its role: the
    standalone model for the blend and for the paper's law (``shield=False``, which has no
    carrot and blends), the hybrid's own for the shielded residual and carrot roles (w2 = 0
    reads no model: the shipped standalone one stands in, never queried)."""
    own = cfg.shield and cfg.learned_role != 'blend' and cfg.w2 > 0.0
    return predictor_for(cfg, default=HYBRID_WEIGHTS if own else SHIPPED_WEIGHTS)


class HybridStepper(SteppingLaw):
    """The hybrid law one step at a time (the Stepper protocol); see the module docstring.

    The law itself is an object chosen by ``shield`` (:class:`PaperLaw` or
    :class:`.hybrid_shield.ShieldedLaw`), made fresh at each reset (``law``); what both
    share -- the learned direction, momentum state, the trail the model reads, stagnation
    detection -- is here. ``velocity`` is the last step's displacement (cells/step,
    = eta v); a supplied velocity is read in the same unit.
    """

    def __init__(self, config: HybridConfig | None = None,
                 predictor: Predictor | None = None) -> None:
        super().__init__()
        self.config = cfg = config if config is not None else HybridConfig()
        self.predictor = predictor if predictor is not None else hybrid_predictor(cfg)
        self.step_size = self.velocity_scale = float(cfg.eta)
        self._law_type = ShieldedLaw if cfg.shield else PaperLaw
        self._trail = TrajectoryWindow(self.predictor.cfg.window)
        self._stag = StagnationDetector(cfg.stagnation_window, cfg.stagnation_var)
        self._blocked = np.zeros((0, 0), dtype=np.uint8)
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.law: PaperLaw | ShieldedLaw = self._law_type(self)
        self._fallbacks = self._stagnations = self._inferences = 0
        self._learned_last: np.ndarray | None = None
        self._learned_unit: np.ndarray | None = None  # of the last valid learned direction
        self.learned_valid = False  # the last learned direction is the model's own

    def prepare(self) -> None:
        """After :meth:`reset`: compute now what a later step might otherwise compute on the
        spot -- the full-resolution navigation field, the shield's last resort -- so that no
        step pays it. Optional (the same path either way); the node's episode worker calls it
        (:class:`..follower.SteppedReference`), ``plan()`` does not."""
        self.law.prepare()

    def _begin(self, terrain: Terrain, seed: int) -> None:
        self._blocked = terrain.unsafe_u8
        self.predictor.bind(terrain)
        self._stag.reset()
        self._reset_counters()
        self._status = self.law.begin(seed)

    def _at_goal(self) -> bool:
        return self.law.at_goal(self._p)

    def _on_position(self, moved: bool) -> None:
        self._resume_if_off_goal()  # pushed off the goal: go back

    def _advance(self) -> None:
        p = self._p.copy()
        new = self.clamp(self.law.next_position(p))
        self._v = (new - p) / self.config.eta
        self._p = new
        assert self._trail is not None
        self._trail.push(new)
        if self._status is StepStatus.RUNNING and self.law.at_goal(new):
            self._status = StepStatus.REACHED

    def learned(self, p: np.ndarray, d_goal: np.ndarray) -> np.ndarray:
        """d_learned at ``p``: the model's direction, or ``d_goal`` when the prediction is
        invalid; held between inferences (``model_every``), zero for the ablation w2 = 0."""
        if self.config.w2 == 0.0:
            self.learned_valid = False
            return np.zeros(2)  # the ablation: no learned term, so no inference either
        every = self.config.model_every
        if every > 1 and self._learned_last is not None and self._steps % every:
            return self._learned_last  # between inferences: the last learned direction
        self._inferences += 1
        assert self._trail is not None
        first, aim = self._start, self._goal
        context = self.predictor.cfg.context
        carrot = getattr(self.law, 'rule_carrot', None)
        if context != 'start' and carrot is not None:
            # a hybrid's own model reads the rule's carrot where the start would be and
            # ('carrot+route') the route beyond it where the goal would be
            first = carrot
            if context == 'carrot+route':
                aim = self.law.route_beyond(carrot)
        p_hat = self.predictor.predict(self._trail.view(), first, aim)
        self.learned_valid = prediction_ok(p, p_hat, self._goal, min_disp=1e-3,
                                           backward_cos=self.config.backward_cos)
        if self.learned_valid:
            self._learned_last = self._smoothed(p_hat - p)
        else:
            self._fallbacks += 1
            self._learned_last = d_goal.copy()
        return self._learned_last

    def preview(self, steps: int, **config: Any) -> np.ndarray:
        """The positions (``<= steps + 1``, the current one first) of the next ``steps``
        steps of this law from its current state with the options ``config`` changed (e.g.
        ``w2=0.0``: where the law alone would take the vehicle from here), without changing
        this stepper. Shielded law only; a current is not flown (the steps are the law's own).
        """
        if not isinstance(self.law, ShieldedLaw):
            raise ValueError('preview needs the shielded law (shield=True)')
        twin = copy.copy(self)
        twin.config = replace(self.config, **config)
        twin._state = self._state.copy()
        twin._trail = copy.deepcopy(self._trail)
        twin._stag = copy.deepcopy(self._stag)
        twin._flight = None
        twin._forces = {}
        twin.law = self.law.fork(twin)
        out = [twin.position]
        for _ in range(int(steps)):
            if twin.status is not StepStatus.RUNNING:
                break
            twin.step()
            out.append(twin.position)
        return np.array(out)

    def _smoothed(self, d: np.ndarray) -> np.ndarray:
        """``d`` turned toward the last valid learned direction by ``learned_smoothing``
        (an exponential low-pass of the unit direction; the length is ``d``'s)."""
        g = self.config.learned_smoothing
        n = math.hypot(d[0], d[1])
        last = self._learned_unit
        if g > 0.0 and last is not None and n > 0.0:
            u = g * last + (1.0 - g) * (d / n)
            m = math.hypot(u[0], u[1])
            if m > 1e-12:
                d = u * (n / m)
        self._learned_unit = d / n if n > 0.0 else last
        return d

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """The terms of the last step: f_att, f_rep, f_apf, d_learned, d_goal, d_final and,
        shielded, the carrot."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {'fallbacks': self._fallbacks, 'stagnations': self._stagnations,
                'hybrid_steps': self._steps, 'inferences': self._inferences,
                **self.law.stats()}


class HybridAPFSTPlanner(ModelStepperPlanner):
    """``hybrid_apf_st``: a rollout of :class:`HybridStepper`."""

    name = 'hybrid_apf_st'
    Config = HybridConfig
    stepper_type = HybridStepper

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        # the model of the configured role, as the stepper alone would read it (the base
        # class reads the standalone file, which is the blend's only)
        self._predictor = hybrid_predictor(self.config)

    def warm_up_variants(self) -> list[HybridAPFSTPlanner]:
        """Itself (see core.warmup), after the kernels of a coarsened navigation field, which
        the warm-up's tiny grid does not coarsen."""
        warm_kernels()
        return [self]
