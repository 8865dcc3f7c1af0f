"""The hybrid's own model: the heading of the law's own smoothed path, learned by DAgger.

The oracles (:mod:`.oracle`) show which learned term can help the hybrid: not a direction
blended into ``d_final`` nor a learned carrot, but a *residual* (``learned_role='residual'``):
the learned direction is the heading the vehicle should take, and the law turns its own blend
(after momentum) onto it as far as ``w2`` allows. With the heading of pure pursuit along the
``w2=0`` hybrid's own path, string-pulled (:class:`.oracle.Pursuit`: the law's own future
without its wiggles), that oracle roughly halves the turning at a slightly shorter length.

This module trains a model to give that heading from what the law has at the query: the recent
trajectory, the navigation field's carrot (the first context point) and where the field leads
beyond it (``ModelConfig.context = 'carrot+route'``; ``'carrot'`` reads the goal instead), and
the terrain around the vehicle. Data, per training map (seeds from
:data:`.dataset.TRAIN_SEED_BASE`, never an evaluation seed) and start/goal pair
(:func:`.dataset.map_pairs`): round 0 records the states the residual hybrid visits with the
oracle in the model's place, each labelled with the oracle's heading; every DAgger round (Ross,
Gordon & Bagnell 2011) rolls the residual hybrid out with the current model and labels the
states *it* visits with the oracle's heading there. The fits are
:func:`..core.learning.train.fit` (seeded, single-threaded, deterministic).

Two oracles (``HybridDataSpec.label``): ``preview`` (the default), pursuit along where the law
alone would go *from the visited state* (:class:`.oracle.Preview`: ``preview_steps`` steps of
the ``w2=0`` law simulated from the stepper's state, string-pulled), a function of the state;
and ``reference``, pursuit along the episode's ``w2=0`` rollout (:class:`.oracle.Pursuit`),
whose label off that path pulls the vehicle back to it, so it depends on where an earlier
rollout went. The preview costs ~50 law steps per query, too much for the control loop: the
model amortises it into one forward pass.

``python -m auv_planner_ros.training.hybrid_model --out DIR --seed S --workers 2`` trains what
ships: an *ensemble* of three models, training seeds ``3 S``, ``3 S + 1``, ``3 S + 2`` (each
:func:`train_hybrid_model`, into ``DIR/members/seed-N``, ``--workers`` at a time; a member
already trained there with the same options is kept), written as one weights file
(:func:`..core.learning.weights.save_ensemble`: the mean of the members' predicted
displacements) ``DIR/hybrid_residual.pt``, its card listing the members' cards. The mean of
several models' headings errs less from query to query than one model does, and every such
error is a turn. ``--members 1`` trains one model of seed ``S`` into ``DIR``.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, replace
import datetime
from pathlib import Path
import sys
import time
from typing import Any, Sequence

import numpy as np

from .dataset import check_training_seed, map_pairs, TRAIN_SEED_BASE
from .oracle import Preview, preview_stepper, Pursuit
from ..core.learning.dataset import concat_samples, encode_states, Samples
from ..core.learning.features import ModelConfig
from ..core.planners.base import rollout
from ..core.planners.hybrid import HybridConfig, HybridStepper
from ..core.seabed import generate_seabed
from ..core.terrain import Terrain

__all__ = ['HybridDataSpec', 'RecordingPredictor', 'map_samples', 'train_hybrid_model',
           'train_hybrid_ensemble', 'WEIGHTS_NAME', 'RESIDUAL_OPTIONS', 'main']

WEIGHTS_NAME = 'hybrid_residual.pt'
# The hybrid options the model is trained and evaluated under (besides its weights file).
RESIDUAL_OPTIONS = {'learned_role': 'residual', 'w2': 0.5, 'model_every': 1,
                    'backward_cos': -1.0}
HYBRID_MODEL = ModelConfig(wide_stride=16.0, context='carrot+route')  # the model's defaults


@dataclass(frozen=True)
class HybridDataSpec:
    """Where the data comes from and the law it is gathered under."""
    n_maps: int = 32
    sizes: tuple[int, ...] = (256,)
    pairs_per_map: int = 4
    seed: int = 0
    look: int = 80               # the oracle's pursuit look-ahead, cells
    label: str = 'preview'       # the oracle: Preview, or Pursuit of the episode's w2=0 path
    preview_steps: int = 50      # steps of the law a Preview simulates at every query
    w1: float = 0.8
    w2: float = 0.5
    w3: float = 0.05
    max_steps: int = 6000

    def law(self, **over: Any) -> HybridConfig:
        return HybridConfig(**{'w1': self.w1, 'w2': self.w2, 'w3': self.w3,
                               'learned_role': 'residual', **over})

    def to_dict(self) -> dict:
        return {**asdict(self), 'sizes': list(self.sizes)}


class RecordingPredictor:
    """A predictor that records every query with the heading of the oracle ``aim`` as its
    label, and answers with ``inner`` (the current model) or, without one, with the oracle
    itself."""

    def __init__(self, cfg: ModelConfig, aim: Pursuit | Preview, inner: Any = None) -> None:
        self.cfg = cfg
        self.aim = aim
        self.inner = inner
        self.windows: list[np.ndarray] = []
        self.carrots: list[np.ndarray] = []
        self.aims: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def bind(self, terrain: Terrain) -> None:
        self.aim.reset()
        if self.inner is not None:
            self.inner.bind(terrain)

    def predict(self, window: np.ndarray, first: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = np.asarray(window[-1], dtype=np.float64)
        h = self.aim.heading(p)
        if h is not None and np.any(h) and not np.array_equal(first, p):
            self.windows.append(np.array(window, dtype=np.float64))
            self.carrots.append(np.array(first, dtype=np.float64))
            self.aims.append(np.array(goal, dtype=np.float64))
            self.labels.append(h)
        if self.inner is not None:
            return self.inner.predict(window, first, goal)
        return p + 2.0 * h if h is not None and np.any(h) else p.copy()


def map_samples(cfg: ModelConfig, spec: HybridDataSpec, index: int,
                model: Any = None) -> tuple[Samples, dict]:
    """Samples of training map ``index``: the residual hybrid's visited states, driven by the
    oracle (``model`` None, round 0) or by ``model`` (a DAgger round), with oracle labels."""
    seed = TRAIN_SEED_BASE + index
    check_training_seed(seed)
    terrain = generate_seabed(spec.sizes[index % len(spec.sizes)], seed)
    rng = np.random.default_rng((spec.seed, seed))
    base = spec.law(w2=0.0)
    parts: list[Samples] = []
    episodes = 0
    law = spec.law(model_every=1, backward_cos=-1.0)
    for k, (s, g) in enumerate(map_pairs(terrain, spec.pairs_per_map, rng)):
        s, g = np.asarray(s, float), np.asarray(g, float)
        if spec.label == 'preview':
            stepper = preview_stepper(
                law, terrain, steps=spec.preview_steps, look=spec.look, inner=model,
                record=lambda aim, inner: RecordingPredictor(cfg, aim, inner))
        else:
            own, ok, _ = rollout(HybridStepper(base), terrain, s, g, seed=k,
                                 max_steps=spec.max_steps)
            if not ok:
                continue
            stepper = HybridStepper(
                law, RecordingPredictor(cfg, Pursuit(terrain, own, look=spec.look), model))
        rec = stepper.predictor
        rollout(stepper, terrain, s, g, seed=k, max_steps=spec.max_steps)
        episodes += 1
        if rec.windows:
            parts.append(encode_states(cfg, terrain.elevation, terrain.tau, rec.windows,
                                       np.array(rec.carrots), np.array(rec.aims), rec.labels,
                                       sequence=True))
    out = concat_samples(parts) if parts else Samples.empty(cfg)
    return out, {'episodes': episodes, 'samples': len(out)}


def _round(cfg: ModelConfig, spec: HybridDataSpec, model: Any) -> tuple[Samples, dict]:
    parts, totals = [], {'episodes': 0, 'samples': 0}
    for i in range(spec.n_maps):
        s, meta = map_samples(cfg, spec, i, model)
        parts.append(s)
        for key in totals:
            totals[key] += meta[key]
    return concat_samples(parts), totals


def train_hybrid_model(out_dir: str | Path, *, spec: HybridDataSpec | None = None,
                       model_cfg: ModelConfig | None = None, epochs: int = 6,
                       dagger_rounds: int = 3, dagger_epochs: int = 3, lr: float = 3e-3,
                       threads: int = 1, seed: int = 0, delta_weight: float = 0.0,
                       resume: bool = False) -> dict:
    """Round 0, the fit, the DAgger rounds; writes the weights and the card, returns it.
    With ``resume``, weights already in ``out_dir`` whose card records these very options
    (and whose sha256 is the card's) are kept and their card returned."""
    from ..core.learning.model import STTransformer
    from ..core.learning.train import environment, TrainSpec, write_card
    from ..core.learning.weights import load_model, make_predictor, save_weights
    from .pipeline import fit_round

    t0 = time.perf_counter()
    spec = spec or HybridDataSpec(seed=seed)
    cfg = model_cfg or HYBRID_MODEL
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    weights = out / WEIGHTS_NAME
    train = TrainSpec(epochs=epochs, lr=lr, seed=seed, threads=threads,
                      delta_weight=delta_weight)
    done = _trained(weights, spec, cfg, {**train.to_dict(), 'dagger_rounds': dagger_rounds,
                                         'dagger_epochs': dagger_epochs}) if resume else None
    if done is not None:
        return done
    samples, meta = _round(cfg, spec, None)
    rounds = [{'round': 0, 'kind': 'residual hybrid driven by the oracle', **meta,
               'wall_s': round(time.perf_counter() - t0, 1)}]
    import torch
    torch.manual_seed(seed)
    model = STTransformer(cfg)
    history = fit_round(model, samples, train, 0, None)
    save_weights(model, weights)
    for r in range(1, dagger_rounds + 1):
        t1 = time.perf_counter()
        new, meta = _round(cfg, spec, make_predictor(weights=str(weights)))
        rounds.append({'round': r, 'kind': 'DAgger: residual hybrid driven by the model',
                       **meta, 'wall_s': round(time.perf_counter() - t1, 1)})
        samples = concat_samples([samples, new])
        model = load_model(weights).train()
        tune = replace(train, epochs=dagger_epochs, lr=lr * 0.3)
        history += fit_round(model, samples, tune, r, None)
        sha = save_weights(model, weights)
    sha = save_weights(model, weights)
    card = {
        'model': 'ST-Transformer of the hybrid (learned_role residual; '
                 'auv_planner_ros.training.hybrid_model)',
        'weights_file': weights.name, 'weights_sha256': sha,
        'weights_bytes': weights.stat().st_size, 'model_config': cfg.to_dict(),
        'parameters': model.n_parameters(),
        'data': {**spec.to_dict(), 'samples': len(samples), 'rounds': rounds,
                 'labels': ('heading of pure pursuit along the w2=0 hybrid\'s own path of the '
                            'episode, string-pulled (training.oracle.Pursuit)'
                            if spec.label == 'reference' else
                            'heading of pure pursuit along a preview of the law alone (w2=0) '
                            f'from the visited state, {spec.preview_steps} steps, '
                            'string-pulled (training.oracle.Preview)'),
                 'evaluation_seeds_excluded': f'every seed below {TRAIN_SEED_BASE}'},
        'training': {**train.to_dict(), 'dagger_rounds': dagger_rounds,
                     'dagger_epochs': dagger_epochs, 'dagger_lr_scale': 0.3,
                     'loss': 'MSE on tanh output (normalised next waypoint)' + (
                         f' + {delta_weight:g} x squared change of the error from one query '
                         'to the next' if delta_weight > 0 else ''),
                     'optimizer': 'AdamW + one-cycle cosine LR', 'deterministic': True},
        'losses': history,
        'train_seconds': round(time.perf_counter() - t0, 1),
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'environment': environment(threads),
    }
    write_card(weights.with_suffix('.card.json'), card)
    return card


def _trained(weights: Path, spec: HybridDataSpec, cfg: ModelConfig,
             training: dict) -> dict | None:
    """The card of ``weights`` if it was trained with exactly these options, else None."""
    import json

    from ..core.learning.weights import sha256_file
    card_path = weights.with_suffix('.card.json')
    if not (weights.is_file() and card_path.is_file()):
        return None
    card = json.loads(card_path.read_text())
    same = (card.get('weights_sha256') == sha256_file(weights)
            and card.get('model_config') == cfg.to_dict()
            and all(card.get('data', {}).get(k) == v for k, v in spec.to_dict().items())
            and all(card.get('training', {}).get(k) == v for k, v in training.items()))
    return card if same else None


def _member(job: tuple) -> dict:
    out, seed, spec, cfg, kw = job
    return train_hybrid_model(out, spec=replace(spec, seed=seed), model_cfg=cfg, seed=seed,
                              resume=True, **kw)


def train_hybrid_ensemble(out_dir: str | Path, *, members: int = 3, seed: int = 0,
                          workers: int = 1, spec: HybridDataSpec | None = None,
                          model_cfg: ModelConfig | None = None, **kw: Any) -> dict:
    """``members`` models of seeds ``members * seed + m`` (:func:`train_hybrid_model` with
    ``kw``; ``workers`` processes at a time, each single-threaded as alone, so a member's
    weights do not depend on ``workers``) and their ensemble file with its card. A member
    already trained in its folder with the same options is kept (an interrupted run
    resumes)."""
    import concurrent.futures
    import multiprocessing

    from ..core.learning.train import environment, write_card
    from ..core.learning.weights import save_ensemble

    if members < 2:
        raise ValueError('an ensemble needs at least two members')
    t0 = time.perf_counter()
    out = Path(out_dir)
    spec = spec or HybridDataSpec()
    seeds = [members * seed + m for m in range(members)]
    jobs = [(out / 'members' / f'seed-{k}', k, spec, model_cfg, kw) for k in seeds]
    if workers > 1:
        ctx = multiprocessing.get_context('spawn')
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            cards = list(pool.map(_member, jobs))
    else:
        cards = [_member(j) for j in jobs]
    weights = out / WEIGHTS_NAME
    sha = save_ensemble([j[0] / WEIGHTS_NAME for j in jobs], weights)
    card = {
        'model': 'ensemble of ST-Transformers of the hybrid (the mean of the members\' '
                 'predicted displacements; learned_role residual; '
                 'auv_planner_ros.training.hybrid_model --members)',
        'weights_file': weights.name, 'weights_sha256': sha,
        'weights_bytes': weights.stat().st_size, 'model_config': cards[0]['model_config'],
        'parameters': sum(c['parameters'] for c in cards),
        'ensemble': {'seed': seed, 'member_seeds': seeds,
                     'members_train_seconds': [c['train_seconds'] for c in cards],
                     'members': [{'seed': k, 'folder': str(j[0].relative_to(out)), **c}
                                 for k, j, c in zip(seeds, jobs, cards)]},
        'data': {**cards[0]['data'], 'samples': sum(c['data']['samples'] for c in cards),
                 'seed': seeds},
        'training': {**cards[0]['training'], 'seed': seeds, 'workers': workers},
        'train_seconds': round(time.perf_counter() - t0, 1),  # this run (members kept: 0)
        # what the members took when each was trained (in this run or an earlier one)
        'members_train_seconds_total': round(sum(c['train_seconds'] for c in cards), 1),
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'environment': environment(cards[0]['training']['threads']),
    }
    write_card(weights.with_suffix('.card.json'), card)
    return card


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, type=Path, help='output directory')
    ap.add_argument('--seed', type=int, default=0, help='seed of data, init and shuffling')
    ap.add_argument('--maps', type=int, default=32, help='training seabeds (default 32)')
    ap.add_argument('--pairs', type=int, default=4,
                    help='random start/goal pairs per map besides the five scenarios')
    ap.add_argument('--sizes', default='256',
                    help='sides of the training seabeds, cycled over the maps (default 256: '
                         'on larger ones the model turns more, docs/learning.md)')
    ap.add_argument('--epochs', type=int, default=6, help='epochs of the first fit')
    ap.add_argument('--dagger-rounds', type=int, default=3)
    ap.add_argument('--dagger-epochs', type=int, default=3)
    ap.add_argument('--threads', type=int, default=1, help='torch threads (1: byte-identical)')
    ap.add_argument('--context', default='carrot+route', choices=('carrot', 'carrot+route'),
                    help="the model's context points: the carrot and the goal, or the carrot "
                         'and the route beyond it')
    ap.add_argument('--look', type=int, default=80,
                    help="the oracle's pursuit look-ahead along the w2=0 path, cells")
    ap.add_argument('--label', default='preview', choices=('reference', 'preview'),
                    help="the oracle: pursuit of the episode's w2=0 path, or of a preview "
                         'of the law alone from the visited state (training.oracle.Preview)')
    ap.add_argument('--preview-steps', type=int, default=50,
                    help='steps of the law a preview simulates')
    ap.add_argument('--d-model', type=int, default=32, help="the model's width")
    ap.add_argument('--ff-dim', type=int, default=64, help="its feed-forward width")
    ap.add_argument('--w2', type=float, default=0.5,
                    help='the learned term\'s weight in the law the data is gathered under')
    ap.add_argument('--sampling', default='nearest', choices=('nearest', 'bilinear'),
                    help='how the terrain patches are sampled')
    ap.add_argument('--delta-weight', type=float, default=0.0,
                    help='weight of the squared change of the error from one query of an '
                         'episode to the next (0: plain MSE)')
    ap.add_argument('--members', type=int, default=3,
                    help='models in an ensemble (default 3: seeds 3*seed ... 3*seed+2; 1: one '
                         'model of seed --seed)')
    ap.add_argument('--workers', type=int, default=1,
                    help="an ensemble's members trained at a time (processes)")
    args = ap.parse_args(argv)
    spec = HybridDataSpec(n_maps=args.maps, pairs_per_map=args.pairs, seed=args.seed,
                          sizes=tuple(int(v) for v in args.sizes.split(',')), look=args.look,
                          label=args.label, preview_steps=args.preview_steps, w2=args.w2)
    cfg = ModelConfig(wide_stride=16.0, context=args.context, sampling=args.sampling,
                      d_model=args.d_model, ff_dim=args.ff_dim)
    kw = dict(epochs=args.epochs, dagger_rounds=args.dagger_rounds,
              dagger_epochs=args.dagger_epochs, threads=args.threads,
              delta_weight=args.delta_weight)
    if args.members > 1:
        card = train_hybrid_ensemble(args.out, members=args.members, seed=args.seed,
                                     workers=args.workers, spec=spec, model_cfg=cfg, **kw)
    else:
        card = train_hybrid_model(args.out, spec=spec, model_cfg=cfg, seed=args.seed, **kw)
    from ..core.learning.train import record_command
    words = sys.argv[1:] if argv is None else argv
    record_command(args.out / Path(card['weights_file']).with_suffix('.card.json'),
                   ['python', '-m', 'auv_planner_ros.training.hybrid_model', *words])
    print(f"{card['weights_file']} sha256 {card['weights_sha256'][:12]}: "
          f"{card['data']['samples']} samples, {card['train_seconds']} s")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
