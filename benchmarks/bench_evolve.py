"""Closed-loop simulations per minute of the memory's grid search, run the way ``lilo memory evolve`` runs it.

    lilo bench evolve --data D [--split train] [--scenarios N] [--grid default] [--workers 2] [--no-share]

N scenarios of the split (spread over the types) become records of a scratch memory (embedded with the
packaged encoder, nothing simulated), then every grid candidate is simulated on every record through
:class:`lilo_memory.evolve.CachedSimulator` in one call, as the full search of one cluster does (the tasks
of one scenario share the behavior-independent work; ``--no-share`` rebuilds it per candidate). The clock
runs from the first task handed to the pool to the last result stored in the memory, so the pool's start
and the workers' imports count. The last line is one JSON object with ``sims_per_min``, the simulations,
the seconds, the workers and the 1-minute load average (the figure depends on what else the machine runs),
and beside it the workers' CPU time per simulation with ``sims_per_min_cpu_bound``: what the workers
reach when each has a core to itself (workers x 60 / CPU seconds per simulation), the figure to compare
across loads. Target (issue 26): >= 300 a minute on two workers with the default grid; measured with ``--split train
--scenarios 4``: 0.75 s of CPU per simulation, 159 a minute CPU-bound at load 5 (main: 1.18 s, 102). The CPU
includes each worker's start (about 2.3 s), so a few scenarios understate the rate. Nothing is tuned or learned
from the figure; the default split is ``train``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
from pathlib import Path


def main(argv=None) -> int:
    from lilo_common.dataset import load_split
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.config import MemoryConfig
    from lilo_memory.evolve import CachedSimulator
    from lilo_memory.grid import load_grid
    from lilo_memory.operations import add_from_dataset, init_memory

    p = argparse.ArgumentParser(prog='lilo bench evolve', description=__doc__.splitlines()[0])
    p.add_argument('--data', required=True, type=Path)
    p.add_argument('--split', default='train')
    p.add_argument('--scenarios', type=int, default=14, help='records (one per type in turn)')
    p.add_argument('--grid', default='default')
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--no-share', action='store_true', help='rebuild the behavior-independent work per candidate')
    args = p.parse_args(argv)
    grid = load_grid(args.grid)
    types = sorted({r.scenario_type for r in load_split(args.data, args.split)})
    per_type = -(-args.scenarios // len(types))
    with tempfile.TemporaryDirectory(prefix='lilo-bench-evolve-') as tmp:
        with init_memory(Path(tmp) / 'evolve.db', default_checkpoint_path(), MemoryConfig()) as bank:
            add_from_dataset(bank, args.data, args.split, per_type=per_type, simulate=False)
            tokens = sorted(bank.tokens, key=lambda t: (bank.types[bank.row_of[t]], t))
            by_type: dict[str, list[str]] = {}
            for t in tokens:
                by_type.setdefault(bank.types[bank.row_of[t]], []).append(t)
            chosen = [t for k in range(per_type) for ts in by_type.values() if k < len(ts) for t in ts[k : k + 1]]
            chosen = chosen[: args.scenarios]
            sim = CachedSimulator(bank, str(args.data), args.workers, share=not args.no_share)
            cpu0 = _cpu_s(args.workers)
            sim.scores(list(grid.candidates), chosen)
            cpu = _cpu_s(args.workers) - cpu0
            stats = sim.stats
    out = {
        'grid': grid.name,
        'candidates': len(grid),
        'scenarios': len(chosen),
        'simulated': stats.simulated,
        'failed': stats.failed,
        'seconds': round(stats.seconds, 2),
        'sims_per_min': round(60.0 * stats.simulated / stats.seconds, 1),
        'cpu_s_per_sim': round(cpu / stats.simulated, 3),
        'sims_per_min_cpu_bound': round(args.workers * 60.0 * stats.simulated / cpu, 1),
        'workers': args.workers,
        'share': not args.no_share,
        'load_average': round(os.getloadavg()[0], 2),
    }
    print(json.dumps(out))
    return 0


def _cpu_s(workers: int) -> float:
    """CPU seconds of the simulating processes: the pool's reaped workers, or this process for one worker."""
    who = resource.RUSAGE_CHILDREN if workers > 1 else resource.RUSAGE_SELF
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


if __name__ == '__main__':
    raise SystemExit(main())
