"""`auv-planner train`: imitation-learn the ST-Transformer and write weights + model card.

Example (what produced the shipped ``auv_planner_ros/data/st_transformer.pt``)::

    auv-planner train --out auv_planner_ros/data --epochs 8 --seed 0

Deterministic for a seed (single thread by default). With ``--eval-seeds N`` the written
weights are evaluated on held-out seabeds 1..N (trained vs untrained ``st_transformer``, the
hybrid) and the results stored in the card.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ['register', 'run']


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        'train', help='train the ST-Transformer on expert paths (imitation learning)',
        description='Imitation learning of the ST-Transformer on A*+shortcut expert paths over '
                    'procedural seabeds (seeds from 10000; evaluation seeds 0..20 never used). '
                    'Writes st_transformer.pt (torch.load(..., weights_only=True)) and '
                    'st_transformer.card.json into --out.')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--epochs', type=int, default=8, help='training epochs (default 8)')
    p.add_argument('--seed', type=int, default=0, help='seed of data, init and shuffling')
    p.add_argument('--maps', type=int, default=48, help='number of training seabeds (default 48)')
    p.add_argument('--sizes', type=int, nargs='+', default=[256, 384, 512],
                   help='seabed sizes, cycled over the maps (default 256 384 512)')
    p.add_argument('--pairs', type=int, default=8,
                   help='random start/goal pairs per map, besides the five scenarios (default 8)')
    p.add_argument('--batch-size', type=int, default=512)
    p.add_argument('--lr', type=float, default=3e-3)
    p.add_argument('--threads', type=int, default=1,
                   help='torch threads (default 1: byte-identical results for a seed)')
    p.add_argument('--eval-seeds', type=int, default=0,
                   help='evaluate on held-out seabeds 1..N after training (default 0: skip)')
    p.add_argument('--eval-size', type=int, default=992, help='held-out seabed size')
    p.add_argument('--eval-only', action='store_true',
                   help='do not train: evaluate the weights already in --out (with '
                        '--eval-seeds) and store the results in its card')
    p.add_argument('--no-terrain', action='store_true',
                   help='train the model without the local terrain patch input')
    p.add_argument('--quiet', action='store_true', help='no progress bars')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.learning.dataset import DatasetSpec
    from ..core.learning.model import ModelConfig
    from ..core.learning.train import train_model, TrainSpec

    if args.epochs < 1 or args.maps < 1:
        raise ValueError('--epochs and --maps must be at least 1')
    progress = None if args.quiet else _tqdm_factory
    heldout = _heldout_evaluator(args, progress) if args.eval_seeds > 0 else None

    if args.eval_only:
        return _eval_only(args, heldout)
    cfg = ModelConfig(use_terrain=not args.no_terrain)
    data = DatasetSpec(n_maps=args.maps, sizes=tuple(args.sizes), pairs_per_map=args.pairs,
                       seed=args.seed)
    spec = TrainSpec(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                     seed=args.seed, threads=args.threads)
    card = train_model(args.out, model_cfg=cfg, data=data, spec=spec, progress=progress,
                       heldout=heldout)
    last = card['losses'][-1]
    print(f"wrote {args.out / card['weights_file']} ({card['weights_bytes']} bytes, sha256 "
          f"{card['weights_sha256'][:12]}...): {card['data']['samples']} samples, "
          f"{card['parameters']} parameters, final train loss {last['train_loss']:.5f}, "
          f"val loss {last['val_loss']:.5f}, {card['train_seconds']:.0f} s training")
    if 'heldout' in card:
        _print_heldout(card['heldout'])
    return 0


def _tqdm_factory(desc: str, total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit='it', leave=False, dynamic_ncols=True)


def _heldout_evaluator(args: argparse.Namespace, progress):
    import tempfile

    from ..training.evaluate import evaluate_heldout

    def heldout(weights: Path) -> dict:
        with tempfile.TemporaryDirectory(prefix='heldout_') as tmp:
            return evaluate_heldout([weights], seabeds=args.eval_seeds, size=args.eval_size,
                                    out=tmp, progress=progress is not None)

    return heldout


def _print_heldout(heldout: dict) -> None:
    keys = ('success_rate', 'collision_rate_mean', 'fallbacks_per_episode', 'length_mean')
    print(json.dumps({name: {k: r[k] for k in keys} for name, r in heldout['results'].items()},
                     indent=2))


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
    card['heldout'] = heldout(weights)
    write_card(card_path, card)
    _print_heldout(card['heldout'])
    return 0
