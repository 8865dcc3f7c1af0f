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
``info['fallbacks']`` counts them.

``untrained=True`` uses the module's initialisation under ``torch.manual_seed(untrained_seed)``,
the paper's configuration; by default the shipped trained weights are loaded (``weights``
names another file). Inference is the compiled forward of :mod:`..learning.fast`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, ClassVar, Sequence

import numpy as np

from .base import StepOutcome, StepperPlanner, StepStatus
from ..geometry import segment_is_free
from ..learning.weights import Predictor, predictor_for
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
    model_every: int = param(1, 'run the model every this many steps; in between, the last '
                             'accepted prediction (as a displacement) is held, and still '
                             'checked like a fresh one', low=1, high=100)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)


class TrajectoryWindow:
    """The last ``size`` positions, oldest first: a fixed buffer, O(size) per push."""

    __slots__ = ('buf', 'n', 'size')

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self.buf = np.zeros((self.size, 2))
        self.n = 0

    def reset(self, p: Sequence[float]) -> None:
        self.n = 0
        self.push(p)

    def push(self, p: Sequence[float]) -> None:
        b = self.buf
        b[:-1] = b[1:]
        b[-1, 0] = p[0]
        b[-1, 1] = p[1]
        self.n = min(self.n + 1, self.size)

    def replace_last(self, p: Sequence[float]) -> None:
        self.buf[-1, 0] = p[0]
        self.buf[-1, 1] = p[1]

    def view(self) -> np.ndarray:
        return self.buf[self.size - self.n:]


def prediction_ok(p: np.ndarray, p_hat: np.ndarray, goal: np.ndarray, *, min_disp: float,
                  backward_cos: float) -> bool:
    """The paper's validity test of a prediction: finite, not ~zero, not pointing backwards."""
    dx = float(p_hat[0] - p[0])
    dy = float(p_hat[1] - p[1])
    if not (math.isfinite(dx) and math.isfinite(dy)):
        return False
    n = math.hypot(dx, dy)
    if n <= min_disp or n == 0.0:
        return False
    gx = float(goal[0] - p[0])
    gy = float(goal[1] - p[1])
    gn = math.hypot(gx, gy)
    return gn == 0.0 or (dx * gx + dy * gy) / (n * gn) >= backward_cos


class STTransformerStepper:
    """Follows the model's predicted direction with step ``eta`` (the Stepper protocol).

    State: position and velocity (the last step's displacement, cells/step). A supplied
    ``position`` replaces the current one (closed loop on a measured pose).
    """

    def __init__(self, config: STTransformerConfig | None = None,
                 predictor: Predictor | None = None) -> None:
        self.config = cfg = config if config is not None else STTransformerConfig()
        self.predictor = predictor if predictor is not None else predictor_for(cfg)
        self.step_size = float(cfg.eta)
        self._window = TrajectoryWindow(self.predictor.cfg.window)
        self._terrain: Terrain | None = None
        self._status = StepStatus.RUNNING
        self._p = np.zeros(2)
        self._v = np.zeros(2)
        self._start = np.zeros(2)
        self._goal = np.zeros(2)
        self._forces: dict[str, np.ndarray] = {}
        self._steps = self._fallbacks = 0

    def reset(self, terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
              seed: int = 0) -> None:
        self._terrain = terrain
        self._blocked = terrain.unsafe_u8
        self.predictor.bind(terrain)
        self._start = np.array(start, dtype=np.float64).reshape(2)
        self._goal = np.array(goal, dtype=np.float64).reshape(2)
        self._p = self._start.copy()
        self._v = np.zeros(2)
        self._window.reset(self._p)
        self._steps = self._fallbacks = self._inferences = 0
        self._held: np.ndarray | None = None
        self._forces = {}
        self._status = (StepStatus.REACHED if np.hypot(*(self._goal - self._p))
                        <= self.config.goal_reach else StepStatus.RUNNING)

    def step(self, position: Sequence[float] | None = None,
             velocity: Sequence[float] | None = None) -> StepOutcome:
        if self._terrain is None:
            raise RuntimeError('STTransformerStepper.step() called before reset()')
        if position is not None:
            self._p = np.array(position, dtype=np.float64).reshape(2)
            self._window.replace_last(self._p)
        if velocity is not None:
            self._v = np.array(velocity, dtype=np.float64).reshape(2)
        if self._status is not StepStatus.RUNNING:
            return StepOutcome(self._p.copy(), self._v.copy(), self._status, self._forces)
        cfg = self.config
        p, g = self._p, self._goal
        to_goal = g - p
        dist = math.hypot(to_goal[0], to_goal[1])
        d_goal = to_goal / dist if dist > 0 else np.zeros(2)
        if dist <= cfg.eta:
            new = g.copy()
            d_learned = d_goal
            used = d_goal
        else:
            every = cfg.model_every
            if every > 1 and self._held is not None and self._steps % every:
                p_hat = p + self._held
            else:
                self._inferences += 1
                p_hat = self.predictor.predict(self._window.view(), self._start, g)
            d_learned = p_hat - p
            self._held = None
            ok = prediction_ok(p, p_hat, g, min_disp=cfg.min_displacement,
                               backward_cos=cfg.backward_cos)
            if ok:
                self._held = d_learned
                used = d_learned / math.hypot(d_learned[0], d_learned[1])
                new = p + cfg.eta * used
                if cfg.fallback_on_unsafe and not segment_is_free(
                        self._blocked, p[0], p[1], new[0], new[1]):
                    # Entering unsafe terrain is refused; once inside (after a fallback), a
                    # predicted step that ends on a safe cell is the way out, so it is kept.
                    ok = self._terrain.is_safe_point(new) and not self._terrain.is_safe_point(p)
            if not ok:
                self._held = None
                self._fallbacks += 1
                used = d_goal
                new = p + cfg.eta * used
        new[0] = min(max(new[0], 0.0), self._terrain.width - 1.0)
        new[1] = min(max(new[1], 0.0), self._terrain.height - 1.0)
        self._v = new - p
        self._p = new
        self._window.push(new)
        self._steps += 1
        if math.hypot(g[0] - new[0], g[1] - new[1]) <= cfg.goal_reach:
            self._status = StepStatus.REACHED
        self._forces = {'d_learned': np.asarray(d_learned, dtype=np.float64), 'd_goal': d_goal,
                        'direction': used}
        return StepOutcome(new.copy(), self._v.copy(), self._status, self._forces)

    @property
    def status(self) -> StepStatus:
        return self._status

    @property
    def position(self) -> np.ndarray:
        return self._p.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._v.copy()

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """``d_learned`` (p_hat - p), ``d_goal``, ``direction`` (the one followed)."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {'fallbacks': self._fallbacks, 'model_steps': self._steps,
                'inferences': self._inferences,
                'fallback_rate': self._fallbacks / self._steps if self._steps else 0.0}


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
