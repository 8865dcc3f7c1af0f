"""Artificial potential field (APF): the paper's reactive control law, as a stepper.

Reference: the paper's §3.1 (seed text, "Artificial Potential Field") and §3.4 ("Long-Scenario
Adaptation"); the method itself goes back to O. Khatib, "Real-time obstacle avoidance for
manipulators and mobile robots", IJRR 5(1), 1986.

The law, exactly as the paper writes it (cell units, ``p = (x, y)``)::

    F_att = g - p                                 (scaled by att_gain_far while |g - p| > d_th)
    F_rep = grad Z(p)                             (scaled by rep_gain_above_tau where Z > tau)
    F_APF = lambda_att F_att - lambda_rep F_rep
    v    <- beta v + (1 - beta) F_APF / |F_APF|
    p    <- p + eta v

plus §3.4's stagnation detection: when the variance of the last ``stagnation_window``
positions falls below ``stagnation_var``, the position gets a random kick of ``perturbation``
cells (seeded, reproducible); after ``max_perturbations`` kicks the stepper reports STUCK.

Why plain APF collides (kept on purpose, this is the honest baseline): F_att grows linearly
with the distance to the goal (hundreds of cells here) while the seabed gradient is ~1e-2 per
cell, and F_APF is normalised before it drives the motion. Far from the goal the attraction
therefore dominates the direction completely and the vehicle runs nearly straight through
high terrain; repulsion only matters within roughly ``lambda_rep * |grad Z| / lambda_att``
cells of the goal. Raising ``lambda_rep`` moves that radius but not the mechanism: on the
default seabed, lambda_rep from 100 to 1000 leaves the collision rates where they are, and from
about 300 on the vehicle settles in an equilibrium a few cells short of some goals (the classic
"goal non-reachable with obstacles nearby" of APF), which the kicks do not cure; hence the
default 200. The guided planners (``guided_apf``) attract to a look-ahead point a few cells
ahead on a global path instead, which keeps the two terms comparable.

The force terms are small pure functions (``attraction``, ``repulsion``, ``apf_force``,
``momentum_update``, ``StagnationDetector``, ``PerturbationKicks``) that other control laws
(the hybrid APF + ST-Transformer) import; their names and signatures are stable. They take a
``cfg`` that is an :class:`APFConfig` or any object with the attributes they read (listed per
function).

Internally a step is one call of a compiled kernel built from the same compiled force terms
the public functions wrap (``attraction_xy``, ``repulsion_xy``), so it allocates only its
outputs.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Sequence

from numba import njit
import numpy as np

from .base import StepperPlanner, StepStatus
from .stepping import SteppingLaw
from ..geometry import bilinear_cell
from ..params import param
from ..terrain import Terrain

__all__ = ['APFConfig', 'attraction', 'repulsion', 'apf_force', 'momentum_update',
           'StagnationDetector', 'PerturbationKicks', 'RepulsionField', 'attraction_xy',
           'gradient_cell', 'gradient_source', 'repulsion_xy', 'step_record', 'APFStepper',
           'APFPlanner']


@dataclass(frozen=True)
class APFConfig:
    """Parameters of the paper's APF (§3.1, §3.4). The paper gives no values; these defaults
    are ours, chosen for the normalised 992 x 992 seabed (|grad Z| ~ 0.015 per cell)."""

    lambda_att: float = param(1.0, 'lambda_att: weight of the attraction F_att = g - p',
                              low=0.0)
    lambda_rep: float = param(
        200.0, 'lambda_rep: weight of the repulsion F_rep = grad Z (Z per cell, ~1e-2 on a '
        'seabed, hence the large weight)', low=0.0)
    rep_gain_above_tau: float = param(
        4.0, 'amplification of F_rep where the nearest cell is unsafe (Z > tau)', low=1.0)
    beta: float = param(0.9, 'beta: momentum coefficient of v <- beta v + (1 - beta) F_hat',
                        low=0.0, high=0.999)
    eta: float = param(1.0, 'eta: step size in cells (p <- p + eta v)', low=1e-3, high=50.0)
    d_th: float = param(300.0, 'd_th: goal distance (cells) beyond which the attraction is '
                        'scaled by att_gain_far (long-scenario adaptation)', low=0.0)
    att_gain_far: float = param(2.0, 'attraction gain while |g - p| > d_th', low=1.0)
    stagnation_window: int = param(30, 'number of recent positions whose variance detects '
                                   'stagnation', low=2, high=10000)
    stagnation_var: float = param(1.0, 'stagnation when the positional variance (trace of the '
                                  'covariance, cells^2) of the window falls below this', low=0.0)
    perturbation: float = param(2.0, 'size (cells) of the random kick applied on stagnation',
                                low=0.0)
    max_perturbations: int = param(10, 'kicks allowed per episode; the next stagnation '
                                   'reports STUCK', low=0)
    goal_reach: float = param(1.0, 'distance (cells) to the goal at which the stepper reports '
                              'REACHED', low=1e-3)
    max_steps: int = param(20000, 'step budget of one plan() rollout', low=1)


# --------------------------------------------------------------------------- compiled kernels
@njit(cache=True, nogil=True)
def attraction_xy(px, py, gx, gy, d_th, gain_far):
    """F_att at (px, py) towards (gx, gy) as two floats, compiled (see :func:`attraction`)."""
    ax = gx - px
    ay = gy - py
    if math.hypot(ax, ay) > d_th:
        return gain_far * ax, gain_far * ay
    return ax, ay


def gradient_source(terrain: Terrain) -> tuple[np.ndarray, np.ndarray | None]:
    """What the laws hand :func:`repulsion_xy` for grad Z: ``(elevation, None)``, or for a
    terrain made from an OccupancyGrid's codes ``(codes, table)`` (``Terrain.elevation_codes``:
    the same float32 elevations, read through the 256-entry table, so the laws never build the
    float32 elevation grid, 67 MB at 4096^2). The central differences are taken at the cells a
    lookup reads (:func:`gradient_cell`), so no gradient grid is held either."""
    codes = terrain.elevation_codes
    if codes is not None:
        return codes
    return terrain.elevation, None


class RepulsionField:
    """grad Z of a terrain, bilinear at any point, amplified where the nearest cell is unsafe.

    Holds references to the terrain's arrays, so building one costs nothing; a lookup is one
    call of the compiled :func:`repulsion_xy`. ``at(x, y)`` equals ``Terrain.gradient_at``
    (same clamping at the grid edge), times ``gain`` on unsafe cells.
    """

    __slots__ = ('gx', 'gy', 'unsafe', 'gain')

    def __init__(self, terrain: Terrain, gain: float) -> None:
        self.gx, self.gy = gradient_source(terrain)
        self.unsafe = terrain.unsafe_u8
        self.gain = float(gain)

    def at(self, px: float, py: float) -> tuple[float, float]:
        return repulsion_xy(self.gx, self.gy, self.unsafe, self.gain, px, py)


@njit(cache=True, nogil=True)
def _z(z, table, r, c):
    """Elevation of cell (r, c): ``z`` itself (``table`` None) or ``table[z]`` (codes)."""
    if table is None:
        return z[r, c]
    return table[z[r, c]]


@njit(cache=True, nogil=True)
def gradient_cell(z, r, c, table=None):
    """``np.gradient(Z)`` at cell (r, c) as (dZ/dx, dZ/dy), bit for bit: central differences
    inside, one-sided at the edges, in float32 (a float32 difference, halved in float32, as
    numpy computes it). Z is ``z``, or ``table[z]`` when ``z`` holds uint8 codes."""
    h, w = z.shape
    if c == 0:
        gx = _z(z, table, r, 1) - _z(z, table, r, 0)
    elif c == w - 1:
        gx = _z(z, table, r, c) - _z(z, table, r, c - 1)
    else:
        gx = (_z(z, table, r, c + 1) - _z(z, table, r, c - 1)) / np.float32(2.0)
    if r == 0:
        gy = _z(z, table, 1, c) - _z(z, table, 0, c)
    elif r == h - 1:
        gy = _z(z, table, r, c) - _z(z, table, r - 1, c)
    else:
        gy = (_z(z, table, r + 1, c) - _z(z, table, r - 1, c)) / np.float32(2.0)
    return gx, gy


@njit(cache=True, nogil=True)
def repulsion_xy(gx, gy, unsafe, gain, px, py):
    """F_rep at (px, py) as two floats, compiled (callable from other numba kernels).

    Bilinear (gx, gy) = grad Z, clamped at the grid edge like ``Terrain.gradient_at``, times
    ``gain`` where the nearest cell is unsafe (``unsafe``: ``Terrain.unsafe_u8``). ``gx, gy``
    are :func:`gradient_source`'s pair: the elevation and None, or uint8 codes and their
    256 float32 elevations. The gradient at the four cells is taken from the elevation as
    ``np.gradient`` takes it (:func:`gradient_cell`), the same float32 values a gradient grid
    would hold."""
    # The weights are formed as products, not as currents.bilinear's nested blend: the two
    # orders round differently, and this one is what the APF paths were recorded with.
    x, y, r0, c0, fx, fy = bilinear_cell(gx.shape[0], gx.shape[1], px, py)
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    x00, y00 = gradient_cell(gx, r0, c0, gy)
    x01, y01 = gradient_cell(gx, r0, c0 + 1, gy)
    x10, y10 = gradient_cell(gx, r0 + 1, c0, gy)
    x11, y11 = gradient_cell(gx, r0 + 1, c0 + 1, gy)
    rx = x00 * w00 + x01 * w01 + x10 * w10 + x11 * w11
    ry = y00 * w00 + y01 * w01 + y10 * w10 + y11 * w11
    # Z > tau is judged on the nearest cell, like the unsafe mask and collision_rate.
    if unsafe[int(math.floor(y + 0.5)), int(math.floor(x + 0.5))]:
        return gain * rx, gain * ry
    return rx, ry


# --------------------------------------------------------------------------- public force terms
def attraction(p: Sequence[float], goal: Sequence[float], cfg: Any) -> np.ndarray:
    """F_att = g - p, scaled by ``cfg.att_gain_far`` while ``|g - p| > cfg.d_th`` (§3.4).

    Reads ``cfg.d_th`` and ``cfg.att_gain_far``. Not yet weighted by lambda_att.
    """
    ax, ay = attraction_xy(float(p[0]), float(p[1]), float(goal[0]), float(goal[1]),
                           float(cfg.d_th), float(cfg.att_gain_far))
    return np.array((ax, ay))


def repulsion(terrain: Terrain, p: Sequence[float], cfg: Any) -> np.ndarray:
    """F_rep = grad Z at p (bilinear), times ``cfg.rep_gain_above_tau`` where Z > tau.

    Z > tau means the nearest cell of p is unsafe. Reads ``cfg.rep_gain_above_tau``. Not yet
    weighted by lambda_rep; it points uphill, the law subtracts it.
    """
    rx, ry = RepulsionField(terrain, cfg.rep_gain_above_tau).at(float(p[0]), float(p[1]))
    return np.array((rx, ry))


def apf_force(terrain: Terrain, p: Sequence[float], goal: Sequence[float],
              cfg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F_att, F_rep, F_APF) with F_APF = lambda_att F_att - lambda_rep F_rep.

    Reads ``cfg.lambda_att``, ``cfg.lambda_rep`` and what :func:`attraction` and
    :func:`repulsion` read.
    """
    f_att = attraction(p, goal, cfg)
    f_rep = repulsion(terrain, p, cfg)
    return f_att, f_rep, cfg.lambda_att * f_att - cfg.lambda_rep * f_rep


