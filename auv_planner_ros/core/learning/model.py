"""The Spatio-Temporal Transformer of the paper (Rais et al., §3.2), small enough for a 1 ms step.

Architecture (what the paper describes, plus a local terrain token):

- **Frame.** Every input is expressed in a *goal-aligned body frame*: origin at the current
  position ``p_t``, x axis pointing at the goal. The model therefore never sees absolute grid
  coordinates, so one set of weights works on any grid size, and it only has to learn the
  deviation from the straight line (rotation invariance for free). The output is rotated back.
- **Waypoint tokens.** The last ``window`` positions (padded at the front with the first
  position while the trajectory is shorter) relative to ``p_t``, divided by ``pos_scale``
  cells; each is embedded by a linear projection plus a learned positional embedding.
- **Context.** ``c = [s, g]`` encoded separately, each point as
  ``[ux, uy, tanh(d / ctx_scale)]`` (unit direction and squashed distance in the same frame;
  the goal's direction is (1, 0) by construction), projected to ``d_model`` and *added* to
  every token, as in the paper.
- **Terrain token (beyond the paper, on by default).** Two ``patch`` x ``patch`` elevation
  patches around ``p_t`` in the same rotated frame, sampled every ``patch_stride`` cells (near
  field, +-14 cells) and every ``far_stride`` cells (far field, +-42 cells: the seabed's
  obstacles are tens to hundreds of cells wide), as ``clip(Z - tau, -0.5, 0.5)`` (off-grid
  counts as unsafe, ``+0.5``); they are the two channels of a small CNN that makes one token
  prepended to the sequence. Subtracting ``tau`` makes the input mean the same thing whatever
  the map's threshold.
- **Encoder.** ``nn.TransformerEncoder`` (pre-norm, GELU), self-attention over the tokens.
- **Output.** The current-position token through a linear head and ``tanh``: the next waypoint
  in normalised coordinates, ``p_hat = p_t + out_scale * R * tanh(.)``, bounded by construction.

Default size: d_model 32, 2 layers, 4 heads, feed-forward 64, window 12, a 15 x 15 patch:
28.5 k parameters (~0.12 MB of float32). The size is set by the control loop: one forward is
~0.2 M multiply-adds, which the compiled forward of :mod:`.fast` runs in about 0.1 ms on
one core (d_model 64 / window 16 costs ~6x more). The feature assembly lives in
:func:`encode_inputs` (compiled, shared by the dataset, so training and inference see
identical features).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import math
from typing import Any, Mapping

from numba import njit
import numpy as np
import torch
from torch import nn

__all__ = ['ModelConfig', 'STTransformer', 'encode_inputs', 'goal_frame', 'patch_offsets',
           'CTX_DIM']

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


@njit(cache=True, nogil=True)
def _encode(window, n_window, start, goal, elevation, tau, offsets, pos_scale, ctx_scale,
            use_terrain, patch):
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
        h, w = elevation.shape
        for i in range(offsets.shape[0]):
            ox = offsets[i, 0]
            oy = offsets[i, 1]
            x = px + rot[0, 0] * ox + rot[0, 1] * oy
            y = py + rot[1, 0] * ox + rot[1, 1] * oy
            r = int(math.floor(y + 0.5))
            cc = int(math.floor(x + 0.5))
            v = 0.5
            if 0 <= r < h and 0 <= cc < w:
                v = min(0.5, max(-0.5, elevation[r, cc] - tau))
            k = i % pp
            out[i // pp, k // patch, k % patch] = v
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
        float(cfg.ctx_scale), use, cfg.patch)
    return traj, ctx, (patch if use else None), rot


class STTransformer(nn.Module):
    """Next waypoint: (traj (B, W, 2), ctx (B, 6), patch (B, C, P, P)) -> (B, 2) in [-1, 1].

    The output is the next waypoint relative to the current one in the goal-aligned frame,
    divided by ``cfg.out_scale`` (see the module docstring and :func:`encode_inputs`).
    """

    def __init__(self, cfg: ModelConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ModelConfig()
        if cfg.d_model % cfg.n_heads:
            raise ValueError(f'd_model {cfg.d_model} is not divisible by n_heads {cfg.n_heads}')
        if cfg.patch % 2 == 0:
            raise ValueError(f'patch must be odd (centred on the vehicle), got {cfg.patch}')
        d = cfg.d_model
        self.point_embed = nn.Linear(2, d)
        self.ctx_embed = nn.Sequential(nn.Linear(CTX_DIM, d), nn.GELU(), nn.Linear(d, d))
        n_tok = cfg.window + (1 if cfg.use_terrain else 0)
        self.pos_embed = nn.Parameter(torch.zeros(1, n_tok, d))
        nn.init.normal_(self.pos_embed, std=0.02)
        if cfg.use_terrain:
            self.terrain_cnn = nn.Sequential(
                nn.Conv2d(cfg.channels, 8, 3, stride=2, padding=1), nn.GELU(),
                nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.GELU(),
                nn.Flatten())
            side = (((cfg.patch + 1) // 2) + 1) // 2
            self.terrain_proj = nn.Linear(16 * side * side, d)
        layer = nn.TransformerEncoderLayer(d, cfg.n_heads, cfg.ff_dim, cfg.dropout,
                                           activation='gelu', batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, 2)

    def forward(self, traj: torch.Tensor, ctx: torch.Tensor,
                patch: torch.Tensor | None = None) -> torch.Tensor:
        tokens = self.point_embed(traj)
        if self.cfg.use_terrain:
            if patch is None:
                raise ValueError('this model takes a terrain patch (cfg.use_terrain)')
            if patch.dim() == 3:
                patch = patch.unsqueeze(1)
            t = self.terrain_proj(self.terrain_cnn(patch)).unsqueeze(1)
            tokens = torch.cat([t, tokens], dim=1)
        tokens = tokens + self.pos_embed + self.ctx_embed(ctx).unsqueeze(1)
        h = self.encoder(tokens)
        return torch.tanh(self.head(self.norm(h[:, -1])))

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
