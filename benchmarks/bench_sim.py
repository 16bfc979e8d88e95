"""Simulator cost: `lilo bench sim [--data DIR] [--split S] [--scenarios N]`.

- ``sim_step_ms``: one closed-loop tick without the planner (trajectory check, resampling, the two-stage
  controller, history bookkeeping), from log-replay runs;
- ``metrics_ms_per_scenario``: all CLS-NR metrics of one 150-step history;
- ``scenarios_per_min``: IDM end to end (load, simulate, score) on two local worker processes.

Without ``--data`` a small synthetic val14 dataset is generated into a temp folder first.
Last printed line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='lilo bench sim')
    ap.add_argument('--data', help='dataset folder (default: generate a small val14 one)')
    ap.add_argument('--split', default='val14')
    ap.add_argument('--scenarios', type=int, default=14, help='scenarios for the IDM throughput run')
    args = ap.parse_args(argv)

    from threadpoolctl import threadpool_limits

    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_sim_bridge.evaluation import evaluate
    from lilo_sim_bridge.metrics import compute_metrics
    from lilo_sim_bridge.planner_registry import build_planner
    from lilo_sim_bridge.simulation import run_simulation

    tmp = None
    data = args.data
    if data is None:
        tmp = tempfile.TemporaryDirectory(prefix='lilo_bench_sim_')
        data = tmp.name
        subprocess.run(
            [
                sys.executable,
                '-m',
                'lilo_common.cli',
                'data',
                'generate',
                '--split',
                args.split,
                '--per-type',
                '1',
                '--out',
                data,
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    refs = load_split(data, args.split)
    roots = maps_root(data)

    step_ms, metric_ms = [], []
    with threadpool_limits(limits=1):
        warm = load_scenario(refs[0], roots)
        run_simulation(warm, build_planner('log_replay', warm))  # JIT and map cache warm-up
        for ref in refs[:5]:
            sc = load_scenario(ref, roots)
            hist = run_simulation(sc, build_planner('log_replay', sc))
            step_ms.append(1e3 * hist.timing['sim_s'] / hist.timing['steps'])
            t0 = time.perf_counter()
            compute_metrics(hist, sc)
            metric_ms.append(1e3 * (time.perf_counter() - t0))

    sel = (refs * ((args.scenarios // len(refs)) + 1))[: args.scenarios] if refs else []
    # Distinct tokens only (the runner keys results by token); cycle through the split as needed.
    sel = list({r.token: r for r in sel}.values())
    t0 = time.perf_counter()
    summary = evaluate('idm', sel, roots, workers=2, progress=False)
    wall = time.perf_counter() - t0
    result = {
        'sim_step_ms': round(sorted(step_ms)[len(step_ms) // 2], 3),
        'metrics_ms_per_scenario': round(sorted(metric_ms)[len(metric_ms) // 2], 2),
        'scenarios_per_min': round(60.0 * len(sel) / wall, 2),
        'idm_scenarios': len(sel),
        'idm_wall_s': round(wall, 1),
        'idm_score': summary['final_score'],
        'data': str(Path(data)),
    }
    if tmp is not None:
        tmp.cleanup()
        result['data'] = 'generated val14, 1 per type'
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
