"""The closed loop: log replay tracks the expert, IDM drives and stops behind a lead, bad planners fail."""

import numpy as np
import pytest

from lilo_common.planning import AbstractPlanner, Trajectory
from lilo_common.state import AgentType, TrackedObjects, TrafficLightStatus
from lilo_sim_bridge.history import HistoryBuffer
from lilo_sim_bridge.metrics import compute_metrics
from lilo_sim_bridge.planner_registry import build_planner
from lilo_sim_bridge.simulation import SimulationFailure, run_simulation


def test_log_replay_follows_the_expert_and_scores_full(scenario_factory):
    sc = scenario_factory()
    hist = run_simulation(sc, build_planner('log_replay', sc))
    assert len(hist) == sc.num_iterations - 1 == 150
    expert = np.array([[s.x, s.y] for s in sc.expert_trajectory[:150]])
    assert np.max(np.abs(hist.ego_states[:, :2] - expert)) < 0.3
    assert len(hist.trajectories) == 150 and hist.timing['steps'] == 150
    m = compute_metrics(hist, sc)
    assert m['score'] == pytest.approx(1.0, abs=0.02)
    assert all(v is not None for v in m['scores'].values())


def test_idm_stops_behind_a_parked_car(scenario_factory):
    def objects(k):
        return TrackedObjects(
            ['b'],
            ['parked'],
            np.array([AgentType.VEHICLE], np.int8),
            np.array([[60.0, 1.75, 0.0]]),
            np.array([[4.5, 2.0, 1.5]]),
            np.zeros((1, 2)),
        )

    sc = scenario_factory(objects=objects, speed=8.0, iterations=80)
    hist = run_simulation(sc, build_planner('idm', sc))
    front = hist.ego_states[:, 0] + 1.461 + 5.176 / 2
    assert front.max() < 60.0 - 2.25  # never touches the parked car
    assert hist.ego_states[-1, 3] < 0.5  # and has come to a stop
    m = compute_metrics(hist, sc)
    assert m['scores']['no_ego_at_fault_collisions'] == 1.0


def test_idm_stops_at_a_red_connector(scenario_factory):
    sc = scenario_factory(lights=lambda k: {'10': TrafficLightStatus.RED}, speed=8.0, x0=45.0, iterations=80)
    hist = run_simulation(sc, build_planner('idm', sc))
    front = hist.ego_states[:, 0] + 1.461 + 5.176 / 2
    assert front.max() < 100.5 and hist.ego_states[-1, 3] < 0.5


class Broken(AbstractPlanner):
    name = 'broken'

    def __init__(self, mode):
        self.mode = mode

    def initialize(self, initialization):
        pass

    def compute_trajectory(self, planner_input):
        if self.mode == 'raise' and planner_input.iteration == 3:
            raise RuntimeError('boom')
        n = 81 if self.mode != 'short' else 50
        t = planner_input.time_us + np.arange(n) * 100_000
        s = np.zeros((n, 11))
        s[:, 0] = planner_input.current_state.x + np.arange(n) * 0.8
        s[:, 1] = 1.75
        if self.mode == 'nan' and planner_input.iteration == 5:
            s[10, 0] = np.nan
        return Trajectory(t, s)


@pytest.mark.parametrize(
    'mode,text',
    [('raise', 'iteration 3: planner broken: RuntimeError: boom'), ('nan', 'iteration 5'), ('short', '4.90 s')],
)
def test_bad_planners_fail_with_a_reason(scenario_factory, mode, text):
    sc = scenario_factory()
    with pytest.raises(SimulationFailure, match=text.replace('(', r'\(')):
        run_simulation(sc, Broken(mode))


def test_history_buffer_is_22_samples(scenario_factory):
    sc = scenario_factory()
    seen = []

    class Probe(Broken):
        def compute_trajectory(self, planner_input):
            seen.append((len(planner_input.ego_history), planner_input.ego_history[-1].time_us, planner_input.time_us))
            return super().compute_trajectory(planner_input)

    run_simulation(sc, Probe('ok'))
    assert seen[0][0] == 21 and all(n == 22 for n, _, _ in seen[1:])
    assert all(last == now for _, last, now in seen)
    buf = HistoryBuffer(sc.ego_states[:3], sc.tracked_objects[:3])
    assert len(buf) == 3
