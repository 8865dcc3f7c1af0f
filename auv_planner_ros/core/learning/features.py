"""Torch-free half of the ST-Transformer: its config, input features and parameter shapes.

Everything the run-time needs (the planners, the compiled forward of :mod:`.fast`, the weights
reader of :mod:`.weights`) lives here, so a node that plans with shipped weights never imports
torch (about 235 MB of resident memory for nothing at run time). :mod:`.model` re-exports these
names beside the torch module, which is checked against :func:`state_shapes` in the tests.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import math
from typing import Any, Mapping

from numba import njit
import numpy as np

__all__ = ['ModelConfig', 'encode_inputs', 'goal_frame', 'patch_offsets', 'check_config',
           'state_shapes', 'CTX_DIM']

CTX_DIM = 6


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters and input normalisation; stored with the weights."""
    window: int = 12
    d_model: int = 32
    n_heads: int = 4
    n_layers: int = 2
    ff_dim: int = 64
    dropout: float = 0.0
    step: float = 2.0          # cells between training waypoints (the stepper's eta)
    pos_scale: float = 16.0    # cells: window coordinates are divided by this
    ctx_scale: float = 64.0    # cells: context distances are squashed by tanh(d / ctx_scale)
    out_scale: float = 4.0     # cells: |predicted displacement| per axis is at most this
    use_terrain: bool = True
    patch: int = 15            # odd: the patch is centred on the current position
    patch_stride: float = 2.0  # cells between patch samples (covers (patch-1)*stride cells)
    far_stride: float = 6.0    # cells between far-field samples; 0 = no far-field channel
    wide_stride: float = 0.0   # cells between wide-field samples; 0 = no wide-field channel
    context: str = 'start'     # the first context point: the episode's start, or (a hybrid's
    #                            own model) the carrot of its navigation field at the query
    sampling: str = 'nearest'  # terrain samples: the nearest cell, or 'bilinear' (continuous
    #                            in the position, so the input does not jump from cell to cell)

    @property
    def strides(self) -> tuple[float, ...]:
        """Sample spacing of each terrain channel: near, then far and wide where in use."""
        return (self.patch_stride,) + tuple(s for s in (self.far_stride, self.wide_stride)
                                            if s > 0)

    @property
    def channels(self) -> int:
        return len(self.strides)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> 'ModelConfig':
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in d.items() if k in names}
        values.setdefault('far_stride', 0.0)  # files written before the far-field channel
        values.setdefault('wide_stride', 0.0)  # ... and before the wide-field one
        values.setdefault('sampling', 'nearest')  # ... and before bilinear sampling
        return cls(**values)


