"""MapAPI on the hand-built two-lane map of conftest.py: objects, lane graph and every spatial query."""

import numpy as np
import pytest

from lilo_common.errors import DataError
from lilo_common.maps.map_api import MapAPI
from lilo_common.maps.map_data import STOP_TRAFFIC_LIGHT
from lilo_common.maps.map_objects import Lane, LaneConnector, Roadblock, RoadblockConnector


@pytest.fixture
def api(two_lane_map):
    return MapAPI(two_lane_map)


def test_common_map_api_lanes_neighbours_and_speed_limits(api):
    assert sorted(api.lanes) == ['1', '2', '3', '4']
    l1, l2, l4 = api.lanes['1'], api.lanes['2'], api.lanes['4']
    assert isinstance(l1, Lane) and not l1.is_connector
    assert (l1.left_neighbor_id, l1.right_neighbor_id) == (None, '2')
    assert (l2.left_neighbor_id, l2.right_neighbor_id) == ('1', None)
    assert l1.roadblock_id == '100' and api.lanes['3'].roadblock_id == '101'
    assert l1.speed_limit_mps == 13.0 and l2.speed_limit_mps == 11.0 and l4.speed_limit_mps is None
    assert l1.baseline.length == pytest.approx(50.0)
    np.testing.assert_allclose(l1.baseline.interpolate(25.0), [25.0, 1.75, 0.0])
    np.testing.assert_allclose(l1.left_boundary.xy[:, 1], [3.5, 3.5])
    np.testing.assert_allclose(l1.right_boundary.xy[:, 1], [0.0, 0.0])


def test_common_map_api_lane_graph(api):
    c10, c11 = api.lane_connectors['10'], api.lane_connectors['11']
    assert isinstance(c10, LaneConnector) and c10.is_connector
    assert api.lanes['1'].outgoing_ids == ['10'] and api.lanes['1'].incoming_ids == []
    assert api.lanes['3'].incoming_ids == ['10'] and api.lanes['4'].incoming_ids == ['11']
    assert (c10.incoming_ids, c10.outgoing_ids) == (['1'], ['3'])
    assert (c11.incoming_ids, c11.outgoing_ids) == (['2'], ['4'])
    assert c10.stop_line_ids == ['50'] and c11.stop_line_ids == []
    assert c10.intersection_id == '30' and c10.roadblock_id == '20'
    assert c10.speed_limit_mps == 8.0 and c10.baseline.length == pytest.approx(10.0)
    assert api.edge('10') is c10 and api.edge(1) is api.lanes['1']
    with pytest.raises(DataError, match='999'):
        api.edge('999')


def test_common_map_api_roadblocks_and_polygon_layers(api):
    rb, rc = api.roadblocks['100'], api.roadblock_connectors['20']
    assert isinstance(rb, Roadblock) and isinstance(rc, RoadblockConnector) and rc.is_connector
    assert rb.edge_ids == ['1', '2'] and rb.outgoing_ids == ['20'] and rb.incoming_ids == []
    assert api.roadblocks['101'].incoming_ids == ['20']
    assert rc.edge_ids == ['10', '11'] and (rc.incoming_ids, rc.outgoing_ids) == (['100'], ['101'])
    assert rc.intersection_id == '30'
    assert api.roadblock_like('20') is rc and api.roadblock_like('101') is api.roadblocks['101']
    with pytest.raises(DataError):
        api.roadblock_like('1')
    assert list(api.crosswalks) == ['40'] and list(api.intersections) == ['30']
    assert list(api.walkways) == ['60'] and list(api.carpark_areas) == ['70']
    assert api.stop_lines['50'].stop_type == STOP_TRAFFIC_LIGHT
    # drivable area = road segments + intersection + generic drivable area + carpark
    assert api.drivable_area.area == pytest.approx(2 * 50 * 7 + 10 * 11 + 5 * 7 + 20 * 8)


