"""Closed-loop behaviour of PDMClosedPlanner on the straight two-lane road of conftest.py."""

import numpy as np
import pytest

from lilo_common.maps.map_api import MapAPI
from lilo_common.state import AgentType, EgoState, TrafficLightStatus
from lilo_common.vehicle import PACIFICA
from lilo_planner.behavior import get_preset
from lilo_planner.pdm.observation import MAP_RADIUS, braking_radius
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions

FRONT = PACIFICA.front_length  # rear axle to front bumper


@pytest.mark.parametrize('options', [PDMOptions(), PDMOptions.faithful()], ids=['fixed', 'faithful'])
def test_planner_stops_before_red_light_and_goes_on_green(kit, straight_api, options):
    # the left lane's connector after roadblock 0 starts at x = 50
    red = {kit.conn(0): TrafficLightStatus.RED}
    green = {kit.conn(0): TrafficLightStatus.GREEN}
    planner = PDMClosedPlanner(options=options)
    states = kit.drive(
        planner, straight_api, kit.ego_state(x=5.0, v=8.0), 150, lights_at=lambda i: red if i < 100 else green
    )
    stopped = states[100]
    assert stopped.vx < 0.15
    assert 48.0 < stopped.x + FRONT <= 50.0  # stopped just before the connector entry
    assert max(s.x for s in states[:101]) + FRONT <= 50.0
    assert states[-1].x + FRONT > 55.0 and states[-1].vx > 2.0  # drove on after the light turned green


@pytest.mark.parametrize('preset', ['default', 'cautious'])
def test_planner_stops_behind_stopped_lead_at_min_gap(kit, straight_api, preset):
    behavior = get_preset(preset)
    lead = kit.objects(('lead', kit.VEHICLE, 45.0, 1.75, 0.0, 0.0, 0.0, 4.5, 2.0))  # rear bumper at x = 42.75
    planner = PDMClosedPlanner(behavior)
    states = kit.drive(planner, straight_api, kit.ego_state(x=5.0, v=8.0), 120, objects_at=lambda i: lead)
    final = states[-1]
    gap = 42.75 - (final.x + FRONT)
    assert final.vx < 0.1
    assert abs(gap - behavior.min_gap) < 0.6, gap
    assert not planner.last.emergency_brake


def test_on_a_45_mph_road_only_the_lookahead_variant_sees_a_standing_car_in_time_to_stop(kit):
    # 20 m/s on a 7-block road; a broken-down car in the ego's lane with its rear bumper at x = 247.75
    api = MapAPI(kit.build_straight_road(7, lane_speed=20.0, connector_speed=20.0))
    car = kit.objects(('broken', kit.VEHICLE, 250.0, 1.75, 0.0, 0.0, 0.0, 4.5, 2.0))
    rear_bumper = 250.0 - 2.25
    runs = {}
    for options in (PDMOptions(), PDMOptions.lookahead_variant()):
        planner = PDMClosedPlanner(options=options)
        runs[options.name] = (
            kit.drive(planner, api, kit.ego_state(x=5.0, v=20.0), 200, objects_at=lambda i: car, n_blocks=7),
            planner,
        )
    fixed, _ = runs['pdm_closed']
    # PDM's 50 m: the car enters the observation ~45 m ahead, inside the 67 m braking distance at 3 m/s²
    assert max(s.x for s in fixed) + FRONT > rear_bumper + 0.5
    states, planner = runs['pdm_closed_lookahead']
    assert planner.observation.map_radius == pytest.approx(braking_radius(20.0, planner.behavior))
    assert planner.observation.map_radius > 100.0 > MAP_RADIUS
    assert max(s.x for s in states) + FRONT < rear_bumper
    assert states[-1].vx < 0.1
    assert min(s.vx - t.vx for s, t in zip(states[1:], states)) > -0.1 * planner.behavior.decel_max - 0.05


def test_planner_emergency_brake_fires_when_collision_is_imminent_at_low_speed(kit, straight_api):
    # a stopped car 1.5 m ahead of the bumper at 4.5 m/s: no IDM proposal can stop in time
    ego = kit.ego_state(x=10.0, v=4.5)
    obstacle = kit.objects(('car', kit.VEHICLE, 10.0 + FRONT + 1.5 + 2.25, 1.75, 0.0, 0.0, 0.0, 4.5, 2.0))
    planner = PDMClosedPlanner()
    planner.initialize(kit.initialization(straight_api))
    traj = planner.compute_trajectory(kit.planner_input(0, ego, obstacle))
    assert planner.last.emergency_brake
    assert np.isfinite(planner.last.result.collision_time_idx[planner.last.best])
    # the brake line lies on the ego heading at upstream's correcting velocity 1.1·(v − 4.05) = 0.495 m/s
    assert np.allclose(traj.states[:, 1], ego.y)
    assert traj.states[-1, 0] - ego.x == pytest.approx(8.0 * 0.495)
    assert np.all(traj.states[:, 3] == 0.0)
    traj.validate()


