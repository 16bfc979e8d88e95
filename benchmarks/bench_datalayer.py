"""Data-layer speed: writing logs and maps, discovering and loading scenarios, map API build and queries.

`lilo bench datalayer [--frames F] [--agents A] [--repeats R]`; the last line is one JSON object with
seconds per operation (medians) and rates.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

from lilo_common.maps.gpkg import read_gpkg, write_gpkg
from lilo_common.maps.map_api import MapAPI
from lilo_common.maps.map_data import LAYER_COLUMNS, Feature, MapData
from lilo_common.nuplan_db.log_data import LogData, ScenarioTag, Scene, Track
from lilo_common.nuplan_db.scenario_builder import discover_scenarios, load_scenario
from lilo_common.nuplan_db.writer import write_log


def _log(frames: int, agents: int, seed: int = 0) -> LogData:
    rng = np.random.default_rng(seed)
    t = np.arange(frames) * 50_000 + 1_600_000_000_000_000
    s = np.arange(frames) * 0.05 * 10.0
    ego = np.stack(
        [
            s,
            np.zeros(frames),
            np.zeros(frames),
            np.zeros(frames),
            np.full(frames, 10.0),
            np.zeros(frames),
            np.zeros(frames),
            np.zeros(frames),
        ],
        -1,
    )
    tracks = [Track(f'{i + 1:016x}', 'vehicle', 4.5, 2.0, 1.6) for i in range(agents)]
    f, a = np.meshgrid(np.arange(frames), np.arange(agents), indexing='ij')
    f, a = f.ravel(), a.ravel()
    boxes = np.stack(
        [
            f,
            a,
            rng.normal(size=f.size) * 50,
            rng.normal(size=f.size) * 50,
            np.zeros(f.size),
            rng.uniform(-3, 3, f.size),
            rng.normal(size=f.size),
            rng.normal(size=f.size),
            np.full(f.size, 4.5),
            np.full(f.size, 2.0),
            np.full(f.size, 1.6),
        ],
        -1,
    )
    lights = [(k, c, 'green') for k in range(frames) for c in range(8)]
    per_scene = frames // 5
    scenes = [
        Scene(f'scene-{i}', i * per_scene, (i + 1) * per_scene - 1, ['1', '2'], (i + 1) * per_scene - 1)
        for i in range(5)
    ]
    tags = [ScenarioTag(2 * per_scene + per_scene // 2, 'changing_lane')]
    return LogData(
        'bench-log',
        'bench-town',
        'bench-town',
        timestamps_us=t,
        ego=ego,
        tracks=tracks,
        boxes=boxes,
        traffic_lights=lights,
        scenes=scenes,
        tags=tags,
    )


def _grid_map(n_roads: int) -> MapData:
    """n_roads parallel 2-lane roads of 200 m, each with its baselines: a map of a few thousand features."""
    layers = {name: [] for name in LAYER_COLUMNS}
    fid = 1
    for r in range(n_roads):
        y0 = 20.0 * r
        layers['lane_groups_polygons'].append(Feature(str(fid), shapely.box(0, y0, 200, y0 + 7)))
        layers['road_segments'].append(Feature(str(fid + 1), shapely.box(0, y0, 200, y0 + 7)))
        group = fid
        fid += 2
        for k in range(2):
            yc = y0 + 1.75 + 3.5 * k
            layers['lanes_polygons'].append(
                Feature(
                    str(fid),
                    shapely.box(0, yc - 1.75, 200, yc + 1.75),
                    {
                        'lane_fid': fid,
                        'lane_group_fid': group,
                        'lane_index': 1 - k,
                        'left_boundary_fid': None,
                        'right_boundary_fid': None,
                        'speed_limit_mps': 15.0,
                    },
                )
            )
            layers['baseline_paths'].append(
                Feature(
                    str(fid + 1),
                    shapely.LineString(np.stack([np.linspace(0, 200, 41), np.full(41, yc)], -1)),
                    {'lane_fid': fid, 'lane_connector_fid': None},
                )
            )
            fid += 2
    return MapData('bench-town', '1.0', layers, {'projectedCoordSystem': 'EPSG:32619'})


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='lilo bench datalayer')
    ap.add_argument('--frames', type=int, default=2000, help='20 Hz frames per log (2000 = 100 s, 5 scenes)')
    ap.add_argument('--agents', type=int, default=40, help='tracked objects per frame')
    ap.add_argument('--roads', type=int, default=250, help='roads of the benchmark map (4 features each)')
    ap.add_argument('--repeats', type=int, default=5)
    args = ap.parse_args(argv)
    log = _log(args.frames, args.agents)
    m = _grid_map(args.roads)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / 'bench.db'
        write_s = _median_time(lambda: write_log(log, db), args.repeats)
        discover_s = _median_time(lambda: discover_scenarios([db]), args.repeats)
        ref = discover_scenarios([db])[0]
        load_s = _median_time(lambda: load_scenario(ref, None), args.repeats)
        gpkg = Path(tmp) / 'bench-town' / '1.0' / 'map.gpkg'
        write_gpkg_s = _median_time(lambda: write_gpkg(m, gpkg), args.repeats)
        read_gpkg_s = _median_time(lambda: read_gpkg(gpkg), args.repeats)
        build_s = _median_time(lambda: MapAPI(m), args.repeats)
        api = MapAPI(m)
        pts = np.random.default_rng(1).uniform([0, 0], [200, 20 * args.roads], size=(10_000, 2))
        contain_s = _median_time(lambda: api.edges_containing(pts), args.repeats)
        drivable_s = _median_time(lambda: api.is_in_layer(pts, 'drivable_area'), args.repeats)
        db_mb = db.stat().st_size / 1e6
    result = {
        'log_frames': args.frames,
        'log_boxes': int(len(log.boxes)),
        'log_mb': round(db_mb, 2),
        'write_log_s': round(write_s, 4),
        'logs_per_s': round(1.0 / write_s, 2),
        'discover_s': round(discover_s, 5),
        'load_scenario_s': round(load_s, 4),
        'scenarios_loaded_per_s': round(1.0 / load_s, 1),
        'map_features': sum(len(v) for v in m.layers.values()),
        'write_gpkg_s': round(write_gpkg_s, 4),
        'read_gpkg_s': round(read_gpkg_s, 4),
        'map_api_build_s': round(build_s, 4),
        'edges_containing_10k_points_s': round(contain_s, 4),
        'is_in_drivable_10k_points_s': round(drivable_s, 5),
    }
    print(json.dumps(result))
    return 0
