"""The logged expert of every generated scenario drives like a human (``situations.EXPERT_STYLES``): mostly
comfortable, at most 12 % over the speed limit, inside the drivable area, keeping gaps; walkers cross in
front of it where the type says so."""

from __future__ import annotations

import numpy as np
import pytest

from lilo_common.comfort import is_comfortable
from lilo_common.dataset import load_split, maps_root
from lilo_common.geometry import to_local
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.state import AgentType
from lilo_common.vehicle import PACIFICA
from lilo_scenarios.situations import MAX_EXPERT_SPEED_FACTOR


@pytest.fixture(scope='module')
def scenarios(small_dataset):
    return [load_scenario(r, maps_root(small_dataset)) for r in load_split(small_dataset, 'val14')]


def _states(scenario) -> np.ndarray:
    return np.stack([s.to_array() for s in scenario.ego_states])


def test_every_type_is_there(scenarios):
    assert len({s.scenario_type for s in scenarios}) == 14


def test_expert_mostly_within_comfort_bounds(scenarios):
    """Half the experts are careful drivers; hard brakers and speeders may leave the bounds."""
    comfortable = [bool(is_comfortable(_states(sc)[sc.history_len :], 0.1)) for sc in scenarios]
    assert sum(comfortable) >= len(scenarios) // 2, comfortable


def test_expert_within_speed_limits(scenarios):
    for sc in scenarios:
        api = sc.map_api
        centres = np.array([s.center() for s in sc.expert_trajectory])[:, :2]
        speeds = np.array([s.speed for s in sc.expert_trajectory])
        for objs, speed in zip(api.edges_containing(centres), speeds):
            limits = []
            for eid in objs:
                edge = api.edge(eid)
                if edge.is_connector:  # nuPlan: the max over the connector's incoming and outgoing lanes
                    limits += [api.edge(n).speed_limit_mps for n in edge.incoming_ids + edge.outgoing_ids]
                else:
                    limits.append(edge.speed_limit_mps)
            if limits and all(limits):
                assert speed <= MAX_EXPERT_SPEED_FACTOR * max(limits) + 1e-6, (sc.scenario_type, speed, limits)


def test_expert_inside_drivable_area_and_on_route(scenarios):
    for sc in scenarios:
        api = sc.map_api
        corners = np.concatenate([s.corners(PACIFICA) for s in sc.expert_trajectory])
        outside = ~api.is_in_layer(corners, 'drivable_area')
        if outside.any():
            assert api.distance_to_layer(corners[outside], 'drivable_area').max() < 0.3, sc.scenario_type
        centres = np.array([s.center() for s in sc.expert_trajectory])[:, :2]
        route = set(sc.route_roadblock_ids)
        for objs in api.edges_containing(centres):
            assert objs, sc.scenario_type  # always on a lane or a lane connector
            assert any(api.edge(e).roadblock_id in route for e in objs), sc.scenario_type


def test_expert_keeps_a_time_gap_to_vehicles_ahead(scenarios):
    """Vehicles in the ego's lane corridor ahead: bumper gap / ego speed stays above 0.5 s (a close
    follower's headway is 0.8-1.2 s; the careful expert's 1.6-2.0 s)."""
    for sc in scenarios:
        for k in range(sc.num_iterations):
            ego, objs = sc.ego_at(k), sc.objects_at(k)
            if ego.speed < 0.5 or not len(objs):
                continue
            local = to_local(objs.pose[:, :2], (ego.x, ego.y, ego.heading))
            ahead = (local[:, 0] > 0) & (np.abs(local[:, 1]) < 1.5) & (objs.types == AgentType.VEHICLE)
            if ahead.any():
                gap = (local[ahead, 0] - objs.size[ahead, 0] / 2 - PACIFICA.front_length).min()
                assert gap / ego.speed > 0.5, (sc.scenario_type, k, gap, ego.speed)


def test_walkers_cross_in_front_of_the_ego_and_it_yields(scenarios):
    sc = next(s for s in scenarios if s.scenario_type == 'waiting_for_pedestrian_to_cross')
    api = sc.map_api
    crossing_ahead = []
    for k in range(sc.num_iterations):
        ego, objs = sc.ego_at(k), sc.objects_at(k)
        peds = objs.types == AgentType.PEDESTRIAN
        if not peds.any():
            continue
        xy = objs.pose[peds, :2]
        local = to_local(xy, (ego.x, ego.y, ego.heading))
        on_cw = api.is_in_layer(xy, 'crosswalks')
        front = (local[:, 0] > PACIFICA.front_length) & (local[:, 0] < 40.0) & (np.abs(local[:, 1]) < 8.0)
        if (on_cw & front).any():
            crossing_ahead.append(k)
    assert crossing_ahead, 'no walker on a crosswalk in front of the ego'
    speeds = np.array([sc.ego_at(k).speed for k in crossing_ahead])
    assert speeds.min() < 1.0  # the ego slows down (to a stop) for them


def test_scenario_types_show_their_situation(scenarios):
    by_type = {s.scenario_type: s for s in scenarios}
    speeds = {t: np.array([e.speed for e in s.expert_trajectory]) for t, s in by_type.items()}
    assert speeds['high_magnitude_speed'].mean() > 17.0
    assert speeds['low_magnitude_speed'].mean() < 5.0
    assert np.median(speeds['stationary_in_traffic']) < 0.5
    stopping = speeds['stopping_with_lead']
    assert stopping.min() < 0.5 * stopping.max()
    lateral = max(abs(e.ay) for e in by_type['high_lateral_acceleration'].expert_trajectory)
    assert lateral >= 2.6
    long_vehicle = by_type['behind_long_vehicle'].objects_at(0)
    assert (long_vehicle.size[:, 0] > 9.0).any()
