"""Node-graph overhead: the same scenarios driven directly (run_simulation + PDMClosedPlanner), through
sim_bridge + planner nodes, and through the whole graph (+ perception, encoder with seeded weights) on the
lockstep host. Reports seconds per tick for each and checks that the scores agree.

``--rclpy``: the tick latency of that whole graph under real rclpy and Fast DDS (one process per node,
started by ``scripts/bringup.sh --ros``) beside the lockstep host's, median and p95 over the ticks: the wall
time between two consecutive ``/clock`` publications one tick apart (sim_bridge publishes a tick's frame,
waits for the planner's trajectory, then advances), as a probe node receives them over DDS and as a tap sees
them on the lockstep host. Runs in the caller's ROS_DOMAIN_ID; the scores must agree with the lockstep's.

    .venv/bin/lilo bench graph [--data DIR] [--split val14] [--scenarios 3] [--rclpy]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TICK_US = 100_000


def tick_latencies_ms(samples: list[tuple[float, int]]) -> list[float]:
    """Wall milliseconds between consecutive ``(wall_s, clock_us)`` samples one tick apart (a scenario change,
    or a /clock sample lost by the best-effort topic, is not a tick)."""
    return [(b[0] - a[0]) * 1000.0 for a, b in itertools.pairwise(samples) if b[1] - a[1] == TICK_US]


def summary(latencies_ms: list[float]) -> dict:
    return {
        'ticks': len(latencies_ms),
        'median_ms': round(float(np.median(latencies_ms)), 2),
        'p95_ms': round(float(np.percentile(latencies_ms, 95)), 2),
    }


def rclpy_run(data: Path, split: str, types: list[str], checkpoint: Path) -> tuple[list[float], dict]:
    """bringup.sh --ros on ``types`` (perception, encoder, planner): (tick latencies in ms, score per token)."""
    from lilo_common.messages import codecs
    from lilo_common.runtime import topics
    from lilo_common.runtime.rclpy_host import GraphProbe

    clock, scores = [], {}
    cmd = ['bash', str(REPO / 'scripts' / 'bringup.sh'), '--ros', '--data', str(data), '--split', split]
    cmd += ['--per-type', '1', '--types', *types, '--checkpoint', str(checkpoint), '--without', 'viz']
    with GraphProbe('lilo_bench_probe') as probe:
        probe.subscribe(topics.CLOCK, lambda m: clock.append((time.perf_counter(), codecs.time_us_of(m.clock))))
        probe.subscribe(
            topics.SCENARIO_RESULT,
            lambda m: scores.__setitem__(m.scenario_token, codecs.msg_to_scenario_result(m).score),
        )
        proc = subprocess.Popen(cmd, env={**os.environ, 'LILO_STOP_GRACE_S': '30'})
        while proc.poll() is None:
            probe.spin(0.2)
        probe.spin(1.0)
    if proc.returncode != 0:
        raise SystemExit(f'bringup.sh --ros exited {proc.returncode}')
    return tick_latencies_ms(clock), scores


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='lilo bench graph')
    parser.add_argument('--data', default=None, help='dataset folder (default: generate val14, 1 per type)')
    parser.add_argument('--split', default='val14')
    parser.add_argument('--scenarios', type=int, default=3)
    parser.add_argument('--rclpy', action='store_true', help='the whole graph under real rclpy and Fast DDS too')
    args = parser.parse_args(argv)

    from lilo_bringup.graph_runner import build_graph, run_graph
    from lilo_bringup.regression_bags import seeded_checkpoint
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.messages.codecs import time_us_of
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

        lockstep_clock = []

        def graph_run(nodes, overrides=None):
            start = time.perf_counter()
            graph = build_graph(data, args.split, tokens=tokens, nodes=nodes, overrides=overrides)
            lockstep_clock.clear()
            graph.tap(
                lambda topic, _t, msg, _n, _q: (
                    topic == '/clock' and lockstep_clock.append((time.perf_counter(), time_us_of(msg.clock)))
                )
            )
            results = run_graph(graph)
            return [
                r.score for r in sorted(results, key=lambda r: tokens.index(r.scenario_token))
            ], time.perf_counter() - start

        planner_scores, t_planner = graph_run(('planner',))
        ckpt = seeded_checkpoint(Path(tmp) / 'seeded.pt')
        full_scores, t_full = graph_run(
            ('perception', 'encoder', 'planner'), {'encoder_node': {'checkpoint': str(ckpt)}}
        )
        latency = {'lockstep': summary(tick_latencies_ms(lockstep_clock))}
        if args.rclpy:
            dds_latencies, dds_scores = rclpy_run(data, args.split, [r.scenario_type for r in refs], ckpt)
            latency['rclpy_fastdds'] = {**summary(dds_latencies), 'scores': dds_scores}

    row = {
        'scenarios': len(refs),
        'ticks': ticks,
        'direct_s_per_tick': round(t_direct / ticks, 5),
        'graph_planner_s_per_tick': round(t_planner / ticks, 5),
        'graph_full_s_per_tick': round(t_full / ticks, 5),
        'scores_equal': direct == planner_scores == full_scores
        and latency.get('rclpy_fastdds', {}).get('scores', dict(zip(tokens, full_scores)))
        == dict(zip(tokens, full_scores)),
        'scores': direct,
        'tick_latency_full_graph': latency,
    }
    print(
        f'direct {t_direct:.1f} s, sim_bridge+planner nodes {t_planner:.1f} s, '
        f'full graph {t_full:.1f} s for {ticks} ticks'
    )
    print(json.dumps(row))
    return 0 if row['scores_equal'] else 1
