"""Perception latency per frame: scene tensors (and, separately, the motion description) on CPU.

    lilo bench perception [--data DIR] [--split val14] [--per-type 1] [--frames 30]

Without ``--data`` a small val14 set (1 scenario per type) is generated into a temporary folder first.
The per-map index is built before timing (it is built once per map in a run); every timed frame is a full
``scenario_tensors`` call at an iteration spread over the scenario.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from lilo_common.cli import main as lilo_main
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.errors import LiloError
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_perception.config import load_config
    from lilo_perception.map_index import map_index_for
    from lilo_perception.motion_description import describe_scene
    from lilo_perception.scene_tensors import scenario_tensors

    p = argparse.ArgumentParser(prog='lilo bench perception', description=__doc__.splitlines()[0])
    p.add_argument('--data', default=None)
    p.add_argument('--split', default='val14')
    p.add_argument('--per-type', type=int, default=1)
    p.add_argument('--frames', type=int, default=30, help='timed frames per scenario')
    args = p.parse_args(argv)
    cfg = load_config()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / 'data'
        if args.data is None:
            rc = lilo_main(
                ['data', 'generate', '--split', args.split, '--out', str(data), '--per-type', str(args.per_type)]
            )
            if rc:
                raise LiloError('lilo data generate failed')
        refs = load_split(data, args.split, per_type=args.per_type)
        root = maps_root(data)
        tensor_ms, text_ms, edges = [], [], 0
        for ref in refs:
            sc = load_scenario(ref, root)
            index = map_index_for(sc.map_api, cfg.dense_spacing_m, cfg.crosswalk_points)
            edges = max(edges, len(index.edge_ids))
            for it in np.linspace(0, sc.num_iterations - 1, args.frames).astype(int):
                t0 = time.perf_counter()
                st = scenario_tensors(sc, int(it), cfg, index)
                t1 = time.perf_counter()
                describe_scene(st, cfg)
                t2 = time.perf_counter()
                tensor_ms.append((t1 - t0) * 1e3)
                text_ms.append((t2 - t1) * 1e3)
    t, d = np.array(tensor_ms), np.array(text_ms)
    print(f'perception: {len(t)} frames from {len(refs)} scenarios (largest map: {edges} lanes/connectors)')
    print(
        json.dumps(
            {
                'median_ms': round(float(np.median(t)), 3),
                'p90_ms': round(float(np.percentile(t, 90)), 3),
                'describe_median_ms': round(float(np.median(d)), 3),
                'frames': int(len(t)),
                'max_map_edges': int(edges),
            }
        )
    )
    return 0
