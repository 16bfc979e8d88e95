"""The long-tail ingredients show up and behave: unprotected left turns where the expert waits for its gap,
red-light runners that cross on red, cyclists, jaywalkers off the crosswalks, drifting agents."""

from __future__ import annotations

import numpy as np
import shapely

from lilo_scenarios.generate import scenario_rng
from lilo_scenarios.log_builder import ego_columns
from lilo_scenarios.quality import expert_problems
from lilo_scenarios.situations import build_situation, light_status, simulate_situation
from lilo_scenarios.traffic import _lights_on_path


def _situations(scenario_type: str, count: int, hard: bool = True):
    split = 'test14-hard' if hard else 'val14'
    return [build_situation(scenario_type, scenario_rng(split, 7, scenario_type, k), hard) for k in range(count)]


def test_unprotected_left_turn_expert_waits_for_a_gap_in_oncoming_traffic():
    permissive = [s for s in _situations('starting_left_turn', 4) if s.shared_phase]
    assert permissive
    sit = permissive[0]
    (iid, opposite), shown = next(iter(sit.shared_phase.items()))
    status = light_status(sit)
    assert (status[(iid, opposite)] == status[(iid, shown)]).all()  # both arms green together
    rollout = simulate_situation(sit)
    t_go = sit.ego.virtual_stops[-1][1]
    assert (rollout.speed[0, int(t_go / 0.05) - 20 : int(t_go / 0.05)] < 0.5).all()  # it waited at the line
    assert rollout.speed[0, -1] > 1.0 and not expert_problems(sit, rollout, ego_columns(rollout))


def test_red_light_runner_crosses_its_stop_line_on_red():
    for sit in _situations('starting_straight_traffic_light_intersection_traversal', 10):
        runners = [i for i, v in enumerate(sit.vehicles) if v.driver.ignores_lights]
        if runners:
            break
    assert runners
    rollout = simulate_situation(sit)
    status = light_status(sit)
    i = runners[0]
    veh = sit.vehicles[i]
    s_stop, inter, slot = _lights_on_path(sit.net, veh.path)[0]
    k = int(np.argmax(rollout.s[i] + veh.front >= s_stop))
    assert k > 0 and status[(inter, slot)][k] == 'red'


def test_cyclists_jaywalkers_and_drifting_agents():
    sits = _situations('following_lane_with_lead', 6) + _situations('traversing_pickup_dropoff', 4)
    bikes = [v for s in sits for v in s.vehicles if v.category == 'bicycle']
    assert bikes and all(v.lateral < 0 and v.length < 2.0 for v in bikes)
    assert any(v.drift is not None for s in sits for v in s.vehicles[1:])
    # some walker crosses a lane away from every crosswalk
    off_crosswalk = 0
    for s in sits:
        crosswalks = shapely.union_all([c.polygon for c in s.net.crosswalks.values()])
        lanes = shapely.union_all([e.polygon for e in s.net.lanes()])
        for ped in s.pedestrians:
            pts = shapely.points(ped.xy[::20])
            on_lane = shapely.intersects(lanes, pts) & ~shapely.intersects(crosswalks, pts)
            off_crosswalk += bool(on_lane.sum() > 3)
    assert off_crosswalk


def test_each_stop_of_a_stop_and_go_wave_is_a_standstill():
    """A stop-and-go lead brakes to a standstill at every stop that ends within the log (a stop line placed
    ahead of time, as before, lay behind the lead by then and it drove on)."""
    sit = next(s for s in _situations('near_multiple_vehicles', 6) if 'stop_and_go' in s.long_tail)
    rollout = simulate_situation(sit)
    i = next(i for i, v in enumerate(sit.vehicles) if v.brake_events)
    checked = 0
    for t0, t1, decel in sit.vehicles[i].brake_events:
        k0, k1 = int(t0 / 0.05), int(t1 / 0.05)
        if k1 < rollout.speed.shape[1]:
            assert rollout.speed[i, k0:k1].min() < 0.1
            assert rollout.accel[i, k0:k1].min() < -0.9 * decel
            checked += 1
    assert checked >= 2


