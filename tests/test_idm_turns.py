"""The IDM baseline through the closed loop on a generated left turn: its plans follow its lane, as the devkit's.

Before its ego path kept the map's headings, a lane joint got heading atan2(0, 0) = 0, the planned rear axle
jumped sideways there and the turn failed comfort (issue 9: nuPlan's IDMPlanner scored 100 where ours scored 0).
"""

import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.geometry import normalize_angle
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.state import StateIndex as S
from lilo_common.vehicle import PACIFICA
from lilo_sim_bridge.metrics import compute_metrics
from lilo_sim_bridge.planner_registry import build_planner
from lilo_sim_bridge.simulation import run_simulation


def test_idm_starting_left_turn_stays_on_its_lane(small_dataset):
    (ref,) = load_split(small_dataset, 'val14', types=['starting_left_turn'])
    scenario = load_scenario(ref, maps_root(small_dataset))
    planner = build_planner('idm', scenario)
    plans = []
    plan = planner.compute_trajectory
    planner.compute_trajectory = lambda planner_input: plans.append(plan(planner_input)) or plans[-1]
    history = run_simulation(scenario, planner)

    # Every planned pose points where its lane goes: along the path's direction of travel (the chord of
    # +-0.5 m) at its centre's projection.
    states = np.concatenate([p.states for p in plans])
    heading = states[:, S.HEADING]
    centres = states[:, [S.X, S.Y]] + PACIFICA.rear_axle_to_center * np.stack([np.cos(heading), np.sin(heading)], -1)
    s, lateral = planner.path.project(centres)
    assert np.abs(lateral).max() < 1e-6
    inner = (s > 0.5) & (s < planner.path.length - 0.5)
    chord = planner.path.interpolate(s[inner] + 0.5) - planner.path.interpolate(s[inner] - 0.5)
    travel = np.arctan2(chord[:, 1], chord[:, 0])
    assert np.abs(normalize_angle(heading[inner] - travel)).max() < 0.05

    scores = compute_metrics(history, scenario)['scores']
    assert scores['drivable_area_compliance'] == 1.0
    assert scores['ego_is_comfortable'] == 1.0
