"""The training pipeline: expert data, behaviour cloning, DAgger rounds, weights and card.

1. **Expert data** (:mod:`.dataset`): one sweep task per training map, run by the sweep engine
   (:func:`..core.sweep.run_sweep`: an embedded ``LocalCluster``, an existing scheduler, or
   ``workers=0`` in this process); each task writes its map's samples to
   ``<work>/round0/map_NNNN.npz`` and returns their counts.
2. **Fit** (:func:`..core.learning.train.fit`) from scratch on the samples, maps in index order.
3. **DAgger rounds** (:mod:`.dagger`): with the weights of the previous fit, one sweep task per
   map rolls the model's planners out and labels the visited states; the aggregate of all
   rounds so far is fitted again, starting from the previous weights (``dagger_epochs``, a
   lower peak learning rate).

Determinism: each map's samples depend only on the spec and the map (never on the worker or
the order tasks finish in), the aggregate is assembled in map order, and the fits are seeded,
deterministic and single-threaded by default: same machine + seed + threads, same weights file,
byte for byte. Output (``out_dir``): ``st_transformer.pt`` and ``st_transformer.card.json``.
"""
from __future__ import annotations

from dataclasses import dataclass
import datetime
from pathlib import Path
import shutil
import tempfile
import time
from typing import Any, Callable

import numpy as np
import torch

from .dagger import dagger_map_samples, DaggerSpec
from .dataset import DatasetSpec, expert_map_samples
from ..core.learning.dataset import concat_samples, Samples
from ..core.learning.model import ModelConfig, STTransformer
from ..core.learning.train import environment, fit, TrainSpec, write_card
from ..core.learning.weights import load_model, save_weights
from ..core.sweep import read_results, run_sweep

__all__ = ['PipelineSpec', 'train_pipeline', 'map_task', 'fit_round']


@dataclass(frozen=True)
class PipelineSpec:
    """How the data is generated: sweep engine options and the DAgger rounds' training."""
    workers: int | None = 0          # 0: in this process; None: one per core
    scheduler: str | None = None     # an existing dask scheduler's address
    dagger_epochs: int = 2
    dagger_lr_scale: float = 0.3


def map_task(task: dict) -> dict:
    """One sweep task: a map's samples for one round, written to ``task['file']``."""
    cfg = ModelConfig.from_dict(task['model'])
    spec = DatasetSpec(**{**task['data'], 'sizes': tuple(task['data']['sizes'])})
    if task['round'] == 0:
        s = expert_map_samples(cfg, spec, task['index'])
    else:
        d = task['dagger']
        dagger = DaggerSpec(rounds=d['rounds'], planners=tuple(d['planners']),
                            max_steps=d['max_steps'], every=d['every'])
        s = dagger_map_samples(cfg, spec, dagger, task['index'], task['weights'], task['round'])
    path = Path(task['file'])
    tmp = path.with_suffix('.tmp.npz')
    np.savez(tmp, **s.arrays())
    tmp.replace(path)
    return {'round': task['round'], 'index': task['index'], 'samples': len(s),
            **{k: float(v) for k, v in s.meta.items() if k != 'samples'}}


def _round_samples(work: Path, r: int, base: dict, spec: DatasetSpec, pipe: PipelineSpec,
                   progress: bool) -> tuple[Samples, dict]:
    folder = work / f'round{r}'
    folder.mkdir(parents=True, exist_ok=True)
    tasks = [{**base, 'round': r, 'index': i, 'file': str(folder / f'map_{i:04d}.npz')}
             for i in range(spec.n_maps)]
    summary = run_sweep(tasks, map_task, key=lambda t: f"r{t['round']}-m{t['index']:04d}",
                        out=work / f'round{r}.parquet', scheduler=pipe.scheduler,
                        workers=pipe.workers, progress=progress,
                        desc=f'round {r} maps', log=lambda m: None)
    rows = read_results(work / f'round{r}.parquet')
    errors = [row['error'] for row in rows if row.get('error')]
    if errors:
        raise RuntimeError(f'round {r}: {len(errors)} map task(s) failed, e.g. {errors[0]}')
    parts = []
    for t in tasks:
        with np.load(t['file']) as z:
            parts.append(Samples(z['traj'], z['ctx'], z['patch'], z['target'],
                                 z['bounds'] if 'bounds' in z else None,
                                 succ=z['succ'] if 'succ' in z else None))
    totals: dict[str, float] = {}
    for row in rows:
        for k, v in row.items():
            if k not in ('round', 'index', 'key', 'error', 'host', 'task_wall_s') and \
                    isinstance(v, (int, float)):
                totals[k] = totals.get(k, 0.0) + float(v)
    totals['wall_s'] = round(summary.wall_s, 1)
    totals['workers'] = summary.workers
    return concat_samples(parts), totals