@pytest.mark.parametrize('options', [PDMOptions(), PDMOptions.faithful()], ids=['fixed', 'faithful'])
def test_planner_brake_line_of_a_standing_ego_lies_behind_it_and_stops_it(kit, straight_api, options):
    # Standing (v = 0) but still accelerating (a = 1 m/s², the actuator lag of a start), a pedestrian 0.2 m
    # ahead of the bumper: every proposal creeps into it, so the emergency brake fires. Upstream's correcting
    # velocity clip(-4·v - a, -4.05, 2.4) = -1 m/s puts the line 8 m behind the ego. For the pose-only
    # tracker that is a brake command (stopping controller -0.5·(v - v_ref)), not a reverse: the ego never
    # moves backwards. A line clamped at the ego's pose brakes at -0.5·v only and touches the pedestrian at
    # 1.6 s instead of 3.4 s (docs/planner.md, emergency-brake line).
    ego = EgoState(0, 10.0, 1.75, 0.0, vx=0.0, ax=1.0)
    ped_rear = ego.x + FRONT + 0.2
    ped = kit.objects(('ped', AgentType.PEDESTRIAN, ped_rear + 0.3, 1.75, 0.0, 0.0, 0.0, 0.6, 0.6))
    planner = PDMClosedPlanner(options=options)
    planner.initialize(kit.initialization(straight_api))
    traj = planner.compute_trajectory(kit.planner_input(0, ego, ped))
    assert planner.last.emergency_brake
    assert traj.states[-1, 0] - ego.x == pytest.approx(-8.0)
    assert np.allclose(traj.states[:, 1], ego.y)

    states = kit.drive(PDMClosedPlanner(options=options), straight_api, ego, 30, objects_at=lambda i: ped)
    x = np.array([s.x for s in states])
    assert np.diff(x).min() >= -1e-9 and min(s.vx for s in states) >= -1e-9  # the ego never reverses
    assert x.max() + FRONT < ped_rear  # and it stays short of the pedestrian for 3 s


def test_planner_no_emergency_brake_above_the_speed_threshold(kit, straight_api):
    ego = kit.ego_state(x=10.0, v=8.0)
    obstacle = kit.objects(('car', kit.VEHICLE, 10.0 + FRONT + 3.0 + 2.25, 1.75, 0.0, 0.0, 0.0, 4.5, 2.0))
    planner = PDMClosedPlanner()
    planner.initialize(kit.initialization(straight_api))
    planner.compute_trajectory(kit.planner_input(0, ego, obstacle))
    assert np.isfinite(planner.last.result.collision_time_idx).all()  # every proposal collides
    assert not planner.last.emergency_brake  # but the ego is faster than 5 m/s


def test_planner_output_is_8s_of_rear_axle_states(kit, straight_api):
    planner = PDMClosedPlanner()
    planner.initialize(kit.initialization(straight_api))
    ego = kit.ego_state(x=10.0, v=10.0, time_us=1_000_000)
    traj = planner.compute_trajectory(kit.planner_input(0, ego))
    traj.validate()
    assert traj.states.shape == (81, 11)
    assert traj.time_us[0] == 1_000_000 and np.all(np.diff(traj.time_us) == 100_000)
    assert np.allclose(traj.states[:, 1], 1.75, atol=1e-6)  # centerline of the left lane
    assert np.all(np.diff(traj.states[:, 0]) > 0)
    # on an empty road the fastest centerline proposal wins (fraction 1.0 of 15 m/s)
    assert planner.last.best == 4


def test_planner_passes_a_pedestrian_standing_at_the_lane_edge_with_an_offset(kit, straight_api):
    # a pedestrian in the left part of the lane: the centerline box would touch it, the right offset not
    ped = kit.objects(('ped', AgentType.PEDESTRIAN, 40.0, 2.7, 0.0, 0.0, 0.0, 0.6, 0.6))
    planner = PDMClosedPlanner()
    states = kit.drive(planner, straight_api, kit.ego_state(x=5.0, v=6.0), 60, objects_at=lambda i: ped)
    ys = np.array([s.y for s in states])
    assert states[-1].x > 45.0  # it got past
    assert ys.min() < 1.2  # by moving towards the right


@pytest.mark.parametrize(
    'options, replans', [(PDMOptions(), True), (PDMOptions.faithful(), False)], ids=['fixed', 'faithful']
)
def test_planner_centerline_replan_after_leaving_it(kit, straight_api, options, replans):
    planner = PDMClosedPlanner(options=options)
    planner.initialize(kit.initialization(straight_api))
    planner.compute_trajectory(kit.planner_input(0, kit.ego_state(x=10.0, y=1.75)))
    assert planner._centerline_lanes[0] == kit.lane(0, 0)
    # the ego is now in the right lane (as after a lane change)
    traj = planner.compute_trajectory(kit.planner_input(1, kit.ego_state(x=14.0, y=-1.75, time_us=100_000)))
    assert (planner._centerline_lanes[0] == kit.lane(0, 1)) == replans
    assert planner.last.starting_lane == kit.lane(0, 1)
    if replans:
        assert np.allclose(traj.states[10:, 1], -1.75, atol=0.05)  # follows the right lane now


@pytest.mark.parametrize('options', [PDMOptions(), PDMOptions.faithful()], ids=['fixed', 'faithful'])
def test_planner_stops_at_the_end_of_the_route(kit, straight_api, options):
    # the route ends with roadblock 1 (x = 60..110): no lane continues on the route after x = 110
    planner = PDMClosedPlanner(options=options)
    ego = kit.drive(planner, straight_api, kit.ego_state(x=70.0, v=6.0), 150, n_blocks=2)[-1]
    front = ego.x + FRONT
    assert ego.vx < 0.1
    if options.quirks.half_length_path_end:
        assert front > 110.0  # upstream: the bumper ends past the end of the path
    else:
        assert 108.0 < front <= 110.0  # stopped before the end of the route
