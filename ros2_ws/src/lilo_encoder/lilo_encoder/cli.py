"""`lilo encoder train|eval`: train the scene encoder on a generated dataset and measure its embeddings.

The heavy modules (torch, the dataset loader) are imported inside the handlers so that ``lilo --help``
stays fast for every other sub-command.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _train(args: argparse.Namespace) -> int:
    from lilo_encoder.train import train_from_dataset

    train_from_dataset(
        Path(args.data),
        Path(args.out),
        split=args.split,
        exclude_types=args.exclude_types or (),
        epochs=args.epochs,
        per_type=args.per_type,
        config_path=args.config,
        seed=args.seed,
        cache_dir=Path(args.cache) if args.cache else None,
    )
    return 0


def _eval(args: argparse.Namespace) -> int:
    from lilo_encoder.evaluate import evaluate_from_dataset

    evaluate_from_dataset(
        Path(args.data),
        ckpt=Path(args.ckpt) if args.ckpt else None,
        split=args.split,
        per_type=args.per_type,
        report_dir=Path(args.report) if args.report else None,
        as_json=args.json,
        cache_dir=Path(args.cache) if args.cache else None,
        focus_types=args.focus_types or (),
    )
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'encoder',
        help='train / evaluate the scene encoder',
        description='Scene encoder: prototype-loss training and embedding evaluation.',
    )
    sub = p.add_subparsers(dest='encoder_command', metavar='ACTION', required=True)

    t = sub.add_parser('train', help='train on a generated dataset split, save a checkpoint')
    t.add_argument('--data', required=True, help='dataset folder (DIR/maps, DIR/splits/<split>/*.db)')
    t.add_argument('--out', required=True, help='checkpoint file to write (.pt)')
    t.add_argument('--split', default='train', help='split to train on (default: train)')
    t.add_argument('--exclude-types', nargs='*', metavar='TYPE', help='scenario types to leave out')
    t.add_argument('--epochs', type=int, default=None, help='maximum epochs (default: the config file)')
    t.add_argument('--per-type', type=int, default=None, help='at most this many scenarios per type')
    t.add_argument('--config', default=None, help='encoder YAML (default: the packaged encoder.yaml)')
    t.add_argument('--seed', type=int, default=None, help='seed (default: the config file)')
    t.add_argument('--cache', default=None, help='feature cache folder (default: DIR/cache/encoder)')
    t.set_defaults(func=_train)

    e = sub.add_parser('eval', help='accuracy, kNN, DBSCAN and a 2-D projection of the embeddings')
    e.add_argument('--data', required=True, help='dataset folder')
    e.add_argument('--ckpt', default=None, help='checkpoint (default: the packaged pre-trained one)')
    e.add_argument('--split', default='val14', help='split to evaluate (default: val14)')
    e.add_argument('--per-type', type=int, default=None, help='at most this many scenarios per type')
    e.add_argument('--report', default=None, help='folder for report.md, metrics.json and PNGs')
    e.add_argument(
        '--focus-types',
        nargs='*',
        metavar='TYPE',
        help="also report the measures restricted to these types (default: the checkpoint's excluded types)",
    )
    e.add_argument('--cache', default=None, help='feature cache folder (default: DIR/cache/encoder)')
    e.add_argument('--json', action='store_true', help='print the metrics as one JSON object last')
    e.set_defaults(func=_eval)
