"""The compiled traffic loop keeps the traffic model's numbers: a generated scenario's draws depend on them.

The pins were computed with the Python frame loop that :mod:`lilo_scenarios.traffic_kernel` replaced (its
rollouts were compared bit for bit with the kernel's on every simulation of generating all four splits). A
change of the model's rules moves them; so would a change in how the kernel rounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lilo_common.scenario import SCENARIO_TYPES
from lilo_scenarios.generate import scenario_rng
from lilo_scenarios.situations import build_situation, simulate_situation
from lilo_scenarios.traffic_kernel import brake_ahead

#: split/type -> (vehicles, sum of the final arc lengths, mean speed, lowest acceleration, ego's final arc
#: length) of the situation drawn for (split, seed 7, type, index 0)
PINS = {
    'val14/starting_left_turn': (13, 2746.344621, 5.328983379, -3.542017237, 319.953167),
    'val14/starting_right_turn': (13, 2427.956336, 4.513598686, -6.0, 248.62704),
    'val14/starting_straight_traffic_light_intersection_traversal': (12, 4865.13335, 9.576353544, -6.0, 526.965473),
    'val14/stopping_with_lead': (13, 10012.617292, 15.068428208, -6.0, 323.759359),
    'val14/high_lateral_acceleration': (8, 1517.831404, 6.360265889, -2.28020465, 306.997378),
    'val14/high_magnitude_speed': (10, 7946.685693, 17.710736901, -3.933963955, 514.49155),
    'val14/low_magnitude_speed': (12, 2676.789584, 5.796276687, -6.0, 327.346528),
    'val14/traversing_pickup_dropoff': (17, 2683.675595, 3.244642674, -6.0, 151.140433),
    'val14/waiting_for_pedestrian_to_cross': (10, 4875.405907, 15.005526688, -6.0, 494.984825),
    'val14/behind_long_vehicle': (15, 9232.063307, 13.297020868, -6.0, 1041.050672),
    'val14/stationary_in_traffic': (23, 16072.972649, 4.868200308, -6.0, 864.768663),
    'val14/near_multiple_vehicles': (28, 9731.604522, 6.729330048, -6.0, 660.246056),
    'val14/changing_lane': (13, 6040.563925, 11.629464864, -3.572293098, 1008.166064),
    'val14/following_lane_with_lead': (14, 4391.722446, 10.522821454, -6.0, 247.642571),
    'test14-hard/starting_left_turn': (20, 5398.195232, 7.194543523, -6.0, 462.164033),
    'test14-hard/starting_right_turn': (20, 4420.159693, 6.117376269, -5.098781677, 506.515477),
    'test14-hard/starting_straight_traffic_light_intersection_traversal': (
        20,
        10039.360749,
        11.979374846,
        -6.0,
        1034.929122,
    ),
    'test14-hard/stopping_with_lead': (13, 3143.630747, 7.334092856, -6.406522007, 88.042436),
    'test14-hard/high_lateral_acceleration': (6, 1542.736331, 5.896723771, -3.63855806, 302.051062),
    'test14-hard/high_magnitude_speed': (15, 10002.997455, 11.564776409, -6.0, 887.868197),
    'test14-hard/low_magnitude_speed': (18, 11102.568369, 12.346307804, -6.0, 761.158571),
    'test14-hard/traversing_pickup_dropoff': (26, 9009.839259, 5.983667443, -4.227069349, 1060.703528),
    'test14-hard/waiting_for_pedestrian_to_cross': (17, 9899.823781, 10.061144985, -6.0, 992.802436),
    'test14-hard/behind_long_vehicle': (18, 9470.317409, 11.937712126, -6.0, 1112.592359),
    'test14-hard/stationary_in_traffic': (23, 12001.346058, 3.93929312, -2.480270491, 707.788203),
    'test14-hard/near_multiple_vehicles': (43, 10789.104871, 6.660497423, -6.0, 410.551619),
    'test14-hard/changing_lane': (17, 4943.588197, 8.755558059, -6.0, 199.551119),
    'test14-hard/following_lane_with_lead': (15, 4567.313577, 9.606100652, -6.0, 194.012309),
}


@pytest.mark.parametrize('split', ['val14', 'test14-hard'])
def test_the_rollouts_of_every_type_are_as_pinned(split):
    for scenario_type in SCENARIO_TYPES:
        sit = build_situation(scenario_type, scenario_rng(split, 7, scenario_type, 0), split != 'val14')
        rollout = simulate_situation(sit)
        got = (
            len(sit.vehicles),
            float(rollout.s[:, -1].sum()),
            float(rollout.speed.mean()),
            float(rollout.accel.min()),
            float(rollout.s[0, -1]),
        )
        want = PINS[f'{split}/{scenario_type}']
        assert got[0] == want[0], scenario_type
        assert got[1:] == pytest.approx(want[1:], abs=2e-6), scenario_type


def test_brake_ahead_squares_as_python_does():
    """``x ** 2`` is libm's pow, not ``x * x``: they differ in the last bit for some values, and a compiled
    ``pow(x, 2.0)`` becomes ``x * x``. The cap profile must follow the Python rule on exactly those."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 30.0, 20_000)
    differs = np.sort(x[[v**2 != v * v for v in x.tolist()]])
    assert len(differs) > 5  # the case this test is about occurs
    cap = np.ravel(np.column_stack([np.full(len(differs), np.inf), differs]))  # each open cell brakes to an x

    def python_rule(square):
        out = cap.copy()
        for i in range(len(out) - 2, -1, -1):
            out[i] = min(out[i], math.sqrt(square(out[i + 1]) + 0.5))
        return out

    want = python_rule(lambda v: v**2)
    assert want.tobytes() != python_rule(lambda v: v * v).tobytes()  # the test can tell them apart
    brake_ahead(cap, 0.5)
    assert cap.tobytes() == want.tobytes()
