"""PDM-Closed at standstill on the generated pedestrian crossing: where its chosen trajectory runs backwards.

The logged expert of val14's waiting_for_pedestrian_to_cross stops for the pedestrian and stands (v = 0) for
about 4 s. Planned open loop from the log, PDM-Closed's chosen trajectory goes up to ~21 m backwards at
ticks 39-45, while the expert brakes from 3.8 to 1.6 m/s: those are the emergency-brake lines (velocity
fields 0) at upstream's correcting velocity 1.1·(v - 4.05) < 0, the tracker's hard-brake command. No IDM
proposal ever moves backwards along its path, and a standing ego never gets a backward line here.
"""

import numpy as np
import pytest

from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.planning import PlannerInput
from lilo_common.state import StateIndex as S
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions
from lilo_sim_bridge.planner_registry import build_planner
from lilo_sim_bridge.simulation import ClosedLoop, run_simulation

STANDING = 0.2  # [m/s] upstream's emergency brake switches to its standstill law at or below this


@pytest.fixture(scope='module')
def crossing(small_dataset):
    (ref,) = load_split(small_dataset, 'val14', types=['waiting_for_pedestrian_to_cross'])
    return load_scenario(ref, maps_root(small_dataset))


def along_steps(states: np.ndarray) -> np.ndarray:
    """Displacement of each trajectory step along the heading of the pose it starts from."""
    d = np.diff(states[:, :2], axis=0)
    return d[:, 0] * np.cos(states[:-1, S.HEADING]) + d[:, 1] * np.sin(states[:-1, S.HEADING])


@pytest.mark.parametrize('options', [PDMOptions(), PDMOptions.faithful()], ids=['fixed', 'faithful'])
def test_only_brake_lines_of_a_moving_ego_run_backwards_on_the_logged_crossing(crossing, options):
    sc, h = crossing, crossing.history_len
    planner = PDMClosedPlanner(options=options)
    planner.initialize(ClosedLoop(sc).planner_initialization())
    standing = backward = 0
    for it in range(sc.num_iterations - 1):
        k = h + it
        ego = sc.ego_states[k]
        planner_input = PlannerInput(
            it,
            sc.time_us_at(it),
            list(sc.ego_states[k - h : k + 1]),
            list(sc.tracked_objects[k - h : k + 1]),
            sc.lights_at(it),
        )
        steps = along_steps(planner.compute_trajectory(planner_input).states)
        standing += ego.vx <= STANDING
        if steps.min() < -1e-6:
            backward += 1
            assert planner.last.emergency_brake and ego.vx > STANDING, it
    assert standing >= 30  # the expert waits for the pedestrian
    assert backward >= 5  # and PDM's brake lines lie behind the ego while it slows down


def test_the_closed_loop_ego_never_reverses_on_the_crossing(crossing):
    history = run_simulation(crossing, build_planner('pdm_closed', crossing))
    assert history.ego_states[:, S.VELOCITY_X].min() >= 0.0
    for trajectory in history.trajectories:
        assert along_steps(trajectory.states).min() >= -1e-6
