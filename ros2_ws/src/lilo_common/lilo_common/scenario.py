"""A nuPlan-style scenario held in memory: 2 s of history, then ~151 iterations at 10 Hz.

Built by :mod:`lilo_common.nuplan_db.scenario_builder` from a log (anchor frame = the tagged lidar_pc,
iteration 0 = 3 s before it), or directly in tests. Index ``k`` of the per-frame lists is history for
``k < history_len`` and iteration ``k - history_len`` after that.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from lilo_common.state import EgoState, TrackedObjects, TrafficLights

if TYPE_CHECKING:
    from lilo_common.maps.map_api import MapAPI

SCENARIO_DURATION_S = 15.0
SCENARIO_OFFSET_S = -3.0
#: THE simulation tick and scenario sample interval (nuPlan's 0.1 s), in seconds and microseconds.
INTERVAL_S = 0.1
INTERVAL_US = 100_000
HISTORY_S = 2.0
#: The 14 nuPlan challenge types (nuplan_challenge_scenarios.yaml), in the devkit's order: what the generator
#: writes and the only ``scenario_tag.type`` text a prompt shows as it is (lilo_reasoner.prompt).
SCENARIO_TYPES = (
    'starting_left_turn',
    'starting_right_turn',
    'starting_straight_traffic_light_intersection_traversal',
    'stopping_with_lead',
    'high_lateral_acceleration',
    'high_magnitude_speed',
    'low_magnitude_speed',
    'traversing_pickup_dropoff',
    'waiting_for_pedestrian_to_cross',
    'behind_long_vehicle',
    'stationary_in_traffic',
    'near_multiple_vehicles',
    'changing_lane',
    'following_lane_with_lead',
)


@dataclass(slots=False)
class Scenario:
    token: str  # the anchor lidar_pc token (16 hex chars)
    log_name: str
    scenario_type: str
    map_name: str
    timestamps_us: np.ndarray  # (history_len + num_iterations,)
    ego_states: list[EgoState]
    tracked_objects: list[TrackedObjects]
    traffic_lights: list[TrafficLights]
    route_roadblock_ids: list[str]
    mission_goal: tuple[float, float, float] | None
    history_len: int = 20
    map_root: str | None = None
    db_path: str | None = None
    _map_api: MapAPI | None = field(default=None, repr=False)

    @property
    def num_iterations(self) -> int:
        return len(self.ego_states) - self.history_len

    def ego_at(self, iteration: int) -> EgoState:
        return self.ego_states[self.history_len + iteration]

    def objects_at(self, iteration: int) -> TrackedObjects:
        return self.tracked_objects[self.history_len + iteration]

    def lights_at(self, iteration: int) -> TrafficLights:
        return self.traffic_lights[self.history_len + iteration]

    def time_us_at(self, iteration: int) -> int:
        return int(self.timestamps_us[self.history_len + iteration])

    @property
    def initial_ego_state(self) -> EgoState:
        return self.ego_at(0)

    @cached_property
    def expert_trajectory(self) -> list[EgoState]:
        """The logged ego state at every iteration (what the metrics compare against)."""
        return self.ego_states[self.history_len :]

    @property
    def map_api(self) -> MapAPI:
        if self._map_api is None:
            from lilo_common.maps.map_api import get_map_api

            self._map_api = get_map_api(self.map_root, self.map_name)
        return self._map_api
