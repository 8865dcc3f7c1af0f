"""Imitation learning of the ST-Transformer on expert paths (behaviour cloning).

Loss: mean squared error between the model's tanh output and the expert's next waypoint in
the same normalised, goal-aligned coordinates (:func:`.model.encode_inputs`). AdamW with a
cosine learning-rate schedule, a held-back validation split for the per-epoch validation loss.

Determinism: ``torch.manual_seed(seed)``, a seeded shuffling generator, the dataset's own
``numpy`` seed, ``torch.use_deterministic_algorithms(True)`` and a fixed thread count (1 by
default): the same arguments give the same weights file, byte for byte.

Output (``out_dir``): ``st_transformer.pt`` (see :mod:`.weights`) and
``st_transformer.card.json``, the model card: data (seeds, sizes, counts), model config and
size, training settings, losses per epoch, held-out results, wall time, and the weights
file's sha256.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import datetime
import json
import math
import os
from pathlib import Path
import platform
import time
from typing import Any, Callable

import numba
import numpy as np
import torch
from torch import nn

from ..machine import cpu_model
from .dataset import build_dataset, DatasetSpec, Samples
from .model import ModelConfig, STTransformer
from .weights import save_weights

__all__ = ['TrainSpec', 'train_model', 'fit', 'write_card', 'environment']


@dataclass(frozen=True)
class TrainSpec:
    epochs: int = 8
    batch_size: int = 512
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    val_frac: float = 0.05
    threads: int = 1

    def to_dict(self) -> dict:
        return asdict(self)


def _tensors(s: Samples) -> tuple[torch.Tensor, ...]:
    return (torch.from_numpy(s.traj), torch.from_numpy(s.ctx), torch.from_numpy(s.patch),
            torch.from_numpy(s.target))


def _loss(model: STTransformer, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
    traj, ctx, patch, target = batch
    pred = model(traj, ctx, patch if model.cfg.use_terrain else None)
    return nn.functional.mse_loss(pred, target)


def fit(model: STTransformer, train: Samples, val: Samples, spec: TrainSpec,
        progress: Callable[[str, int], Any] | None = None) -> list[dict[str, float]]:
    """Train in place; returns per-epoch ``{'epoch', 'train_loss', 'val_loss'}``.

    ``progress(desc, total)`` returns an object with ``update(n)`` and ``close()`` (a tqdm
    factory), or None for silence.
    """
    torch.manual_seed(spec.seed)
    gen = torch.Generator().manual_seed(spec.seed)
    tr = _tensors(train)
    va = _tensors(val)
    n = len(train)
    steps_per_epoch = max(1, math.ceil(n / spec.batch_size))
    opt = torch.optim.AdamW(model.parameters(), lr=spec.lr, weight_decay=spec.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=spec.lr, total_steps=spec.epochs * steps_per_epoch, pct_start=0.1)
    history = []
    for epoch in range(spec.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        bar = progress(f'epoch {epoch + 1}/{spec.epochs}', steps_per_epoch) if progress else None
        total = 0.0
        for b in range(steps_per_epoch):
            idx = perm[b * spec.batch_size:(b + 1) * spec.batch_size]
            loss = _loss(model, tuple(t[idx] for t in tr))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        model.eval()
        with torch.no_grad():
            vl = 0.0
            for b in range(0, len(val), 4096):
                chunk = tuple(t[b:b + 4096] for t in va)
                vl += float(_loss(model, chunk)) * len(chunk[0])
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


def train_model(out_dir: str | Path, *, model_cfg: ModelConfig | None = None,
                data: DatasetSpec | None = None, spec: TrainSpec | None = None,
                progress: Callable[[str, int], Any] | None = None,
                heldout: Callable[[Path], dict] | None = None) -> dict:
    """Build the data, train, write weights + card into ``out_dir``; returns the card.

    ``heldout(weights_path) -> dict`` (optional) evaluates the written weights; its result is
    stored in the card under ``heldout``.
    """
    t0 = time.perf_counter()
    model_cfg = model_cfg or ModelConfig()
    data = data or DatasetSpec()
    spec = spec or TrainSpec()
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(spec.threads)
    prev_det = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        bar = progress('expert paths (maps)', data.n_maps) if progress else None
        samples = build_dataset(model_cfg, data, progress=bar.update if bar else None)
        if bar is not None:
            bar.close()
        t_data = time.perf_counter() - t0
        train, val = samples.split(spec.val_frac, spec.seed)
        torch.manual_seed(spec.seed)
        model = STTransformer(model_cfg)
        history = fit(model, train, val, spec, progress)
    finally:
        torch.set_num_threads(prev_threads)
        torch.use_deterministic_algorithms(prev_det)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    weights = out / 'st_transformer.pt'
    sha = save_weights(model, weights)
    card: dict[str, Any] = {
        'model': 'ST-Transformer (auv_planner_ros.core.learning.model.STTransformer)',
        'weights_file': weights.name,
        'weights_sha256': sha,
        'weights_bytes': weights.stat().st_size,
        'model_config': model_cfg.to_dict(),
        'parameters': model.n_parameters(),
        'data': {**data.to_dict(), **samples.meta, 'train_samples': len(train),
                 'val_samples': len(val),
                 'evaluation_seeds_excluded': 'seed 0 (default seabed) and 1..20 (held-out)'},
        'training': {**spec.to_dict(), 'loss': 'MSE on tanh output (normalised next waypoint)',
                     'optimizer': 'AdamW + one-cycle cosine LR', 'deterministic': True},
        'losses': history,
        'data_seconds': round(t_data, 1),
        'train_seconds': round(time.perf_counter() - t0 - t_data, 1),
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'environment': environment(spec.threads),
    }
    if heldout is not None:
        card['heldout'] = heldout(weights)
    write_card(out / 'st_transformer.card.json', card)
    return card
