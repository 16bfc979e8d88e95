"""What ``lilo eval`` runs (kept out of eval_cmd.py so that ``lilo --help`` stays fast)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError, DataError
from lilo_sim_bridge.evaluation.report import write_report
from lilo_sim_bridge.evaluation.results import OutputLock, load_finished
from lilo_sim_bridge.evaluation.runner import evaluate

#: ``lilo eval`` options that go to the planner's factory (an entry-point planner's keyword arguments).
PLANNER_OPTIONS = ('memory', 'reasoner', 'model', 'lockstep')


def planner_options(args: argparse.Namespace) -> dict:
    """The factory options given on the command line, with what names the planner's inputs by content."""
    from lilo_sim_bridge.planner_registry import planner_identity

    given = {k: getattr(args, k) for k in PLANNER_OPTIONS if getattr(args, k, None) is not None}
    return planner_identity(args.planner, given)


def run_eval_command(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f'--workers must be >= 1, got {args.workers}')
    if args.per_type is not None and args.per_type < 1:
        raise ConfigError(f'--per-type must be >= 1, got {args.per_type}')
    if args.drive_cache is not None and args.graph:
        raise ConfigError('--drive-cache drives in this process; the node graph (--graph) drives every scenario anew')
    refs = load_split(args.data, args.split, types=args.types, per_type=args.per_type)
    if not refs:
        raise DataError(
            f'split {args.split!r} of {args.data} has no scenario'
            + (f' of types {", ".join(args.types)}' if args.types else '')
        )
    roots = maps_root(args.data)
    out = Path(args.out)
    with OutputLock(out, f'lilo eval --planner {args.planner}'):
        return _evaluate_and_report(args, refs, roots, out)


def _evaluate_and_report(args, refs, roots, out: Path) -> int:
    """The evaluation, then its report, with OUT locked throughout (no other run writes between them)."""
    options = planner_options(args)
    summary = evaluate(
        args.planner,
        refs,
        roots,
        workers=args.workers,
        out=out,
        use_ray=args.ray is not None,
        ray_address=args.ray,
        resume=args.resume,
        split=args.split,
        graph=args.graph,
        planner_options=options,
        drive_cache=args.drive_cache,
    )
    results = list(load_finished(out, args.planner, options).values())
    wanted = {r.token for r in refs}
    results = [r for r in results if r['token'] in wanted]
    report = write_report(out, summary, results, roots, {r.token: r.db_path for r in refs})
    print(
        json.dumps(
            {
                'final_score': summary['final_score'],
                'num_scenarios': summary['num_scenarios'],
                'num_failed': summary['num_failed'],
                'summary': str(out / 'summary.json'),
                'report': str(report),
            }
        )
    )
    return 0
