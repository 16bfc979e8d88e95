"""nuPlan's IDM baseline: its ego path keeps the map's headings at lane joints, as the devkit's does."""

import dataclasses

import numpy as np
import pytest
import shapely

from lilo_common.geometry import Polyline, box_corners
from lilo_common.maps.map_api import MapAPI
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA
from lilo_planner.idm import idm_acceleration
from lilo_planner.idm_planner import IDMPlanner, ego_path

NORTH = np.pi / 2
LANE_SPEED = 15.0  # the test road's lanes


@pytest.fixture(scope='module')
def north_api(kit):
    """The straight test road turned to run north (x -> y): a joint's zero-length segment no longer points
    along the road by chance, as atan2(0, 0) = 0 does on an eastbound one."""
    md = kit.build_straight_road(4)
    layers = {
        name: [dataclasses.replace(f, geometry=shapely.affinity.rotate(f.geometry, 90, origin=(0, 0))) for f in feats]
        for name, feats in md.layers.items()
    }
    return MapAPI(dataclasses.replace(md, layers=layers))


def test_planner_idm_polyline_headings_ignore_duplicated_joint_points():
    line = Polyline([[0, 0], [0, 5], [0, 5], [0, 10]])
    assert len(line.xy) == 3
    np.testing.assert_allclose(line.heading, NORTH)


def test_planner_idm_ego_path_takes_the_entered_edges_heading_at_a_joint():
    a = Polyline([[0, 0], [0, 5], [0, 10]])
    b = Polyline([[0, 10], [5, 15], [10, 20]], heading=[0.0, 0.25, 0.25])  # the map's headings, kept as given
    path = ego_path([a, b])
    np.testing.assert_allclose(path.xy, [[0, 0], [0, 5], [0, 10], [5, 15]])  # the devkit drops the last point
    np.testing.assert_allclose(path.heading, [NORTH, NORTH, 0.0, 0.25])


def test_planner_idm_stays_on_the_lane_across_lane_joints(kit, north_api):
    """Rear axle at x = -1.75 (the left lane's centre turned north), y = 10: the 8 s plan crosses the lane ->
    connector -> lane joints at y = 50 and 60 and must stay on the centreline, heading north."""
    planner = IDMPlanner()
    planner.initialize(kit.initialization(north_api))
    ego = kit.ego_state(x=-1.75, y=10.0, heading=NORTH, v=10.0)
    states = planner.compute_trajectory(kit.planner_input(0, ego)).states
    assert states[-1, S.Y] > 60.0 + PACIFICA.rear_axle_to_center  # the plan reaches past both joints
    np.testing.assert_allclose(states[:, S.HEADING], NORTH, atol=1e-9)
    np.testing.assert_allclose(states[:, S.X], -1.75, atol=1e-9)


def test_planner_idm_first_step_from_the_ego_later_steps_from_the_planned_state(kit, north_api):
    """The devkit's loop: step 0 measures the gap from the ego's own footprint and projects the lead's velocity
    on the ego's heading; later steps use the state planned on the path. The ego here is yawed 0.4 rad off
    its lane (centre on the centreline), a lead drives north 25 m ahead."""
    yaw, lead_speed = NORTH + 0.4, 6.0
    centre = np.array([-1.75, 20.0])
    rear = centre - PACIFICA.rear_axle_to_center * np.array([np.cos(yaw), np.sin(yaw)])
    ego = kit.ego_state(x=rear[0], y=rear[1], heading=yaw, v=10.0)
    lead = kit.objects(('lead', kit.VEHICLE, -1.75, 45.0, NORTH, 0.0, lead_speed))
    planner = IDMPlanner()
    planner.initialize(kit.initialization(north_api))
    v = planner.compute_trajectory(kit.planner_input(0, ego, lead)).states[[0, 5, 10], S.VELOCITY_X]

    lead_box = shapely.Polygon(box_corners(-1.75, 45.0, NORTH, 4.5, 2.0))
    p = planner.params
    law = dict(
        min_gap=p.min_gap_to_lead_agent, headway_time=p.headway_time, accel_max=p.accel_max, decel_max=p.decel_max
    )
    expected, progress = [10.0], float(planner.path.project(centre[None])[0][0])
    for pose in ((*centre, yaw), None):
        pose = pose or planner.path.interpolate(progress)
        gap = shapely.Polygon(box_corners(*pose, PACIFICA.length, PACIFICA.width)).distance(lead_box)
        accel = idm_acceleration(expected[-1], lead_speed * np.cos(NORTH - pose[2]), gap, LANE_SPEED, **law)
        progress += expected[-1] * p.planned_trajectory_sample_interval
        expected.append(max(expected[-1] + float(accel) * p.planned_trajectory_sample_interval, 0.0))
    assert planner.target_velocity == LANE_SPEED
    np.testing.assert_allclose(v, expected, rtol=1e-12)
