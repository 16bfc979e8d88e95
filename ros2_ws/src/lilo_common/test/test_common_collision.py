"""Collision classification (every CollisionType), fault rules, energy and the {0, 0.5, 1} score."""

import numpy as np
import pytest

from lilo_common.collision import (
    CollisionType,
    at_fault_collision_score,
    classify_collisions,
    collision_delta_v,
    collision_group,
    is_ahead,
    is_at_fault,
    is_behind,
)
from lilo_common.geometry import box_corners
from lilo_common.state import AgentType
from lilo_common.vehicle import PACIFICA

D = PACIFICA.rear_axle_to_center
EGO = np.array([0.0, 0.0, 0.0])  # rear axle at the origin, heading +x
EGO_CORNERS = box_corners(D, 0.0, 0.0, PACIFICA.length, PACIFICA.width)


def classify(track_xy, ego_speed=5.0, track_speed=3.0, agent=True, size=(4.0, 2.0), heading=0.0):
    corners = box_corners(track_xy[0], track_xy[1], heading, *size)
    return CollisionType(
        int(classify_collisions(EGO, ego_speed, EGO_CORNERS, np.asarray(track_xy, float), track_speed, agent, corners))
    )


def test_stopped_ego_wins_over_everything():
    assert classify((D + 4.0, 0.0), ego_speed=0.05) is CollisionType.STOPPED_EGO
    assert classify((D + 4.0, 0.0), ego_speed=0.051) is CollisionType.ACTIVE_FRONT


def test_stopped_track_and_static_objects():
    assert classify((D + 4.0, 0.0), track_speed=0.05) is CollisionType.STOPPED_TRACK
    assert classify((D + 4.0, 0.0), track_speed=9.0, agent=False) is CollisionType.STOPPED_TRACK


def test_rear_front_lateral():
    # Track centre 2 m behind the rear axle: 180 deg > 150 deg -> rear.
    assert classify((-2.0, 0.0)) is CollisionType.ACTIVE_REAR
    # Overlapping the front bumper segment.
    assert classify((D + PACIFICA.length / 2 + 1.5, 0.5)) is CollisionType.ACTIVE_FRONT
    # Touching the left side only, centre beside the car (90 deg).
    assert classify((1.0, PACIFICA.width / 2 + 0.9), size=(2.0, 2.0)) is CollisionType.ACTIVE_LATERAL


def test_behind_threshold_is_strict_at_150_degrees():
    ang = np.deg2rad([149.9, 150.1])
    pts = np.stack([np.cos(ang), np.sin(ang)], -1) * 3.0
    assert is_behind(EGO, pts).tolist() == [False, True]
    ang = np.deg2rad([29.9, 30.1])
    pts = np.stack([np.cos(ang), np.sin(ang)], -1) * 3.0
    assert is_ahead(EGO, pts).tolist() == [True, False]


def test_vectorised_over_tracks():
    xy = np.array([[-2.0, 0.0], [D + 4.0, 0.0], [1.0, PACIFICA.width / 2 + 0.9]])
    corners = box_corners(xy[:, 0], xy[:, 1], 0.0, np.array([4.0, 4.0, 2.0]), 2.0)
    out = classify_collisions(EGO, 5.0, EGO_CORNERS, xy, np.array([3.0, 3.0, 0.0]), np.array([1, 1, 1], bool), corners)
    assert out.tolist() == [CollisionType.ACTIVE_REAR, CollisionType.ACTIVE_FRONT, CollisionType.STOPPED_TRACK]


def test_fault_rules():
    types = np.array(list(CollisionType))
    in_lane = is_at_fault(types, True)
    off_lane = is_at_fault(types, False)
    assert dict(zip(types.tolist(), in_lane.tolist())) == {0: False, 1: True, 2: True, 3: False, 4: False}
    assert dict(zip(types.tolist(), off_lane.tolist())) == {0: False, 1: True, 2: True, 3: False, 4: True}


def test_delta_v():
    # Ego at 1 m/s hits a static object: 0.5 * 1.
    assert collision_delta_v(1.0, 0.0, 5.0, 0.0, False) == pytest.approx(0.5)
    # Head-on 3 and 4 m/s: 0.5 * 7.
    assert collision_delta_v(3.0, 0.0, 4.0, np.pi, True) == pytest.approx(3.5)


def test_score_groups():
    assert at_fault_collision_score({'vru': 0, 'vehicle': 0, 'object': 0}) == 1.0
    assert at_fault_collision_score({'object': 1}) == 0.5
    assert at_fault_collision_score({'object': 2}) == 0.0
    assert at_fault_collision_score({'vehicle': 1}) == 0.0
    assert at_fault_collision_score({'vru': 1}) == 0.0
    assert collision_group(AgentType.BICYCLE) == 'vru'
    assert collision_group(AgentType.BARRIER) == 'object'
    with pytest.raises(ValueError):
        collision_group(AgentType.EGO)


def test_boxes_overlap_matches_shapely():
    import shapely

    from lilo_common.collision import boxes_overlap

    rng = np.random.default_rng(0)
    a = box_corners(0.0, 0.0, 0.3, 4.0, 2.0)
    xy = rng.uniform(-6, 6, (400, 2))
    b = box_corners(xy[:, 0], xy[:, 1], rng.uniform(-np.pi, np.pi, 400), 3.0, 1.5)
    expect = shapely.intersects(shapely.polygons(a), shapely.polygons(b))
    assert np.array_equal(boxes_overlap(a, b), expect)
    assert expect.any() and not expect.all()