def train_pipeline(out_dir: str | Path, *, model_cfg: ModelConfig | None = None,
                   data: DatasetSpec | None = None, spec: TrainSpec | None = None,
                   dagger: DaggerSpec | None = None, pipe: PipelineSpec | None = None,
                   progress: Callable[[str, int], Any] | None = None,
                   heldout: Callable[[Path], dict] | None = None,
                   work_dir: str | Path | None = None) -> dict:
    """Generate the data, train, run the DAgger rounds, write weights + card; returns the card.

    ``heldout(weights_path) -> dict`` (optional) evaluates the written weights; its result is
    stored in the card under ``heldout``.
    """
    t0 = time.perf_counter()
    model_cfg = model_cfg or ModelConfig()
    data = data or DatasetSpec()
    spec = spec or TrainSpec()
    dagger = dagger or DaggerSpec()
    pipe = pipe or PipelineSpec()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    weights = out / 'st_transformer.pt'
    own_work = work_dir is None
    work = Path(tempfile.mkdtemp(prefix='st-train-')) if own_work else Path(work_dir)
    base = {'model': model_cfg.to_dict(), 'data': {**data.to_dict(), 'sizes': list(data.sizes)},
            'dagger': dagger.to_dict(), 'weights': str(weights)}
    rounds: list[dict] = []
    history: list[dict] = []
    try:
        samples, meta = _round_samples(work, 0, base, data, pipe, progress is not None)
        rounds.append({'round': 0, 'kind': 'expert paths', **meta})
        torch.manual_seed(spec.seed)
        model = STTransformer(model_cfg)
        history += fit_round(model, samples, spec, 0, progress)
        save_weights(model, weights)
        for r in range(1, dagger.rounds + 1):
            new, meta = _round_samples(work, r, base, data, pipe, progress is not None)
            rounds.append({'round': r, 'kind': 'DAgger rollouts of ' +
                           ', '.join(dagger.planners), **meta})
            samples = concat_samples([samples, new])
            model = load_model(weights).train()
            tune = TrainSpec(**{**spec.to_dict(), 'epochs': pipe.dagger_epochs,
                                'lr': spec.lr * pipe.dagger_lr_scale})
            history += fit_round(model, samples, tune, r, progress)
            save_weights(model, weights)
    finally:
        if own_work:
            shutil.rmtree(work, ignore_errors=True)
    sha = save_weights(model, weights)
    card = _card(model, model_cfg, data, spec, dagger, samples, rounds, history, sha, weights,
                 time.perf_counter() - t0)
    if heldout is not None:
        card['heldout'] = heldout(weights)
    write_card(out / 'st_transformer.card.json', card)
    return card


def fit_round(model: STTransformer, samples: Samples, spec: TrainSpec, r: int,
              progress) -> list[dict]:
    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(spec.threads)
    torch.use_deterministic_algorithms(True)
    try:
        train, val = samples.split(spec.val_frac, spec.seed + r)
        hist = fit(model, train, val, spec, progress)
    finally:
        torch.set_num_threads(prev_threads)
        torch.use_deterministic_algorithms(prev_det)
    return [{'round': r, 'samples': len(samples), **h} for h in hist]


_EXPERTS = {
    'field': 'string-pulled descent of the exact cost-to-go (lookahead {look:g} cells)',
    'cone': 'least-collision way within the validity cone (16 moves, aim 8 moves ahead)',
    'combined': 'the exact cost-to-go (lookahead {look:g} cells) where the cone allows its '
                'heading, else the least-collision way within the cone, string-pulled',
}


def _card(model, model_cfg, data, spec, dagger, samples, rounds, history, sha, weights,
          seconds) -> dict:
    return {
        'model': 'ST-Transformer (auv_planner_ros.core.learning.model.STTransformer)',
        'weights_file': weights.name,
        'weights_sha256': sha,
        'weights_bytes': weights.stat().st_size,
        'model_config': model_cfg.to_dict(),
        'parameters': model.n_parameters(),
        'data': {**data.to_dict(), 'samples': len(samples), 'rounds': rounds,
                 'expert': _EXPERTS[data.expert].format(look=data.lookahead) +
                 (f', kept {data.margin:g} cells off unsafe terrain where it can'
                  if data.margin > 0 and data.expert != 'cone' else '') +
                 f', labels within {data.cone_deg:g} deg of the goal direction',
                 'evaluation_seeds_excluded': f'every seed below {data.seed_base}'},
        'dagger': dagger.to_dict(),
        'training': {**spec.to_dict(), 'loss': 'MSE on tanh output (normalised next waypoint)' + (
                         f' + {spec.safety_weight:g} x squared hinge of the heading outside '
                         f'its safe interval shrunk by {spec.safety_margin_deg:g} deg'
                         if spec.safety_weight > 0 else '') + (
                         f' + {spec.angle_weight:g} x absolute heading error (rad)'
                         if spec.angle_weight > 0 else ''),
                     'optimizer': 'AdamW + one-cycle cosine LR', 'deterministic': True},
        'losses': history,
        'train_seconds': round(seconds, 1),
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'environment': environment(spec.threads),
    }
