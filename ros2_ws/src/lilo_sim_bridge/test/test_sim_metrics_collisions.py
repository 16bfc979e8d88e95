"""no_ego_at_fault_collisions and the lane-change bookkeeping, built by hand on the test map."""

import numpy as np
import pytest

from lilo_common.collision import CollisionType
from lilo_common.state import AgentType
from lilo_common.vehicle import PACIFICA
from lilo_sim_bridge.metrics.collisions import find_collisions, no_ego_at_fault_collisions
from lilo_sim_bridge.metrics.context import MetricContext

D = PACIFICA.rear_axle_to_center
HALF_L = PACIFICA.length / 2


def run(test_map, b, states, observations):
    ctx = MetricContext(b['times'](len(states)), states, observations, test_map, states)
    collisions = find_collisions(ctx)
    return ctx, collisions, no_ego_at_fault_collisions(ctx, collisions)


def cruise(b, n=20, x0=20.0, y=1.75, v=5.0):
    x = x0 + v * 0.1 * np.arange(n)
    return b['ego_states'](x, y, 0.0, v)


def front_x(states, i):
    return states[i, 0] + D + HALF_L


def test_no_collision_scores_one(test_map, sim_builders):
    b = sim_builders
    s = cruise(b)
    obs = [b['tracks'](('far', AgentType.VEHICLE, 90.0, 1.75, 0.0, 4.0, 2.0, 5.0, 0.0))] * len(s)
    _, cols, res = run(test_map, b, s, obs)
    assert cols == [] and res.score == 1.0


def test_stopped_track_is_at_fault_and_counted_once(test_map, sim_builders):
    b = sim_builders
    s = cruise(b)
    # A parked car whose rear is reached by the ego front at step 10 and stays overlapping afterwards.
    xc = front_x(s, 10) + 2.0 - 0.1
    obs = [b['tracks'](('parked', AgentType.VEHICLE, xc, 1.75, 0.0, 4.0, 2.0, 0.0, 0.0))] * len(s)
    _, cols, res = run(test_map, b, s, obs)
    assert [(c.step, c.collision_type, c.at_fault) for c in cols] == [(10, CollisionType.STOPPED_TRACK, True)]
    assert res.score == 0.0
    assert res.statistics['number_of_at_fault_collisions_with_vehicle'] == 1
    # Energy against a stopped car: 2000/(2000+2000) * 5 m/s (the devkit fixture: 0.5 at 1 m/s).
    assert res.statistics['max_collision_energy_with_vehicle'] == pytest.approx(2.5)


def test_active_front_vru_and_objects(test_map, sim_builders):
    b = sim_builders
    s = cruise(b)
    xc = front_x(s, 5) + 0.2
    ped = [b['tracks'](('ped', AgentType.PEDESTRIAN, xc, 1.75, np.pi / 2, 0.6, 0.6, 0.0, 1.0))] * len(s)
    _, cols, res = run(test_map, b, s, ped)
    assert cols[0].collision_type == CollisionType.ACTIVE_FRONT and res.score == 0.0
    cone = [b['tracks'](('cone', AgentType.TRAFFIC_CONE, xc, 1.75, 0.0, 0.4, 0.4, 0.0, 0.0))] * len(s)
    assert run(test_map, b, s, cone)[2].score == 0.5
    two = [
        b['tracks'](
            ('cone', AgentType.TRAFFIC_CONE, xc, 1.75, 0.0, 0.4, 0.4, 0.0, 0.0),
            ('cone2', AgentType.BARRIER, xc + 0.5, 1.0, 0.0, 0.4, 0.4, 0.0, 0.0),
        )
    ] * len(s)
    assert run(test_map, b, s, two)[2].score == 0.0


def test_rear_end_by_other_is_not_at_fault(test_map, sim_builders):
    b = sim_builders
    s = cruise(b)
    obs = []
    for i in range(len(s)):
        # A faster car from behind: its front reaches the ego rear at step 8.
        rear_x = s[i, 0] + D - HALF_L
        obs.append(
            b['tracks'](
                ('fast', AgentType.VEHICLE, rear_x - 2.0 + 0.8 * (i - 8) + 0.05, 1.75, 0.0, 4.0, 2.0, 13.0, 0.0)
            )
        )
    _, cols, res = run(test_map, b, s, obs)
    assert cols[0].collision_type == CollisionType.ACTIVE_REAR and res.score == 1.0


def test_stopped_ego_is_not_at_fault(test_map, sim_builders):
    b = sim_builders
    s = b['ego_states'](np.full(10, 30.0), 1.75, 0.0, 0.0)
    obs = [b['tracks'](('x', AgentType.VEHICLE, front_x(s, 0) + 1.9, 1.75, np.pi, 4.0, 2.0, -3.0, 0.0))] * 10
    _, cols, res = run(test_map, b, s, obs)
    assert cols[0].collision_type == CollisionType.STOPPED_EGO and res.score == 1.0


@pytest.mark.parametrize('ego_y,expect_fault', [(1.75, False), (0.0, True)])
def test_lateral_fault_depends_on_lane_bookkeeping(test_map, sim_builders, ego_y, expect_fault):
    b = sim_builders
    s = cruise(b, y=ego_y)
    # A car alongside, drifting into the ego's left side at step 6.
    side = ego_y + PACIFICA.width / 2
    obs = [
        b['tracks'](
            ('side', AgentType.VEHICLE, s[i, 0] + D, side + 1.0 + 0.1 - 0.05 * (i - 4), 0.0, 4.0, 2.0, 5.0, -0.5)
        )
        for i in range(len(s))
    ]
    ctx, cols, res = run(test_map, b, s, obs)
    assert cols[0].collision_type == CollisionType.ACTIVE_LATERAL
    assert bool(ctx.in_common_route[cols[0].step]) is (not expect_fault)
    assert res.score == (0.0 if expect_fault else 1.0)


def test_corners_across_lane_to_connector_are_connected(test_map, sim_builders):
    b = sim_builders
    # Straddling the lane-1 / connector-10 boundary at x = 100: rear corners in lane 1, front in connector 10.
    s = b['ego_states'](np.array([100.0 - D, 100.0 - D]), 1.75, 0.0, 5.0)
    ctx = MetricContext(b['times'](2), s, [b['tracks'](), b['tracks']()], test_map, s)
    assert ctx.corners_route[0] == (['10'], ['1'], ['1'], ['10'])
    assert ctx.in_common_route.tolist() == [True, True]
    # Off the lane graph entirely (generic drivable area): no common objects.
    s = b['ego_states'](np.array([-20.0, -20.0]), 0.0, 0.0, 5.0)
    ctx = MetricContext(b['times'](2), s, [b['tracks'](), b['tracks']()], test_map, s)
    assert ctx.in_common_route.tolist() == [False, False]
