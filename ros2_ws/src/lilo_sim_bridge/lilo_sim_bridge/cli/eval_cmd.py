"""`lilo eval`: closed-loop evaluation of one planner over a dataset split (nuPlan's CLS-NR)."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'eval',
        help='closed-loop evaluation of a planner on a dataset split (CLS-NR, 0-100)',
        description="Runs every selected scenario in nuPlan's non-reactive closed loop, scores it with "
        'CLS-NR and writes OUT/summary.json, OUT/scenarios/<token>.json and OUT/report.md.',
    )
    p.add_argument('--planner', required=True, help='planner name (see lilo_sim_bridge.planner_registry)')
    p.add_argument('--data', required=True, help='dataset folder (DIR/maps, DIR/splits/<split>/*.db)')
    p.add_argument('--split', required=True, help='split name, e.g. val14, test14-hard')
    p.add_argument('--per-type', type=int, default=None, help='at most N scenarios per scenario type')
    p.add_argument('--types', nargs='+', default=None, help='only these scenario types')
    group = p.add_mutually_exclusive_group()
    group.add_argument('--workers', type=int, default=None, help='local worker processes (default: CPUs)')
    group.add_argument(
        '--ray',
        nargs='?',
        const='local',
        default=None,
        metavar='ADDRESS',
        help='run on Ray (a local cluster when no address is given)',
    )
    p.add_argument('--resume', action='store_true', help='skip scenarios whose results are already in OUT')
    p.add_argument('--out', required=True, help='output folder')
    p.add_argument(
        '--graph',
        action='store_true',
        help='drive each scenario through the node graph (sim_bridge + planner nodes, lockstep host)',
    )
    p.add_argument(
        '--drive-cache',
        default=None,
        metavar='DIR',
        help='keep each drive of a planner that drives one behavior throughout (PDM-Closed; LiloDriver with one '
        "decision a run) in DIR, and reuse the drives there of the same behavior: other evaluations', "
        "`lilo memory library --drive-cache`'s (not with --graph)",
    )
    lilo = p.add_argument_group('LiloDriver', 'options of --planner lilodriver (passed to its factory)')
    lilo.add_argument('--memory', default=None, metavar='M', help='memory bank (lilo memory init/add/evolve)')
    lilo.add_argument('--reasoner', default=None, metavar='B', help='reasoner backend (default: llama_cpp)')
    lilo.add_argument('--model', default=None, metavar='PATH', help='GGUF model of the llama_cpp backend')
    lilo.add_argument(
        '--lockstep',
        action='store_const',
        const=True,
        default=None,
        help="the simulation waits for the model instead of the reasoner's wall-clock deadline (scores then do "
        'not depend on the load)',
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from lilo_sim_bridge.evaluation.cli_entry import run_eval_command

    return run_eval_command(args)
