"""What planners of one scenario share (PDMShared) changes nothing they compute.

Non-reactive agents replay the log, so the forecast of every object of a frame is the same for every
behavior and ego path; each planner selects its own rows (radius around its ego, collided tokens, caps).
These tests check, on a generated scenario with dense traffic, that the selected rows of the shared
forecast are bit for bit the forecast of the selected objects, and that a planner reading what another
behavior's run built drives exactly the path it drives alone.
"""

import numpy as np
import pytest

from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.state import EgoState
from lilo_planner.behavior import get_preset
from lilo_planner.pdm.observation import PDMObservation, forecast_scene, red_light_geometry
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMShared
from lilo_sim_bridge.simulation import run_simulation

FIELDS = ('types', 'is_agent', 'is_red_light', 'headings', 'speeds', 'radius', 'corners', 'centers')


@pytest.fixture(scope='module')
def dense(small_dataset):
    refs = load_split(small_dataset, 'val14', types=['near_multiple_vehicles', 'starting_left_turn'])
    return [load_scenario(r, maps_root(small_dataset)) for r in refs]


def test_the_selected_rows_of_a_shared_scene_forecast_equal_the_forecast_of_the_selection(dense):
    compared = 0
    for sc in dense:
        reds = {c: red_light_geometry(sc.map_api.lane_connectors[c]) for c in sc.map_api.lane_connectors}
        alone, shared = PDMObservation(), PDMObservation()
        for it in range(0, sc.num_iterations - 1, 5):
            frame, lights = sc.objects_at(it), sc.lights_at(it)
            scene = forecast_scene(frame, alone.num_maps, alone.sample_res)
            for dx in (0.0, 35.0):  # the logged ego, and one that sees another part of the scene
                e = sc.ego_states[sc.history_len + it]
                ego = EgoState(e.time_us, e.x + dx, e.y, e.heading, vx=e.vx)
                alone.update(ego, frame, lights, reds)
                shared.update(ego, frame, lights, reds, scene)
                assert alone.tokens == shared.tokens
                for name in FIELDS:
                    a, b = getattr(alone, name), getattr(shared, name)
                    assert a.shape == b.shape and np.array_equal(a, b), f'{name} at iteration {it}'
                assert alone.collided == shared.collided
                compared += len(alone)
    assert compared > 100  # the comparison saw real traffic


def test_a_planner_reading_what_another_behavior_built_drives_exactly_its_own_path(dense):
    sc = dense[0]
    alone = run_simulation(sc, PDMClosedPlanner(get_preset('default')))
    shared = PDMShared()
    run_simulation(sc, PDMClosedPlanner(get_preset('cautious'), shared=shared))
    assert len(shared.forecasts) == sc.num_iterations - 1  # every frame forecast once, by the first run
    after = run_simulation(sc, PDMClosedPlanner(get_preset('default'), shared=shared))
    assert np.array_equal(alone.ego_states, after.ego_states)
    assert all(np.array_equal(a.states, b.states) for a, b in zip(alone.trajectories, after.trajectories))


def test_a_planner_without_a_shared_instance_keeps_no_frames(dense):
    planner = PDMClosedPlanner()
    run_simulation(dense[0], planner)
    assert planner.shared.forecasts is None
    assert planner.shared.scene_forecast(dense[0].objects_at(0), 41, 2) is None
