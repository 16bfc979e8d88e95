"""Node-graph overhead: the same scenarios driven directly (run_simulation + PDMClosedPlanner), through
sim_bridge + planner nodes, and through the whole graph (+ perception, encoder with seeded weights) on the
lockstep host. Reports seconds per tick for each and checks that the scores agree.

    .venv/bin/lilo bench graph [--data DIR] [--split val14] [--scenarios 3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='lilo bench graph')
    parser.add_argument('--data', default=None, help='dataset folder (default: generate val14, 1 per type)')
    parser.add_argument('--split', default='val14')
    parser.add_argument('--scenarios', type=int, default=3)
    args = parser.parse_args(argv)

    from lilo_bringup.graph_runner import build_graph, run_graph
    from lilo_bringup.regression_bags import seeded_checkpoint
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_planner.pdm.planner import PDMClosedPlanner
    from lilo_sim_bridge.evaluation.results import to_percent
    from lilo_sim_bridge.metrics import compute_metrics
    from lilo_sim_bridge.simulation import run_simulation

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / 'data'
        if args.data is None:
            from lilo_scenarios.generate import generate_split

            generate_split(args.split, data, per_type=1, seed=0, workers=1)
        refs = load_split(data, args.split)[: args.scenarios]
        tokens = [r.token for r in refs]

        t0 = time.perf_counter()
        direct, ticks = [], 0
        for ref in refs:
            scenario = load_scenario(ref, maps_root(data))
            history = run_simulation(scenario, PDMClosedPlanner())
            ticks += len(history)
            direct.append(to_percent(compute_metrics(history, scenario)['score']))
        t_direct = time.perf_counter() - t0

        def graph_run(nodes, overrides=None):
            start = time.perf_counter()
            results = run_graph(build_graph(data, args.split, tokens=tokens, nodes=nodes, overrides=overrides))
            return [
                r.score for r in sorted(results, key=lambda r: tokens.index(r.scenario_token))
            ], time.perf_counter() - start

        planner_scores, t_planner = graph_run(('planner',))
        ckpt = seeded_checkpoint(Path(tmp) / 'seeded.pt')
        full_scores, t_full = graph_run(
            ('perception', 'encoder', 'planner'), {'encoder_node': {'checkpoint': str(ckpt)}}
        )

    row = {
        'scenarios': len(refs),
        'ticks': ticks,
        'direct_s_per_tick': round(t_direct / ticks, 5),
        'graph_planner_s_per_tick': round(t_planner / ticks, 5),
        'graph_full_s_per_tick': round(t_full / ticks, 5),
        'scores_equal': direct == planner_scores == full_scores,
        'scores': direct,
    }
    print(
        f'direct {t_direct:.1f} s, sim_bridge+planner nodes {t_planner:.1f} s, '
        f'full graph {t_full:.1f} s for {ticks} ticks'
    )
    print(json.dumps(row))
    return 0 if row['scores_equal'] else 1
