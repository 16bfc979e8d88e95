"""drivable_area_compliance, driving_direction_compliance, progress, speed limit: hand-built cases."""

import numpy as np
import pytest

from lilo_common.vehicle import PACIFICA
from lilo_sim_bridge.metrics.context import MetricContext
from lilo_sim_bridge.metrics.drivable_area import drivable_area_compliance
from lilo_sim_bridge.metrics.driving_direction import driving_direction_compliance
from lilo_sim_bridge.metrics.progress import ego_is_making_progress, ego_progress_along_expert_route, progress_ratio
from lilo_sim_bridge.metrics.speed_limit import speed_limit_compliance

HALF_W = PACIFICA.width / 2
D = PACIFICA.rear_axle_to_center


def ctx(test_map, b, states, expert=None, dt=0.1):
    n = len(states)
    return MetricContext(b['times'](n, dt), states, [b['tracks']()] * n, test_map, states if expert is None else expert)


# ------------------------------------------------------------------------------------ drivable area
@pytest.mark.parametrize('outside,score', [(0.29, 1.0), (0.31, 0.0)])
def test_corner_outside_road_with_lane_rescue(test_map, sim_builders, outside, score):
    b = sim_builders
    # Right corners `outside` metres south of the road edge y = -3.5; the centre stays in lane 2.
    y = -3.5 - outside + HALF_W
    s = b['ego_states'](30.0 + 0.5 * np.arange(10), y, 0.0, 5.0)
    res = drivable_area_compliance(ctx(test_map, b, s))
    assert res.score == score
    assert res.statistics['corners_in_drivable_area'] is False


@pytest.mark.parametrize('outside,score', [(0.29, 1.0), (0.31, 0.0)])
def test_corner_outside_off_lane_area_uses_drivable_distance(test_map, sim_builders, outside, score):
    b = sim_builders
    # In the lane-less generic drivable area (x -40..0): only the distance to the drivable area counts.
    y = 3.5 + outside - HALF_W
    s = b['ego_states'](-30.0 + 0.5 * np.arange(10), y, 0.0, 5.0)
    assert drivable_area_compliance(ctx(test_map, b, s)).score == score


def test_inside_road_is_compliant(test_map, sim_builders):
    b = sim_builders
    s = b['ego_states'](30.0 + 0.5 * np.arange(10), 1.75, 0.0, 5.0)
    res = drivable_area_compliance(ctx(test_map, b, s))
    assert res.score == 1.0 and res.statistics['corners_in_drivable_area'] is True


# -------------------------------------------------------------------------------- driving direction
@pytest.mark.parametrize('back,score', [(1.9, 1.0), (5.9, 0.5), (6.1, 0.0)])
def test_backward_drive(test_map, sim_builders, back, score):
    b = sim_builders
    # 1 s still, then `back` metres backwards within 1 s (10 steps), then still again.
    x = np.concatenate([np.full(10, 50.0), 50.0 - back * np.arange(1, 11) / 10, np.full(10, 50.0 - back)])
    s = b['ego_states'](x, 1.75, 0.0)
    res = driving_direction_compliance(ctx(test_map, b, s))
    assert res.score == score
    assert res.statistics['min_progress_along_driving_direction_in_1s'] == pytest.approx(-back)


def test_slow_reversing_spread_over_time_is_tolerated(test_map, sim_builders):
    b = sim_builders
    # 6.1 m backwards over 4 s: never more than ~1.7 m in any 1 s window.
    x = 60.0 - 6.1 * np.arange(41) / 40
    assert driving_direction_compliance(ctx(test_map, b, b['ego_states'](x, 1.75, 0.0))).score == 1.0


# ---------------------------------------------------------------------------------------- progress
def test_progress_ratio_examples():
    assert progress_ratio(20.0, 40.0) == 0.5
    assert progress_ratio(50.0, 40.0) == 1.0
    assert progress_ratio(0.0, 40.0) == pytest.approx(2.0 / 40.0)
    assert progress_ratio(1.0, 1.0) == 1.0
    assert progress_ratio(-1.9, 40.0) == pytest.approx(0.05)
    assert progress_ratio(-2.1, 40.0) == 0.0


