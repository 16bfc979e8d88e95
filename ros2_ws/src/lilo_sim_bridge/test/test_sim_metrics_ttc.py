"""time_to_collision_within_bound: the 0.95 s threshold, stopped ego, the track filters, collisions."""

import numpy as np
import pytest

from lilo_common.state import AgentType
from lilo_common.vehicle import PACIFICA
from lilo_sim_bridge.metrics.collisions import find_collisions
from lilo_sim_bridge.metrics.context import MetricContext
from lilo_sim_bridge.metrics.ttc import time_to_collision, time_to_collision_within_bound

D = PACIFICA.rear_axle_to_center
HALF_L = PACIFICA.length / 2


def ctx(test_map, b, states, obs):
    return MetricContext(b['times'](len(states)), states, obs, test_map, states)


def single_step(test_map, b, gap, v=10.0, x=30.0, y=1.75, track=None):
    s = b['ego_states'](np.array([x, x]), y, 0.0, v)
    front = x + D + HALF_L
    tr = track or ('lead', AgentType.VEHICLE, front + gap + 2.0, y, 0.0, 4.0, 2.0, 0.0, 0.0)
    obs = [b['tracks'](tr)] * 2
    c = ctx(test_map, b, s, obs)
    return c, time_to_collision(c, find_collisions(c))


@pytest.mark.parametrize('gap_s,ttc,score', [(0.92, 1.0, 1.0), (0.88, 0.9, 0.0)])
def test_ttc_just_above_and_below_threshold(test_map, sim_builders, gap_s, ttc, score):
    c, values = single_step(test_map, sim_builders, gap=10.0 * gap_s)
    assert values[0] == pytest.approx(ttc)
    assert time_to_collision_within_bound(c, find_collisions(c)).score == score


def test_far_lead_and_stopped_ego_give_inf(test_map, sim_builders):
    _, far = single_step(test_map, sim_builders, gap=40.0)  # beyond 2.9 s at 10 m/s
    assert np.isinf(far).all()
    # The TTC metric's stopped threshold is 5e-3 m/s (not the collision metric's 5e-2).
    _, stopped = single_step(test_map, sim_builders, gap=0.0003, v=0.004)
    assert np.isinf(stopped).all()
    _, creeping = single_step(test_map, sim_builders, gap=0.0003, v=0.006)
    assert creeping[0] == pytest.approx(0.1)


def test_crossing_track_counts_only_in_intersection_or_off_lane(test_map, sim_builders):
    b = sim_builders

    # A car 60 deg off the heading, 10 m away, driving towards the ego's path (not 'ahead' within 30 deg).
    def crossing(x_rear, y):
        ang = np.deg2rad(60.0)
        tx, ty = x_rear + 10.0 * np.cos(ang), y + 10.0 * np.sin(ang)
        return ('cross', AgentType.VEHICLE, tx, ty, -np.pi / 2, 4.0, 2.0, 0.0, -8.0)

    in_lane = single_step(test_map, b, gap=0.0, x=40.0, track=crossing(40.0, 1.75))[1]
    assert np.isinf(in_lane).all()
    in_junction = single_step(test_map, b, gap=0.0, x=102.0, track=crossing(102.0, 1.75))[1]
    assert np.isfinite(in_junction).all()


def test_at_fault_collision_gives_zero_and_the_track_is_then_ignored(test_map, sim_builders):
    b = sim_builders
    x = 30.0 + np.arange(6) * 1.0
    s = b['ego_states'](x, 1.75, 0.0, 10.0)
    parked = x[2] + D + HALF_L + 2.0 - 0.1  # the ego front enters it at step 2
    obs = [b['tracks'](('p', AgentType.VEHICLE, parked, 1.75, 0.0, 4.0, 2.0, 0.0, 0.0))] * 6
    c = ctx(test_map, b, s, obs)
    values = time_to_collision(c, find_collisions(c))
    assert values[0] == pytest.approx(0.2) and values[1] == pytest.approx(0.1)
    assert values[2] == 0.0 and np.isinf(values[3:]).all()
