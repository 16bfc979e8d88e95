"""`lilo data generate|info|render`: the synthetic nuPlan-format benchmark on disk.

- ``generate --split S --out DIR [--per-type N] [--seed S] [--workers N] [--pool-factor F] [--types T ..]``:
  writes DIR/maps and DIR/splits/<split>/*.db (each file to a temporary name first), with a progress bar;
  the hard splits are selected from F x N candidates per type scored by PDM-Closed (selection.json).
  ``--types`` regenerates only those types and leaves the others' logs (and selection records) alone.
  ``--reuse`` keeps a split that already holds this draw (seed, size, pool, types) and refuses another one.
- ``info DIR [--json]``: scenarios per split and type (``--json``: the last line is one JSON object).
- ``render DIR --scenario TOKEN --out FILE.png``: draws one scenario.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

from lilo_common.dataset import SPLITS_DIR, maps_root, split_db_paths
from lilo_common.errors import DataError


def register(subparsers) -> None:
    from lilo_scenarios.generate import SPLITS
    from lilo_scenarios.selection import POOL_FACTOR
    from lilo_scenarios.situations import SCENARIO_TYPES

    p = subparsers.add_parser('data', help='generate, inspect and render the synthetic nuPlan-format benchmark')
    sub = p.add_subparsers(dest='data_command', metavar='ACTION', required=True)

    g = sub.add_parser('generate', help='write a benchmark split (maps + log databases) into a dataset folder')
    g.add_argument('--split', required=True, choices=list(SPLITS), help='which split to generate')
    g.add_argument('--out', required=True, type=Path, help='dataset folder (DIR/maps, DIR/splits/<split>)')
    g.add_argument(
        '--per-type',
        type=int,
        default=None,
        help='scenarios per type (default: ' + ', '.join(f'{k} {v[2]}' for k, v in SPLITS.items()) + ')',
    )
    g.add_argument('--seed', type=int, default=0, help='base seed (default 0)')
    g.add_argument(
        '--workers', type=int, default=min(2, os.cpu_count() or 1), help='worker processes (default: min(2, CPUs))'
    )
    g.add_argument(
        '--pool-factor',
        type=int,
        default=POOL_FACTOR,
        help=f'hard splits: candidates generated and scored per kept scenario (default {POOL_FACTOR})',
    )
    g.add_argument(
        '--types',
        nargs='+',
        choices=SCENARIO_TYPES,
        default=SCENARIO_TYPES,
        metavar='TYPE',
        help='only these scenario types (the others already in the split are kept; default: all 14)',
    )
    g.add_argument(
        '--reuse',
        action='store_true',
        help='keep the split if it already holds this draw (the same seed, size, pool and types); another draw '
        'there is an error (exit 2)',
    )
    g.set_defaults(func=_generate)

    i = sub.add_parser('info', help='count the scenarios per split and type of a dataset folder')
    i.add_argument('data_dir', type=Path)
    i.add_argument('--json', action='store_true', help='print one JSON object {split: {type: count}} last')
    i.set_defaults(func=_info)

    r = sub.add_parser('render', help='draw one scenario (map, agents, lights, expert path) to a PNG')
    r.add_argument('data_dir', type=Path)
    r.add_argument('--scenario', required=True, help='scenario token (16 hex characters)')
    r.add_argument('--out', required=True, type=Path, help='PNG file to write')
    r.set_defaults(func=_render)


def _generate(args) -> int:
    from lilo_scenarios.generate import generate_split

    if args.out.exists() and not args.out.is_dir():
        raise DataError(f'{args.out}: exists and is not a folder')

    paths = generate_split(
        args.split,
        args.out,
        per_type=args.per_type,
        seed=args.seed,
        workers=args.workers,
        progress=True,
        pool_factor=args.pool_factor,
        types=tuple(args.types),
        reuse=args.reuse,
    )
    print(f'{len(paths)} scenarios of split {args.split} in {args.out / SPLITS_DIR / args.split}')
    return 0


def _splits(data_dir: Path) -> list[str]:
    if not data_dir.is_dir():
        raise DataError(f'{data_dir}: no such dataset folder')
    root = data_dir / SPLITS_DIR
    names = sorted(p.name for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    if not names:
        raise DataError(f'{data_dir}: not a dataset folder (no split folders under {root})')
    return names


def dataset_counts(data_dir) -> dict[str, dict[str, int]]:
    """{split: {scenario type: count}} of a dataset folder; DataError for a split still being generated
    (:func:`~lilo_common.dataset.split_db_paths` refuses it)."""
    from lilo_common.nuplan_db.scenario_builder import discover_scenarios

    data_dir = Path(data_dir)
    out = {}
    for split in _splits(data_dir):
        refs = discover_scenarios(split_db_paths(data_dir, split))
        out[split] = dict(sorted(Counter(r.scenario_type for r in refs).items()))
    return out


def _info(args) -> int:
    counts = dataset_counts(args.data_dir)
    for split, per_type in counts.items():
        print(f'{split}: {sum(per_type.values())} scenarios')
        for name, n in per_type.items():
            print(f'  {name:58s} {n:6d}')
    if args.json:
        print(json.dumps(counts, sort_keys=True))
    return 0


def find_scenario(data_dir, token: str):
    """The ScenarioRef with anchor ``token`` in any split of the dataset folder."""
    from lilo_common.nuplan_db.scenario_builder import discover_scenarios

    data_dir = Path(data_dir)
    for split in _splits(data_dir):
        refs = discover_scenarios(split_db_paths(data_dir, split), tokens=[token])
        if refs:
            return refs[0]
    raise DataError(f'{data_dir}: no scenario with token {token!r} in any split')


def _render(args) -> int:
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_scenarios.render import render_scenario

    if args.out.suffix.lower() != '.png':
        raise DataError(f'{args.out}: the output must be a .png file')
    ref = find_scenario(args.data_dir, args.scenario)
    scenario = load_scenario(ref, maps_root(args.data_dir))
    out = render_scenario(scenario, args.out)
    print(f'wrote {out}')
    return 0
