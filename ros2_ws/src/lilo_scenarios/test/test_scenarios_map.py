"""The generated towns have nuPlan's topology, and the logs have the structure nuPlan's discovery needs."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
import shapely

from lilo_common.dataset import load_split, maps_root, split_db_paths
from lilo_common.maps.map_api import get_map_api
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_scenarios.generate import SPLITS, generate_split, scenario_rng
from lilo_scenarios.log_builder import BOX_RANGE_M
from lilo_scenarios.map_export import network_to_map
from lilo_scenarios.towns import TOWNS, build_town


@pytest.fixture(scope='module', params=sorted(TOWNS))
def town(request, small_dataset):
    return build_town(request.param), get_map_api(maps_root(small_dataset), request.param)


def test_meta_and_coordinates(town):
    net, api = town
    data = network_to_map(net)
    assert data.meta['projectedCoordSystem'] == 'EPSG:32619'
    lane = next(iter(api.lanes.values()))
    x, y = lane.baseline.xy[0]
    assert 300_000 < x < 400_000 and 4_600_000 < y < 4_800_000


def test_connectors_join_their_lanes(town):
    net, api = town
    assert api.lane_connectors
    for conn in api.lane_connectors.values():
        (exit_id,), (entry_id,) = conn.incoming_ids, conn.outgoing_ids
        exit_lane, entry_lane = api.lanes[exit_id], api.lanes[entry_id]
        assert np.linalg.norm(exit_lane.baseline.xy[-1] - conn.baseline.xy[0]) < 0.05
        assert np.linalg.norm(conn.baseline.xy[-1] - entry_lane.baseline.xy[0]) < 0.05
        assert conn.id in exit_lane.outgoing_ids and conn.id in entry_lane.incoming_ids
        assert conn.intersection_id in api.intersections
        for sid in conn.stop_line_ids:
            assert sid in api.stop_lines


def test_lanes_run_in_travel_direction_with_neighbours(town):
    net, api = town
    for lane in api.lanes.values():
        mid = lane.baseline.interpolate(lane.baseline.length / 2)
        assert lane.polygon.buffer(0.01).contains(shapely.Point(mid[:2]))
        if lane.left_neighbor_id is not None:
            left = api.lanes[lane.left_neighbor_id]
            _, lateral = lane.baseline.project(left.baseline.interpolate(left.baseline.length / 2)[None, :2])
            assert lateral[0] > 2.0  # the left neighbour lies to the left of the direction of travel
            assert left.lane_index == lane.lane_index - 1 and left.roadblock_id == lane.roadblock_id
    assert any(lane.left_neighbor_id for lane in api.lanes.values())


def test_drivable_area_covers_lanes_connectors_and_carparks(town):
    net, api = town
    for obj in list(api.lanes.values()) + list(api.lane_connectors.values()):
        pts = obj.baseline.xy
        assert (
            api.is_in_layer(pts[1:-1], 'drivable_area').all()
            or api.distance_to_layer(pts, 'drivable_area').max() < 0.05
        )
    assert api.carpark_areas and api.crosswalks and api.walkways and api.intersections


def test_four_way_signalized_intersections_with_all_turns(town):
    net, _ = town
    assert net.intersections
    for inter in net.intersections.values():
        conns = [e for e in net.connectors() if e.intersection == inter.id]
        assert {c.turn for c in conns} == {'left', 'right', 'straight'}
        assert all(c.signal_slot is not None and c.stop_line in net.stop_lines for c in conns)
        assert inter.plan.slots == 4
    limits = {round(e.speed_limit, 2) for e in net.lanes()}
    assert len(limits) >= 2


def test_log_structure_follows_nuplan(small_dataset):
    db = split_db_paths(small_dataset, 'val14')[0]
    con = sqlite3.connect(db)
    try:
        assert con.execute('SELECT COUNT(*) FROM lidar_pc').fetchone()[0] == 361
        ts = np.array([r[0] for r in con.execute('SELECT timestamp FROM lidar_pc ORDER BY timestamp')])
        assert set(np.diff(ts)) == {50_000}
        scenes = con.execute('SELECT name, roadblock_ids, goal_ego_pose_token FROM scene ORDER BY name').fetchall()
        assert len(scenes) >= 5 and all(s[1] and s[2] for s in scenes)
        ((tag_scene,),) = con.execute(
            'SELECT s.name FROM scenario_tag t JOIN lidar_pc p ON p.token = t.lidar_pc_token '
            'JOIN scene s ON s.token = p.scene_token'
        ).fetchall()
        names = [s[0] for s in scenes]
        assert 2 <= names.index(tag_scene) < len(names) - 2
    finally:
        con.close()


def test_lights_cover_the_signalized_connectors_in_sensor_range(small_dataset):
    ref = load_split(small_dataset, 'val14', types=['starting_straight_traffic_light_intersection_traversal'])[0]
    sc = load_scenario(ref, maps_root(small_dataset))
    api = sc.map_api
    signalized = [c for c in api.lane_connectors.values() if c.stop_line_ids]
    for k in range(0, sc.num_iterations, 10):
        ego = shapely.Point(sc.ego_at(k).x, sc.ego_at(k).y)
        distance = {c.id: api.intersections[c.intersection_id].polygon.centroid.distance(ego) for c in signalized}
        reported = set(sc.lights_at(k))
        assert {c for c, d in distance.items() if d < BOX_RANGE_M - 5} <= reported
        assert all(distance[c] < BOX_RANGE_M + 5 for c in reported)
        if k == 0:  # the scenario starts at the intersection it traverses: its lights are reported
            assert any(distance[c] < 60 for c in reported)


def test_splits_never_share_a_scenario(small_dataset, tmp_path):
    types = ('changing_lane', 'waiting_for_pedestrian_to_cross')
    generate_split('train', tmp_path, per_type=1, seed=0, workers=1, types=types)
    # selection is not what this test is about: keep the one candidate of each type without scoring it
    unscored = lambda paths, maps, workers: {Path(p).stem: 0.0 for p in paths}  # noqa: E731
    generate_split('test14-hard', tmp_path, per_type=1, seed=0, workers=1, types=types, pool_factor=1, scorer=unscored)
    starts, tokens = {}, {}
    for root, split in ((small_dataset, 'val14'), (tmp_path, 'train'), (tmp_path, 'test14-hard')):
        for ref in load_split(root, split, types=list(types)):
            ego = load_scenario(ref, maps_root(root)).initial_ego_state
            starts[(split, ref.scenario_type)] = (round(ego.x, 3), round(ego.y, 3), round(ego.vx, 3))
            tokens[(split, ref.scenario_type)] = ref.token
    assert len(set(tokens.values())) == len(tokens) == 6
    for t in types:
        assert len({starts[(s, t)] for s in ('val14', 'train', 'test14-hard')}) == 3
    draws = {s: scenario_rng(s, 0, 'changing_lane', 0).random(4).tolist() for s in SPLITS}
    assert len({tuple(v) for v in draws.values()}) == len(SPLITS) == 4
