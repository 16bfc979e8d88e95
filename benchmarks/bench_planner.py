"""PDM-Closed latency per planning step, in nuPlan's closed loop, on one core.

    lilo bench planner [--preset P] [--variant V] [--data DIR] [--split val14] [--scenarios N]

Without ``--data`` a small val14 set (1 scenario per type) is generated into a temporary folder first.
Every ``compute_trajectory`` call of every scenario is timed (the first step of a scenario, which repairs
the route and prepares the drivable-area raster, included), in wall-clock and in thread CPU time (the
latter is what one core spends, also when other processes share the machine); the process is pinned to
one CPU with BLAS threads limited to 1. Prints the per-stage breakdown (mean ms per step) and, last, one JSON line with
``median_ms`` and ``p95_ms`` (wall-clock) and ``cpu_median_ms`` / ``cpu_p95_ms`` (thread CPU, the figure to compare
on a shared machine). Target (issue 26): thread-CPU median <= 2.5 ms, p95 <= 6 ms; measured 1.35 / 1.89 ms on
test14-hard and 1.29 / 1.76 ms on val14 of a generated benchmark at load 1.6-1.8 (docs/planner.md, issue 26);
upstream PDM-Closed: 91 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits
    from tqdm import tqdm

    from lilo_common.cli import main as lilo_main
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.errors import LiloError
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_planner.behavior import resolve_behavior
    from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions
    from lilo_planner.variants import PDM_CLOSED, VARIANTS
    from lilo_sim_bridge.simulation import ClosedLoop

    p = argparse.ArgumentParser(prog='lilo bench planner', description=__doc__.splitlines()[0])
    p.add_argument('--preset', default='default', help='behavior preset name or YAML/JSON file')
    p.add_argument(
        '--variant',
        default=PDM_CLOSED,
        choices=VARIANTS,
        help='PDM-Closed variant (pdm_closed_faithful: upstream quirks)',
    )
    p.add_argument('--data', default=None, help='dataset folder (default: generate a small val14 set)')
    p.add_argument('--split', default='val14')
    p.add_argument('--scenarios', type=int, default=14, help='at most this many scenarios')
    p.add_argument('--plot', default=None, help='write a PNG: latency histogram and stage breakdown')
    args = p.parse_args(argv)
    behavior = resolve_behavior(args.preset)
    options = PDMOptions.for_variant(args.variant)
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    step_ms: list[float] = []
    cpu_ms: list[float] = []
    first_ms: list[float] = []
    stages: dict[str, float] = defaultdict(float)
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        data = Path(args.data) if args.data else Path(tmp) / 'data'
        if args.data is None:
            rc = lilo_main(['data', 'generate', '--split', args.split, '--out', str(data), '--per-type', '1'])
            if rc:
                raise LiloError('lilo data generate failed')
        refs = load_split(data, args.split)[: args.scenarios]
        if not refs:
            raise LiloError(f'no {args.split} scenarios in {data}')
        root = maps_root(data)
        warm = PDMClosedPlanner(behavior, options)  # compile the numba kernels outside the timing
        _run(warm, ClosedLoop(load_scenario(refs[0], root)), [], [], max_steps=2)
        for ref in tqdm(refs, desc='bench planner', unit='scenario'):
            scenario = load_scenario(ref, root)
            _ = scenario.map_api  # map loading is not planning
            planner = PDMClosedPlanner(behavior, options)
            times: list[float] = []
            _run(planner, ClosedLoop(scenario), times, cpu_ms)
            first_ms.append(times[0])
            step_ms.extend(times)
            for k, v in planner.timings.items():
                stages[k] += v * 1e3
    t, c = np.array(step_ms), np.array(cpu_ms)
    n = len(t)
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    print(f'planner {options.name} preset {behavior.identity}: {n} steps over {len(refs)} scenarios, one core')
    print('stage breakdown (mean ms per step): ' + ', '.join(f'{k} {v / n:.3f}' for k, v in stages.items()))
    print(f'first step of a scenario: mean {np.mean(first_ms):.1f} ms (route repair, raster)')
    print(
        f'thread CPU time per step: median {np.median(c):.3f} ms, p95 {np.percentile(c, 95):.3f} ms '
        f'(wall-clock is inflated when the machine is shared: 1-min load average {load:.1f})'
    )
    result = {
        'planner': options.name,
        'preset': behavior.identity,
        'steps': n,
        'scenarios': len(refs),
        'median_ms': round(float(np.median(t)), 3),
        'p95_ms': round(float(np.percentile(t, 95)), 3),
        'mean_ms': round(float(t.mean()), 3),
        'max_ms': round(float(t.max()), 3),
        'cpu_median_ms': round(float(np.median(c)), 3),
        'cpu_p95_ms': round(float(np.percentile(c, 95)), 3),
        'load_average': round(load, 2),
        'stages_ms': {k: round(v / n, 3) for k, v in stages.items()},
    }
    if args.plot:
        _plot(Path(args.plot), t, c, {k: v / n for k, v in stages.items()}, result)
    print(json.dumps(result))
    return 0


def _plot(path: Path, wall: np.ndarray, cpu: np.ndarray, stages: dict, result: dict) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    top = float(np.percentile(wall, 99.5))
    bins = np.linspace(0.0, max(top, 1.0), 60)
    a.hist(wall, bins=bins, alpha=0.6, label='wall-clock')
    a.hist(cpu, bins=bins, alpha=0.6, label='thread CPU')
    for x, style in ((5.0, '--'), (10.0, ':')):
        a.axvline(x, color='k', linestyle=style, linewidth=0.8)
    a.set_xlabel('ms per planning step')
    a.set_ylabel('steps')
    a.set_title(f'PDM-Closed: median {result["median_ms"]} ms, p95 {result["p95_ms"]} ms (wall)')
    a.legend()
    names = list(stages)
    b.barh(names, [stages[k] for k in names])
    b.invert_yaxis()
    b.set_xlabel('mean ms per step (wall)')
    b.set_title('where the time goes')
    fig.tight_layout()
    tmp = path.with_name(path.name + '.tmp.png')
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _run(planner, loop, times: list, cpu: list, max_steps: int | None = None) -> None:
    planner.initialize(loop.planner_initialization())
    steps = 0
    while not loop.done and (max_steps is None or steps < max_steps):
        inp = loop.planner_input()
        t0, c0 = time.perf_counter(), time.thread_time()
        trajectory = planner.compute_trajectory(inp)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
        loop.check(trajectory)
        loop.step(trajectory)
        steps += 1


if __name__ == '__main__':
    raise SystemExit(main())
