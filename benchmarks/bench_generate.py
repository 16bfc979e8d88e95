"""Benchmark generation rate: a sample of one split, written to a temporary dataset folder.

`lilo bench generate [--split S] [--per-type N] [--workers W] [--seed S] [--pool-factor F]`; the last line is
one JSON object with ``scenarios_per_s`` (whole pipeline: situation, traffic simulation, log writing; maps
included once; for a selected split also the PDM-Closed scoring of the ``F x N`` candidates per type) and the
time the split's default size would take at that rate (``train``: 12,000 scenarios; a selected split: 20 per
type). ``candidates_per_s`` counts the generated candidates of a selected split (the kept ones for the others).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from lilo_scenarios.generate import SPLITS, generate_split
from lilo_scenarios.selection import POOL_FACTOR
from lilo_scenarios.situations import SCENARIO_TYPES

#: The size each split's projection is for: the full train split, 20 per type for the others.
FULL_SCENARIOS = {'train': 12000, 'val14': 280, 'test14-hard': 280, 'learn14-hard': 280}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='lilo bench generate', description=__doc__.splitlines()[0])
    parser.add_argument('--split', default='train', choices=list(SPLITS), help='split to generate (default train)')
    parser.add_argument('--per-type', type=int, default=5, help='scenarios per type (default 5)')
    parser.add_argument('--workers', type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--pool-factor', type=int, default=POOL_FACTOR, help='selected splits: candidates per kept')
    args = parser.parse_args(argv)
    selected = SPLITS[args.split][3]
    with tempfile.TemporaryDirectory(prefix='lilo-bench-generate-') as tmp:
        t0 = time.perf_counter()
        paths = generate_split(
            args.split, tmp, per_type=args.per_type, seed=args.seed, workers=args.workers, pool_factor=args.pool_factor
        )
        elapsed = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in paths)
    n = len(paths)
    candidates = n * (args.pool_factor if selected else 1)
    rate = n / elapsed
    full = FULL_SCENARIOS[args.split]
    result = {
        'split': args.split,
        'scenarios': n,
        'candidates': candidates,
        'types': len(SCENARIO_TYPES),
        'workers': args.workers,
        'seconds': round(elapsed, 2),
        'scenarios_per_s': round(rate, 3),
        'candidates_per_s': round(candidates / elapsed, 3),
        'mean_db_kib': round(size / n / 1024, 1),
        f'{args.split}_{full}_minutes': round(full / rate / 60, 1),
        'load_average_1min': round(os.getloadavg()[0], 2),
    }
    print(
        f'generated {n} {args.split} scenarios ({candidates} candidates) in {elapsed:.1f} s, {args.workers} worker(s)'
    )
    print(json.dumps(result))
    return 0
