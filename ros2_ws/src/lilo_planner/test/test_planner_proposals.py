"""IDM unroll and proposal set of PDM-Closed against hand-computed values."""

import math

import numpy as np
import pytest

from lilo_common.geometry import Polyline
from lilo_common.state import AgentType, EgoState
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.idm import idm_acceleration
from lilo_planner.pdm.observation import PDMObservation
from lilo_planner.pdm.proposal import ProposalUnroll, StackedPaths, UnrollQuirks

LINE = Polyline(np.column_stack([np.linspace(0.0, 200.0, 201), np.zeros(201)]))
EGO_HALF = 5.176 / 2
FRONT = 4.049  # rear axle to front bumper: the fixed variant's free-road rear length


def _unroll(
    objs=None, v=10.0, x=10.0, limit=15.0, quirks=UnrollQuirks(), behavior=BehaviorParameters(), kit=None, **kw
):
    """The unroll of one planning step on LINE; ``kw`` goes to ProposalUnroll (route_end_always)."""
    obs = PDMObservation()
    ego = EgoState(0, x, 0.0, 0.0, vx=v)
    obs.update(ego, objs if objs is not None else kit.objects(), {}, {})
    paths = StackedPaths(LINE, behavior.path_offsets())
    return ProposalUnroll(paths, behavior, limit, obs, x, v, quirks=quirks, **kw)


def test_planner_default_has_15_proposals_in_upstream_order(kit):
    u = _unroll(kit=kit)
    assert u.num_proposals == 15
    assert list(u.path_of) == [0] * 5 + [1] * 5 + [2] * 5
    assert np.allclose(u.target_velocity, np.tile([3.0, 6.0, 9.0, 12.0, 15.0], 3))
    poses = u.proposal_poses()
    assert poses.shape == (15, 41, 3)
    assert np.allclose(poses[:5, :, 1], 0.0) and np.allclose(poses[5:10, :, 1], -1.0)
    assert np.allclose(poses[10:, :, 1], 1.0)  # positive offset = left


def test_planner_idm_free_road_first_steps_by_hand(kit):
    u = _unroll(kit=kit)
    # proposal 4: v0 = 15, v = 10, no lead: x_lead = path length 200, v_lead = 0, l_rear = front length
    s_star = 1.0 + 10.0 * 1.5 + 10.0 * 10.0 / (2.0 * math.sqrt(1.5 * 3.0))
    gap = 200.0 - 10.0 - FRONT
    a1 = 1.5 * (1.0 - (10.0 / 15.0) ** 10 - (s_star / gap) ** 2)
    assert u.a[4, 0] == pytest.approx(a1, abs=1e-12)
    assert u.x[4, 1] == pytest.approx(10.0 + 0.1 * 10.0)
    assert u.v[4, 1] == pytest.approx(10.0 + 0.1 * a1)
    v1 = 10.0 + 0.1 * a1
    s_star2 = 1.0 + v1 * 1.5 + v1 * v1 / (2.0 * math.sqrt(4.5))
    a2 = 1.5 * (1.0 - (v1 / 15.0) ** 10 - (s_star2 / (200.0 - 11.0 - FRONT)) ** 2)
    assert u.a[4, 1] == pytest.approx(a2, abs=1e-12)
    # proposal 0: v0 = 3 m/s, far above the target speed: the free term saturates the brake at -b
    assert u.a[0, 0] == -3.0


def test_planner_idm_faithful_first_step_brakes_on_the_zero_lead_slot(kit):
    u = _unroll(kit=kit, quirks=UnrollQuirks(first_step_zero_lead=True))
    # x_lead = 0, l_rear = 0 -> gap floored at s0 = 1; (s*/1)^2 is huge -> clipped to -b
    assert np.all(u.a[:, 0] == -3.0)
    assert np.allclose(u.lead[:, 1], 0.0)
    assert u.a[4, 2] > 0.0  # a real lead slot from t = 2 on


def test_planner_idm_lead_vehicle_by_hand(kit):
    # a car 20 m ahead (box to box), moving at 6 m/s
    ego_front = 10.0 + 4.049
    lead = kit.objects(('car', AgentType.VEHICLE, ego_front + 20.0 + 2.25, 0.0, 0.0, 6.0, 0.0, 4.5, 2.0))
    u = _unroll(lead, kit=kit)
    # t = 1 (fixed variant): lead found from the ego box at t = 0 and the forecast at t = 1 (map 0)
    assert u.lead[4, 1, 0] == pytest.approx(10.0 + 20.0)
    assert u.lead[4, 1, 1] == pytest.approx(6.0)
    assert u.lead[4, 1, 2] == 0.0
    s_star = 1.0 + 10.0 * 1.5 + 10.0 * (10.0 - 6.0) / (2.0 * math.sqrt(1.5 * 3.0))
    a1 = 1.5 * (1.0 - (10.0 / 15.0) ** 10 - (s_star / 20.0) ** 2)
    assert u.a[4, 0] == pytest.approx(max(a1, -3.0), abs=1e-12)
    # t = 2 reads map 1 (0.2 s): the car moved 1.2 m, the ego box is at x + 1.0
    assert u.lead[4, 2, 0] == pytest.approx(11.0 + 20.0 + 1.2 - 1.0)


