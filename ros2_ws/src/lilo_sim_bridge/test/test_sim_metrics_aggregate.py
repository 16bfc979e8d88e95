"""Scenario score and aggregation: the devkit aggregator test's numbers and a hand-computed CLS-NR case."""

import pytest

from lilo_sim_bridge.metrics.aggregate import aggregate, scenario_score

DUMMY = {'default': 1.0, 'dummy_metric': 0.5}


def test_devkit_weighted_average_example():
    # test_weighted_average_metric_aggregator.py: simple_planner test_1 -> 0.4; dummy_planner test_2 -> 0.5
    # (second metric missing), test_3 -> 0.4; dummy_planner final 0.45.
    s1 = scenario_score({'dummy_metric': 1.0, 'second_dummy_metric': 0.1}, DUMMY, multipliers=())
    s2 = scenario_score({'dummy_metric': 0.5, 'second_dummy_metric': None}, DUMMY, multipliers=())
    s3 = scenario_score({'dummy_metric': 0.8, 'second_dummy_metric': 0.2}, DUMMY, multipliers=())
    assert s1 == pytest.approx(0.4) and s2 == pytest.approx(0.5) and s3 == pytest.approx(0.4)
    agg = aggregate([('ego_stop_at_stop_line', s2), ('unknown', s3)])
    assert agg['per_type'] == pytest.approx({'ego_stop_at_stop_line': 0.5, 'unknown': 0.4})
    assert agg['final_score'] == pytest.approx(0.45)


def test_cls_nr_hand_computed():
    a = {
        'no_ego_at_fault_collisions': 0.5,
        'drivable_area_compliance': 1.0,
        'ego_is_making_progress': 1.0,
        'driving_direction_compliance': 1.0,
        'ego_progress_along_expert_route': 0.8,
        'time_to_collision_within_bound': 0.0,
        'speed_limit_compliance': 0.9,
        'ego_is_comfortable': 1.0,
    }
    # 0.5 * (5*0.8 + 5*0 + 4*0.9 + 2*1) / 16 = 0.5 * 9.6 / 16 = 0.3
    assert scenario_score(a) == pytest.approx(0.3)
    b = dict(a, no_ego_at_fault_collisions=1.0, driving_direction_compliance=0.5, time_to_collision_within_bound=1.0)
    # 0.5 * (4 + 5 + 3.6 + 2) / 16 = 0.45625
    assert scenario_score(b) == pytest.approx(0.45625)
    perfect = {k: 1.0 for k in a}
    assert scenario_score(perfect) == 1.0
    # Per-type means, then the scenario-count-weighted final = plain mean over the 3 scenarios.
    agg = aggregate([('x', 0.3), ('x', 0.45625), ('y', 1.0)])
    assert agg['per_type'] == pytest.approx({'x': 0.378125, 'y': 1.0})
    assert agg['final_score'] == pytest.approx((0.3 + 0.45625 + 1.0) / 3)
    assert agg['num_scenarios'] == 3


def test_no_weighted_metric_is_an_error():
    with pytest.raises(ValueError):
        scenario_score({'drivable_area_compliance': 1.0})
