"""Decoder fuzz run: seeded mutated CDR inputs of every decoded message type (lilo_common.messages.fuzz).

`lilo bench fuzz [--per-type N] [--seed S]` (the issue's full run: N = 10000). The line before the last says
how many inputs ran, how long, and how many escaped; the last line is one JSON object keyed by message type,
each holding counts keyed ``ok``, ``DataError`` and by any other exception class name (which must not occur;
the exit status is 1 when one does).
"""

from __future__ import annotations

import argparse
import json
import time

from lilo_common.messages.fuzz import fuzz


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='lilo bench fuzz')
    ap.add_argument('--per-type', type=int, default=10000, help='mutated inputs per message type')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    counts = fuzz(args.per_type, args.seed)
    seconds = time.perf_counter() - t0
    escaped = sum(n for per in counts.values() for k, n in per.items() if k not in ('ok', 'DataError'))
    for typename, per in counts.items():
        print(f'{typename:<40s} ' + '  '.join(f'{k} {v}' for k, v in per.items()))
    print(
        f'{args.per_type * len(counts)} inputs in {seconds:.1f} s; {escaped} escaped as another exception than DataError'
    )
    print(json.dumps(counts, sort_keys=True))
    return 0 if escaped == 0 else 1
