"""`auv-planner train`: imitation-learn the ST-Transformer and write weights + model card.

Example (what produced the shipped ``auv_planner_ros/data/st_transformer.pt``: twice the
default maps for half the epochs, the same fitting work)::

    auv-planner train --out auv_planner_ros/data --seed 0 --maps 96 --epochs 2 --dagger-epochs 1

Expert data and DAgger rollouts run one task per training map on the sweep engine
(``--workers``, ``--scheduler``; ``--workers 0`` in this process); the fits are deterministic
for a seed (single thread by default). With ``--eval-seeds N`` the written weights are
evaluated on held-out seabeds 1..N and the results stored in the card; ``--spread-seeds``
trains the same pipeline with further seeds (into ``--out``/seeds/) and records their spread.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import shlex

__all__ = ['register', 'run']


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        'train', help='train the ST-Transformer (expert field labels + DAgger rounds)',
        description='Imitation learning of the ST-Transformer over procedural seabeds (seeds '
                    'from 10000; every lower seed is reserved for evaluation): expert headings '
                    'from the exact cost-to-go, then DAgger rounds on rollouts of the model. '
                    'Writes st_transformer.pt (torch.load(..., weights_only=True)) and '
                    'st_transformer.card.json into --out.')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--epochs', type=int, default=4, help='epochs of the first fit (default 4)')
    p.add_argument('--seed', type=int, default=0, help='seed of data, init and shuffling')
    p.add_argument('--spread-seeds', type=int, nargs='*', default=[],
                   help='further training seeds whose results go into the card as the spread')
    p.add_argument('--maps', type=int, default=48, help='number of training seabeds (default 48)')
    p.add_argument('--sizes', type=int, nargs='+', default=[256, 384, 512],
                   help='seabed sizes, cycled over the maps (default 256 384 512)')
    p.add_argument('--pairs', type=int, default=8,
                   help='random start/goal pairs per map, besides the five scenarios (default 8)')
    p.add_argument('--expert', choices=('field', 'cone', 'combined'), default='field',
                   help='expert labels: the exact field (default), the least-collision way '
                        'within the validity cone, or combined (the field where the cone '
                        'allows its heading, else the cone way)')
    p.add_argument('--margin', type=float, default=0.0,
                   help='cells the field expert keeps off unsafe terrain where it can (default '
                        '0: the shortest path, touching the corners)')
    p.add_argument('--sampling', choices=('nearest', 'bilinear'), default='nearest',
                   help="the model's terrain samples: the nearest cell (default) or bilinear")
    p.add_argument('--strides', type=float, nargs=3, default=[2.0, 6.0, 16.0],
                   metavar=('NEAR', 'FAR', 'WIDE'),
                   help="cells between the samples of the model's near, far and wide terrain "
                        'patches (default 2 6 16)')
    p.add_argument('--safety-weight', type=float, default=0.0,
                   help="weight of the loss on a predicted heading outside its step's safe "
                        'interval (default 0: MSE only)')
    p.add_argument('--safety-margin', type=float, default=10.0,
                   help='degrees the safe interval is shrunk by in that loss (default 10)')
    p.add_argument('--angle-weight', type=float, default=0.0,
                   help='weight of the absolute heading error (radians) in the loss (default 0)')
    p.add_argument('--dagger-rounds', type=int, default=2, help='DAgger rounds (default 2)')
    p.add_argument('--dagger-epochs', type=int, default=2, help='epochs per DAgger round')
    p.add_argument('--batch-size', type=int, default=512)
    p.add_argument('--lr', type=float, default=3e-3)
    p.add_argument('--threads', type=int, default=1,
                   help='torch threads (default 1: byte-identical results for a seed)')
    p.add_argument('--workers', type=int, default=0,
                   help='sweep workers for the data (default 0: in this process)')
    p.add_argument('--scheduler', default=None, help='an existing dask scheduler address')
    p.add_argument('--eval-seeds', type=int, default=0,
                   help='evaluate on held-out seabeds 1..N after training (default 0: skip)')
    p.add_argument('--eval-size', type=int, default=992, help='held-out seabed size')
    p.add_argument('--eval-only', action='store_true',
                   help='do not train: evaluate the weights already in --out (with '
                        '--eval-seeds) and store the results in its card')
    p.add_argument('--d-model', type=int, default=32,
                   help="the model's width (default 32; a multiple of its 4 heads)")
    p.add_argument('--ff-dim', type=int, default=64,
                   help="the model's feed-forward width (default 64)")
    p.add_argument('--layers', type=int, default=2, help="the model's encoder layers (default 2)")
    p.add_argument('--patch', type=int, default=15,
                   help='samples across each terrain patch (odd; default 15)')
    p.add_argument('--no-terrain', action='store_true',
                   help='train the model without the local terrain patch input')
    p.add_argument('--quiet', action='store_true', help='no progress bars')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.learning.model import ModelConfig
    from ..core.learning.train import TrainSpec, write_card
    from ..training.dagger import DaggerSpec
    from ..training.dataset import DatasetSpec
    from ..training.pipeline import PipelineSpec, train_pipeline

    if args.epochs < 1 or args.maps < 1 or args.dagger_rounds < 0 or args.dagger_epochs < 1 \
            or args.margin < 0 or args.layers < 1 or args.ff_dim < 1:
        raise ValueError('--epochs, --maps, --dagger-epochs, --layers and --ff-dim must be at '
                         'least 1, --dagger-rounds and --margin at least 0')
    if args.patch < 3 or args.patch % 2 == 0:
        raise ValueError(f'--patch must be odd and at least 3, got {args.patch}')
    if args.d_model < 4 or args.d_model % 4:
        raise ValueError(f'--d-model must be a positive multiple of 4 (the heads), got '
                         f'{args.d_model}')
    progress = None if args.quiet else _tqdm_factory
    heldout = _heldout_evaluator(args, progress) if args.eval_seeds > 0 else None
    if args.eval_only:
        return _eval_only(args, heldout)
    size = dict(d_model=args.d_model, ff_dim=args.ff_dim, n_layers=args.layers, patch=args.patch)
    cfg = (ModelConfig(use_terrain=False, **size) if args.no_terrain
           else ModelConfig(patch_stride=args.strides[0], far_stride=args.strides[1],
                            wide_stride=args.strides[2], sampling=args.sampling, **size))
    pipe = PipelineSpec(workers=args.workers, scheduler=args.scheduler,
                        dagger_epochs=args.dagger_epochs)
    dagger = DaggerSpec(rounds=args.dagger_rounds)

    def one(seed: int, out: Path) -> dict:
        data = DatasetSpec(n_maps=args.maps, sizes=tuple(args.sizes),
                           pairs_per_map=args.pairs, seed=seed, expert=args.expert,
                           margin=args.margin)
        spec = TrainSpec(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                         seed=seed, threads=args.threads, safety_weight=args.safety_weight,
                         safety_margin_deg=args.safety_margin, angle_weight=args.angle_weight)
        return train_pipeline(out, model_cfg=cfg, data=data, spec=spec, dagger=dagger,
                              pipe=pipe, progress=progress)

    card = one(args.seed, args.out)
    others = [(s, one(s, args.out / 'seeds' / str(s))) for s in args.spread_seeds]
    if others:
        card['seed_spread'] = _spread(card, others)
    if heldout is not None:
        card['heldout'] = heldout([args.out / card['weights_file']] + [
            args.out / 'seeds' / str(s) / c['weights_file'] for s, c in others])
    if getattr(args, 'argv', None):
        card['command'] = shlex.join(['auv-planner', *args.argv])
    write_card(args.out / 'st_transformer.card.json', card)
    last = card['losses'][-1]
    print(f"wrote {args.out / card['weights_file']} ({card['weights_bytes']} bytes, sha256 "
          f"{card['weights_sha256'][:12]}...): {card['data']['samples']} samples, "
          f"{card['parameters']} parameters, final train loss {last['train_loss']:.5f}, "
          f"val loss {last['val_loss']:.5f}, {card['train_seconds']:.0f} s")
    if 'heldout' in card:
        _print_heldout(card['heldout'])
    return 0


def _spread(card: dict, others: list[tuple[int, dict]]) -> dict:
    """Per training seed: its weights, final validation loss and wall time (the held-out
    spread over the same weights files is the ``heldout`` block's)."""
    rows = [(card['training']['seed'], card)] + others
    return {str(seed): {'weights_sha256': c['weights_sha256'],
                        'val_loss': c['losses'][-1]['val_loss'],
                        'train_seconds': c['train_seconds']} for seed, c in rows}


def _tqdm_factory(desc: str, total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit='it', leave=False, dynamic_ncols=True)


def _heldout_evaluator(args: argparse.Namespace, progress):
    """``heldout(weights files) -> dict``: the held-out evaluation of
    :mod:`..training.evaluate` (every ablation on the same episodes; with several weights
    files, their spread)."""
    import tempfile

    from ..training.evaluate import evaluate_heldout

    def heldout(weights: list[Path]) -> dict:
        with tempfile.TemporaryDirectory(prefix='heldout_') as tmp:
            return evaluate_heldout(weights, seabeds=args.eval_seeds, size=args.eval_size,
                                    out=tmp, workers=args.workers or None,
                                    scheduler=args.scheduler, progress=progress is not None)

    return heldout


def _print_heldout(heldout: dict) -> None:
    keys = ('success_rate', 'collision_rate_mean', 'fallbacks_per_episode', 'length_mean')
    print(json.dumps({name: {k: r[k] for k in keys if k in r}
                      for name, r in heldout.get('results', {}).items()}, indent=2))


def _eval_only(args: argparse.Namespace, heldout) -> int:
    from ..core.learning.train import write_card
    from ..core.learning.weights import sha256_file

    if heldout is None:
        raise ValueError('--eval-only needs --eval-seeds N (N >= 1)')
    weights = args.out / 'st_transformer.pt'
    card_path = args.out / 'st_transformer.card.json'
    card = json.loads(card_path.read_text())
    if card.get('weights_sha256') != sha256_file(weights):
        raise ValueError(f'{card_path} does not describe {weights} (sha256 differs)')
    card['heldout'] = heldout([weights])
    write_card(card_path, card)
    _print_heldout(card['heldout'])
    return 0
