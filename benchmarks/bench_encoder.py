"""Scene-encoder latency: one scene (batch 1) through the model on CPU, median over many runs.

    lilo bench encoder [--ckpt CKPT] [--threads 1] [--runs 300]

Inputs are full-size perception tensors with every mask True (the worst case: no padded tokens). Without
a checkpoint file, a freshly initialised model of the packaged config is timed (same cost).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch


def main(argv=None) -> int:
    from lilo_common.errors import LiloError
    from lilo_encoder.checkpoint import default_checkpoint_path, load_checkpoint
    from lilo_encoder.config import load_config
    from lilo_encoder.model import SceneEncoder
    from lilo_perception.config import load_config as load_perception
    from lilo_perception.scene_tensors import ARRAY_KEYS

    p = argparse.ArgumentParser(prog='lilo bench encoder', description=__doc__.splitlines()[0])
    p.add_argument('--ckpt', default=None)
    p.add_argument('--threads', type=int, default=1)
    p.add_argument('--runs', type=int, default=300)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    path = args.ckpt or default_checkpoint_path()
    try:
        ckpt = load_checkpoint(path)
        model, pcfg, weights = ckpt.model, ckpt.perception, str(path)
    except LiloError:
        if args.ckpt:
            raise
        cfg = load_config()
        model, pcfg, weights = SceneEncoder(cfg.model, len(cfg.scenario_types)).eval(), load_perception(), 'random'
    rng = np.random.default_rng(0)
    shapes = {
        'lanes': (pcfg.max_lanes, pcfg.lane_points, 7),
        'crosswalks': (pcfg.max_crosswalks, pcfg.crosswalk_points, 3),
        'route_lanes': (pcfg.max_route_lanes, pcfg.route_lane_points, 3),
        'agents': (pcfg.max_agents, pcfg.history_steps, 11),
        'ego': (pcfg.history_steps, 8),
    }
    batch = {}
    for k in ARRAY_KEYS:
        if k.endswith('_mask'):
            batch[k] = torch.ones((1, *shapes[k[:-5]][:-1]), dtype=torch.bool)
        else:
            batch[k] = torch.from_numpy(rng.normal(size=(1, *shapes[k])).astype(np.float32))
    times = []
    with torch.inference_mode():
        for _ in range(20):
            model(batch)
        for _ in range(args.runs):
            t0 = time.perf_counter()
            model(batch)
            times.append((time.perf_counter() - t0) * 1e3)
    t = np.array(times)
    params = sum(p.numel() for p in model.parameters())
    print(f'encoder: {params} parameters, {args.threads} thread(s), weights {weights}')
    print(
        json.dumps(
            {
                'median_ms': round(float(np.median(t)), 3),
                'p90_ms': round(float(np.percentile(t, 90)), 3),
                'runs': args.runs,
                'threads': args.threads,
                'batch': 1,
                'parameters': int(params),
            }
        )
    )
    return 0