def momentum_update(v: Sequence[float], direction: Sequence[float], beta: float) -> np.ndarray:
    """v <- beta v + (1 - beta) d_hat, with d_hat = direction / |direction| (0 when it is 0)."""
    dx, dy = float(direction[0]), float(direction[1])
    n = math.hypot(dx, dy)
    if n > 0.0:
        dx /= n
        dy /= n
    else:
        dx = dy = 0.0
    return np.array((beta * float(v[0]) + (1.0 - beta) * dx,
                     beta * float(v[1]) + (1.0 - beta) * dy))


class StagnationDetector:
    """Fires when the variance of the last ``window`` positions drops below ``var_threshold``.

    The variance is the trace of the positions' covariance (mean squared distance to their
    centroid), in cells^2, kept as running sums so a push is O(1). Coordinates are taken
    relative to the first position after a reset, which keeps the sums small and exact enough.
    After firing it clears itself, so it fires again only after a fresh full window.
    """

    __slots__ = ('window', 'var_threshold', '_bx', '_by', '_i', '_n', '_ox', '_oy',
                 '_sx', '_sy', '_sq')

    def __init__(self, window: int, var_threshold: float) -> None:
        if window < 2:
            raise ValueError(f'stagnation window must be at least 2, got {window}')
        self.window = int(window)
        self.var_threshold = float(var_threshold)
        self._bx = [0.0] * self.window
        self._by = [0.0] * self.window
        self.reset()

    def reset(self) -> None:
        """Forget every position."""
        self._i = 0
        self._n = 0
        self._ox = self._oy = 0.0
        self._sx = self._sy = self._sq = 0.0

    @property
    def variance(self) -> float:
        """Current variance of the buffered positions (cells^2); inf until the window is full."""
        if self._n < self.window:
            return math.inf
        n = self._n
        mx = self._sx / n
        my = self._sy / n
        return max(self._sq / n - mx * mx - my * my, 0.0)

    def push(self, p: Sequence[float]) -> bool:
        """Add a position; True when the full window's variance is below the threshold."""
        return self.push_xy(float(p[0]), float(p[1]))

    def push_xy(self, x: float, y: float) -> bool:
        if self._n == 0:
            self._ox, self._oy = x, y
        dx = x - self._ox
        dy = y - self._oy
        i = self._i
        if self._n == self.window:
            ox, oy = self._bx[i], self._by[i]
            self._sx -= ox
            self._sy -= oy
            self._sq -= ox * ox + oy * oy
        else:
            self._n += 1
        self._bx[i] = dx
        self._by[i] = dy
        self._sx += dx
        self._sy += dy
        self._sq += dx * dx + dy * dy
        self._i = i + 1 if i + 1 < self.window else 0
        if self._n == self.window and self.variance < self.var_threshold:
            self.reset()
            return True
        return False


