"""Hand-built nuPlan-format map and log shared by the lilo_common data-layer tests.

The map: two roadblocks of two eastbound lanes (x 0..50 and 60..110, lane width 3.5 m, the left lane at
y 0..3.5 has lane_index 0), joined through an intersection (x 50..60) by a roadblock connector holding two
straight lane connectors; a crosswalk and a traffic-light stop line at the intersection entry, a walkway
north of the road and a carpark area south of it.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from lilo_common.maps.map_data import STOP_TRAFFIC_LIGHT, Feature, MapData
from lilo_common.nuplan_db.log_data import LogData, ScenarioTag, Scene, Track

W = 3.5


def box(x0, y0, x1, y1):
    return shapely.box(x0, y0, x1, y1)


def line(*pts):
    return shapely.LineString(pts)


def build_two_lane_map(name='us-test-town', version='1.0.0') -> MapData:
    lanes, baselines, boundaries = [], [], []
    # lane fid, group, index, x0, x1, y0, y1, speed limit
    specs = [
        ('1', 100, 0, 0, 50, 0, W, 13.0),
        ('2', 100, 1, 0, 50, -W, 0, 11.0),
        ('3', 101, 0, 60, 110, 0, W, 15.0),
        ('4', 101, 1, 60, 110, -W, 0, None),
    ]
    bfid = 500
    for fid, group, index, x0, x1, y0, y1, vmax in specs:
        left, right = str(bfid), str(bfid + 1)
        boundaries += [Feature(left, line((x0, y1), (x1, y1))), Feature(right, line((x0, y0), (x1, y0)))]
        bfid += 2
        lanes.append(
            Feature(
                fid,
                box(x0, y0, x1, y1),
                {
                    'lane_fid': int(fid),
                    'lane_group_fid': group,
                    'lane_index': index,
                    'left_boundary_fid': int(left),
                    'right_boundary_fid': int(right),
                    'speed_limit_mps': vmax,
                },
            )
        )
        yc = (y0 + y1) / 2
        baselines.append(
            Feature(
                str(200 + int(fid)),
                line((x0, yc), ((x0 + x1) / 2, yc), (x1, yc)),
                {'lane_fid': int(fid), 'lane_connector_fid': None},
            )
        )
    connectors, conn_polys = [], []
    for fid, exit_lane, entry_lane, y0, y1, stops in (('10', 1, 3, 0, W, '50'), ('11', 2, 4, -W, 0, '')):
        yc = (y0 + y1) / 2
        connectors.append(
            Feature(
                fid,
                line((50, yc), (60, yc)),
                {
                    'exit_lane_fid': exit_lane,
                    'entry_lane_fid': entry_lane,
                    'lane_group_connector_fid': 20,
                    'speed_limit_mps': 8.0,
                    'traffic_light_stop_line_fids': stops,
                    'intersection_fid': 30,
                },
            )
        )
        conn_polys.append(
            Feature(
                str(300 + int(fid)),
                box(50, y0, 60, y1),
                {'lane_connector_fid': int(fid), 'left_boundary_fid': None, 'right_boundary_fid': None},
            )
        )
        baselines.append(
            Feature(
                str(400 + int(fid)),
                line((50, yc), (55, yc), (60, yc)),
                {'lane_fid': None, 'lane_connector_fid': int(fid)},
            )
        )
    layers = {
        'lanes_polygons': lanes,
        'lane_connectors': connectors,
        'gen_lane_connectors_scaled_width_polygons': conn_polys,
        'baseline_paths': baselines,
        'boundaries': boundaries,
        'lane_groups_polygons': [Feature('100', box(0, -W, 50, W)), Feature('101', box(60, -W, 110, W))],
        'lane_group_connectors': [
            Feature(
                '20', box(50, -W, 60, W), {'from_lane_group_fid': 100, 'to_lane_group_fid': 101, 'intersection_fid': 30}
            )
        ],
        'stop_polygons': [Feature('50', box(49, 0, 50, W), {'stop_polygon_type_fid': STOP_TRAFFIC_LIGHT})],
        'crosswalks': [Feature('40', box(52, -W - 1, 55, W + 1))],
        'intersections': [Feature('30', box(50, -W - 2, 60, W + 2))],
        'walkways': [Feature('60', box(0, W + 2, 110, W + 4))],
        'carpark_areas': [Feature('70', box(20, -W - 8, 40, -W))],
        'generic_drivable_areas': [Feature('80', box(110, -W, 115, W))],
        'road_segments': [Feature('90', box(0, -W, 50, W)), Feature('91', box(60, -W, 110, W))],
    }
    return MapData(name=name, version=version, layers=layers, meta={'projectedCoordSystem': 'EPSG:32619'})


@pytest.fixture
def two_lane_map() -> MapData:
    return build_two_lane_map()


def build_small_log(
    num_scenes=5, scene_frames=400, tag_frames=(1000,), log_name='2021.06.01.12.00.00_test', map_name='us-test-town'
) -> LogData:
    """A log of ``num_scenes`` consecutive 20 s scenes at 20 Hz: the ego drives east, two tracks around it.

    Every value varies per frame so that a mix-up of frames or columns shows in the round trip.
    """
    n = num_scenes * scene_frames
    t = np.arange(n) * 50_000 + 1_622_548_800_000_000
    s = np.arange(n) * 0.05
    heading = 0.3 * np.sin(s / 7.0) + np.where(np.arange(n) % 2, 3.0, -3.0)  # spans both signs near +-pi
    ego = np.stack(
        [
            1000.0 + 8.0 * s,
            2000.0 + np.sin(s),
            0.1 * np.cos(s),
            heading,
            8.0 + np.sin(s),
            0.01 * np.cos(s),
            0.2 * np.cos(s),
            -0.05 * np.sin(s),
        ],
        -1,
    )
    tracks = [
        Track('00000000000000a1', 'vehicle', 4.8, 2.0, 1.6),
        Track('00000000000000a2', 'pedestrian', 0.6, 0.6, 1.8),
        Track('00000000000000a3', 'traffic_cone', 0.4, 0.4, 0.7),
    ]
    rows = []
    for f in range(n):
        rows.append([f, 0, ego[f, 0] + 15.0, ego[f, 1], 0.0, 0.01 * f, 8.5, 0.1, 4.8 + 1e-4 * f, 2.0, 1.6])
        if f % 3:  # the pedestrian is missing from every third frame
            rows.append([f, 1, ego[f, 0] + 5.0, ego[f, 1] + 4.0, 0.0, 1.5, 0.0, -1.2, 0.6, 0.6, 1.8])
        rows.append([f, 2, 1300.0, 2003.0, 0.0, 0.0, 0.0, 0.0, 0.4, 0.4, 0.7])
    lights = [(f, 10, ('green', 'yellow', 'red')[(f // 100) % 3]) for f in range(n)]
    lights += [(f, 11, 'red') for f in range(0, n, 2)]
    scenes = [
        Scene(
            f'scene-{i:04d}',
            i * scene_frames,
            (i + 1) * scene_frames - 1,
            ['100', '20', '101'],
            (i + 1) * scene_frames - 1,
        )
        for i in range(num_scenes)
    ]
    tags = [ScenarioTag(f, 'following_lane_with_lead', 0) for f in tag_frames]
    return LogData(
        log_name=log_name,
        map_name=map_name,
        location=map_name.removeprefix('us-').replace(
            '-', '_'
        ),  # nuPlan's area: 'las_vegas' in 'us-nv-las-vegas-strip'
        timestamps_us=t,
        ego=ego,
        tracks=tracks,
        boxes=np.array(rows, dtype=float),
        traffic_lights=lights,
        scenes=scenes,
        tags=tags,
    )


@pytest.fixture
def make_small_log():
    """The :func:`build_small_log` builder (tests pass their own scene and tag layout)."""
    return build_small_log
