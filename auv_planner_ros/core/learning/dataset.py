"""Training samples of the ST-Transformer: model inputs and targets, from labelled states.

A *state* is what the planner has when it asks the model: the recent trajectory (oldest first,
last = current position), the episode's start and goal, on one terrain. Its *label* is the
expert's heading there (a world unit vector); the target is the next waypoint ``step`` cells
along it, in the model's normalised goal-aligned coordinates (:func:`.model.encode_inputs`), so
training and inference see identical features. Where the states and labels come from (expert
paths, closed-loop rollouts) is the planner-facing side, :mod:`auv_planner_ros.training`; this
module imports nothing from the planners.

With the terrain's blocked cells, each sample also gets its *safe interval* (``bounds``): the
run of headings around the label, in the goal-aligned frame, whose step of ``step`` cells
passes the unsafe-step test and lies within the planners' 60-degree validity cone -- the
headings a prediction may take without handing the step to the unchecked fallback
(:func:`safe_interval`; ``(-pi, pi)``, no constraint, where the label's own step fails).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

from numba import njit
import numpy as np

from .model import encode_inputs, ModelConfig, patch_offsets
from ..geometry import segment_is_free

__all__ = ['Samples', 'encode_states', 'concat_samples', 'safe_interval', 'CONE_HALF_ANGLE']

CONE_HALF_ANGLE = math.acos(0.5)  # the planners' validity cone (backward_cos 0.5)
_FREE = (-math.pi, math.pi)


@dataclass
class Samples:
    """Model inputs and normalised targets, float32; ``meta`` counts what went in."""
    traj: np.ndarray
    ctx: np.ndarray
    patch: np.ndarray
    target: np.ndarray
    bounds: np.ndarray | None = None  # (n, 2) float32 safe interval, radians (see above)
    meta: dict = field(default_factory=dict)
    # (n,) int64: the index of the episode's next query after sample i, -1 where there is
    # none (the last query, or one left out); None for samples that are not sequences
    succ: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.target)

    @classmethod
    def empty(cls, cfg: ModelConfig) -> 'Samples':
        ch, side = (cfg.channels, cfg.patch) if cfg.use_terrain else (1, 1)
        return cls(np.zeros((0, cfg.window, 2), np.float32), np.zeros((0, 6), np.float32),
                   np.zeros((0, ch, side, side), np.float32), np.zeros((0, 2), np.float32))

    def split(self, frac: float, seed: int) -> tuple['Samples', 'Samples']:
        """(train, validation), shuffled with ``seed``."""
        idx = np.random.default_rng(seed).permutation(len(self))
        k = int(round(len(self) * (1.0 - frac)))
        return self.take(idx[:k]), self.take(idx[k:])

    def take(self, idx: np.ndarray) -> 'Samples':
        """The samples ``idx`` (distinct), successors renumbered; a successor not taken
        becomes -1."""
        idx = np.asarray(idx, dtype=np.int64)
        succ = None
        if self.succ is not None:
            new = np.full(len(self) + 1, -1, dtype=np.int64)  # new[-1]: "no successor"
            new[idx] = np.arange(len(idx))
            succ = new[self.succ[idx]]
        return Samples(self.traj[idx], self.ctx[idx], self.patch[idx], self.target[idx],
                       None if self.bounds is None else self.bounds[idx], self.meta, succ)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {'traj': self.traj, 'ctx': self.ctx, 'patch': self.patch, 'target': self.target}
        if self.bounds is not None:
            out['bounds'] = self.bounds
        if self.succ is not None:
            out['succ'] = self.succ
        return out

    def bounds_or_free(self) -> np.ndarray:
        """``bounds``, or no constraint for every sample when there are none."""
        if self.bounds is not None:
            return self.bounds
        return np.broadcast_to(np.array(_FREE, dtype=np.float32), (len(self), 2)).copy()


def concat_samples(parts: Sequence[Samples], meta: dict | None = None) -> Samples:
    """One sample set from several, in the given order (deterministic aggregation)."""
    parts = [p for p in parts if len(p)]
    if not parts:
        raise ValueError('no samples to concatenate')
    keys = ('traj', 'ctx', 'patch', 'target')
    cat = {k: np.concatenate([p.arrays()[k] for p in parts]) for k in keys}
    if any(p.bounds is not None for p in parts):
        cat['bounds'] = np.concatenate([p.bounds_or_free() for p in parts])
    if any(p.succ is not None for p in parts):
        succ, base = [], 0
        for p in parts:
            s = (np.full(len(p), -1, np.int64) if p.succ is None else
                 np.where(p.succ >= 0, p.succ + base, -1))
            succ.append(s)
            base += len(p)
        cat['succ'] = np.concatenate(succ)
    return Samples(**cat, meta=dict(meta or {}))


@njit(cache=True, nogil=True)
def safe_interval(blocked, px, py, rot, label, step, half, res):
    """(lo, hi): the headings (radians from the goal direction, within ``+-half``) reachable
    from ``label`` in increments of ``res`` whose step of ``step`` cells from (px, py) is
    free; ``(-pi, pi)`` if the label's own step is not."""
    def free(a):
        c = math.cos(a)
        s = math.sin(a)
        x = px + step * (rot[0, 0] * c + rot[0, 1] * s)
        y = py + step * (rot[1, 0] * c + rot[1, 1] * s)
        return segment_is_free(blocked, px, py, x, y)

    if not free(label):
        return -math.pi, math.pi
    lo = label
    while lo - res >= -half and free(lo - res):
        lo -= res
    if lo - res < -half and free(-half):
        lo = -half
    hi = label
    while hi + res <= half and free(hi + res):
        hi += res
    if hi + res > half and free(half):
        hi = half
    return lo, hi