class PerturbationKicks:
    """§3.4's way out of a stagnation: a random kick of ``size`` cells in a seeded direction,
    at most ``limit`` per episode (then the law is stuck)."""

    __slots__ = ('size', 'limit', 'count', '_rng')

    def __init__(self, size: float, limit: int) -> None:
        self.size = float(size)
        self.limit = int(limit)
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.count = 0
        self._rng = np.random.default_rng(seed)

    def next(self) -> tuple[float, float] | None:
        """The next kick (dx, dy); None once ``limit`` kicks are spent."""
        if self.count >= self.limit:
            return None
        self.count += 1
        a = self._rng.uniform(0.0, 2.0 * math.pi)
        return self.size * math.cos(a), self.size * math.sin(a)


# --------------------------------------------------------------------------- stepper
@njit(cache=True, nogil=True)
def _apf_step(grad_x, grad_y, unsafe, state, params):
    """The law of one step; updates ``state`` = [x, y, wx, wy, goal x, goal y] in place.

    ``params`` = [lambda_att, lambda_rep, rep_gain_above_tau, beta, eta, d_th, att_gain_far].
    Returns [x, y, wx, wy, f_att, f_rep, f_apf] (10 floats), w = eta v in cells/step.
    """
    x = state[0]
    y = state[1]
    ax, ay = attraction_xy(x, y, state[4], state[5], params[5], params[6])
    rx, ry = repulsion_xy(grad_x, grad_y, unsafe, params[2], x, y)
    fx = params[0] * ax - params[1] * rx
    fy = params[0] * ay - params[1] * ry
    # v <- beta v + (1 - beta) F_hat, carried as w = eta v so that p <- p + w.
    n = math.hypot(fx, fy)
    k = (1.0 - params[3]) * params[4] / n if n > 0.0 else 0.0
    wx = params[3] * state[2] + k * fx
    wy = params[3] * state[3] + k * fy
    h, w = unsafe.shape
    x = min(max(x + wx, 0.0), w - 1.0)
    y = min(max(y + wy, 0.0), h - 1.0)
    return step_record(state, 10, x, y, wx, wy, ax, ay, rx, ry, fx, fy)


