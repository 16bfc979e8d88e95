"""``lilo experiment NAME``: the paper's tables as commands (main, lifelong, safety, ablation, efficiency).

Each writes ``OUT/NAME.md``, ``OUT/NAME.json`` and ``OUT/figures/``, lists the tokens the memories learned
from and the tokens scored, and fails (exit 2) if they intersect. ``--data D`` is a dataset folder; the
splits it lacks are generated into it (``--small``: a few scenarios of two types, for CI), deterministic
for ``--seed``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import shlex
import sys
from pathlib import Path

NAMES = {
    'main': 'main_table',
    'lifelong': 'lifelong',
    'safety': 'safety',
    'ablation': 'ablation',
    'efficiency': 'efficiency',
}
#: ``--small``: one common type and one rare one (W), two scenarios per type to learn from, one to score.
SMALL_TYPES = ['following_lane_with_lead', 'waiting_for_pedestrian_to_cross']
SMALL_PER_TYPE = {'train': 2, 'learn14-hard': 2, 'val14': 1, 'test14-hard': 1}
SMALL_GRID = 'small'
SMALL_POOL_FACTOR = 2  # hard-split candidates per kept scenario


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'experiment',
        help="the paper's experiments on held-out scenarios (main, lifelong, safety, ablation, efficiency)",
        description=__doc__.split('\n\n')[0],
    )
    p.add_argument('name', choices=list(NAMES))
    p.add_argument('--out', required=True, help='output folder (NAME.md, NAME.json, figures/, evals/, memories)')
    p.add_argument('--data', default=None, help='dataset folder (default: OUT/data); missing splits are generated')
    p.add_argument('--small', action='store_true', help='CI size: 2 types, 1-2 scenarios per type, the small grid')
    p.add_argument('--per-type', type=int, default=None, help='scenarios per type of every split (default 20)')
    p.add_argument('--grid', default=None, help='grid of the memory evolve (default: the memory default)')
    p.add_argument('--halving', action='store_true', help='evolve by successive halving instead of the full grid')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--reasoner', default='llama_cpp', help='reasoner backend of LiloDriver (default llama_cpp)')
    p.add_argument('--model', default=None, help='GGUF model for the llama_cpp backend')
    p.add_argument(
        '--wall-clock',
        action='store_true',
        help="the reasoner's wall-clock deadline as on the vehicle (default: lockstep, the simulation waits for "
        'the model, so the scores do not depend on the load)',
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument('--workers', type=int, default=None, help='local worker processes (default: CPUs)')
    group.add_argument('--ray', nargs='?', const='local', default=None, metavar='ADDRESS', help='run on Ray')
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from lilo_bringup.experiments.common import Experiment, Sizes, check_sizes

    check_sizes(args.per_type)
    sizes = Sizes.default()
    if args.small:
        sizes = Sizes(dict(SMALL_PER_TYPE), list(SMALL_TYPES), SMALL_GRID, SMALL_POOL_FACTOR)
    if args.per_type:
        sizes.per_type = dict.fromkeys(sizes.per_type, args.per_type)
    if args.grid:
        sizes.grid = args.grid
    sizes.halving = args.halving
    out = Path(args.out)
    exp = Experiment(
        args.name,
        out,
        Path(args.data) if args.data else out / 'data',
        sizes,
        seed=args.seed,
        workers=args.workers,
        ray=args.ray,
        reasoner=args.reasoner,
        model=args.model,
        wall_clock=args.wall_clock,
    )
    command = 'lilo ' + shlex.join(sys.argv[1:] if sys.argv[1:2] == ['experiment'] else ['experiment', args.name])
    module = importlib.import_module(f'lilo_bringup.experiments.{NAMES[args.name]}')
    payload = module.run(exp, command)
    print(
        json.dumps(
            {
                'report': str(out / f'{args.name}.md'),
                'json': str(out / f'{args.name}.json'),
                'wall_s': payload['wall_s'],
            }
        )
    )
    return 0
