"""What a closed-loop run leaves behind: the 22-sample planner buffer and the SimulationHistory.

The history holds one sample per planner call (iterations 0 .. N−2, as nuPlan's StepSimulationTimeController
stops at N−1): the ego state, the replayed observation, the traffic lights and the trajectory the planner
returned. Metrics read the arrays; pictures read the ego path and the trajectories.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lilo_common.planning import HISTORY_BUFFER_SIZE, Trajectory
from lilo_common.state import EgoState, TrackedObjects, TrafficLights
from lilo_common.vehicle import PACIFICA, VehicleParameters

if TYPE_CHECKING:
    from lilo_common.maps.map_api import MapAPI


class HistoryBuffer:
    """The planner's rolling 2 s window: the last 22 (ego state, observation) pairs, oldest first.

    nuPlan sizes it int((2.0 + 0.1) / 0.1) + 1 = 22. It starts from the scenario's logged history plus the
    current state (21 samples for a 20-sample history) and then rolls.
    """

    def __init__(self, ego_states: list[EgoState], observations: list[TrackedObjects], size: int = HISTORY_BUFFER_SIZE):
        if len(ego_states) != len(observations) or not ego_states:
            raise ValueError('the history buffer needs as many ego states as observations, at least one')
        self.ego: deque[EgoState] = deque(ego_states[-size:], maxlen=size)
        self.observations: deque[TrackedObjects] = deque(observations[-size:], maxlen=size)

    def append(self, ego_state: EgoState, observation: TrackedObjects) -> None:
        self.ego.append(ego_state)
        self.observations.append(observation)

    def __len__(self) -> int:
        return len(self.ego)


@dataclass
class SimulationHistory:
    """A finished (or failed part-way) closed-loop run of one planner on one scenario."""

    scenario_token: str
    planner_name: str
    time_us: np.ndarray  # (N,) int64
    ego_states: np.ndarray  # (N, 11) rear axle, StateIndex layout
    observations: list[TrackedObjects]
    traffic_lights: list[TrafficLights] = field(default_factory=list)
    trajectories: list[Trajectory] = field(default_factory=list)
    map_api: MapAPI | None = None
    timing: dict = field(default_factory=dict)  # planner_s, sim_s (controller + bookkeeping), steps
    vehicle: VehicleParameters = PACIFICA

    def __post_init__(self):
        self.time_us = np.asarray(self.time_us, dtype=np.int64)
        self.ego_states = np.asarray(self.ego_states, dtype=float)
        if len(self.time_us) != len(self.ego_states) or len(self.observations) != len(self.time_us):
            raise ValueError(
                f'history of {self.scenario_token}: {len(self.time_us)} times, '
                f'{len(self.ego_states)} ego states, {len(self.observations)} observations'
            )

    def __len__(self) -> int:
        return len(self.time_us)

    def ego_state(self, index: int) -> EgoState:
        return EgoState.from_array(int(self.time_us[index]), self.ego_states[index])