@njit(cache=True, nogil=True)
def step_record(state, size, x, y, wx, wy, ax, ay, rx, ry, fx, fy):
    """The end of an APF step kernel: the new position and w into ``state[0:4]``, and a fresh
    record of ``size`` (>= 10) floats [x, y, wx, wy, F_att, F_rep, F_APF, <the caller's>]."""
    state[0] = x
    state[1] = y
    state[2] = wx
    state[3] = wy
    out = np.empty(size)
    out[0] = x
    out[1] = y
    out[2] = wx
    out[3] = wy
    out[4] = ax
    out[5] = ay
    out[6] = rx
    out[7] = ry
    out[8] = fx
    out[9] = fy
    return out


class APFStepper(SteppingLaw):
    """The paper's APF law advanced one step at a time (the :class:`Stepper` protocol).

    State: position p (cells) and velocity ``eta * v`` (cells/step, the displacement of the
    last step; kept in this form so that feeding a step's outputs back in is exact), then the
    goal: the compiled kernel's state vector. Positions are clamped to the grid. Status:
    REACHED once within ``goal_reach`` of the goal (RUNNING again if a supplied position is
    farther), STUCK when stagnation recurs after ``max_perturbations`` kicks. The law is one
    compiled call; stagnation and the seeded kicks stay in Python.
    """

    state_size = 6  # [x, y, wx, wy, goal x, goal y], as _apf_step reads it

    def __init__(self, config: APFConfig | None = None) -> None:
        super().__init__()
        self.config = c = config if config is not None else APFConfig()
        self.step_size = float(c.eta)
        self._params = np.array([c.lambda_att, c.lambda_rep, c.rep_gain_above_tau, c.beta,
                                 c.eta, c.d_th, c.att_gain_far])
        self._stag = StagnationDetector(c.stagnation_window, c.stagnation_var)
        self._kicks = PerturbationKicks(c.perturbation, c.max_perturbations)
        self._stagnations = 0

    def _begin(self, terrain: Terrain, seed: int) -> None:
        self._grad_x, self._grad_y = gradient_source(terrain)
        self._unsafe = terrain.unsafe_u8
        self._xmax = terrain.width - 1.0
        self._ymax = terrain.height - 1.0
        self._state[4:6] = self._goal
        self._kicks.reset(seed)
        self._stag.reset()
        self._stagnations = 0
        if self._at_goal():
            self._status = StepStatus.REACHED

    def _at_goal(self) -> bool:
        st = self._state
        return math.hypot(st[4] - st[0], st[5] - st[1]) <= self.config.goal_reach

    def _on_position(self, moved: bool) -> None:
        self._resume_if_off_goal()  # moved away from the goal again

    def _advance(self) -> None:
        st = self._state
        out = _apf_step(self._grad_x, self._grad_y, self._unsafe, st, self._params)
        if self._at_goal():
            self._status = StepStatus.REACHED
        elif self._stag.push_xy(out[0], out[1]):
            self._stagnations += 1
            kick = self._kicks.next()
            if kick is None:
                self._status = StepStatus.STUCK
            else:
                st[0] = min(max(out[0] + kick[0], 0.0), self._xmax)
                st[1] = min(max(out[1] + kick[1], 0.0), self._ymax)
        # One fresh buffer per step, handed out as views: the caller may keep them.
        self._forces = {'f_att': out[4:6], 'f_rep': out[6:8], 'f_apf': out[8:10]}

    @property
    def last_forces(self) -> dict[str, np.ndarray]:
        """``f_att``, ``f_rep``, ``f_apf`` of the last step (empty before the first)."""
        return self._forces

    def stats(self) -> dict[str, Any]:
        return {'perturbations': self._kicks.count, 'stagnations': self._stagnations,
                'apf_steps': self._steps}


class APFPlanner(StepperPlanner):
    """``apf``: the paper's standalone APF, a rollout of :class:`APFStepper`.

    The honest baseline: it does not check collisions (it may cross unsafe terrain) and it
    reports failure when trapped (STUCK) or out of steps.
    """

    name = 'apf'
    Config = APFConfig

    def make_stepper(self) -> APFStepper:
        return APFStepper(self.config)
