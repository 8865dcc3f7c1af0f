"""``st_transformer``: the standalone Spatio-Temporal Transformer planner (paper §3.2).

Reference: the paper's §3.2 (the model; see :mod:`..learning.model`) and its Table 1 row
"ST-Transformer (untrained)", which relied on a fallback to the goal direction.

Each step feeds the last ``window`` positions, the context [start, goal] and (by default) a
local elevation patch to the model and moves ``eta`` cells along the predicted direction
``d = p_hat - p``. The paper's fallback replaces ``d`` by the goal direction whenever the
prediction is unusable: not finite, (nearly) zero, pointing backwards (its cosine with the goal
direction below ``backward_cos``, default 0.5: more than 60 degrees off), or -- with
``fallback_on_unsafe`` -- when the step would enter (end in or cross) an unsafe cell; a step
that leads out of unsafe terrain the vehicle is already in is kept.

With the default threshold nearly all of the untrained model's predictions are rejected
(99.8 % on the held-out seabeds), so ``untrained=True`` follows the straight line to the goal,
which is what the paper's row shows (its smoothness ~1e-14 is a straight line); the trained
model's predictions mostly pass, and it steers around the terrain it sees. The fallback itself
is *not* checked (that is the paper's method: no safety shield), so this planner can collide;
``info['fallbacks']`` counts them. With ``search_deg`` > 0 (off by default) a refused prediction
first gets ``greedy_heading``'s search (:func:`.stepping.first_safe_heading`): the headings
``search_deg`` apart around it (around the goal direction if it is unusable) within the cone,
the first safe one taken (``info['searches']``); only if none is safe, the fallback.

``untrained=True`` uses the module's initialisation under ``torch.manual_seed(untrained_seed)``,
the paper's configuration; by default the shipped trained weights are loaded (``weights``
names another file). Inference is the compiled forward of :mod:`..learning.fast`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar

from numba import njit
import numpy as np

from .base import finish_rollout, StepperPlanner, StepStatus
from .stepping import first_safe_heading, SteppingLaw, TrajectoryWindow, window_push
from ..geometry import point_is_free, segment_is_free
from ..learning.weights import predict, Predictor, predictor_for
from ..params import param
from ..terrain import Terrain

__all__ = ['STTransformerConfig', 'STTransformerStepper', 'STTransformerPlanner',
           'TrajectoryWindow', 'ModelStepperPlanner']


@dataclass(frozen=True)
class STTransformerConfig:
    weights: str = param('', 'weights file (.pt, see learning.weights); empty = the shipped '
                         'trained model')
    untrained: bool = param(False, "use the untrained model (fixed torch seed): the paper's row")
    untrained_seed: int = param(0, 'torch seed of the untrained model', low=0)
    eta: float = param(2.0, 'step size in cells (the shipped model was trained at 2 cells)',
                       low=0.1, high=20.0)
    goal_reach: float = param(1.0, 'distance (cells) to the goal at which the stepper reports '
                              'REACHED (the path then ends exactly at the goal)', low=1e-3)
    backward_cos: float = param(0.5, 'fallback when the cosine between the predicted and the '
                                'goal direction is below this (pointing backwards: more than '
                                '60 degrees off by default)', low=-1.0, high=1.0)
    min_displacement: float = param(1e-3, 'fallback when |p_hat - p| (cells) is below this',
                                    low=0.0)
    fallback_on_unsafe: bool = param(True, 'fallback when the predicted step would end in or '
                                     'cross an unsafe cell')
    search_deg: float = param(0.0, 'when a prediction is refused, first try headings this '
                              'many degrees apart around it (around the goal direction if '
                              'the prediction is unusable) within the validity cone, as '
                              "greedy_heading does; 0 = the paper's immediate fallback",
                              low=0.0, high=90.0)
    model_every: int = param(1, 'run the model every this many steps; in between, the last '
                             'accepted prediction (as a displacement) is held, and still '
                             'checked like a fresh one', low=1, high=100)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)


@njit(cache=True, nogil=True)
def prediction_ok(p, p_hat, goal, min_disp, backward_cos):
    """The paper's validity test of a prediction: finite, not ~zero, not pointing backwards."""
    dx = p_hat[0] - p[0]
    dy = p_hat[1] - p[1]
    if not (math.isfinite(dx) and math.isfinite(dy)):
        return False
    n = math.hypot(dx, dy)
    if n <= min_disp or n == 0.0:
        return False
    gx = goal[0] - p[0]
    gy = goal[1] - p[1]
    gn = math.hypot(gx, gy)
    return gn == 0.0 or (dx * gx + dy * gy) / (n * gn) >= backward_cos


