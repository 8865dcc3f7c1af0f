"""Imitation learning of the ST-Transformer on expert paths (behaviour cloning).

Loss: mean squared error between the model's tanh output and the expert's next waypoint in
the same normalised, goal-aligned coordinates (:func:`.model.encode_inputs`); with
``safety_weight`` > 0 plus that weight times the mean squared hinge of the predicted heading
outside its sample's safe interval shrunk by ``safety_margin_deg`` (at most to its middle;
:func:`.dataset.safe_interval`): a heading there would hand the step to the planner's unchecked
fallback, so the error the model keeps should lie inside the interval, not across it; with
``angle_weight`` > 0 plus that weight times the mean absolute heading error (radians): the
stepper follows only the heading, and a squared error's shrinkage toward the mean heading makes
the model turn too little round an obstacle (the median error of an absolute loss does not
shrink so); with ``delta_weight`` > 0 (samples with successors, :attr:`.dataset.Samples.succ`)
plus that weight times the mean squared *change* of the error from one query of an episode to
the next: a controller that follows the prediction every step turns with its step-to-step
changes, so an error that jitters from query to query adds turning where a steady one of the
same size does not. AdamW with a
cosine learning-rate schedule, a held-back validation split for the per-epoch validation loss.

Determinism: ``torch.manual_seed(seed)``, a seeded shuffling generator, the dataset's own
``numpy`` seed, ``torch.use_deterministic_algorithms(True)`` and a fixed thread count (1 by
default): the same arguments give the same weights file, byte for byte.

The data and the pipeline around this loop (expert labels, DAgger rounds, the card) are the
planner-facing side: :mod:`auv_planner_ros.training.pipeline`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import json
import math
import os
from pathlib import Path
import platform
import shlex
from typing import Any, Callable, Sequence

import numba
import numpy as np
import torch
from torch import nn

from .dataset import Samples
from .model import STTransformer
from ..machine import cpu_model

__all__ = ['TrainSpec', 'fit', 'write_card', 'record_command', 'environment']


@dataclass(frozen=True)
class TrainSpec:
    epochs: int = 8
    batch_size: int = 512
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    val_frac: float = 0.05
    threads: int = 1
    safety_weight: float = 0.0      # weight of the safe-interval hinge (0: MSE only)
    safety_margin_deg: float = 10.0
    angle_weight: float = 0.0       # weight of the absolute heading error (radians)
    delta_weight: float = 0.0       # weight of the step-to-step change of the error

    def to_dict(self) -> dict:
        return asdict(self)


def _tensors(s: Samples, spec: TrainSpec) -> tuple[torch.Tensor, ...]:
    out = (torch.from_numpy(s.traj), torch.from_numpy(s.ctx), torch.from_numpy(s.patch),
           torch.from_numpy(s.target))
    if spec.safety_weight > 0:
        out += (torch.from_numpy(s.bounds_or_free()),)
    return out


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def _loss(model: STTransformer, batch: tuple[torch.Tensor, ...], spec: TrainSpec,
          succ: tuple[torch.Tensor, ...] | None = None) -> torch.Tensor:
    """The loss of ``batch``; ``succ``, the batch's samples that have a successor (their
    positions in the batch, then the successors' inputs and targets), adds the step-to-step
    term."""
    traj, ctx, patch, target = batch[:4]
    n = len(target)
    if succ is not None and len(succ[0]):
        traj, ctx, patch = (torch.cat([a, b]) for a, b in zip((traj, ctx, patch), succ[1:4]))
    out = model(traj, ctx, patch if model.cfg.use_terrain else None)
    pred = out[:n]
    loss = nn.functional.mse_loss(pred, target)
    if succ is not None and len(succ[0]):
        change = (out[n:] - succ[4]) - (pred[succ[0]] - target[succ[0]])
        loss = loss + spec.delta_weight * (change * change).sum(dim=1).mean()
    if spec.angle_weight > 0:
        err = _wrap(torch.atan2(pred[:, 1], pred[:, 0]) - torch.atan2(target[:, 1], target[:, 0]))
        loss = loss + spec.angle_weight * err.abs().mean()
    if len(batch) > 4:
        lo, hi = batch[4][:, 0], batch[4][:, 1]
        m = torch.clamp(0.5 * (hi - lo), max=math.radians(spec.safety_margin_deg))
        a = torch.atan2(pred[:, 1], pred[:, 0])
        out = torch.relu(lo + m - a) + torch.relu(a - (hi - m))
        loss = loss + spec.safety_weight * (out * out).mean()
    return loss


def fit(model: STTransformer, train: Samples, val: Samples, spec: TrainSpec,
        progress: Callable[[str, int], Any] | None = None,
        loss: Callable[..., torch.Tensor] | None = None) -> list[dict[str, float]]:
    """Train in place; returns per-epoch ``{'epoch', 'train_loss', 'val_loss'}``.

    ``progress(desc, total)`` returns an object with ``update(n)`` and ``close()`` (a tqdm
    factory), or None for silence. ``loss(model, batch, spec, pairs=None)`` replaces the
    regression loss (a model with another output head brings its own).
    """
    loss_of = _loss if loss is None else loss
    torch.manual_seed(spec.seed)
    gen = torch.Generator().manual_seed(spec.seed)
    tr = _tensors(train, spec)
    va = _tensors(val, spec)
    n = len(train)
    steps_per_epoch = max(1, math.ceil(n / spec.batch_size))
    opt = torch.optim.AdamW(model.parameters(), lr=spec.lr, weight_decay=spec.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=spec.lr, total_steps=spec.epochs * steps_per_epoch, pct_start=0.1)
    history = []
    succ = None
    if spec.delta_weight > 0:
        if train.succ is None:
            raise ValueError('delta_weight needs samples with successors (Samples.succ)')
        succ = torch.from_numpy(train.succ)
    for epoch in range(spec.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        bar = progress(f'epoch {epoch + 1}/{spec.epochs}', steps_per_epoch) if progress else None
        total = 0.0
        for b in range(steps_per_epoch):
            idx = perm[b * spec.batch_size:(b + 1) * spec.batch_size]
            pairs = None
            if succ is not None:
                nxt = succ[idx]
                has = torch.nonzero(nxt >= 0).flatten()
                pairs = (has,) + tuple(t[nxt[has]] for t in tr[:4])
            value = loss_of(model, tuple(t[idx] for t in tr), spec, pairs)
            opt.zero_grad(set_to_none=True)
            value.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            total += float(value.detach()) * len(idx)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        model.eval()
        with torch.no_grad():
            vl = 0.0
            for b in range(0, len(val), 4096):
                chunk = tuple(t[b:b + 4096] for t in va)
                vl += float(loss_of(model, chunk, spec)) * len(chunk[0])
        history.append({'epoch': epoch + 1, 'train_loss': total / n,
                        'val_loss': vl / max(1, len(val))})
    model.eval()
    return history


def environment(threads: int) -> dict[str, Any]:
    """What the weights depend on besides the seed: CPU, torch threads, library versions
    (same machine + seed + threads gives byte-identical weights)."""
    return {'cpu': cpu_model(), 'cpu_count': os.cpu_count(), 'torch_threads': int(threads),
            'torch': torch.__version__, 'numpy': np.__version__, 'numba': numba.__version__,
            'python': platform.python_version(), 'machine': platform.machine()}


def write_card(path: Path, card: dict) -> None:
    path.write_text(json.dumps(card, indent=2, sort_keys=False) + '\n')


def record_command(path: Path, words: Sequence[str]) -> None:
    """Store the command line that trained a card's weights as its ``command``."""
    card = json.loads(Path(path).read_text())
    card['command'] = shlex.join(str(w) for w in words)
    write_card(Path(path), card)
