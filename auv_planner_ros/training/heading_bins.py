"""An experiment: the standalone model with a heading-bin output instead of regression.

The shipped ST-Transformer regresses the next waypoint (MSE). Where the expert may go either
way round an obstacle, regression can learn the mean of the two ways: straight at it. A model
with a heading-bin head cannot: it predicts a distribution over ``bins`` headings across the
label cone (``half_angle_deg`` either side of the goal direction), trained with cross-entropy on
Gaussian-smoothed bins (``sigma`` bins), and the most probable bin's heading is its prediction.

``python -m auv_planner_ros.training.heading_bins`` draws the field expert's samples of
``--maps`` training seabeds (behaviour cloning, no DAgger round), fits both heads on the same
samples (same body, seed, schedule; the regression one through the package's own training
loop), and drives the standalone stepper with each on validation seabeds, paired against
``greedy_heading`` (:func:`.st_pilot.pilot_rows`), each also with the safe-heading search
(``--search-deg``). Measured (docs/learning.md): the bin head is a little better, inside the
regression head's interval and far from the standalone target, so the package keeps regression;
this module is the record of that, and the start should a bin head be taken further. The bin
model runs in torch from Python (a few hundred microseconds a step), not in the compiled step
kernel.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import time
from typing import Sequence

import numpy as np
import torch
from torch import nn

from .dataset import DatasetSpec, expert_samples
from .st_pilot import pilot_rows, print_rows
from .turn_bound import parse_seeds
from ..core.learning.dataset import Samples
from ..core.learning.model import encode_inputs, ModelConfig, STTransformer
from ..core.learning.train import fit, TrainSpec
from ..core.learning.weights import save_weights
from ..core.terrain import Terrain

__all__ = ['BinSpec', 'HeadingBinModel', 'BinPredictor', 'bin_loss', 'soft_bins', 'main']


@dataclass(frozen=True)
class BinSpec:
    bins: int = 23
    half_angle_deg: float = 55.0   # the expert labels' cone
    sigma: float = 1.0             # width of the smoothed target, in bins

    @property
    def centres(self) -> np.ndarray:
        h = math.radians(self.half_angle_deg)
        return np.linspace(-h, h, self.bins)


class HeadingBinModel(STTransformer):
    """The ST-Transformer's body with a head of ``spec.bins`` logits (no tanh)."""

    def __init__(self, cfg: ModelConfig, spec: BinSpec) -> None:
        super().__init__(cfg)
        self.spec = spec
        self.head = nn.Linear(cfg.d_model, spec.bins)

    def forward(self, traj: torch.Tensor, ctx: torch.Tensor,
                patch: torch.Tensor | None = None) -> torch.Tensor:
        return self.head(self.encode(traj, ctx, patch))


def soft_bins(target: torch.Tensor, spec: BinSpec) -> torch.Tensor:
    """(n, bins) target distributions: a Gaussian of ``sigma`` bins around each target's
    heading (in the goal-aligned frame), normalised."""
    c = torch.as_tensor(spec.centres, dtype=target.dtype)
    a = torch.atan2(target[:, 1], target[:, 0])
    d = (a[:, None] - c[None, :]) / float(c[1] - c[0])
    w = torch.exp(-0.5 * (d / spec.sigma) ** 2)
    return w / w.sum(dim=1, keepdim=True)


def bin_loss(model: HeadingBinModel, batch: tuple[torch.Tensor, ...], spec: TrainSpec,
             pairs=None) -> torch.Tensor:
    """Cross-entropy of the logits against :func:`soft_bins` of the regression targets (the
    loss :func:`..core.learning.train.fit` takes in place of its own)."""
    traj, ctx, patch, target = batch[:4]
    logits = model(traj, ctx, patch if model.cfg.use_terrain else None)
    return -(soft_bins(target, model.spec) * torch.log_softmax(logits, dim=1)).sum(1).mean()


class BinPredictor:
    """The predictor interface (``cfg``, ``bind``, ``predict``) over a bin model: the most
    probable bin's heading, ``step`` cells on."""

    def __init__(self, model: HeadingBinModel, step: float = 2.0) -> None:
        self.model = model.eval()
        self.cfg = model.cfg
        self.step = float(step)
        self._elevation: np.ndarray | None = None
        self._tau = 0.5

    def bind(self, terrain: Terrain) -> None:
        self._elevation = np.ascontiguousarray(terrain.elevation, dtype=np.float64)
        self._tau = float(terrain.tau)

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        traj, ctx, patch, rot = encode_inputs(self.cfg, window, start, goal, self._elevation,
                                              self._tau)
        with torch.no_grad():
            logits = self.model(*(torch.from_numpy(np.asarray(x, dtype=np.float32)[None])
                                  for x in (traj, ctx, patch)))
        a = float(self.model.spec.centres[int(logits[0].argmax())])
        p = np.asarray(window[-1], dtype=np.float64)
        return p + self.step * (rot @ np.array([math.cos(a), math.sin(a)]))


def train_both(cfg: ModelConfig, samples: Samples, spec: TrainSpec, bins: BinSpec
               ) -> tuple[STTransformer, HeadingBinModel]:
    """The regression model and the bin model, fitted on the same samples and split."""
    torch.set_num_threads(spec.threads)
    train, val = samples.split(spec.val_frac, spec.seed)
    torch.manual_seed(spec.seed)
    reg = STTransformer(cfg)
    fit(reg, train, val, spec)
    torch.manual_seed(spec.seed)
    binned = HeadingBinModel(cfg, bins)
    fit(binned, train, val, spec, loss=bin_loss)
    return reg, binned


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, required=True, help='folder for the regression weights')
    ap.add_argument('--maps', type=int, default=96, help='training seabeds (default 96)')
    ap.add_argument('--epochs', type=int, default=4)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--seeds', default='20001-20020',
                    help='validation seabeds (default 20001-20020)')
    ap.add_argument('--size', type=int, default=992, help='validation seabed size')
    ap.add_argument('--search-deg', type=float, default=10.0,
                    help='the rows with the safe-heading search use this (0: no such rows)')
    args = ap.parse_args(argv)
    if args.maps < 1 or args.epochs < 1:
        ap.error('--maps and --epochs must be at least 1')
    t0 = time.perf_counter()
    cfg = ModelConfig(wide_stride=16.0)
    samples = expert_samples(cfg, DatasetSpec(n_maps=args.maps, seed=args.seed))
    reg, binned = train_both(cfg, samples, TrainSpec(epochs=args.epochs, seed=args.seed),
                             BinSpec())
    args.out.mkdir(parents=True, exist_ok=True)
    weights = args.out / 'regression.pt'
    save_weights(reg, weights)
    print(f'{len(samples)} samples, both heads fitted in {time.perf_counter() - t0:.0f} s')
    rows = ['greedy', f'model:{weights}', 'bins']
    if args.search_deg > 0:
        rows += [f'model:{weights}@search_deg={args.search_deg:g}',
                 f'bins@search_deg={args.search_deg:g}']
    res = pilot_rows(parse_seeds(args.seeds), rows, size=args.size,
                     predictors={'bins': BinPredictor(binned)})
    print_rows(res, f'seabeds {args.seeds} at {args.size}^2')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
