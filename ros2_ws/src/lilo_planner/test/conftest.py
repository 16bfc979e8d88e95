"""Hand-built maps and planner inputs for the planner tests.

``straight_road(n)``: ``n`` roadblocks ``100 + k`` of two eastbound lanes (50 m long, 3.5 m wide; lane
``1000 + 10k + 1`` is the left lane at y 0..3.5, ``+ 2`` the right one at y -3.5..0) joined by 10 m roadblock
connectors ``300 + k`` holding two straight lane connectors (``2000 + 10k + 1`` left, ``+ 2`` right), so
roadblock k spans x = 60k .. 60k + 50 and its connector x = 60k + 50 .. 60k + 60. Speed limit 15 m/s on lanes,
10 m/s on connectors, unless given.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from lilo_common.maps.map_api import MapAPI
from lilo_common.maps.map_data import Feature, MapData
from lilo_common.planning import PlannerInitialization, PlannerInput
from lilo_common.state import AgentType, EgoState, TrackedObjects

W = 3.5
LANE_SPEED = 15.0
CONNECTOR_SPEED = 10.0


def _line(x0, x1, y, n=11):
    return shapely.LineString(np.column_stack([np.linspace(x0, x1, n), np.full(n, y)]))


def rb(k):
    return str(100 + k)


def rbc(k):
    return str(300 + k)


def lane(k, j=0):
    """Lane j (0 left, 1 right) of roadblock k."""
    return str(1000 + 10 * k + j + 1)


def conn(k, j=0):
    """Lane connector j after roadblock k."""
    return str(2000 + 10 * k + j + 1)


def build_straight_road(
    n_blocks: int = 4, lane_speed: float = LANE_SPEED, connector_speed: float = CONNECTOR_SPEED
) -> MapData:
    lanes, conns, conn_polys, baselines, groups, group_conns = [], [], [], [], [], []
    for k in range(n_blocks):
        x0 = 60.0 * k
        groups.append(Feature(rb(k), shapely.box(x0, -W, x0 + 50, W)))
        for j, (y0, y1) in enumerate(((0.0, W), (-W, 0.0))):
            fid = lane(k, j)
            lanes.append(
                Feature(
                    fid,
                    shapely.box(x0, y0, x0 + 50, y1),
                    {
                        'lane_fid': int(fid),
                        'lane_group_fid': int(rb(k)),
                        'lane_index': j,
                        'left_boundary_fid': None,
                        'right_boundary_fid': None,
                        'speed_limit_mps': lane_speed,
                    },
                )
            )
            baselines.append(
                Feature(
                    str(5000 + int(fid)),
                    _line(x0, x0 + 50, (y0 + y1) / 2),
                    {'lane_fid': int(fid), 'lane_connector_fid': None},
                )
            )
            if k + 1 < n_blocks:
                cid = conn(k, j)
                conns.append(
                    Feature(
                        cid,
                        _line(x0 + 50, x0 + 60, (y0 + y1) / 2, 3),
                        {
                            'exit_lane_fid': int(fid),
                            'entry_lane_fid': int(lane(k + 1, j)),
                            'lane_group_connector_fid': int(rbc(k)),
                            'speed_limit_mps': connector_speed,
                            'traffic_light_stop_line_fids': '',
                            'intersection_fid': 400 + k,
                        },
                    )
                )
                conn_polys.append(
                    Feature(
                        str(6000 + int(cid)),
                        shapely.box(x0 + 50, y0, x0 + 60, y1),
                        {'lane_connector_fid': int(cid), 'left_boundary_fid': None, 'right_boundary_fid': None},
                    )
                )
                baselines.append(
                    Feature(
                        str(7000 + int(cid)),
                        _line(x0 + 50, x0 + 60, (y0 + y1) / 2, 3),
                        {'lane_fid': None, 'lane_connector_fid': int(cid)},
                    )
                )
        if k + 1 < n_blocks:
            group_conns.append(
                Feature(
                    rbc(k),
                    shapely.box(x0 + 50, -W, x0 + 60, W),
                    {
                        'from_lane_group_fid': int(rb(k)),
                        'to_lane_group_fid': int(rb(k + 1)),
                        'intersection_fid': 400 + k,
                    },
                )
            )
    inters = [Feature(str(400 + k), shapely.box(60.0 * k + 50, -W, 60.0 * k + 60, W)) for k in range(n_blocks - 1)]
    layers = {
        'lanes_polygons': lanes,
        'lane_connectors': conns,
        'gen_lane_connectors_scaled_width_polygons': conn_polys,
        'baseline_paths': baselines,
        'boundaries': [],
        'lane_groups_polygons': groups,
        'lane_group_connectors': group_conns,
        'stop_polygons': [],
        'crosswalks': [],
        'intersections': inters,
        'walkways': [],
        'carpark_areas': [],
        'generic_drivable_areas': [],
        'road_segments': [],
    }
    return MapData(name='us-test-straight', version='1.0', layers=layers, meta={})


def route_ids(n_blocks: int = 4) -> list[str]:
    out = []
    for k in range(n_blocks):
        out.append(rb(k))
        if k + 1 < n_blocks:
            out.append(rbc(k))
    return out


@pytest.fixture(scope='session')
def straight_api() -> MapAPI:
    return MapAPI(build_straight_road(4))


def ego_state(x=10.0, y=1.75, heading=0.0, v=10.0, time_us=0) -> EgoState:
    return EgoState(time_us, x, y, heading, vx=v)


def objects(*boxes) -> TrackedObjects:
    """Tracked objects from (token, type, x, y, heading, vx, vy[, length, width]) tuples."""
    if not boxes:
        return TrackedObjects()
    toks, types, pose, size, vel = [], [], [], [], []
    for b in boxes:
        token, kind, x, y, h, vx, vy = b[:7]
        length, width = (b[7], b[8]) if len(b) > 7 else (4.5, 2.0)
        toks.append(token)
        types.append(int(kind))
        pose.append((x, y, h))
        size.append((length, width, 1.7))
        vel.append((vx, vy))
    return TrackedObjects(
        list(toks),
        list(toks),
        np.array(types, dtype=np.int8),
        np.array(pose, float),
        np.array(size, float),
        np.array(vel, float),
    )


def planner_input(iteration, ego, objs=None, lights=None) -> PlannerInput:
    objs = objs if objs is not None else TrackedObjects()
    return PlannerInput(iteration, ego.time_us, [ego], [objs], dict(lights or {}))


def initialization(api, n_blocks=4) -> PlannerInitialization:
    return PlannerInitialization(route_ids(n_blocks), None, api)


VEHICLE = AgentType.VEHICLE


def drive(planner, api, ego, steps, objects_at=None, lights_at=None, n_blocks=4):
    """Closed loop: plan, then advance the ego one 0.1 s tick with the shared two-stage controller.

    ``objects_at(i)`` / ``lights_at(i)`` give the observation of iteration i. Returns the ego states.
    """
    from lilo_common.control import simulate_tracking

    planner.initialize(initialization(api, n_blocks))
    states = [ego]
    for i in range(steps):
        objs = objects_at(i) if objects_at else None
        lights = lights_at(i) if lights_at else None
        traj = planner.compute_trajectory(planner_input(i, ego, objs, lights))
        nxt = simulate_tracking(ego.to_array()[None], traj.states[None, :, :3], 1)[0, 1]
        ego = EgoState.from_array(ego.time_us + 100_000, nxt)
        states.append(ego)
    return states


@pytest.fixture(scope='session')
def kit():
    """The helpers of this file for test modules (importlib mode cannot import conftest by name)."""
    import types

    return types.SimpleNamespace(
        build_straight_road=build_straight_road,
        route_ids=route_ids,
        rb=rb,
        rbc=rbc,
        lane=lane,
        conn=conn,
        ego_state=ego_state,
        objects=objects,
        planner_input=planner_input,
        initialization=initialization,
        drive=drive,
        VEHICLE=VEHICLE,
        W=W,
        LANE_SPEED=LANE_SPEED,
    )
