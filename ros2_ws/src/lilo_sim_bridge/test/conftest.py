"""Hand-built map and ego/track builders for the simulator and metric tests.

The map ("sim-test-town"), all eastbound:
- roadblock 100: lanes 1 (y 0..3.5, limit 10 m/s) and 2 (y −3.5..0, limit 10 m/s), x 0..100;
- roadblock connector 20 in intersection 30 (x 100..120, y −5.5..5.5): connectors 10 (1 -> 3) and 11
  (2 -> 4), own limit 5 m/s (which the speed metric must ignore);
- roadblock 101: lanes 3 and 4 (limit 15 m/s; lane 4 has none), x 120..220;
- a generic drivable area (x −40..0, y −3.5..3.5) with no lanes;
- road segments under both roadblocks.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from lilo_common.maps.map_api import MapAPI
from lilo_common.maps.map_data import Feature, MapData
from lilo_common.state import AgentType, TrackedObjects
from lilo_common.state import StateIndex as S

W = 3.5


def _line(*pts):
    return shapely.LineString(pts)


def build_test_map_data(connector_limit=5.0) -> MapData:
    lanes, baselines = [], []
    for fid, group, index, x0, x1, y0, y1, vmax in (
        ('1', 100, 0, 0, 100, 0, W, 10.0),
        ('2', 100, 1, 0, 100, -W, 0, 10.0),
        ('3', 101, 0, 120, 220, 0, W, 15.0),
        ('4', 101, 1, 120, 220, -W, 0, None),
    ):
        lanes.append(
            Feature(
                fid,
                shapely.box(x0, y0, x1, y1),
                {
                    'lane_fid': int(fid),
                    'lane_group_fid': group,
                    'lane_index': index,
                    'left_boundary_fid': None,
                    'right_boundary_fid': None,
                    'speed_limit_mps': vmax,
                },
            )
        )
        yc = (y0 + y1) / 2
        baselines.append(
            Feature(str(200 + int(fid)), _line((x0, yc), (x1, yc)), {'lane_fid': int(fid), 'lane_connector_fid': None})
        )
    connectors, polys = [], []
    for fid, exit_lane, entry_lane, y0, y1 in (('10', 1, 3, 0, W), ('11', 2, 4, -W, 0)):
        yc = (y0 + y1) / 2
        connectors.append(
            Feature(
                fid,
                _line((100, yc), (120, yc)),
                {
                    'exit_lane_fid': exit_lane,
                    'entry_lane_fid': entry_lane,
                    'lane_group_connector_fid': 20,
                    'speed_limit_mps': connector_limit,
                    'traffic_light_stop_line_fids': '',
                    'intersection_fid': 30,
                },
            )
        )
        polys.append(
            Feature(
                str(300 + int(fid)),
                shapely.box(100, y0, 120, y1),
                {'lane_connector_fid': int(fid), 'left_boundary_fid': None, 'right_boundary_fid': None},
            )
        )
        baselines.append(
            Feature(
                str(400 + int(fid)), _line((100, yc), (120, yc)), {'lane_fid': None, 'lane_connector_fid': int(fid)}
            )
        )
    layers = {
        'lanes_polygons': lanes,
        'lane_connectors': connectors,
        'gen_lane_connectors_scaled_width_polygons': polys,
        'baseline_paths': baselines,
        'boundaries': [],
        'lane_groups_polygons': [
            Feature('100', shapely.box(0, -W, 100, W)),
            Feature('101', shapely.box(120, -W, 220, W)),
        ],
        'lane_group_connectors': [
            Feature(
                '20',
                shapely.box(100, -W, 120, W),
                {'from_lane_group_fid': 100, 'to_lane_group_fid': 101, 'intersection_fid': 30},
            )
        ],
        'stop_polygons': [],
        'crosswalks': [],
        'intersections': [Feature('30', shapely.box(100, -W - 2, 120, W + 2))],
        'walkways': [],
        'carpark_areas': [],
        'generic_drivable_areas': [Feature('80', shapely.box(-40, -W, 0, W))],
        'road_segments': [Feature('90', shapely.box(0, -W, 100, W)), Feature('91', shapely.box(120, -W, 220, W))],
    }
    return MapData('sim-test-town', '1.0', layers, {'projectedCoordSystem': 'EPSG:32619'})


def build_test_map(connector_limit=5.0) -> MapAPI:
    return MapAPI(build_test_map_data(connector_limit))


def ego_states(x, y, heading=0.0, speed=None, dt=0.1):
    """(N, 11) rear-axle states along the given points; speed defaults to the finite-difference speed."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    y = np.broadcast_to(np.asarray(y, dtype=float), (n,))
    s = np.zeros((n, S.size()))
    s[:, S.X], s[:, S.Y] = x, y
    s[:, S.HEADING] = heading
    if speed is None:
        speed = np.gradient(x, dt) if n > 1 else 0.0
    s[:, S.VELOCITY_X] = speed
    return s


def times(n, dt=0.1):
    return (np.arange(n) * dt * 1e6).astype(np.int64) + 1_000_000