def test_planner_idm_kernel_matches_the_shared_idm_law(kit):
    rng = np.random.default_rng(3)
    # gaps below 40 m keep the car within the 50 m observation radius of the ego centre
    for v, lead_v, gap in rng.uniform([0, 0, 0.5], [20, 20, 40], (8, 3)):
        lead = kit.objects(('car', AgentType.VEHICLE, 10.0 + 4.049 + gap + 2.25, 0.0, 0.0, lead_v, 0.0, 4.5, 2.0))
        u = _unroll(lead, v=v, kit=kit)
        expected = idm_acceleration(
            v, lead_v, gap, 15.0, min_gap=1.0, headway_time=1.5, accel_max=1.5, decel_max=3.0, exponent=10.0
        )
        assert u.a[4, 0] == pytest.approx(float(expected), abs=1e-9)


def test_planner_shared_lead_buffer_carries_the_velocity_into_a_free_road_proposal(kit):
    # a small object crossing the road diagonally (4, 2) m/s: for a while it is ahead of the slower
    # proposals of the centerline path and already behind the faster ones
    mover = kit.objects(('m', AgentType.PEDESTRIAN, 20.0, -4.0, math.atan2(2.0, 4.0), 4.0, 2.0, 1.0, 1.0))
    fixed = _unroll(mover, kit=kit)
    faithful = _unroll(mover, kit=kit, quirks=UnrollQuirks(shared_lead_buffer=True))
    free = fixed.lead[:5, :41, 2] == FRONT  # free-road slots of the centerline path
    carried = free & (np.abs(faithful.lead[:5, :41, 1] - 4.0) < 1e-9)
    assert carried.any()  # upstream: v_lead of the previous proposal
    assert np.all(fixed.lead[:5, :41, 1][free] == 0.0)  # fixed: a free road has v_lead = 0
    assert np.allclose(faithful.lead[:5, :41, 0], fixed.lead[:5, :41, 0])  # positions are never shared


def test_planner_free_road_stop_point(kit):
    faithful = _unroll(kit=kit, quirks=UnrollQuirks(half_length_path_end=True))
    assert np.all(faithful.lead[:, 1, 2] == EGO_HALF)  # upstream: half the ego length
    assert np.all(_unroll(kit=kit).lead[:, 1, 2] == FRONT)


def test_the_lookahead_idm_brakes_for_the_route_end_behind_the_car_it_follows(kit):
    # ego at x = 150, 12 m/s; a car at 12 m/s with its rear bumper at 187.75; the 200 m path ends behind it
    car = kit.objects(('car', AgentType.VEHICLE, 190.0, 0.0, 0.0, 12.0, 0.0, 4.5, 2.0))
    upstream = _unroll(car, v=12.0, x=150.0, kit=kit)
    lookahead = _unroll(car, v=12.0, x=150.0, kit=kit, route_end_always=True)
    law = dict(min_gap=1.0, headway_time=1.5, accel_max=1.5, decel_max=3.0, exponent=10.0)
    follow = float(idm_acceleration(12.0, 12.0, 187.75 - (150.0 + FRONT), 15.0, **law))
    to_end = float(idm_acceleration(12.0, 0.0, 200.0 - 150.0 - FRONT, 15.0, **law))
    assert follow > 0.5 and to_end < 0.0
    assert upstream.lead[4, 1, 1] == pytest.approx(12.0) and lookahead.lead[4, 1, 1] == pytest.approx(12.0)
    assert upstream.a[4, 0] == pytest.approx(follow, abs=1e-9)  # upstream follows the car
    assert lookahead.a[4, 0] == pytest.approx(to_end, abs=1e-9)  # lookahead slows for the end of the route
    # far from the end the car alone decides
    early = kit.objects(('car', AgentType.VEHICLE, 60.0, 0.0, 0.0, 12.0, 0.0, 4.5, 2.0))
    far = _unroll(early, v=12.0, x=20.0, kit=kit)
    assert _unroll(early, v=12.0, x=20.0, kit=kit, route_end_always=True).a[4, 0] == pytest.approx(far.a[4, 0])


def test_planner_extend_continues_to_8s(kit):
    u = _unroll(kit=kit)
    poses = u.extend(4)
    assert poses.shape == (81, 3)
    assert np.all(np.diff(poses[:, 0]) > 0)
    assert np.all(u.x[3, 41:] == 0.0)  # only the chosen proposal is extended
