"""Benchmark generation rate: a sample of the train split, written to a temporary dataset folder.

`lilo bench generate [--per-type N] [--workers W] [--seed S]`; the last line is one JSON object with
``scenarios_per_s`` (whole pipeline: situation, traffic simulation, log writing; maps included once) and
the time a full 12,000-scenario train split would take at that rate.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from lilo_scenarios.generate import generate_split
from lilo_scenarios.situations import SCENARIO_TYPES


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='lilo bench generate', description=__doc__.splitlines()[0])
    parser.add_argument('--per-type', type=int, default=5, help='train scenarios per type (default 5)')
    parser.add_argument('--workers', type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='lilo-bench-generate-') as tmp:
        t0 = time.perf_counter()
        paths = generate_split('train', tmp, per_type=args.per_type, seed=args.seed, workers=args.workers)
        elapsed = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in paths)
    n = len(paths)
    rate = n / elapsed
    result = {
        'split': 'train',
        'scenarios': n,
        'types': len(SCENARIO_TYPES),
        'workers': args.workers,
        'seconds': round(elapsed, 2),
        'scenarios_per_s': round(rate, 3),
        'mean_db_kib': round(size / n / 1024, 1),
        'train_12000_minutes': round(12000 / rate / 60, 1),
    }
    print(f'generated {n} train scenarios in {elapsed:.1f} s with {args.workers} worker(s)')
    print(json.dumps(result))
    return 0