def goal_frame(p: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Rotation (2, 2) whose columns are the frame axes: x toward the goal, y to its left.

    World vector ``v`` in frame coordinates is ``v @ R``; frame vector ``u`` in world is ``R @ u``.
    At the goal itself the frame is the identity.
    """
    d = np.asarray(goal, dtype=np.float64) - np.asarray(p, dtype=np.float64)
    n = math.hypot(d[0], d[1])
    if n < 1e-9:
        return np.eye(2)
    c, s = d[0] / n, d[1] / n
    return np.array([[c, -s], [s, c]])


def patch_offsets(cfg: ModelConfig) -> np.ndarray:
    """Frame-coordinate offsets (channels*patch*patch, 2) of the terrain samples: per channel
    (near, then far, then wide) row-major (v, u)."""
    h = (cfg.patch - 1) // 2
    out = []
    for stride in cfg.strides:
        ticks = (np.arange(cfg.patch) - h) * stride
        uu, vv = np.meshgrid(ticks, ticks)
        out.append(np.stack([uu.ravel(), vv.ravel()], axis=1))
    return np.concatenate(out)


@njit(cache=True, nogil=True, inline='always')
def _clipped(elevation, tau, r, c):
    """``clip(Z - tau, -0.5, 0.5)`` of cell (r, c); off the grid counts as unsafe (+0.5)."""
    h, w = elevation.shape
    if 0 <= r < h and 0 <= c < w:
        return min(0.5, max(-0.5, elevation[r, c] - tau))
    return 0.5


@njit(cache=True, nogil=True)
def _sample(elevation, tau, x, y, bilinear):
    """The terrain input at the point (x, y): the nearest cell's clipped value, or the bilinear
    interpolation of the four nearest cells' clipped values (cell centres at integers)."""
    if not bilinear:
        return _clipped(elevation, tau, int(math.floor(y + 0.5)), int(math.floor(x + 0.5)))
    r0 = int(math.floor(y))
    c0 = int(math.floor(x))
    fy = y - r0
    fx = x - c0
    top = (1.0 - fx) * _clipped(elevation, tau, r0, c0) + fx * _clipped(elevation, tau, r0, c0 + 1)
    bot = ((1.0 - fx) * _clipped(elevation, tau, r0 + 1, c0)
           + fx * _clipped(elevation, tau, r0 + 1, c0 + 1))
    return (1.0 - fy) * top + fy * bot


@njit(cache=True, nogil=True)
def _encode(window, n_window, start, goal, elevation, tau, offsets, pos_scale, ctx_scale,
            use_terrain, patch, bilinear):
    """Compiled feature assembly (see :func:`encode_inputs`); allocation of four small arrays."""
    k = window.shape[0]
    px = window[k - 1, 0]
    py = window[k - 1, 1]
    dx = goal[0] - px
    dy = goal[1] - py
    n = math.sqrt(dx * dx + dy * dy)
    rot = np.eye(2)
    if n > 1e-9:
        c = dx / n
        s = dy / n
        rot[0, 0] = c
        rot[0, 1] = -s
        rot[1, 0] = s
        rot[1, 1] = c
    traj = np.empty((n_window, 2))
    pad = n_window - k
    for i in range(n_window):
        j = i - pad if i >= pad else 0
        vx = window[j, 0] - px
        vy = window[j, 1] - py
        traj[i, 0] = (vx * rot[0, 0] + vy * rot[1, 0]) / pos_scale
        traj[i, 1] = (vx * rot[0, 1] + vy * rot[1, 1]) / pos_scale
    ctx = np.zeros(6)
    for m in range(2):
        q = start if m == 0 else goal
        vx = q[0] - px
        vy = q[1] - py
        d = math.sqrt(vx * vx + vy * vy)
        if d > 1e-9:
            ctx[3 * m] = (vx * rot[0, 0] + vy * rot[1, 0]) / d
            ctx[3 * m + 1] = (vx * rot[0, 1] + vy * rot[1, 1]) / d
            ctx[3 * m + 2] = math.tanh(d / ctx_scale)
    pp = patch * patch
    n_ch = max(1, offsets.shape[0] // pp)
    out = np.zeros((n_ch, patch, patch))
    if use_terrain:
        for i in range(offsets.shape[0]):
            ox = offsets[i, 0]
            oy = offsets[i, 1]
            x = px + rot[0, 0] * ox + rot[0, 1] * oy
            y = py + rot[1, 0] * ox + rot[1, 1] * oy
            k = i % pp
            out[i // pp, k // patch, k % patch] = _sample(elevation, tau, x, y, bilinear)
    return traj, ctx, out, rot


_NO_TERRAIN = np.zeros((1, 1))


def encode_inputs(cfg: ModelConfig, window: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  elevation: np.ndarray | None = None, tau: float = 0.5,
                  offsets: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """Model inputs for one query: (traj (W, 2), ctx (6,), patch (C, P, P) or None, R (2, 2)).

    ``window``: the most recent positions, oldest first, last = current position; at most
    ``cfg.window`` are used, fewer are front-padded with the oldest. ``R`` maps the model's
    output back to the world: ``p_next = p + cfg.out_scale * R @ y``. float64 throughout.
    """
    w = np.ascontiguousarray(np.asarray(window, dtype=np.float64).reshape(-1, 2)[-cfg.window:])
    use = bool(cfg.use_terrain and elevation is not None)
    off = (patch_offsets(cfg) if offsets is None else offsets) if use else _NO_TERRAIN[:, :0]
    elev = np.ascontiguousarray(elevation, dtype=np.float64) if use else _NO_TERRAIN
    traj, ctx, patch, rot = _encode(
        w, cfg.window, np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64),
        elev, float(tau), np.ascontiguousarray(off, dtype=np.float64), float(cfg.pos_scale),
        float(cfg.ctx_scale), use, cfg.patch, cfg.sampling == 'bilinear')
    return traj, ctx, (patch if use else None), rot


def check_config(cfg: ModelConfig) -> None:
    """Raise ValueError for a config no model can be built from."""
    if cfg.d_model % cfg.n_heads:
        raise ValueError(f'd_model {cfg.d_model} is not divisible by n_heads {cfg.n_heads}')
    if cfg.patch % 2 == 0:
        raise ValueError(f'patch must be odd (centred on the vehicle), got {cfg.patch}')
    if cfg.sampling not in ('nearest', 'bilinear'):
        raise ValueError(f"sampling must be 'nearest' or 'bilinear', got {cfg.sampling!r}")


def terrain_side(cfg: ModelConfig) -> int:
    """Side of the terrain CNN's output map (two stride-2, padding-1 3x3 convolutions)."""
    return (((cfg.patch + 1) // 2) + 1) // 2


def state_shapes(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every tensor in ``STTransformer(cfg).state_dict()``, in its order."""
    check_config(cfg)
    d, ff = cfg.d_model, cfg.ff_dim
    out: dict[str, tuple[int, ...]] = {
        'pos_embed': (1, cfg.window + int(cfg.use_terrain), d),
        'point_embed.weight': (d, 2), 'point_embed.bias': (d,),
        'ctx_embed.0.weight': (d, CTX_DIM), 'ctx_embed.0.bias': (d,),
        'ctx_embed.2.weight': (d, d), 'ctx_embed.2.bias': (d,)}
    if cfg.use_terrain:
        side = terrain_side(cfg)
        out.update({'terrain_cnn.0.weight': (8, cfg.channels, 3, 3), 'terrain_cnn.0.bias': (8,),
                    'terrain_cnn.2.weight': (16, 8, 3, 3), 'terrain_cnn.2.bias': (16,),
                    'terrain_proj.weight': (d, 16 * side * side), 'terrain_proj.bias': (d,)})
    for i in range(cfg.n_layers):
        p = f'encoder.layers.{i}.'
        out.update({p + 'self_attn.in_proj_weight': (3 * d, d),
                    p + 'self_attn.in_proj_bias': (3 * d,),
                    p + 'self_attn.out_proj.weight': (d, d), p + 'self_attn.out_proj.bias': (d,),
                    p + 'linear1.weight': (ff, d), p + 'linear1.bias': (ff,),
                    p + 'linear2.weight': (d, ff), p + 'linear2.bias': (d,),
                    p + 'norm1.weight': (d,), p + 'norm1.bias': (d,),
                    p + 'norm2.weight': (d,), p + 'norm2.bias': (d,)})
    out.update({'norm.weight': (d,), 'norm.bias': (d,), 'head.weight': (2, d), 'head.bias': (2,)})
    return out