def test_a_hard_lane_change_is_under_way_at_iteration_zero_and_has_a_reason():
    """Hard changing_lane draws start with the ego between its lanes (scenario iteration 0 is log frame 50),
    because its own lane is blocked by a broken-down car or held up by a crawling one; the logged expert
    gets past both."""
    from lilo_scenarios.generate import Job, accepted_draw

    draws = [accepted_draw(Job('test14-hard', 7, 'changing_lane', k, '')) for k in range(8)]
    between = [len(sit.ego.path.edge_positions(rollout.s[0, 50])) == 2 for sit, rollout in draws]
    assert sum(between) >= len(draws) // 2, between
    reasons = {name for sit, _ in draws for name in sit.long_tail if name in ('blocked_lane', 'crawler')}
    assert reasons == {'blocked_lane', 'crawler'}
    for sit, rollout in draws:
        own = sit.vehicles[1]  # the own lane's car, placed right after the ego
        start_edges = {e for e, _ in sit.ego.path.edge_positions(rollout.s[0, 10])}
        if 'blocked_lane' in sit.long_tail:
            assert own.parked and own.path.edges()[0] in start_edges
            # the expert ends up past the broken-down car, in the other lane
            end_edges = {e for e, _ in sit.ego.path.edge_positions(rollout.s[0, -1])}
            assert own.path.edges()[0] not in end_edges
            ahead = rollout.pose[0, -1, :2] - rollout.pose[1, -1, :2]
            heading = rollout.pose[1, -1, 2]
            assert ahead @ np.array([np.cos(heading), np.sin(heading)]) > 0.0
        elif 'crawler' in sit.long_tail:
            limit = sit.net.edges[own.path.edges()[0]].speed_limit
            assert rollout.speed[1, 50:].max() < 0.7 * limit


def test_a_long_vehicle_standing_off_centre_in_the_own_lane_passes_only_at_2_m_and_the_expert_overtakes(tmp_path):
    from lilo_common.dataset import maps_root
    from lilo_common.nuplan_db.scenario_builder import discover_scenarios, load_scenario
    from lilo_common.nuplan_db.writer import write_log
    from lilo_common.vehicle import PACIFICA
    from lilo_scenarios.generate import write_maps
    from lilo_scenarios.log_builder import build_log
    from lilo_scenarios.situations import LOG_S

    sit = next(s for s in _situations('behind_long_vehicle', 12) if 'standing_long_vehicle' in s.long_tail)
    bus = next(v for v in sit.vehicles[1:] if v.virtual_stops and v.virtual_stops[0][1] > LOG_S)
    rollout = simulate_situation(sit)
    i = sit.vehicles.index(bus)
    assert (rollout.speed[i, -60:] < 0.05).all()  # it stands for good
    # its near edge reaches past the ego's edge at a 1 m offset but not at a 2 m one (PDM-Closed's proposals)
    near_edge = bus.width / 2 - abs(bus.lateral)
    assert 1.0 - PACIFICA.width / 2 < near_edge < 2.0 - PACIFICA.width / 2
    # the expert has overtaken it by the end of the log, without touching anything
    s_ego = float(bus.path.line.project(rollout.pose[0, -1, None, :2])[0][0])
    assert s_ego > rollout.s[i, -1] + bus.length / 2
    assert not expert_problems(sit, rollout, ego_columns(rollout))
    # and its log reads back as a nuPlan scenario with the bus standing in it
    write_maps(tmp_path)
    db = write_log(build_log(sit, rollout, 'lilo-standing'), tmp_path / 'lilo-standing.db')
    (ref,) = discover_scenarios([db])
    scenario = load_scenario(ref, maps_root(tmp_path))
    assert ref.scenario_type == 'behind_long_vehicle' and scenario.log_name == 'lilo-standing'


def test_a_draw_without_a_timidity_trap_is_the_draw_from_before_the_traps(monkeypatch):
    """The traps draw from a stream of their own: an attempt that takes none is the one drawn without them, and
    leaves the scenario's stream where it was (so the attempts after it are the same too)."""
    from lilo_scenarios import situations

    def attempt(t, k):
        rng = scenario_rng('test14-hard', 7, t, k)
        town = situations.TOWN_CHOICES[t][int(rng.integers(len(situations.TOWN_CHOICES[t])))]
        ctx = situations._Ctx(t, rng, True, town)
        try:
            situations.SITUATIONS[t](ctx)
        except situations.Retry:
            return None, rng
        return ctx.sit, rng

    def fingerprint(sit):
        return [(v.s, v.v, v.length, v.path.length, v.lateral) for v in sit.vehicles] + [
            p.xy[::40].tobytes() for p in sit.pedestrians
        ]

    jobs = [('behind_long_vehicle', k) for k in range(12)]
    with_traps = [attempt(t, k) for t, k in jobs]
    assert any('standing_long_vehicle' in s.long_tail for s, _ in with_traps if s)
    monkeypatch.setattr(situations, 'STANDING_P', (0.0, 0.0))
    compared = 0
    for (trapped, rng_a), (t, k) in zip(with_traps, jobs, strict=True):
        if trapped is None or 'standing_long_vehicle' in trapped.long_tail:
            continue
        plain, rng_b = attempt(t, k)
        assert fingerprint(trapped) == fingerprint(plain)
        assert rng_a.random() == rng_b.random()
        compared += 1
    assert compared >= 6