def encode_states(cfg: ModelConfig, elevation: np.ndarray, tau: float,
                  windows: Sequence[np.ndarray], start: np.ndarray, goal: np.ndarray,
                  headings: Sequence[np.ndarray], *, blocked: np.ndarray | None = None,
                  sequence: bool = False) -> Samples:
    """Samples of one episode's states: ``windows[i]`` labelled with unit ``headings[i]``.

    With ``blocked`` (the terrain's unsafe cells, uint8) each sample's safe interval is
    computed too (``Samples.bounds``).

    ``start`` and ``goal`` are one point for every state, or one per state (``(n, 2)``: a
    hybrid's own model reads the carrot of each query as its start and may read the route
    beyond it as its goal, ``ModelConfig.context``).

    With ``sequence`` the states are one episode's consecutive queries, each followed by the
    next (``Samples.succ``: the step-to-step loss of :class:`.train.TrainSpec`).

    A label whose target falls outside the model's tanh range cannot occur: the target is
    ``cfg.step`` cells long and ``cfg.step < cfg.out_scale`` is required.
    """
    if not cfg.step < cfg.out_scale:
        raise ValueError(f'step {cfg.step} must be below out_scale {cfg.out_scale}')
    offsets = patch_offsets(cfg)
    elev = np.ascontiguousarray(elevation, dtype=np.float64)
    n = len(windows)
    traj = np.empty((n, cfg.window, 2), dtype=np.float32)
    ctx = np.empty((n, 6), dtype=np.float32)
    ch, side = (cfg.channels, cfg.patch) if cfg.use_terrain else (1, 1)
    patch = np.zeros((n, ch, side, side), dtype=np.float32)
    target = np.empty((n, 2), dtype=np.float32)
    bounds = None if blocked is None else np.empty((n, 2), dtype=np.float32)
    starts = np.broadcast_to(np.asarray(start, dtype=np.float64), (n, 2))
    goals = np.broadcast_to(np.asarray(goal, dtype=np.float64), (n, 2))
    for i, (w, u) in enumerate(zip(windows, headings)):
        t, c, p, rot = encode_inputs(cfg, w, starts[i], goals[i], elev, tau, offsets)
        traj[i] = t
        ctx[i] = c
        if p is not None:
            patch[i] = p
        target[i] = (cfg.step * np.asarray(u, dtype=np.float64)) @ rot / cfg.out_scale
        if bounds is not None:
            local = np.asarray(u, dtype=np.float64) @ rot
            q = np.asarray(w, dtype=np.float64)[-1]
            bounds[i] = safe_interval(blocked, float(q[0]), float(q[1]), rot,
                                      math.atan2(local[1], local[0]), float(cfg.step),
                                      CONE_HALF_ANGLE, math.radians(2.5))
    succ = None
    if sequence:
        succ = np.arange(1, n + 1, dtype=np.int64)
        succ[-1:] = -1
    return Samples(traj, ctx, patch, target, bounds, succ=succ)
