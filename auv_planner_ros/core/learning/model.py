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

import torch
from torch import nn

from .features import (check_config, CTX_DIM, encode_inputs, goal_frame, ModelConfig,
                       patch_offsets, terrain_side)

__all__ = ['ModelConfig', 'STTransformer', 'encode_inputs', 'goal_frame', 'patch_offsets',
           'CTX_DIM']


class STTransformer(nn.Module):
    """Next waypoint: (traj (B, W, 2), ctx (B, 6), patch (B, C, P, P)) -> (B, 2) in [-1, 1].

    The output is the next waypoint relative to the current one in the goal-aligned frame,
    divided by ``cfg.out_scale`` (see the module docstring and :func:`encode_inputs`).
    """

    def __init__(self, cfg: ModelConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ModelConfig()
        check_config(cfg)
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
            side = terrain_side(cfg)
            self.terrain_proj = nn.Linear(16 * side * side, d)
        layer = nn.TransformerEncoderLayer(d, cfg.n_heads, cfg.ff_dim, cfg.dropout,
                                           activation='gelu', batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, 2)

    def forward(self, traj: torch.Tensor, ctx: torch.Tensor,
                patch: torch.Tensor | None = None) -> torch.Tensor:
        return torch.tanh(self.head(self.encode(traj, ctx, patch)))

    def encode(self, traj: torch.Tensor, ctx: torch.Tensor,
               patch: torch.Tensor | None = None) -> torch.Tensor:
        """The current-position token after the encoder and the final norm, (B, d_model):
        what the output head reads."""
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
        return self.norm(h[:, -1])

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