# The step kernel's state, in arrays so that compiled and Python callers share it:
# ``ist`` (int64): [steps, fallbacks, inferences, reached, steps the search found];
# ``fst`` (float64): [x, y, vx, vy, held dx, held dy, held?];
# ``forces`` (3, 2): d_learned, d_goal, direction.
_STEPS, _FALLBACKS, _INFERENCES, _REACHED, _SEARCHES = range(5)


@njit(cache=True, nogil=True)
def _st_step(buf, fill, ist, fst, forces, start, goal, blocked, pargs, eta, goal_reach,
             backward_cos, min_disp, fallback_on_unsafe, model_every, search_step):
    """One step of :class:`STTransformerStepper`, in place on its state (see above)."""
    p = fst[0:2].copy()
    p_hat = p.copy()
    if math.hypot(goal[0] - p[0], goal[1] - p[1]) > eta:
        if _holds(ist, fst, model_every):
            p_hat = p + fst[4:6]
        else:
            ist[_INFERENCES] += 1
            p_hat = predict(buf[buf.shape[0] - fill[0]:], start, goal, pargs)
    _st_move(p_hat, buf, fill, ist, fst, forces, goal, blocked, eta, goal_reach, backward_cos,
             min_disp, fallback_on_unsafe, search_step)


@njit(cache=True, nogil=True)
def _holds(ist, fst, model_every):
    """Whether this step reuses the held prediction instead of querying the model."""
    return model_every > 1 and fst[6] != 0.0 and ist[_STEPS] % model_every != 0


@njit(cache=True, nogil=True)
def _st_move(p_hat, buf, fill, ist, fst, forces, goal, blocked, eta, goal_reach, backward_cos,
             min_disp, fallback_on_unsafe, search_step):
    """The step from the prediction ``p_hat``: the validity test, the unsafe-step test,
    with ``search_step`` > 0 the safe-heading search, and the paper's unchecked fallback to the
    goal direction (whatever predicted ``p_hat``)."""
    p = fst[0:2].copy()
    gx = goal[0] - p[0]
    gy = goal[1] - p[1]
    dist = math.hypot(gx, gy)
    dgx = gx / dist if dist > 0 else 0.0
    dgy = gy / dist if dist > 0 else 0.0
    if dist <= eta:
        nx, ny = goal[0], goal[1]
        lx, ly, ux, uy = dgx, dgy, dgx, dgy
    else:
        lx = p_hat[0] - p[0]
        ly = p_hat[1] - p[1]
        fst[6] = 0.0
        ok = prediction_ok(p, p_hat, goal, min_disp, backward_cos)
        ux = uy = nx = ny = 0.0
        if ok:
            fst[4] = lx
            fst[5] = ly
            fst[6] = 1.0
            nl = math.hypot(lx, ly)
            ux = lx / nl
            uy = ly / nl
            nx = p[0] + eta * ux
            ny = p[1] + eta * uy
            if fallback_on_unsafe and not segment_is_free(blocked, p[0], p[1], nx, ny):
                # Entering unsafe terrain is refused; once inside (after a fallback), a
                # predicted step that ends on a safe cell is the way out, so it is kept.
                ok = point_is_free(blocked, nx, ny) and not point_is_free(blocked, p[0], p[1])
        if not ok and search_step > 0.0:
            # greedy_heading's search, around the refused prediction's heading (or around the
            # goal direction when the prediction is unusable), within the validity cone
            valid = prediction_ok(p, p_hat, goal, min_disp, backward_cos)
            nl = math.hypot(lx, ly) if valid else 1.0
            bx, by = (lx / nl, ly / nl) if valid else (dgx, dgy)
            ok, nx, ny, ux, uy = first_safe_heading(
                blocked, p[0], p[1], bx, by, eta, search_step, 1 if valid else 0,
                2 * int(math.floor(math.pi / search_step + 1e-9)) + 1, dgx, dgy,
                backward_cos - 1e-12)
            ist[_SEARCHES] += int(ok)
            fst[6] = 0.0  # the refused prediction is not held
        if not ok:
            fst[6] = 0.0
            ist[_FALLBACKS] += 1
            ux = dgx
            uy = dgy
            nx = p[0] + eta * ux
            ny = p[1] + eta * uy
    nx = min(max(nx, 0.0), blocked.shape[1] - 1.0)
    ny = min(max(ny, 0.0), blocked.shape[0] - 1.0)
    fst[0] = nx
    fst[1] = ny
    fst[2] = nx - p[0]
    fst[3] = ny - p[1]
    window_push(buf, fill, nx, ny)
    ist[_STEPS] += 1
    if math.hypot(goal[0] - nx, goal[1] - ny) <= goal_reach:
        ist[_REACHED] = 1
    forces[0, 0] = lx
    forces[0, 1] = ly
    forces[1, 0] = dgx
    forces[1, 1] = dgy
    forces[2, 0] = ux
    forces[2, 1] = uy