def test_progress_along_route_across_roadblocks(test_map, sim_builders):
    b = sim_builders
    # The expert drives 10 m/s from x 60 through connector 10 into lane 3: 150 m of centre travel.
    expert = b['ego_states'](60.0 + np.arange(151) * 1.0, 1.75, 0.0, 10.0)
    half = b['ego_states'](60.0 + np.arange(151) * 0.5, 1.75, 0.0, 5.0)
    res = ego_progress_along_expert_route(ctx(test_map, b, half, expert))
    assert res.statistics['expert_total_progress_along_route'] == pytest.approx(150.0)
    assert res.statistics['ego_total_progress_along_route'] == pytest.approx(75.0)
    assert res.score == pytest.approx(0.5)
    assert ego_is_making_progress(res).score == 1.0
    still = b['ego_states'](np.full(151, 60.0), 1.75, 0.0, 0.0)
    res = ego_progress_along_expert_route(ctx(test_map, b, still, expert))
    assert res.score == pytest.approx(2.0 / 150.0)
    assert ego_is_making_progress(res).score == 0.0


def test_progress_when_ego_skips_a_roadblock_and_in_lane_change(test_map, sim_builders):
    b = sim_builders
    expert = b['ego_states'](60.0 + np.arange(151) * 1.0, 1.75, 0.0, 10.0)
    # The ego drives in the other lane (2 -> 11 -> 4) of the same roadblocks: same progress.
    other = b['ego_states'](60.0 + np.arange(151) * 1.0, -1.75, 0.0, 10.0)
    res = ego_progress_along_expert_route(ctx(test_map, b, other, expert))
    assert res.statistics['ego_total_progress_along_route'] == pytest.approx(150.0)
    # Teleporting from roadblock 100 to 101 (skipping the connector) still credits the skipped length.
    x = np.concatenate([np.linspace(60.0, 90.0, 10), np.linspace(130.0, 160.0, 10)]) - D
    jump = b['ego_states'](x, 1.75, 0.0, 10.0)
    res = ego_progress_along_expert_route(ctx(test_map, b, jump, expert))
    assert res.statistics['ego_total_progress_along_route'] == pytest.approx(100.0)


def test_no_expert_route_scores_one(test_map, sim_builders):
    b = sim_builders
    expert = b['ego_states'](-35.0 + np.arange(20) * 1.0, 0.0, 0.0, 10.0)  # lane-less area only
    s = b['ego_states'](np.full(20, -35.0), 0.0, 0.0, 0.0)
    assert ego_progress_along_expert_route(ctx(test_map, b, s, expert)).score == 1.0


# ------------------------------------------------------------------------------------- speed limit
def test_speed_limit_fixture_numbers(test_map, sim_builders):
    b = sim_builders
    # The devkit fixture speed_limit_violation: 1 s steps, over-speed [6.59, 8.86, 11.28, 0, 0] on a lane.
    over = np.array([6.59, 8.86, 11.28, -1.0, -2.0])
    s = b['ego_states'](np.linspace(10.0, 60.0, 5), 1.75, 0.0, 10.0 + over)
    res = speed_limit_compliance(ctx(test_map, b, s, dt=1.0))
    st = res.statistics
    assert st['number_of_violations'] == 1
    assert st['max_violation'] == pytest.approx(11.28) and st['min_violation'] == pytest.approx(11.28)
    assert st['mean_violation'] == pytest.approx(8.91, abs=1e-2)
    assert np.round(st['overspeed'], 2).tolist() == [6.59, 8.86, 11.28, 0, 0]
    assert res.score == 0.0


def test_connector_limit_is_max_of_adjoining_lanes(test_map, sim_builders):
    b = sim_builders
    x = np.linspace(102.0, 112.0, 11) - D  # centre inside connector 10 (own limit 5; lanes 10 and 15)
    for v, expect in ((14.0, 1.0), (16.0, None)):
        res = speed_limit_compliance(ctx(test_map, b, b['ego_states'](x, 1.75, 0.0, v)))
        if expect is None:
            # 1 m/s over for 11 samples: 1 - 11 * 0.1 / (2.23 * 1.0)
            assert res.score == pytest.approx(1.0 - 1.1 / 2.23)
            assert res.statistics['max_violation'] == pytest.approx(1.0)
        else:
            assert res.score == expect


def test_missing_speed_limit_skips_the_step(test_map, sim_builders):
    b = sim_builders
    # Connector 11 adjoins lane 4, which has no limit: no check at any speed.
    x = np.linspace(102.0, 112.0, 11) - D
    assert speed_limit_compliance(ctx(test_map, b, b['ego_states'](x, -1.75, 0.0, 40.0))).score == 1.0
    # Lane 4 itself has no limit either.
    x = np.linspace(150.0, 160.0, 11)
    assert speed_limit_compliance(ctx(test_map, b, b['ego_states'](x, -1.75, 0.0, 40.0))).score == 1.0
