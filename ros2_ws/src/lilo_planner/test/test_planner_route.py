import numpy as np
import pytest

from lilo_common.errors import DataError
from lilo_planner.route import Route


def test_planner_route_loading_dedupes_and_collects_lanes(kit, straight_api):
    ids = kit.route_ids(4)
    route = Route(straight_api, ids + ids[:2] + ['no-such-block'])
    assert route.roadblock_ids == ids
    assert kit.lane(0, 0) in route.lane_set and kit.conn(2, 1) in route.lane_set
    with pytest.raises(DataError, match='none of the route roadblocks'):
        Route(straight_api, ['nope'])


def test_planner_route_correction_prepends_the_ego_roadblock(kit, straight_api):
    route = Route(straight_api, kit.route_ids(4)[2:])  # starts at roadblock 1
    fixed = route.corrected((10.0, 1.75, 0.0))  # ego in roadblock 0
    assert fixed.roadblock_ids == kit.route_ids(4)


def test_planner_route_correction_fills_gaps(kit, straight_api):
    ids = kit.route_ids(4)
    gappy = [ids[0], ids[2], ids[4], ids[6]]  # roadblocks only, connectors missing
    fixed = Route(straight_api, gappy).corrected((10.0, 1.75, 0.0))
    assert fixed.roadblock_ids == ids


def test_planner_route_dijkstra_centerline(kit, straight_api):
    route = Route(straight_api, kit.route_ids(4))
    lanes = route.centerline_lanes(kit.lane(0, 1))
    assert lanes == [
        kit.lane(0, 1),
        kit.conn(0, 1),
        kit.lane(1, 1),
        kit.conn(1, 1),
        kit.lane(2, 1),
        kit.conn(2, 1),
        kit.lane(3, 1),
    ]
    line = route.centerline(lanes)
    assert line.length == pytest.approx(230.0)
    assert np.allclose(line.xy[:, 1], -1.75)
    # a short search depth stops at the roadblock that many steps ahead
    assert route.centerline_lanes(kit.lane(0, 0), search_depth=2) == [kit.lane(0, 0), kit.conn(0, 0), kit.lane(1, 0)]


def test_planner_route_remove_loops_truncates_at_an_overlapping_connector(kit, straight_api):
    route = Route(straight_api, kit.route_ids(4))
    ids = route.roadblock_ids + [kit.rbc(0)]  # a repeated connector overlaps itself
    assert route._remove_loops(ids) == route.roadblock_ids