def test_common_map_api_edges_containing(api):
    pts = np.array([[10, 1], [10, -1], [55, 1], [55, -1], [80, 2], [200, 0]], dtype=float)
    assert api.edges_containing(pts) == [['1'], ['2'], ['10'], ['11'], ['3'], []]


def test_common_map_api_is_in_layer_and_distance(api):
    pts = np.array([[112, 0], [30, -6], [30, 20], [53, 0], [53, 5]], dtype=float)
    np.testing.assert_array_equal(api.is_in_layer(pts, 'drivable_area'), [True, True, False, True, True])
    np.testing.assert_array_equal(api.is_in_layer(pts, 'crosswalks'), [False, False, False, True, False])
    np.testing.assert_array_equal(api.is_in_layer(pts, 'intersections'), [False, False, False, True, True])
    np.testing.assert_array_equal(api.is_in_layer(pts, 'carpark_areas'), [False, True, False, False, False])
    np.testing.assert_array_equal(api.is_in_layer(pts, 'roadblock_connectors'), [False, False, False, True, False])
    np.testing.assert_allclose(api.distance_to_layer(pts, 'drivable_area'), [0, 0, 16.5, 0, 0])
    np.testing.assert_allclose(api.distance_to_layer([[30, 0]], 'walkways'), [5.5])
    np.testing.assert_allclose(api.distance_to_layer([[30, 0], [0, 0]], 'crosswalks'), [22.0, 52.0])
    with pytest.raises(ValueError, match='unknown map layer'):
        api.is_in_layer(pts, 'lakes')


def test_common_map_api_objects_within_and_nearest(api):
    assert api.objects_within((56, 0), 3.0, 'crosswalks') == ['40']
    assert api.objects_within((56, 0), 0.5, 'crosswalks') == []
    assert api.objects_within((55, 0), 5.5, 'lanes') == ['1', '2', '3', '4']
    assert api.objects_within((55, 0), 4.0, 'lanes') == []
    assert api.objects_within((55, 0), 0.1, 'lane_connectors') == ['10', '11']
    assert api.nearest_edge((30, 10)) == ('1', pytest.approx(6.5))
    assert api.nearest_edge((55, 20)) == ('10', pytest.approx(16.5))
    # on the shared border of lanes 1 and 2 both are at distance 0: lanes come in layer order
    assert api.nearest_edge((30, 0)) == ('1', 0.0)
    ids, dist = api.nearest_edges(np.array([[80, -2], [57, -10]]))
    assert ids == ['4', '11'] and dist == pytest.approx([0.0, 6.5])


def test_common_map_api_containment_equals_shapely_within_on_a_generated_town(small_dataset):
    """edges_containing and is_in_layer test prepared polygons against bounding-box candidates; they must
    find exactly what shapely's ``within`` finds, also on lane borders, junction overlaps and off the road."""
    import shapely

    from lilo_common.dataset import maps_root
    from lilo_common.maps.map_api import get_map_api, map_versions

    root = maps_root(small_dataset)
    town = get_map_api(root, sorted(map_versions(root))[0])
    rng = np.random.default_rng(11)
    lanes = list(town.lanes.values())[:40]
    on_border = np.array([lane.polygon.exterior.coords[0] for lane in lanes])
    near = np.concatenate([lane.baseline.xy[::7] for lane in lanes])
    xy = np.concatenate([on_border, near + rng.normal(0, 2.0, near.shape), rng.uniform(-300, 300, (200, 2))])
    ids = list(town.lanes) + list(town.lane_connectors)
    polys = [town.edge(e).polygon for e in ids]
    expected = [[ids[j] for j, poly in enumerate(polys) if shapely.Point(p).within(poly)] for p in xy]
    got = town.edges_containing(xy)
    assert [sorted(g) for g in got] == [sorted(e) for e in expected]
    assert sum(map(len, got)) > 50
    walk = [shapely.Point(p).within(shapely.union_all([w.polygon for w in town.walkways.values()])) for p in xy]
    assert town.is_in_layer(xy, 'walkways').tolist() == walk