def tracks(*objs):
    """TrackedObjects from (token, type, x, y, heading, length, width, vx, vy) tuples."""
    if not objs:
        return TrackedObjects()
    tok = [o[0] for o in objs]
    return TrackedObjects(
        tokens=[f'b{t}' for t in tok],
        track_tokens=tok,
        types=np.array([int(o[1]) for o in objs], dtype=np.int8),
        pose=np.array([o[2:5] for o in objs], dtype=float),
        size=np.array([[o[5], o[6], 1.5] for o in objs], dtype=float),
        velocity=np.array([o[7:9] for o in objs], dtype=float),
    )


@pytest.fixture(scope='session')
def test_map() -> MapAPI:
    return build_test_map()


@pytest.fixture
def sim_builders():
    """The builder functions above, for test modules (importlib mode cannot import conftest)."""
    return {
        'ego_states': ego_states,
        'times': times,
        'tracks': tracks,
        'build_test_map': build_test_map,
        'AgentType': AgentType,
    }


def make_scenario(
    map_api,
    speed=8.0,
    y=1.75,
    x0=5.0,
    iterations=151,
    objects=None,
    lights=None,
    route=('100', '20', '101'),
    token='00000000000000aa',
):
    """A scenario on the test map: the logged ego drives east at constant ``speed``.

    ``objects(k)`` gives the TrackedObjects of frame k (0 = first history frame); ``lights(k)`` the lights.
    """
    from lilo_common.scenario import Scenario
    from lilo_common.state import EgoState

    total = 20 + iterations
    t = (np.arange(total) * 100_000 + 1_000_000_000).astype(np.int64)
    xs = x0 + speed * 0.1 * np.arange(total)
    ego = [EgoState(int(t[k]), float(xs[k]), y, 0.0, vx=speed) for k in range(total)]
    objs = [objects(k) if objects else TrackedObjects() for k in range(total)]
    tls = [lights(k) if lights else {} for k in range(total)]
    return Scenario(
        token=token,
        log_name='test-log',
        scenario_type='following_lane_with_lead',
        map_name=map_api.name,
        timestamps_us=t,
        ego_states=ego,
        tracked_objects=objs,
        traffic_lights=tls,
        route_roadblock_ids=list(route),
        mission_goal=(float(xs[-1]), y, 0.0),
        history_len=20,
        _map_api=map_api,
    )


@pytest.fixture
def scenario_factory(test_map):
    return lambda **kw: make_scenario(test_map, **kw)


def write_test_dataset(root):
    """DIR/maps + DIR/splits/mini/<log>.db: 24 s at 20 Hz, 6 scenes of 4 s, 3 tagged frames in valid scenes.

    The ego drives east in lane 1 at 6 m/s behind a car 25 m ahead at the same speed; a parked car stands
    in lane 2.
    """
    from pathlib import Path

    from lilo_common.maps.gpkg import write_maps_root
    from lilo_common.nuplan_db.log_data import LogData, ScenarioTag, Scene, Track
    from lilo_common.nuplan_db.writer import write_log

    root = Path(root)
    write_maps_root(root / 'maps', [build_test_map_data()])
    n = 480
    t = np.arange(n) * 50_000 + 1_622_548_800_000_000
    x = 5.0 + 6.0 * np.arange(n) * 0.05
    ego = np.stack(
        [x, np.full(n, 1.75), np.zeros(n), np.zeros(n), np.full(n, 6.0), np.zeros(n), np.zeros(n), np.zeros(n)], -1
    )
    tracks = [Track('00000000000000c1', 'vehicle', 4.6, 2.0, 1.6), Track('00000000000000c2', 'vehicle', 4.6, 2.0, 1.6)]
    rows = []
    for f in range(n):
        rows.append([f, 0, x[f] + 1.461 + 25.0, 1.75, 0.0, 0.0, 6.0, 0.0, 4.6, 2.0, 1.6])
        rows.append([f, 1, 60.0, -1.75, 0.0, 0.0, 0.0, 0.0, 4.6, 2.0, 1.6])
    scenes = [
        Scene(f'scene-{i:04d}', i * 80, (i + 1) * 80 - 1, ['100', '20', '101'], (i + 1) * 80 - 1) for i in range(6)
    ]
    tags = [
        ScenarioTag(200, 'following_lane_with_lead', 0),
        ScenarioTag(220, 'following_lane_with_lead', 0),
        ScenarioTag(260, 'stationary_in_traffic', None),
    ]
    log = LogData(
        log_name='2021.06.01.12.00.00_simtest',
        map_name='sim-test-town',
        location='sim-test-town',
        timestamps_us=t,
        ego=ego,
        tracks=tracks,
        boxes=np.array(rows, dtype=float),
        scenes=scenes,
        tags=tags,
    )
    (root / 'splits' / 'mini').mkdir(parents=True, exist_ok=True)
    write_log(log, root / 'splits' / 'mini' / f'{log.log_name}.db')
    return root


@pytest.fixture(scope='session')
def sim_dataset(tmp_path_factory):
    return write_test_dataset(tmp_path_factory.mktemp('simdata'))
