"""`lilo bench NAME`: runs ``benchmarks/bench_NAME.py`` of the source tree, which prints its figures.

Benchmarks live outside the packages (they are measurements, not library code); each one is a script with a
``main(argv) -> int`` function whose last printed line is one JSON object.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path

from lilo_common.errors import LiloError


def benchmarks_dir() -> Path:
    env = os.environ.get('LILO_BENCHMARKS')
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'benchmarks').is_dir() and (parent / 'ros2_ws').is_dir():
            return parent / 'benchmarks'
    raise LiloError('cannot find the benchmarks/ folder of the source tree; set LILO_BENCHMARKS')


def available() -> list[str]:
    try:
        return sorted(p.stem[len('bench_') :] for p in benchmarks_dir().glob('bench_*.py'))
    except LiloError:
        return []


def run(args: argparse.Namespace) -> int:
    path = benchmarks_dir() / f'bench_{args.name}.py'
    if not path.is_file():
        raise LiloError(f'no benchmark named {args.name!r} (have: {", ".join(available()) or "none"})')
    spec = importlib.util.spec_from_file_location(f'lilo_bench_{args.name}', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return int(module.main(args.args) or 0)


def register(subparsers) -> None:
    names = available()
    p = subparsers.add_parser(
        'bench',
        help='run a benchmark from benchmarks/ (prints one JSON line last)',
        description='Benchmarks: ' + (', '.join(names) or 'none found'),
    )
    p.add_argument('name', help='benchmark name: ' + ('|'.join(names) or '?'))
    p.add_argument('args', nargs=argparse.REMAINDER, help='arguments passed to the benchmark')
    p.set_defaults(func=run)