@njit(cache=True, nogil=True)
def _st_rollout(points, buf, fill, ist, fst, forces, start, goal, blocked, pargs, eta,
                goal_reach, backward_cos, min_disp, fallback_on_unsafe, model_every, search_step,
                max_steps):
    """:func:`_st_step` until the goal is reached or ``max_steps``; the number of points."""
    n = 1
    for _ in range(max_steps):
        _st_step(buf, fill, ist, fst, forces, start, goal, blocked, pargs, eta, goal_reach,
                 backward_cos, min_disp, fallback_on_unsafe, model_every, search_step)
        points[n, 0] = fst[0]
        points[n, 1] = fst[1]
        n += 1
        if ist[_REACHED]:
            break
    return n


class STTransformerStepper(SteppingLaw):
    """Follows the model's predicted direction with step ``eta`` (the Stepper protocol).

    State (:class:`.stepping.SteppingLaw`): position and velocity (the last step's
    displacement, cells/step), then the held prediction. A supplied ``position`` replaces the
    current one (closed loop on a measured pose). Each step is one compiled call
    (:func:`_st_step`: features, forward, validity test, fallback), and :meth:`run` is the same
    kernel in a compiled loop: a ``plan()`` rollout pays no Python per step. Once REACHED it
    stays so (the kernel's flag).
    """

    state_size = 7  # the kernel's ``fst``

    def __init__(self, config: STTransformerConfig | None = None,
                 predictor: Predictor | None = None) -> None:
        super().__init__()
        self.config = cfg = config if config is not None else STTransformerConfig()
        self.predictor = predictor if predictor is not None else predictor_for(cfg)
        self.step_size = float(cfg.eta)
        self._trail = TrajectoryWindow(self.predictor.cfg.window)
        self._ist = np.zeros(5, dtype=np.int64)
        self._f = np.zeros((3, 2))
        self._compiled = True
        self._pargs: tuple | None = None

    def _begin(self, terrain: Terrain, seed: int) -> None:
        self._blocked = terrain.unsafe_u8
        self.predictor.bind(terrain)
        # Anything with the predictor's ``predict`` can stand in for the model (an oracle of
        # :mod:`...training.st_pilot`); only a compiled model runs inside the kernel.
        self._compiled = isinstance(self.predictor, Predictor)
        self._pargs = self.predictor.kernel_args if self._compiled else None
        self._ist[:] = 0
        if math.hypot(*(self._goal - self._start)) <= self.config.goal_reach:
            self._ist[_REACHED] = 1
        self._sync()

    def _kernel_args(self) -> tuple:
        cfg = self.config
        w = self._trail
        assert w is not None
        return (w.buf, w.fill, self._ist, self._state, self._f, self._start, self._goal,
                self._blocked, self._pargs, float(cfg.eta), float(cfg.goal_reach),
                float(cfg.backward_cos), float(cfg.min_displacement),
                bool(cfg.fallback_on_unsafe), int(cfg.model_every),
                math.radians(cfg.search_deg))

    def _sync(self) -> None:
        """The kernel's flags and force buffer as the protocol's status and forces."""
        if self._ist[_REACHED]:
            self._status = StepStatus.REACHED
        f = self._f
        if self._ist[_STEPS]:
            self._forces = {'d_learned': f[0].copy(), 'd_goal': f[1].copy(),
                            'direction': f[2].copy()}

    def _advance(self) -> None:
        if self._compiled:
            _st_step(*self._kernel_args())
        else:
            self._python_step()
        self._sync()

    def _python_step(self) -> None:
        """:func:`_st_step` with a Python predictor: the same held prediction and move."""
        cfg = self.config
        w = self._trail
        p = self._state[0:2].copy()
        p_hat = p.copy()
        if math.hypot(*(self._goal - p)) > cfg.eta:
            if _holds(self._ist, self._state, int(cfg.model_every)):
                p_hat = p + self._state[4:6]
            else:
                self._ist[_INFERENCES] += 1
                p_hat = np.asarray(self.predictor.predict(w.buf[w.size - w.n:], self._start,
                                                          self._goal), dtype=np.float64)
        _st_move(p_hat, w.buf, w.fill, self._ist, self._state, self._f, self._goal,
                 self._blocked, float(cfg.eta), float(cfg.goal_reach), float(cfg.backward_cos),
                 float(cfg.min_displacement), bool(cfg.fallback_on_unsafe),
                 math.radians(cfg.search_deg))

    def run(self, max_steps: int) -> tuple[np.ndarray, int]:
        """Step until the goal is reached or ``max_steps``, in one compiled loop (after
        :meth:`reset`): (points with room for one more, number of points)."""
        if self._terrain is None:
            raise RuntimeError('STTransformerStepper.run() called before reset()')
        points = np.empty((max_steps + 2, 2))
        points[0] = self._p
        if self.status is not StepStatus.RUNNING:
            return points, 1
        if self._compiled:
            n = _st_rollout(points, *self._kernel_args(), int(max_steps))
        else:
            n = 1
            for _ in range(int(max_steps)):
                self._python_step()
                points[n] = self._state[0:2]
                n += 1
                if self._ist[_REACHED]:
                    break
        self._steps = int(self._ist[_STEPS])
        self._sync()
        return points, n

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """``d_learned`` (p_hat - p), ``d_goal``, ``direction`` (the one followed)."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        steps, fallbacks, inferences = (int(v) for v in self._ist[:3])
        out = {'fallbacks': fallbacks, 'model_steps': steps, 'inferences': inferences,
               'fallback_rate': fallbacks / steps if steps else 0.0}
        if self.config.search_deg > 0:  # steps the search found after a refused prediction
            out['searches'] = int(self._ist[_SEARCHES])
        return out


class ModelStepperPlanner(StepperPlanner):
    """A reactive planner whose stepper consults the ST-Transformer: the model is loaded once
    per planner (not per ``plan()``), and a missing weights file fails here, clearly."""

    stepper_type: ClassVar[type]

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._predictor = predictor_for(self.config)

    def make_stepper(self) -> Any:
        return self.stepper_type(self.config, self._predictor)


class STTransformerPlanner(ModelStepperPlanner):
    """``st_transformer``: a rollout of :class:`STTransformerStepper` (no safety shield)."""

    name = 'st_transformer'
    Config = STTransformerConfig
    stepper_type = STTransformerStepper

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        # The generic rollout() of the same stepper gives the same path (tested); this one
        # runs the loop compiled.
        stepper = self.make_stepper()
        stepper.reset(terrain, start, goal, seed=seed)
        points, n = stepper.run(self.config.max_steps)
        return finish_rollout(stepper, points, n, stepper.status, goal, self.config.max_steps)
